"""The paper's chattering claim, measured as fronts: force-tracking error against the power above 100 Hz of
the valve command, the spool and the force, for the backstepping-SMC and the valve-blind SMC, each with
the same sampling budget over all of its gains, at 5 Hz and 20 Hz, under nine conditions.

Every run is paper-fig4 in the ideal world (8 N at `--frequencies`, Kd = 1.10 ± 0.15 N/mm, piston held, default sensor
noise, seed 1), `--duration` s after the 0.2 s settle, metrics after 0.5 s. Per controller, condition
and frequency the same `--samples` gain sets: the defaults plus a Latin-hypercube sample (seeded, the
same points under every condition), log-uniform over `SPACES`:

* backstepping: η1, φ1, η2, φ2, the cross-term weight w× and the dead-zone slope floor (λ = 60 1/s);
* valve-blind SMC: η and φ (φ up to 20 kPa; λ = 60 1/s).

Conditions (one change from the nominal each): the plant's spool τv 5 / 10 ms (controller told);
control rate 500 Hz / 1 kHz (nominal 2 kHz); a one-tick delay between the controller and the valves (the
command computed at tick k is applied at tick k + 1, by `OneTickDelay` around the controller); the
controller's τv (observer and eq. 28) 30 % above / below the plant's 1.5 ms; the plant's valve dead zone
wider than the controller's curve (eq. 15's tanh offset 4.8 instead of 3.6: Av = 0.01 mm² at |z| ≈ 0.10
instead of 0.08). The valve-blind SMC has no τv, so for it the two observer conditions are the nominal
runs (not rerun).

Power above 100 Hz: one-sided Welch PSD (segments of 1/8 s) of each signal after the transient,
integrated from 100 Hz to the control rate's Nyquist frequency, mean of both chambers for command and
spool (command², z²; force: N²). Between control rates the band differs, so compare controllers within a
condition. Per condition the table gives each controller's best error and, at the matched error e* (the
larger of the two best errors: the best both reach), the least power of the runs at least that accurate,
then which front is lower over the common error range (e* up to the smaller of the two fronts' largest
errors, 25 log-spaced levels): "backstepping" or "SMC" if one is lower throughout, otherwise "crossing"
with the share of the levels where the backstepping's is lower. Unstable runs and runs with a
non-finite error are left off the fronts.

    python benchmarks/chattering.py [--samples N] [--jobs J] [--duration S] [--frequencies 5 20]
                                    [--conditions NAME ...] [--csv PATH] [--png PATH]
    python benchmarks/chattering.py --from-csv PATH [--png PATH]   # the table (and picture) of a saved run

The PNG needs matplotlib (`pip install -e .[plot]`).
"""

from __future__ import annotations

import argparse
import csv
import functools
import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.signal import welch
from scipy.stats import qmc

HF_HZ = 100.0
KINDS = ("backstepping", "smc")
LABEL = {"backstepping": "backstepping", "smc": "valve-blind SMC"}
SIGNALS = {"command": ("valve_a_command", "valve_b_command"), "spool": ("spool_a", "spool_b"),
           "force": ("force_n",)}
SPACES = {  # log-uniform bounds per gain
    "backstepping": {"eta_1_pa_s": (2e5, 1e7), "phi_1_pa": (5e2, 2e4), "eta_2_m2_s": (5e-5, 2e-3),
                     "phi_2_m2": (5e-8, 1e-6), "cross_weight_m4_pa2": (1e-23, 1e-20),
                     "area_slope_floor_m2": (2e-7, 3e-6)},
    "smc": {"eta_pa_s": (2e5, 2e7), "phi_pa": (5e2, 2e4)},
}
NOMINAL_AREA_OFFSET = 3.6  # eq. 15's tanh offset h of the bench valve


@dataclass(frozen=True)
class Condition:
    """One change from the nominal bench: scenario overrides (the plant), the controller's τv relative to
    the plant's, the loop delay in ticks. The controller always keeps the nominal valve-area curve."""

    overrides: tuple[str, ...] = ()
    controller_tau_factor: float = 1.0
    delay_ticks: int = 0
    valve_blind_same_as_nominal: bool = False


def _wider_dead_zone() -> str:
    from orthosim.actuator import PneumaticParams

    coeffs = PneumaticParams().valve.valve_area
    return "plant.valve_area=[" + ", ".join(repr(c) for c in (*coeffs[:6], 4.8)) + "]"


