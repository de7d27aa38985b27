"""Throughput of the batched closed loop (sims/batch.py) against single runs and the physics-only limit.

    python benchmarks/batch_throughput.py [--duration S] [--sizes 16 64 256] [--timestep H] [--nthread N]

Prints, from one run (each figure the fastest of 2 measurements), simulated seconds per wall second (every member's settle + duration counted) for:
single runs (`loop.simulate`, B = 1) and batches of each size (`batch.simulate_batch`, tremor-severe,
seeds 0…B−1), each closed loop (sensors, WFLC estimator, cancel+stiffness strategy, backstepping-SMC)
and physics-only (the same plant with constant valve and wearer commands: only apply + Batch.step per
tick), and their ratio. `--timestep` sets the scenario's `physics.timestep_s` (the model default is implicitfast at
5e-4 s with the plugin's own chamber integration; docs/pneumatic.md's accuracy table lists the error at
others); `--nthread` the Batch's threads
(0: one per CPU). The measurement is `orthosim.sims.perf.batch_throughput` (also in `orthosim bench`).
"""

from __future__ import annotations

import argparse
import os

from orthosim.sims.perf import BATCH_SIZES, batch_setup, batch_throughput, integrator_name


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=1.0, help="recorded seconds per run (default 1.0)")
    ap.add_argument("--sizes", type=int, nargs="+", default=list(BATCH_SIZES))
    ap.add_argument("--timestep", type=float, default=None, help="physics.timestep_s (default: the model's)")
    ap.add_argument("--nthread", type=int, default=0)
    args = ap.parse_args()
    setup = batch_setup(args.duration, args.timestep)
    _, model, nstep, n_ticks, sim_s = setup
    print(f"tremor-severe, {sim_s:g} s simulated per run ({n_ticks} ticks), {integrator_name(model)} "
          f"h = {model.opt.timestep:g} s ({nstep} steps per tick), {os.cpu_count()} CPUs, Batch nthread = {args.nthread or os.cpu_count()}")
    rows = batch_throughput(args.duration, args.sizes, args.timestep, args.nthread, setup=setup)
    print()
    print("| runs | closed loop (sim s / wall s) | physics only (sim s / wall s) | closed / physics |")
    print("|---|---|---|---|")
    for b, c, p in rows:
        label = "single (B = 1)" if b == 1 else f"batch of {b}"
        print(f"| {label} | {c:.1f} | {p:.1f} | {c / p:.2f} |")


if __name__ == "__main__":
    main()
