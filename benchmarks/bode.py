"""Force-tracking Bode table, 1–40 Hz, from the `force-sweep` built-in scenario (stepped sine).

    python benchmarks/bode.py [--set KEY=VALUE ...] [--out DIR] [--png PATH]

Prints a markdown table (frequency, amplitude ratio, dB, phase lag, RMS error on the measured periods)
and the −3 dB bandwidth to stdout. `--out DIR` also writes the run's files there and the Bode plot as
DIR/bode.rrd (`orthosim view DIR/bode.rrd`; sims/output/pictures.py); `--png PATH` draws it as a PNG
(`pip install ".[plot]"`: matplotlib). Same as `orthosim run force-sweep` and reading `bode` from
metrics.json; `--set` takes the same overrides (e.g. `controller.type=smc`,
`reference.force.amplitude_n=4`, `controller.alpha_in=1.4`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from orthosim.sims.engine.api import run_scenario
from orthosim.sims.input.scenario import ScenarioError


def table(metrics: dict) -> str:
    rows = ["| frequency (Hz) | amplitude ratio | amplitude (dB) | phase lag (°) | RMS error (% of amplitude) |",
            "|---:|---:|---:|---:|---:|"]
    for r in metrics["bode"]:
        rows.append(f"| {r['frequency_hz']:g} | {r['amplitude_ratio']:.4f} | {r['amplitude_db']:+.2f} | "
                    f"{r['phase_lag_deg']:.2f} | {r['rms_error_pct']:.2f} |")
    bw = metrics["force_bandwidth_3db_hz"]
    top = metrics.get("force_bandwidth_sweep_max_hz")
    rows.append("")
    rows.append(f"−3 dB bandwidth: {bw:.3g} Hz" if bw is not None else
                f"−3 dB bandwidth: above {top:g} Hz (the amplitude ratio stays above −3 dB over the sweep)")
    return "\n".join(rows)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", dest="overrides", action="extend", nargs="+", default=[], metavar="KEY=VALUE")
    ap.add_argument("--out", metavar="DIR", help="also write traces.csv, metrics.json and bode.rrd there")
    ap.add_argument("--png", metavar="PATH", help="also draw the Bode plot as a PNG (matplotlib)")
    args = ap.parse_args()
    if args.png:
        from orthosim.sims.output.pictures_png import PlotExtraMissing, require_matplotlib

        try:
            require_matplotlib()
        except PlotExtraMissing as exc:
            print(f"bode: error: {exc}", file=sys.stderr)
            return 2
    try:
        result = run_scenario("force-sweep", overrides=args.overrides, out_dir=args.out, progress=True)
    except ScenarioError as exc:
        print(f"bode: error: {exc}", file=sys.stderr)
        return 2
    m = result.metrics
    s = result.scenario
    print(f"Force tracking, {s.force.amplitude_n:g} N stepped sine, Kd = {s.stiffness.mean_n_per_mm:g} N/mm, "
          f"controller {s.controller.type}, {s.control_rate_hz:g} Hz control, sensor noise as configured "
          f"(`python benchmarks/bode.py{' --set ' + ' '.join(args.overrides) if args.overrides else ''}`):\n")
    print(table(m))
    if args.out:
        from orthosim.sims.output.pictures import write_bode

        print(f"\nwrote {write_bode(Path(args.out) / 'bode.rrd', m)}")
    if args.png:
        from orthosim.sims.output.pictures_png import bode_png

        print(f"wrote {bode_png(args.png, m)}")
    return 0 if m["stable"] else 1


if __name__ == "__main__":
    sys.exit(main())
