"""Throughput of the batched closed loop (sims/batch.py) against single runs and the physics-only limit.

    python benchmarks/batch_throughput.py [--duration S] [--sizes 16 64 256] [--timestep H] [--nthread N]

Prints, from one run, simulated seconds per wall second (every member's settle + duration counted) for:
single runs (`loop.simulate`, B = 1) and batches of each size (`batch.simulate_batch`, tremor-severe,
seeds 0…B−1), each closed loop (sensors, WFLC estimator, cancel+stiffness strategy, backstepping-SMC)
and physics-only (the same plant with constant valve and wearer commands: only apply + Batch.step per
tick), and their ratio. `--timestep` sets the scenario's `physics.timestep_s` (the model default is RK4 at
1.25e-4 s; docs/pneumatic.md's accuracy table lists the error at others); `--nthread` the Batch's threads
(0: one per CPU).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

import numpy as np

from orthosim.sims.batch import BatchForearmPlant, simulate_batch
from orthosim.sims.loop import ForearmPlant, build_model, simulate, steps_per_tick, tick_times
from orthosim.sims.scenario import load_scenario


def physics_only(model, batch_size: int, n_ticks: int, nstep: int, nthread: int) -> float:
    """Wall time of n_ticks ticks of constant commands (apply + advance) on one plant."""
    if batch_size == 1:
        plant = ForearmPlant(model)
        plant.reset(0.0, np.full((1, 2), 1e5), np.zeros(1), np.zeros((1, 3)), model.qpos0.copy())
    else:
        plant = BatchForearmPlant(model, batch_size, nthread)
        plant.reset(0.0, np.full((batch_size, 2), 1e5), np.zeros(batch_size), np.zeros((batch_size, 3)),
                    model.qpos0.copy())
    valves = np.full((batch_size, 2), 0.05)
    wearer = np.zeros((batch_size, 3))
    t0 = time.perf_counter()
    for _ in range(n_ticks):
        plant.apply(valves, wearer)
        plant.advance(nstep)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=1.0, help="recorded seconds per run (default 1.0)")
    ap.add_argument("--sizes", type=int, nargs="+", default=[16, 64, 256])
    ap.add_argument("--timestep", type=float, default=None, help="physics.timestep_s (default: the model's)")
    ap.add_argument("--nthread", type=int, default=0)
    args = ap.parse_args()
    overrides = [f"duration_s={args.duration}", f"metrics.lock_on_s={min(2.0, args.duration / 2)}"]
    if args.timestep is not None:
        overrides.append(f"physics.timestep_s={args.timestep!r}")
    base = load_scenario("tremor-severe", overrides)
    model = build_model(base)
    nstep = steps_per_tick(model, base.control_rate_hz)
    n_ticks = len(tick_times(base))
    sim_s = n_ticks * base.control_dt_s
    print(f"tremor-severe, {sim_s:g} s simulated per run ({n_ticks} ticks), RK4 h = {model.opt.timestep:g} s "
          f"({nstep} steps per tick), {os.cpu_count()} CPUs, Batch nthread = {args.nthread or os.cpu_count()}")
    simulate(base.with_duration(min(args.duration, 0.5)))  # compile/warm the kernels
    rows = []
    t0 = time.perf_counter()
    simulate(base)
    closed = time.perf_counter() - t0
    rows.append((1, sim_s / closed, sim_s / physics_only(model, 1, n_ticks, nstep, 1)))
    for b in args.sizes:
        members = [dataclasses.replace(base, seed=i) for i in range(b)]
        t0 = time.perf_counter()
        simulate_batch(members, nthread=args.nthread, model=model)
        closed = time.perf_counter() - t0
        rows.append((b, b * sim_s / closed, b * sim_s / physics_only(model, b, n_ticks, nstep, args.nthread)))
    print()
    print("| runs | closed loop (sim s / wall s) | physics only (sim s / wall s) | closed / physics |")
    print("|---|---|---|---|")
    for b, c, p in rows:
        label = "single (B = 1)" if b == 1 else f"batch of {b}"
        print(f"| {label} | {c:.1f} | {p:.1f} | {c / p:.2f} |")


if __name__ == "__main__":
    main()
