"""What writing the Rerun recording adds to the wall time of a 10 s paper-fig4 run (target: < 10 %).

One run, measured in that run: `run_scenario("paper-fig4", duration_s=10, rrd=False)` with a
`PoseSampler` hooked into the loop at the stage the loop reads the tick's state (`MujocoPlant.read`,
after mj_step + mj_fwdPosition), exactly where the loop calls it once wired. Then, from the same run:

- sampler cost: `maybe_record` replayed for the run's number of ticks on the final MjData (the same
  per-call work as in the loop: an integer countdown, and every `every`-th call a copy);
- import cost: the first `import rerun` (pyarrow and the native bindings), which only recording needs;
- write cost: `write_recording` of the run's traces and the sampled poses to `recording.rrd`;

ratio = (sampler + import + write) / (run wall time − sampler), i.e. recording time over the run without it.

    python benchmarks/recording_overhead.py [--duration 10] [--display-rate 100] [--end-to-end]

`--end-to-end` also times two whole `run_scenario` calls, rrd=True and rrd=False, once
`run_scenario` writes DIR/recording.rrd itself (the loop engineer's wiring); until then it says so.
The measurement is `orthosim.sims.perf.recording_overhead` (also in `orthosim bench`).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from orthosim.sims import recording as R
from orthosim.sims.api import run_scenario
from orthosim.sims.perf import RECORDING_SCENARIO as SCENARIO
from orthosim.sims.perf import recording_overhead


def end_to_end(duration_s: float, tmp: Path) -> None:
    walls = {}
    for rrd in (False, True):
        out = tmp / f"e2e-{rrd}"
        t0 = time.perf_counter()
        run_scenario(SCENARIO, duration_s=duration_s, out_dir=out, rrd=rrd)
        walls[rrd] = time.perf_counter() - t0
        if rrd and not (out / R.RECORDING_FILENAME).is_file():
            print("end-to-end: run_scenario(rrd=True) wrote no recording.rrd yet (the loop does not "
                  "call write_recording); skipped")
            return
    print(f"end-to-end (two runs, noisier): rrd=True {walls[True]:.2f} s, rrd=False {walls[False]:.2f} s, "
          f"ratio {walls[True] / walls[False] - 1:+.1%}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds (default 10)")
    ap.add_argument("--display-rate", type=float, default=R.DEFAULT_DISPLAY_RATE_HZ,
                    help="3D frame rate, Hz (default %(default)s)")
    ap.add_argument("--end-to-end", action="store_true", help="also time rrd=True vs rrd=False runs")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        r = recording_overhead(args.duration, args.display_rate, tmp)
        n_ticks, sampler, model, cols = r["n_ticks"], r["sampler"], r["model"], r["columns"]
        t_sample, t_import, t_write, size_mb = r["sample_s"], r["import_s"], r["write_s"], r["size_mb"]
        base, ratio = r["base_s"], r["ratio"]
        print(f"{SCENARIO}, {args.duration:g} s (+ settle), {n_ticks} ticks, {cols} signal columns, "
              f"{sampler.n} 3D frames at {sampler.display_rate_hz:.1f} Hz, {model.nbody} bodies")
        print(f"run wall time without recording: {base:.3f} s")
        print(f"pose sampling in the loop:        {t_sample * 1e3:.1f} ms "
              f"({t_sample / n_ticks * 1e6:.2f} µs per tick)")
        print(f"import rerun (first time):        {t_import * 1e3:.1f} ms")
        print(f"write_recording:                  {t_write * 1e3:.1f} ms ({size_mb:.2f} MB)")
        print(f"recording overhead ratio: {ratio:.4f} ({ratio:.2%} of the run; target < 10 %) "
              f"-> {'PASS' if ratio < 0.10 else 'FAIL'}")
        if args.end_to_end:
            end_to_end(args.duration, tmp)


if __name__ == "__main__":
    main()
