"""`orthosim montecarlo`: many runs of one scenario, each with its own plant drawn from `[uncertainty]`.

    orthosim montecarlo [SCENARIO] --runs N [--jobs J] [--out DIR] [--first-draw K] [--vary-seed]
                        [--duration S] [--set KEY=VALUE ...]

Run i (i = 0 … N−1) is the scenario with `uncertainty.seed = K + i` (a new plant, sensor-noise level and
friction each run; sims/input/uncertainty.py). The scenario's own `[uncertainty]` ranges are used, or the
issue's (`uncertainty.ISSUE_RANGES`: α ±15 %, dead volumes ±30 %, discharge coefficient ±20 %, supply
±10 %, friction ×/÷3, sensor noise ×1–3) when it has none. The scenario seed (tremor realisation,
sensor-noise sequence) stays fixed unless `--vary-seed` (then seed = scenario seed + i as well). Tremor
scenarios run their orthosis-off baseline on the same perturbed plant each time, in batches of up to
`BATCH_RUNS` runs per worker (`batch.run_batch`: each draw its own compiled model in one
`mujoco.batch.Batch`; every run's metrics those of `orthosim run` of its draw, bit for bit) unless their
draws cannot share a loop (a drawn sensor noise or delay, `batch.draws_share_a_loop`: then one by one).

Writes DIR/runs.csv (one row per run: draw, factors, status, metrics), DIR/summary.json (per metric:
mean, std, min, p5, p50, p95, max over the runs that finished; failures counted and listed),
DIR/distributions.rrd (a histogram per metric, `orthosim view DIR`) and prints the summary; the files
atomically, after the last run (Ctrl-C: the runs finished so far, with
`"interrupted": true` in summary.json, exit 130). A run fails when it
raises (e.g. `SimulationDiverged`, naming the time and quantity) or ends unstable. Exit status 0 no
failure, 1 at least one failure, 2 bad input. Default DIR: runs/montecarlo-<scenario name>.

Python: `run_montecarlo(scenario, runs, jobs=2, out_dir=None)` returns (rows, summary).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import sys
import time
import traceback
from pathlib import Path
from typing import TYPE_CHECKING, Any

from orthosim.sims.workflows.parallel import run_ordered

if TYPE_CHECKING:  # the parser is built in sims/cli.py
    import argparse

#: Metrics summarised (those a run does not report are left out of its row).
METRICS = (
    "tremor_reduction_fundamental_db", "tremor_reduction_harmonic2_db", "tremor_reduction_band_db",
    "tremor_amplitude_deg", "tremor_amplitude_baseline_deg", "resistance_n_rms", "voluntary_error_deg",
    "estimator_lock_on_s", "force_rms_error_n", "force_rms_error_pct", "stiffness_rms_error_n_per_mm",
    "clipped_fraction", "air_mean_slpm", "peak_force_n",
)


def draw_scenario(scenario, i: int, first_draw: int = 0, vary_seed: bool = False):
    """The scenario of run i: its uncertainty ranges (or the issue's) with seed first_draw + i."""
    from orthosim.sims.input.uncertainty import ISSUE_RANGES, Uncertainty

    u = scenario.uncertainty if scenario.uncertainty is not None else Uncertainty(**ISSUE_RANGES)
    u = dataclasses.replace(u, seed=first_draw + i)
    seed = scenario.seed + i if vary_seed else scenario.seed
    return dataclasses.replace(scenario, uncertainty=u, seed=seed, checks=scenario.checks)


#: Runs of a tremor scenario simulated together in a worker, as one `batch.run_batch` (each on its own
#: draw's model; docs/robustness.md, "Monte Carlo"). Larger batches amortise more of the loop's Python per
#: tick (docs/tuning.md, "Throughput") and hold more recordings in memory (a worker peaks at ≈ 0.8 GB with
#: 32 runs of tremor-severe's 8 s).
BATCH_RUNS = 32


def _draw_row(scenario) -> dict[str, Any]:
    from orthosim.sims.input.uncertainty import sample

    draw = sample(scenario).as_dict()
    row: dict[str, Any] = {"draw": draw.pop("seed"), "seed": scenario.seed}
    row.update(draw)
    return row


def _metrics_row(scenario, metrics: dict[str, Any], wall_time_s: float) -> dict[str, Any]:
    row = _draw_row(scenario)
    stable = bool(metrics.get("stable", False))
    row.update(status="ok" if stable else "unstable", error="" if stable else "the run ended unstable",
               passed=bool(metrics.get("passed", False)), wall_time_s=wall_time_s)
    for k in METRICS:
        if isinstance(metrics.get(k), (int, float)) and not isinstance(metrics.get(k), bool):
            row[k] = float(metrics[k])
    return row


def _run_one(scenario) -> dict[str, Any]:
    """One perturbed run: a flat row."""
    from orthosim.sims.engine.api import run_scenario

    t0 = time.perf_counter()
    try:
        r = run_scenario(scenario, rrd=False)
    except Exception as exc:  # noqa: BLE001 — every failure is counted, with its message
        row = _draw_row(scenario)
        row.update(status="error", error=f"{type(exc).__name__}: {exc}", wall_time_s=time.perf_counter() - t0)
        if not isinstance(exc, RuntimeError):
            row["error_detail"] = traceback.format_exc(limit=5)
        return row
    return _metrics_row(scenario, r.metrics, time.perf_counter() - t0)


def _batched(scenario) -> bool:
    """The draws run in batches: a tremor scenario whose draws can share one loop."""
    from orthosim.sims.engine.batch import draws_share_a_loop

    return scenario.has_wearer and draws_share_a_loop(scenario.uncertainty)


def _run_chunk(scenarios: list) -> list[dict[str, Any]]:
    """Perturbed runs (in a worker): tremor runs as one batch on one thread (`batch.run_batch`: the metrics
    of `orthosim run`, each run with its baseline; a row's wall time is the batch's share); other runs, every
    run of a batch that raised and a batch's unstable runs one by one, as `orthosim run` (each failure then
    with its own error: a batch has no guard to name the quantity that diverged)."""
    if len(scenarios) > 1 and scenarios[0].has_wearer:
        from orthosim.sims.engine.batch import run_batch

        t0 = time.perf_counter()
        try:
            results = run_batch(scenarios, nthread=1)
        except Exception:  # noqa: BLE001 — the runs alone tell which one failed and how
            pass
        else:
            share = (time.perf_counter() - t0) / len(scenarios)
            rows = [_metrics_row(s, metrics, share) for s, (_, metrics) in zip(scenarios, results)]
            return [_run_one(s) if r["status"] != "ok" else r for s, r in zip(scenarios, rows)]
    return [_run_one(s) for s in scenarios]


def _percentile(xs, q):
    import numpy as np

    return float(np.percentile(xs, q))


def summarise(rows: list[dict[str, Any]], scenario_name: str, ranges: dict[str, Any]) -> dict[str, Any]:
    import numpy as np

    ok = [r for r in rows if r["status"] == "ok"]
    out: dict[str, Any] = {
        "scenario": scenario_name, "runs": len(rows), "finished": len(ok),
        "failures": len(rows) - len(ok),
        "failed_runs": [{"draw": r["draw"], "status": r["status"], "error": r["error"]}
                        for r in rows if r["status"] != "ok"],
        "checks_passed": sum(bool(r.get("passed")) for r in ok),
        "uncertainty_ranges": ranges, "metrics": {},
    }
    for k in METRICS:
        xs = np.array([r[k] for r in ok if k in r and r[k] is not None and math.isfinite(r[k])])
        if not len(xs):
            continue
        out["metrics"][k] = {"n": int(len(xs)), "mean": float(xs.mean()),
                             "std": float(xs.std(ddof=1)) if len(xs) > 1 else 0.0, "min": float(xs.min()),
                             "p5": _percentile(xs, 5), "p50": _percentile(xs, 50), "p95": _percentile(xs, 95),
                             "max": float(xs.max())}
    worst = [r for r in ok if "tremor_reduction_fundamental_db" in r]
    if worst:
        w = min(worst, key=lambda r: r["tremor_reduction_fundamental_db"])
        out["worst_tremor_reduction_run"] = {k: w[k] for k in w if k != "error_detail"}
    return out


def run_montecarlo(scenario, runs: int, *, jobs: int = 2, out_dir: str | Path | None = None,
                   first_draw: int = 0, vary_seed: bool = False, progress=None):
    """Run `runs` perturbed copies of `scenario` (a `Scenario`) on `jobs` processes: (rows, summary)."""
    from orthosim.sims.input.uncertainty import ISSUE_RANGES

    scenarios = [draw_scenario(scenario, i, first_draw, vary_seed) for i in range(runs)]
    rows: list[dict[str, Any] | None] = [None] * runs
    jobs = max(1, min(int(jobs), runs))
    size = min(BATCH_RUNS, math.ceil(runs / jobs)) if runs and _batched(scenarios[0]) else 1
    chunks = [list(range(first, min(first + size, runs))) for first in range(0, runs, size)]
    chunk_rows: list[list[dict[str, Any]] | None] = [None] * len(chunks)
    t0 = time.perf_counter()

    def finish(done_rows, interrupted=False):
        ranges = dataclasses.asdict(scenarios[0].uncertainty) if scenarios else dict(ISSUE_RANGES)
        ranges.pop("seed", None)
        summary = summarise(done_rows, scenario.name, ranges)
        summary.update(first_draw=first_draw, vary_seed=vary_seed, jobs=jobs, duration_s=scenario.duration_s,
                       wall_time_s=time.perf_counter() - t0, requested_runs=runs, interrupted=interrupted)
        if out_dir is not None:
            write_outputs(Path(out_dir), done_rows, summary)
        return summary

    def report(c: int) -> None:
        for i, r in zip(chunks[c], chunk_rows[c]):
            rows[i] = r
            if progress is None:
                continue
            done = sum(x is not None for x in rows)
            red = r.get("tremor_reduction_fundamental_db")
            what = r["error"] if r["status"] != "ok" else (
                f"{red:.2f} dB (2nd harmonic {r.get('tremor_reduction_harmonic2_db', float('nan')):.2f} dB)"
                if red is not None else f"force error {r.get('force_rms_error_n', float('nan')):.3g} N")
            print(f"[{done}/{runs}] draw {r['draw']}: {r['status']} {what} ({r['wall_time_s']:.1f} s)",
                  file=progress, flush=True)

    def crash(c: int, exc: BaseException) -> list[dict[str, Any]]:
        return [{"draw": scenarios[i].uncertainty.seed, "seed": scenarios[i].seed, "status": "crash",
                 "error": f"{type(exc).__name__}: {exc}", "wall_time_s": 0.0} for i in chunks[c]]

    try:
        run_ordered(_run_chunk, [[scenarios[i] for i in chunk] for chunk in chunks], chunk_rows, jobs,
                    report=report, crash=crash)
    except KeyboardInterrupt:
        if out_dir is not None and any(r is not None for r in rows):
            finish([r for r in rows if r is not None], interrupted=True)
            raise Interrupted(sum(r is not None for r in rows), runs) from None
        raise
    return rows, finish(rows)


class Interrupted(KeyboardInterrupt):
    """Ctrl-C during a Monte Carlo run: the runs that had finished were written (summary `interrupted`)."""

    def __init__(self, done: int, runs: int):
        self.done, self.runs = done, runs
        super().__init__(f"interrupted after {done} of {runs} runs")


def write_outputs(out: Path, rows, summary) -> None:
    """runs.csv, summary.json and distributions.rrd (sims/output/pictures.py), each atomically (temporary name,
    then rename)."""
    from orthosim.sims.output.traces import atomic_write

    names: list[str] = []
    for r in rows:
        names += [k for k in r if k not in names and k != "error_detail"]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=names, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in names})
    text = buf.getvalue()
    atomic_write(out / "runs.csv", lambda f: f.write(text))
    js = json.dumps(summary, indent=2, allow_nan=False, default=str) + "\n"
    atomic_write(out / "summary.json", lambda f: f.write(js))
    from orthosim.sims.output.pictures import write_distributions  # the histograms, for `orthosim view DIR`

    write_distributions(out / "distributions.rrd", rows, summary)


