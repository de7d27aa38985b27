"""Throughput of the batched closed loop (sims/engine/batch.py) against single runs and the physics-only limit.

    python benchmarks/batch_throughput.py [--duration S] [--sizes 16 64 256] [--timestep H] [--nthread N]
                                          [--workers P]

Prints, from one run (each figure the fastest of 2 measurements, the kinds alternating), simulated seconds
per wall second (every member's settle + duration counted) for single runs (`loop.simulate`, B = 1) and
batches of each size (tremor-severe, seeds 0…B−1) of
- the closed loop (sensors, WFLC estimator, cancel+stiffness strategy, backstepping-SMC) as one
  `batch.simulate_batch` in this process, its Batch on `--nthread` threads (0: one per CPU);
- the same B members split over P worker processes (default one per CPU, started and warmed first), each
  simulating its share as one batch on one thread: `orthosim tune`'s local executor;
- physics only: the same plant with constant valve and wearer commands (only apply + Batch.step per tick,
  one process, all threads);
and the ratios closed / physics. `--timestep` sets the scenario's `physics.timestep_s` (the model default is
implicitfast at 5e-4 s with the plugin's own chamber integration; docs/pneumatic.md's accuracy table lists
the error at others). The measurement is `orthosim.sims.workflows.perf.batch_throughput` (also in `orthosim bench`).
"""

from __future__ import annotations

import argparse
import os

from orthosim.sims.workflows.perf import BATCH_SIZES, batch_setup, batch_throughput, integrator_name


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=1.0, help="recorded seconds per run (default 1.0)")
    ap.add_argument("--sizes", type=int, nargs="+", default=list(BATCH_SIZES))
    ap.add_argument("--timestep", type=float, default=None, help="physics.timestep_s (default: the model's)")
    ap.add_argument("--nthread", type=int, default=0)
    ap.add_argument("--workers", type=int, default=None, help="worker processes of the split (default: one per CPU)")
    args = ap.parse_args()
    setup = batch_setup(args.duration, args.timestep)
    _, model, nstep, n_ticks, sim_s = setup
    print(f"tremor-severe, {sim_s:g} s simulated per run ({n_ticks} ticks), {integrator_name(model)} "
          f"h = {model.opt.timestep:g} s ({nstep} steps per tick), {os.cpu_count()} CPUs, Batch nthread = {args.nthread or os.cpu_count()}")
    rows = batch_throughput(args.duration, args.sizes, args.timestep, args.nthread, setup=setup, workers=args.workers)
    print()
    print(f"| runs | closed loop, one process (sim s / wall s) | closed loop, {args.workers or os.cpu_count()} "
          "worker processes | physics only (sim s / wall s) | closed / physics: one process | workers |")
    print("|---|---|---|---|---|---|")
    for b, c, w, p in rows:
        label = "single (B = 1)" if b == 1 else f"batch of {b}"
        split = ("—", "—") if w is None else (f"{w:.1f}", f"{w / p:.2f}")
        print(f"| {label} | {c:.1f} | {split[0]} | {p:.1f} | {c / p:.2f} | {split[1]} |")


if __name__ == "__main__":
    main()