CONDITIONS = {
    "nominal": Condition(),
    "τv 5 ms": Condition(("plant.valve_tau=0.005",)),
    "τv 10 ms": Condition(("plant.valve_tau=0.01",)),
    "500 Hz": Condition(("control_rate_hz=500",)),
    "1 kHz": Condition(("control_rate_hz=1000",)),
    "1-tick delay": Condition(delay_ticks=1),
    "observer τv +30 %": Condition(controller_tau_factor=1.3, valve_blind_same_as_nominal=True),
    "observer τv −30 %": Condition(controller_tau_factor=0.7, valve_blind_same_as_nominal=True),
    "dead zone wider": Condition((_wider_dead_zone(),)),
}


class OneTickDelay:
    """A controller whose outputs reach the valves one tick late: `step` returns the previous call's
    output (the first call after `reset` returns its own, there being no earlier one)."""

    def __init__(self, inner):
        self.inner = inner
        self._held = None

    def reset(self, batch_size: int) -> None:
        self.inner.reset(batch_size)
        self._held = None

    def step(self, measurement, reference):
        out = self.inner.step(measurement, reference)
        held, self._held = (self._held if self._held is not None else out), out
        return held


def gain_samples(kind: str, n: int, seed: int = 0) -> list[dict[str, float]]:
    """The defaults plus n − 1 Latin-hypercube points, log-uniform over SPACES[kind]."""
    from orthosim.control import controller_options

    space = SPACES[kind]
    defaults = controller_options(kind)()
    points = [{k: float(getattr(defaults, k)) for k in space}]
    if n > 1:
        unit = qmc.LatinHypercube(d=len(space), seed=seed).random(n - 1)
        lo = np.log([b[0] for b in space.values()])
        hi = np.log([b[1] for b in space.values()])
        points += [dict(zip(space, map(float, np.exp(lo + u * (hi - lo))))) for u in unit]
    return points


def hf_power(traces, columns, rate_hz: float, t0_s: float) -> float:
    """Mean over `columns` of the power above HF_HZ after t0_s (one-sided Welch PSD, 1/8 s segments)."""
    keep = traces["time_s"] >= t0_s
    out = []
    for col in columns:
        f, pxx = welch(np.asarray(traces[col])[keep], fs=rate_hz, nperseg=max(16, int(rate_hz / 8)))
        band = f >= HF_HZ
        out.append(np.trapezoid(pxx[band], f[band]))
    return float(np.mean(out))


@functools.lru_cache(maxsize=1)
def _bench_params():
    from orthosim.actuator import PneumaticParams
    from orthosim.sims.engine.loop import build_model
    from orthosim.sims.input.scenario import load_scenario

    return PneumaticParams.from_model(build_model(load_scenario("paper-fig4", ["world=ideal"])), 0)


def evaluate(task: tuple) -> dict[str, float]:
    """One run: (kind, gains, condition name, frequency Hz, duration s) → error and powers."""
    from orthosim.sims.engine.api import run_scenario
    from orthosim.sims.engine.loop import make_controller_and_sensors
    from orthosim.sims.input.scenario import load_scenario

    kind, gains, cond_name, frequency_hz, duration_s = task
    cond = CONDITIONS[cond_name]
    overrides = ["world=ideal", f"reference.force.frequency_hz={frequency_hz!r}", f"controller.type={kind}",
                 *(f"controller.{k}={v!r}" for k, v in gains.items()), *cond.overrides]
    scenario = load_scenario("paper-fig4", overrides)
    plant_tau = float(dict(scenario.plant).get("valve_tau", _bench_params().valve.valve_tau))
    believed = _bench_params().with_values(valve_tau=plant_tau * cond.controller_tau_factor)
    controller, sensors = make_controller_and_sensors(scenario, believed)
    if cond.delay_ticks:
        controller = OneTickDelay(controller)
    result = run_scenario(scenario, duration_s=duration_s, rrd=False, controller=controller, sensors=sensors)
    m, tr = result.metrics, result.traces
    rate, t0 = m["run"]["control_rate_hz"], m["transient_s"]
    err = m["force_rms_error_pct"]
    row = {"error_pct": float(err) if m["stable"] and err is not None and math.isfinite(err) else math.inf}
    for name, cols in SIGNALS.items():
        row[name] = hf_power(tr, cols, rate, t0)
    return row


# ----------------------------------------------------------------------------------------------------
# Fronts and the comparison