def format_summary(summary: dict[str, Any]) -> str:
    lines = [f"{summary['scenario']}: {summary['runs']} perturbed runs, {summary['failures']} failed, "
             f"{summary['checks_passed']} passed their [checks] ({summary['wall_time_s']:.0f} s wall, "
             f"{summary['jobs']} jobs)"]
    lines.append(f"  {'metric':36s} {'mean':>9s} {'std':>8s} {'min':>9s} {'p5':>9s} {'p50':>9s} {'p95':>9s} {'max':>9s}")
    for k, s in summary["metrics"].items():
        lines.append(f"  {k:36s} " + " ".join(f"{s[q]:9.4g}" if q != "std" else f"{s[q]:8.3g}"
                                             for q in ("mean", "std", "min", "p5", "p50", "p95", "max")))
    for f in summary["failed_runs"][:10]:
        lines.append(f"  FAILED draw {f['draw']}: {f['status']}: {f['error']}")
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------------------
# CLI


def cmd_montecarlo(args: argparse.Namespace) -> int:
    from orthosim.sims.engine.loop import RunError
    from orthosim.sims.input.scenario import ScenarioError, load_scenario

    if args.png is not None:  # before the runs: a missing extra is bad input
        from orthosim.sims.output.pictures_png import PlotExtraMissing, require_matplotlib

        try:
            require_matplotlib()
        except PlotExtraMissing as exc:
            print(f"orthosim montecarlo: error: {exc}", file=sys.stderr)
            return 2
    try:
        scenario = load_scenario(args.scenario, args.overrides)
        if args.duration is not None:
            scenario = scenario.with_duration(args.duration)
        out = args.out if args.out is not None else Path("runs") / f"montecarlo-{scenario.name}"
        rows, summary = run_montecarlo(scenario, args.runs, jobs=args.jobs, out_dir=out,
                                    first_draw=args.first_draw, vary_seed=args.vary_seed, progress=sys.stderr)
    except ScenarioError as exc:
        print(f"orthosim montecarlo: error: {exc}", file=sys.stderr)
        return 2
    except RunError as exc:
        print(f"orthosim montecarlo: error: {exc}", file=sys.stderr)
        return 1
    except Interrupted as exc:
        print(f"orthosim montecarlo: {exc}; wrote the finished runs to {out} (summary.json: "
              f"\"interrupted\": true)", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print("orthosim montecarlo: interrupted; no output files written", file=sys.stderr)
        return 130
    print(format_summary(summary))
    print(f"  wrote {out / 'runs.csv'}, {out / 'summary.json'}, {out / 'distributions.rrd'}")
    if args.png is not None:
        from orthosim.sims.output.pictures_png import distributions_png

        print(f"  wrote {distributions_png(args.png, rows, summary)}")
    return 0 if summary["failures"] == 0 else 1
