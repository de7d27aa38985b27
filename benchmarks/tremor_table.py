"""The tremor table of docs/tremor.md ("Results"): every tremor scenario × strategy × estimator.

    python benchmarks/tremor_table.py                 # print the markdown table (and the total runtime)
    python benchmarks/tremor_table.py --write         # also replace the table in docs/tremor.md
    python benchmarks/tremor_table.py --jobs 4 --scenarios tremor-severe --duration 6

The damper strategies run with `suppression_seeds.DAMPER` (the tremor-band damper of docs/tremor.md);
`torque` with the scenarios' own settings. Each scenario's orthosis-off baseline (same scenario and seed)
is run once and shared by its rows. Rows:
reduction at the fundamental, the 2nd harmonic and over 3–12 Hz (dB, after the 2 s lock-on window),
resistance to voluntary motion (force below 2 Hz, N RMS), voluntary tracking error with / without the
orthosis (deg RMS below 2 Hz), mean air (SLPM), fraction of ticks with the request clipped, the
estimator's closed-loop lock-on time (s; "–": did not stay locked to the end) and lag (ms). Definitions:
sims/output/tremor_metrics.py.
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

SCENARIOS = ("tremor-mild", "tremor-severe", "tremor-drift", "tremor-voluntary", "tremor-replay")
STRATEGIES = ("cancel", "stiffness", "cancel+stiffness", "torque")
ESTIMATORS = ("bandpass", "wflc", "bmflc")
DOC = Path(__file__).resolve().parent.parent / "docs" / "tremor.md"
START, END = "<!-- tremor-table:start -->", "<!-- tremor-table:end -->"


def _baseline(job):
    name, duration, folder = job
    from orthosim.sims.engine.api import run_scenario

    run_scenario(name, duration_s=duration, overrides=["orthosis.mode=off"], out_dir=folder, rrd=False)
    return name, folder


def _row(job):
    name, strategy, estimator, duration, baseline = job
    from orthosim.sims.engine.api import run_scenario

    t0 = time.perf_counter()
    from suppression_seeds import DAMPER  # the damper strategies' settings (the built-ins carry the torque one's)

    damper = [] if strategy.startswith("torque") else DAMPER
    r = run_scenario(name, duration_s=duration, baseline=baseline,
                     overrides=damper + [f"orthosis.strategy={strategy}", f"orthosis.estimator={estimator}"])
    m = dict(r.metrics)
    m["wall_s"] = time.perf_counter() - t0
    return name, strategy, estimator, m


def _f(v, digits=1):
    return "–" if v is None else f"{v:.{digits}f}"


def table(rows) -> str:
    head = ("| scenario | strategy | estimator | fund. dB | 2nd harm. dB | 3–12 Hz dB | resistance N RMS "
            "| vol. error ° (off) | air SLPM | clipped | lock-on s | lag ms |")
    lines = [head, "|" + "|".join(["---"] * 12) + "|"]
    for name, strategy, estimator, m in rows:
        lines.append(
            f"| {name} | {strategy} | {estimator} | {_f(m['tremor_reduction_fundamental_db'])} "
            f"| {_f(m['tremor_reduction_harmonic2_db'])} | {_f(m['tremor_reduction_band_db'])} "
            f"| {_f(m['resistance_n_rms'], 2)} | {_f(m['voluntary_error_deg'], 2)} "
            f"({_f(m['voluntary_error_baseline_deg'], 2)}) | {_f(m['air_mean_slpm'])} "
            f"| {_f(m['clipped_fraction'], 2)} | {_f(m['estimator_lock_on_s'])} | {_f(m['estimator_lag_ms'])} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    ap.add_argument("--strategies", nargs="+", default=list(STRATEGIES))
    ap.add_argument("--estimators", nargs="+", default=list(ESTIMATORS))
    ap.add_argument("--duration", type=float, default=None, help="override every scenario's duration_s")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--write", action="store_true", help=f"replace the table in {DOC}")
    args = ap.parse_args(argv)

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="tremor-table-") as tmp, ProcessPoolExecutor(args.jobs) as pool:
        base = dict(pool.map(_baseline, [(n, args.duration, str(Path(tmp) / n)) for n in args.scenarios]))
        jobs = [(n, s, e, args.duration, base[n]) for n in args.scenarios for s in args.strategies
                for e in args.estimators]
        rows = list(pool.map(_row, jobs))
    wall = time.perf_counter() - t0
    text = table(rows)
    simulated = sum(m["run"]["simulated_s"] for *_, m in rows)
    footer = (f"\n\n{len(rows)} runs + {len(args.scenarios)} baselines, {simulated:.0f} s simulated, "
              f"{wall:.0f} s wall time on {args.jobs} processes "
              f"(`python benchmarks/tremor_table.py`).")
    print(text + footer)
    if args.write:
        doc = DOC.read_text()
        if START not in doc or END not in doc:
            print(f"{DOC}: no {START} … {END} markers; table not written", file=sys.stderr)
            return 1
        doc = re.sub(re.escape(START) + ".*?" + re.escape(END), START + "\n" + text + footer + "\n" + END,
                     doc, flags=re.S)
        DOC.write_text(doc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