def least_power(rows, signal: str, error_pct: float) -> float:
    """The least `signal` power among runs with error ≤ error_pct (inf if none)."""
    vals = [r[signal] for r in rows if r["error_pct"] <= error_pct]
    return min(vals) if vals else math.inf


def front(rows, signal: str):
    """The Pareto front (error, power; both minimised) of the finite runs, sorted by error."""
    from orthosim.sims.workflows.tune import pareto_mask

    pts = np.array([(r["error_pct"], r[signal]) for r in rows if math.isfinite(r["error_pct"])])
    if len(pts) == 0:
        return pts.reshape(0, 2)
    pts = pts[pareto_mask(pts)]
    return pts[np.argsort(pts[:, 0])]


def compare(bs_rows, smc_rows, signal: str) -> dict:
    """Matched-error powers and which front is lower over the common error range."""
    fb, fs = front(bs_rows, signal), front(smc_rows, signal)
    if len(fb) == 0 or len(fs) == 0:
        return {"e_star": math.nan, "bs": math.nan, "smc": math.nan, "verdict": "no stable runs"}
    e_star = max(fb[0, 0], fs[0, 0])
    e_hi = min(fb[-1, 0], fs[-1, 0])
    grid = np.geomspace(e_star, max(e_hi, e_star), 25)
    ratio = np.array([least_power(smc_rows, signal, e) / least_power(bs_rows, signal, e) for e in grid])
    lower = float(np.mean(ratio > 1))
    verdict = ("backstepping" if lower == 1 else "SMC" if lower == 0 and (ratio < 1).all()
               else f"crossing ({lower:.0%} BS)")
    return {"e_star": e_star, "bs": least_power(bs_rows, signal, e_star),
            "smc": least_power(smc_rows, signal, e_star), "verdict": verdict}


def table(results, conditions, frequencies) -> str:
    lines = ["| condition | f (Hz) | best error BS / SMC (%) | e* (%) | command BS / SMC | spool BS / SMC | "
             "force (N²) BS / SMC | lower front: command; spool; force |",
             "|---|---:|---:|---:|---:|---:|---:|---|"]
    for cond in conditions:
        for f in frequencies:
            bs, smc = results[(cond, f, "backstepping")], results[(cond, f, "smc")]
            best = [min(r["error_pct"] for r in rows) for rows in (bs, smc)]
            c = {s: compare(bs, smc, s) for s in SIGNALS}
            cells = " | ".join(f"{c[s]['bs']:.2e} / {c[s]['smc']:.2e}" for s in SIGNALS)
            lines.append(f"| {cond} | {f:g} | {best[0]:.3f} / {best[1]:.3f} | {c['command']['e_star']:.3f} | "
                         f"{cells} | {'; '.join(c[s]['verdict'] for s in SIGNALS)} |")
    return "\n".join(lines)


def write_csv(path: str, results, gains) -> None:
    from orthosim.sims.output.traces import atomic_write_text
    import io

    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["condition", "frequency_hz", "controller", "sample", "gains", "error_pct", *SIGNALS])
    for (cond, f, kind), rows in results.items():
        for i, r in enumerate(rows):
            w.writerow([cond, f, kind, i, " ".join(f"{k}={v:.4g}" for k, v in gains[kind][i].items()),
                        r["error_pct"], *(r[s] for s in SIGNALS)])
    atomic_write_text(path, buf.getvalue())


def read_csv(path: str):
    """The results of a `--csv` file: {(condition, frequency, controller): [rows]}, in file order."""
    results: dict = {}
    with open(path, newline="") as fh:
        for rec in csv.DictReader(fh):
            key = (rec["condition"], float(rec["frequency_hz"]), rec["controller"])
            results.setdefault(key, []).append({"error_pct": float(rec["error_pct"]),
                                                **{s: float(rec[s]) for s in SIGNALS}})
    return results


