"""The ideal vs realistic table of docs/robustness.md ("The realistic world").

    python benchmarks/world_table.py            # print the markdown table (and the wall time)
    python benchmarks/world_table.py --write    # also replace the table in docs/robustness.md
    python benchmarks/world_table.py --jobs 1
    python benchmarks/world_table.py --parts tremor-severe [--write]   # each part of the realistic set alone
    python benchmarks/world_table.py --realistic-set plant.line_length=0.3   # more in the realistic columns

Each case runs with `world = "ideal"`, with `world = "realistic"` (one draw: the scenario seed's) and in
the realistic world without the controller's delay predictor (`controller.predict_ticks = 0`):
paper-fig4 at 5 Hz (force and stiffness error) and at 20 Hz (force error, amplitude ratio, phase lag),
force-sweep (the −3 dB bandwidth), tremor-severe and tremor-voluntary (with their orthosis-off baselines
in the same world: reduction at the fundamental and the 2nd harmonic, resistance, voluntary error, lock-on,
air, the in-loop force tracking). With `--parts SCENARIO`, the scenario instead runs ideal, with each part
of the realistic world alone (the same draw: each part's slots are drawn whatever the other keys; the delay
also without the predictor), and realistic (with and without). `--realistic-set` adds overrides to every
realistic run (e.g. the plant-side keys of docs/pneumatic.md). Metric definitions:
sims/output/metrics.py, sims/output/tremor_metrics.py.
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

#: (column, overrides): the two worlds, and the realistic one without the controller's delay predictor
NO_PREDICTOR = "controller.predict_ticks=0"
COLUMNS = (("ideal", ["world=ideal"]), ("realistic", ["world=realistic"]),
           ("realistic, no predictor", ["world=realistic", NO_PREDICTOR]))
TREMOR_METRICS = [("tremor_reduction_fundamental_db", "fundamental dB", 1),
                  ("tremor_reduction_harmonic2_db", "2nd harmonic dB", 1), ("resistance_n_rms", "resistance N RMS", 2),
                  ("voluntary_error_deg", "voluntary error °", 3), ("estimator_lock_on_s", "lock-on s", 2),
                  ("air_mean_slpm", "air SLPM", 1), ("force_tracking_error_pct", "force tracking % of demand", 1)]
#: (case label, scenario, overrides, [(metric, label, digits)])
CASES = (
    ("paper-fig4, 5 Hz", "paper-fig4", [], [("force_rms_error_pct", "force error % of 8 N", 2),
                                            ("stiffness_rms_error_n_per_mm", "stiffness error N/mm", 4)]),
    ("paper-fig4, 20 Hz", "paper-fig4", ["reference.force.frequency_hz=20"],
     [("force_rms_error_pct", "force error % of 8 N", 2), ("force_amplitude_ratio", "amplitude ratio", 3),
      ("force_phase_lag_deg", "phase lag °", 2)]),
    ("force-sweep", "force-sweep", [], [("force_bandwidth_3db_hz", "−3 dB bandwidth Hz", 0)]),
    ("tremor-severe", "tremor-severe", [], TREMOR_METRICS),
    ("tremor-voluntary", "tremor-voluntary", [], TREMOR_METRICS),
)
DOC = Path(__file__).resolve().parent.parent / "docs" / "robustness.md"
MARKERS = {"table": ("<!-- world-table:start -->", "<!-- world-table:end -->"),
           "parts": ("<!-- world-parts:start -->", "<!-- world-parts:end -->")}


def parts() -> list[tuple[str, list[str]]]:
    """(label, overrides) of each part of the realistic world alone, between ideal and realistic."""
    from orthosim.sims.input import uncertainty as unc

    def keys(*names):
        return [f"uncertainty.{k}={unc.REALISTIC_RANGES[k]}" for k in names]

    ideal = ["world=ideal"]  # each part on the ideal world (the built-ins are realistic)
    delay = ideal + [f"controller.delay_ticks={unc.REALISTIC_DELAY_TICKS}"]
    return [("ideal", ideal), (f"delay {unc.REALISTIC_DELAY_TICKS} tick", delay),
            (f"delay {unc.REALISTIC_DELAY_TICKS} tick, no predictor", delay + [NO_PREDICTOR]),
            ("valves", ideal + keys("valve_tau", "valve_area", "valve_dead_zone")),
            ("sensor offsets and drift", ideal + keys("pressure_offset_pa", "pressure_drift_pa_s")),
            ("valve null leak", ideal + [f"plant.{k}={v}" for k, v in unc.REALISTIC_PLANT.items()]),
            ("wearer", ideal + [f"uncertainty.{k}={unc.REALISTIC_WEARER}" for k in unc.WEARER_KEYS]),
            ("realistic", ["world=realistic"]), ("realistic, no predictor", ["world=realistic", NO_PREDICTOR])]


def _run(job):
    key, name, overrides = job
    from orthosim.sims.engine.api import run_scenario

    return key, run_scenario(name, overrides=overrides, rrd=False).metrics


def _cell(value, digits):
    return "–" if value is None else f"{value:.{digits}f}"


def table(results) -> str:
    lines = ["| case | metric | " + " | ".join(c for c, _ in COLUMNS) + " |", "|---" * (len(COLUMNS) + 2) + "|"]
    for index, (label, _, _, metrics) in enumerate(CASES):
        for key, text, digits in metrics:
            cells = [_cell(results[index, column].get(key), digits) for column, _ in COLUMNS]
            lines.append(f"| {label} | {text} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def parts_table(name: str, results) -> str:
    metrics = next((m for _, n, _, m in CASES if n == name), TREMOR_METRICS)
    lines = [f"| {name} | " + " | ".join(text for _, text, _ in metrics) + " |",
             "|---" * (len(metrics) + 1) + "|"]
    for label, _ in parts():
        lines.append(f"| {label} | " + " | ".join(_cell(results[label].get(k), d) for k, _, d in metrics) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--parts", metavar="SCENARIO", help="each part of the realistic world alone on SCENARIO")
    ap.add_argument("--write", action="store_true", help=f"replace the table in {DOC}")
    ap.add_argument("--realistic-set", metavar="KEY=VALUE", nargs="+", default=[],
                    help="overrides added to every realistic run")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    def extra(label):
        return args.realistic_set if label.startswith("realistic") else []

    if args.parts:
        jobs = [(label, args.parts, overrides + extra(label)) for label, overrides in parts()]
    else:
        jobs = [((i, column), name, [*overrides, *world, *extra(column)])
                for i, (_, name, overrides, _) in enumerate(CASES) for column, world in COLUMNS]
    with ProcessPoolExecutor(args.jobs) as pool:
        results = dict(pool.map(_run, jobs))
    wall = time.perf_counter() - t0
    command = ("python benchmarks/world_table.py" + (f" --parts {args.parts}" if args.parts else "")
               + (" --realistic-set " + " ".join(args.realistic_set) if args.realistic_set else ""))
    text = (parts_table(args.parts, results) if args.parts else table(results)) + (
        f"\n\n{len(results)} runs (tremor runs with their baselines), {wall:.0f} s wall time on {args.jobs} "
        f"processes (`{command}`).")
    print(text)
    if args.write:
        from orthosim.sims.output.traces import atomic_write_text

        start, end = MARKERS["parts" if args.parts else "table"]
        doc = DOC.read_text()
        if start not in doc or end not in doc:
            print(f"{DOC}: no {start} … {end} markers; table not written", file=sys.stderr)
            return 1
        atomic_write_text(DOC, re.sub(re.escape(start) + ".*?" + re.escape(end),
                                      lambda _: f"{start}\n{text}\n{end}", doc, flags=re.S))
    return 0


if __name__ == "__main__":
    sys.exit(main())
