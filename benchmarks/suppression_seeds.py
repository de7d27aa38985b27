"""Suppression over many seeds and over tremors that are not built-ins: median and worst per case.

    python benchmarks/suppression_seeds.py                        # built-ins and the extra cases, seeds 101–110
    python benchmarks/suppression_seeds.py --strategies torque --cases tremor-severe
    python benchmarks/suppression_seeds.py --set 'uncertainty.wrist_inertia=0.3' --write

Each case is a built-in tremor scenario, or tremor-severe / tremor-voluntary with overrides (the
`EXTRA` cases: 3–12 Hz, 0.03–0.5 N·m, harmonics up to 40 %, holding, point-to-point and 0.5 Hz movements).
Per case and strategy the seeds run as one batch (`orthosim.sims.engine.batch.run_batch`), each against its
own orthosis-off baseline. Columns (definitions: sims/output/tremor_metrics.py): reduction at the fundamental
and the 2nd harmonic (dB, median / worst), the estimator's lock-on (s, median / worst), the opposing
resistance (N RMS), the voluntary-error change (%, worst magnitude), air (SLPM) and the in-loop force
tracking error (% of the demand's RMS), medians unless named. `--set` applies to every case (e.g. the
wearer's uncertainty); `--write` replaces the table in docs/tremor.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import re
import sys
import time
from pathlib import Path

import numpy as np

BUILTIN = ("tremor-severe", "tremor-voluntary", "tremor-mild", "tremor-drift", "tremor-replay")
#: Cases that are not among the built-ins: (label, base scenario, overrides).
EXTRA = (
    ("3 Hz, 0.5 N·m, 40 % harmonic", "tremor-severe",
     ["tremor.frequency_hz=3.0", "tremor.amplitude_nm=0.5", "tremor.harmonic_ratio=0.4"]),
    ("11 Hz, 0.05 N·m", "tremor-severe", ["tremor.frequency_hz=11.0", "tremor.amplitude_nm=0.05"]),
    ("8 Hz, 0.15 N·m, point-to-point", "tremor-severe",
     ["tremor.frequency_hz=8.0", "tremor.amplitude_nm=0.15",
      'voluntary={kind="min_jerk", start_rad=-0.3, end_rad=0.3, start_s=0.5, duration_s=1.2, dwell_s=1.0, '
      'repeat=true}']),
    ("4.5 Hz, 0.3 N·m, 0.5 Hz movement", "tremor-voluntary", ["tremor.frequency_hz=4.5"]),
    ("6 Hz, 0.03 N·m, 0.5 Hz movement", "tremor-voluntary", ["tremor.amplitude_nm=0.03"]),
)
#: The damper strategies' settings (the built-ins carry the torque strategy's defaults only): the
#: tremor-band damper on the high-passed piston motion, halved at 60 °/s, and 500 N·s/m of cancellation.
DAMPER = ['orthosis.profile={kind="scheduled", damping_n_s_per_m=600.0, voluntary_speed_deg_s=60.0, '
          'lowpass_hz=1.5, velocity_lowpass_hz=17.0}', "orthosis.cancel.damping_n_s_per_m=500.0"]
SEEDS = tuple(range(101, 111))
DOC = Path(__file__).resolve().parent.parent / "docs" / "tremor.md"
START, END = "<!-- suppression-seeds:start -->", "<!-- suppression-seeds:end -->"


def _case_scenarios(base: str, overrides: list[str], strategy: str, seeds, duration: float | None):
    from orthosim.sims.input.scenario import load_scenario

    damper = [] if strategy.startswith("torque") else DAMPER
    s = load_scenario(base, damper + overrides + [f'orthosis.strategy="{strategy}"'])
    if duration is not None:
        s = s.with_duration(duration)
    return [dataclasses.replace(s, seed=seed, checks=s.checks) for seed in seeds]


def _fmt(values, worst=min, digits=1):
    v = [x for x in values if x is not None and np.isfinite(x)]
    if not v:
        return "–"
    return f"{np.median(v):.{digits}f} / {worst(v):.{digits}f}" if worst else f"{np.median(v):.{digits}f}"


def run(cases, strategies, seeds, overrides, duration):
    from orthosim.sims.engine.batch import run_batch

    rows = []
    for label, base, extra in cases:
        for strategy in strategies:
            t0 = time.perf_counter()
            results = run_batch(_case_scenarios(base, extra + overrides, strategy, seeds, duration))
            ms = [m for _, m in results]
            get = lambda k: [m.get(k) for m in ms]  # noqa: E731
            lock = [x if x is not None else np.inf for x in get("estimator_lock_on_s")]
            rows.append([
                label, strategy, _fmt(get("tremor_reduction_fundamental_db")),
                _fmt(get("tremor_reduction_harmonic2_db")),
                _fmt(lock, max, 2).replace("inf", "never"),
                _fmt(get("resistance_n_rms"), None, 2),
                _fmt([abs(x) for x in get("voluntary_error_change_pct") if x is not None], max, 1),
                _fmt(get("air_mean_slpm"), None, 2), _fmt(get("force_tracking_error_pct"), None, 1),
            ])
            print(f"  {label} / {strategy}: {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return rows


def table(rows) -> str:
    head = ("case", "strategy", "fund. dB median / worst", "2nd harm. dB median / worst",
            "lock-on s median / worst", "resistance N", "vol. error change % median / worst", "air SLPM",
            "force tracking %")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", nargs="*", help="built-in names and/or 'extra' (default: all)")
    ap.add_argument("--strategies", nargs="*", default=["cancel+stiffness", "torque"])
    ap.add_argument("--seeds", type=int, nargs="*", default=list(SEEDS))
    ap.add_argument("--set", dest="overrides", nargs="*", default=[], help="overrides for every case")
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--write", action="store_true", help="replace the table in docs/tremor.md")
    args = ap.parse_args(argv)
    chosen = args.cases or list(BUILTIN) + ["extra"]
    cases = [(name, name, []) for name in chosen if name in BUILTIN]
    if "extra" in chosen:
        cases += [(label, base, list(o)) for label, base, o in EXTRA]
    t0 = time.perf_counter()
    rows = run(cases, args.strategies, args.seeds, list(args.overrides), args.duration)
    wall = time.perf_counter() - t0
    extra = f" with `--set {' '.join(args.overrides)}`" if args.overrides else ""
    text = (table(rows) + f"\n\nSeeds {args.seeds[0]}–{args.seeds[-1]}{extra}; {len(rows) * len(args.seeds)} runs "
            f"and their baselines in {wall:.0f} s (`python benchmarks/suppression_seeds.py`).")
    print(text)
    if args.write:
        doc = DOC.read_text()
        if START not in doc or END not in doc:
            print(f"{DOC}: no {START} … {END} markers", file=sys.stderr)
            return 2
        new = re.sub(re.escape(START) + ".*?" + re.escape(END), START + "\n" + text + "\n" + END, doc, flags=re.S)
        DOC.write_text(new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