def plot(path: str, results, conditions, frequencies) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    fig, axes = plt.subplots(len(SIGNALS) * len(frequencies), len(conditions),
                             figsize=(2.3 * len(conditions), 2.0 * len(SIGNALS) * len(frequencies)),
                             squeeze=False)
    for j, cond in enumerate(conditions):
        for i, f in enumerate(frequencies):
            for k, s in enumerate(SIGNALS):
                ax = axes[i * len(SIGNALS) + k, j]
                best = max(min(r["error_pct"] for r in results[(cond, f, kind)]) for kind in KINDS)
                for kind, color in zip(KINDS, ("C0", "C3")):
                    rows = results[(cond, f, kind)]
                    pts = np.array([(r["error_pct"], r[s]) for r in rows if math.isfinite(r["error_pct"])])
                    fr = front(rows, s)
                    if len(pts):
                        ax.scatter(pts[:, 0], pts[:, 1], s=4, color=color, alpha=0.3)
                    if len(fr):
                        ax.step(fr[:, 0], fr[:, 1], where="post", color=color, marker=".", ms=3,
                                label=LABEL[kind])
                ax.set_xscale("log")
                if math.isfinite(best):
                    ax.set_xlim(right=10 * best)
                ax.set_yscale("log")
                ax.xaxis.set_minor_formatter(NullFormatter())
                ax.yaxis.set_minor_formatter(NullFormatter())
                ax.tick_params(labelsize=6)
                if i == 0 and k == 0:
                    ax.set_title(cond, fontsize=8)
                if j == 0:
                    ax.set_ylabel(f"{f:g} Hz: {s} > {HF_HZ:g} Hz", fontsize=7)
                if i == len(frequencies) - 1 and k == len(SIGNALS) - 1:
                    ax.set_xlabel("force RMS error (%)", fontsize=7)
    axes[0, 0].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=32, help="gain sets per controller, condition, frequency")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--duration", type=float, default=1.5, help="simulated s per run after settling")
    ap.add_argument("--frequencies", type=float, nargs="+", default=[5.0, 20.0])
    ap.add_argument("--conditions", nargs="+", default=list(CONDITIONS), choices=list(CONDITIONS))
    ap.add_argument("--seed", type=int, default=0, help="Latin-hypercube seed")
    ap.add_argument("--csv", help="write every run (gains, error, powers) here")
    ap.add_argument("--png", help="write the fronts picture here (needs matplotlib)")
    ap.add_argument("--from-csv", metavar="PATH", help="no runs: tabulate (and plot) a saved --csv file")
    args = ap.parse_args()
    if args.from_csv:
        results = read_csv(args.from_csv)
        conditions = list(dict.fromkeys(c for c, _, _ in results))
        frequencies = list(dict.fromkeys(f for _, f, _ in results))
        print(table(results, conditions, frequencies))
        if args.png:
            plot(args.png, results, conditions, frequencies)
        return 0
    if args.samples < 1:
        print("chattering: error: --samples must be >= 1", file=sys.stderr)
        return 2
    from orthosim.sims.workflows.parallel import run_ordered

    gains = {kind: gain_samples(kind, args.samples, args.seed) for kind in KINDS}
    keys, tasks = [], []
    for cond in args.conditions:
        for f in args.frequencies:
            for kind in KINDS:
                if kind == "smc" and CONDITIONS[cond].valve_blind_same_as_nominal:
                    continue
                for i, g in enumerate(gains[kind]):
                    keys.append((cond, f, kind))
                    tasks.append((kind, g, cond, f, args.duration))
    start = time.perf_counter()
    raw: list = [None] * len(tasks)
    done = [0]

    def report(_i):
        done[0] += 1
        if done[0] % 50 == 0 or done[0] == len(tasks):
            print(f"  {done[0]}/{len(tasks)} runs, {time.perf_counter() - start:.0f} s", file=sys.stderr, flush=True)

    run_ordered(evaluate, tasks, raw, args.jobs, report=report,
                crash=lambda i, exc: {"error_pct": math.inf, **{s: math.nan for s in SIGNALS}})
    results: dict = {}
    for key, r in zip(keys, raw):
        results.setdefault(key, []).append(r)
    for cond in args.conditions:
        if CONDITIONS[cond].valve_blind_same_as_nominal:
            for f in args.frequencies:
                results[(cond, f, "smc")] = results[("nominal", f, "smc")] if "nominal" in args.conditions \
                    else [evaluate(("smc", g, "nominal", f, args.duration)) for g in gains["smc"]]
    runtime = time.perf_counter() - start
    print(f"Fronts of force RMS error against power above {HF_HZ:g} Hz, {args.samples} gain sets per controller, "
          f"condition and frequency, {len(tasks)} runs of {args.duration:g} s "
          f"(`python benchmarks/chattering.py --samples {args.samples}`):\n")
    print(table(results, args.conditions, args.frequencies))
    print(f"\nruntime {runtime:.0f} s on {args.jobs} worker(s) (shared machine)")
    if args.csv:
        write_csv(args.csv, results, gains)
    if args.png:
        plot(args.png, results, args.conditions, args.frequencies)
    return 0


if __name__ == "__main__":
    sys.exit(main())
