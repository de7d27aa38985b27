"""What limits the tremor loop's in-loop force tracking (`force_tracking_error_pct`): docs/notes/force-tracking.md.

    python benchmarks/force_tracking.py                       # tremor-severe, seeds 101–110, every variant
    python benchmarks/force_tracking.py --seeds 101 102 --variants realistic corner

Each variant is the case with overrides (one part of the realistic world, or the sensors' noise, or the
softest spring's hand-over, switched off or on), run for each seed without its baseline (no tremor
metrics needed) as one batch. The force error e = `force_n` − `force_desired_n` over t ≥ `metrics.lock_on_s`
is split two ways, each part as 100·RMS/RMS(`force_desired_n`) so that the parts add in squares to the
total: in time, the windows of ±`REVERSAL_S` around each sign change of the demand (where the softest
spring's pressure floor passes from one chamber to the other) against the rest; in frequency, by band
(one FFT over the window, `delay_predictor.band_rms`). "demand > 20 Hz" is the demand's own content above
20 Hz, which a pressure loop of ≈ 100 Hz bandwidth cannot follow. Medians over the seeds, column by
column (a row's parts then add in squares only nearly).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

import numpy as np

from delay_predictor import band_rms

NOISE_OFF = ["sensors.pressure_noise_pa=0", "sensors.pressure_quantum_pa=0", "sensors.position_noise_m=0",
             "sensors.position_quantum_m=0"]
CORNER = ["orthosis.torque.handover_width_n=0"]
#: (name, label, overrides)
VARIANTS = (
    ("realistic", "realistic (the built-in)", []),
    ("corner", "realistic, no hand-over (a corner)", CORNER),
    ("no-delay", "realistic, no delay", ["controller.delay_ticks=0"]),
    ("no-position-noise", "realistic, position sensor exact", NOISE_OFF[2:]),
    ("no-pressure-noise", "realistic, pressure sensors without noise", NOISE_OFF[:2]),
    ("no-noise", "realistic, sensors without noise", NOISE_OFF),
    ("ideal", "ideal", ["world=ideal"]),
    ("ideal-corner", "ideal, no hand-over", ["world=ideal", *CORNER]),
    ("ideal-delay", "ideal + 1 tick of delay (predictor)", ["world=ideal", "controller.delay_ticks=1"]),
    ("ideal-no-noise", "ideal, sensors without noise", ["world=ideal", *NOISE_OFF]),
    ("ideal-no-noise-corner", "ideal, sensors without noise, no hand-over", ["world=ideal", *NOISE_OFF, *CORNER]),
)
BANDS_HZ = ((0.0, 3.0), (3.0, 20.0), (20.0, 55.0), (55.0, 90.0), (90.0, 200.0), (200.0, 1000.0))
REVERSAL_S = 0.01


def split(time_s, force, demand, dt_s, start_s) -> list[float]:
    """[total, reversals, rest, *bands, demand > 20 Hz] in % of the demand's RMS (module docstring)."""
    w = time_s >= start_s - 1e-12
    t, e, fd = time_s[w], force[w] - demand[w], demand[w]
    ref = np.sqrt(np.mean(fd ** 2))
    crossings = t[1:][np.sign(fd[1:]) != np.sign(fd[:-1])]
    near = np.zeros(t.size, bool)
    for tc in crossings:
        near |= np.abs(t - tc) <= REVERSAL_S
    n = e.size
    parts = [np.sqrt(np.mean(e ** 2)), np.sqrt(np.sum(e[near] ** 2) / n), np.sqrt(np.sum(e[~near] ** 2) / n)]
    parts += [band_rms(e, dt_s, lo, hi) for lo, hi in BANDS_HZ]
    parts.append(band_rms(fd, dt_s, 20.0, 1000.0))
    return [100 * p / ref for p in parts]


def run(case: str, variants, seeds) -> list[list[str]]:
    from orthosim.sims.engine.batch import run_batch
    from orthosim.sims.input.scenario import load_scenario

    rows = []
    for name, label, overrides in variants:
        t0 = time.perf_counter()
        s = load_scenario(case, overrides)
        results = run_batch([dataclasses.replace(s, seed=seed, baseline="none") for seed in seeds])
        table = np.array([split(np.asarray(tr["time_s"]), np.asarray(tr["force_n"]),
                                np.asarray(tr["force_desired_n"]), s.control_dt_s, s.lock_on_s)
                          for tr, _ in results])
        rows.append([label, *(f"{v:.2f}" for v in np.median(table, axis=0))])
        print(f"  {name}: {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="tremor-severe")
    ap.add_argument("--seeds", type=int, nargs="*", default=list(range(101, 111)))
    ap.add_argument("--variants", nargs="*", choices=[v[0] for v in VARIANTS], help="default: all")
    args = ap.parse_args(argv)
    chosen = [v for v in VARIANTS if not args.variants or v[0] in args.variants]
    t0 = time.perf_counter()
    rows = run(args.case, chosen, args.seeds)
    bands = [f"{lo:.0f}–{hi:.0f} Hz" for lo, hi in BANDS_HZ]
    head = [args.case, "tracking %", f"reversals ±{1e3 * REVERSAL_S:.0f} ms", "rest", *bands, "demand > 20 Hz"]
    print("| " + " | ".join(head) + " |\n|" + "---|" * len(head))
    print("\n".join("| " + " | ".join(r) + " |" for r in rows))
    print(f"\nMedians over seeds {args.seeds[0]}–{args.seeds[-1]}, % of the demand's RMS; "
          f"{len(rows) * len(args.seeds)} runs in {time.perf_counter() - t0:.0f} s "
          "(`python benchmarks/force_tracking.py`).")
    return 0


if __name__ == "__main__":
    sys.exit(main())
