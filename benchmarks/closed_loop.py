"""Closed-loop speed: real-time factor of a paper-fig4 run and its cost over bare physics.

    python benchmarks/closed_loop.py [--duration 20] [--set KEY=VALUE ...] [--profile-duration 2] [--top 15]

Prints, from one invocation:
1. the real-time factor of a `--duration` s paper-fig4 run (the real controller and sensors; the wall
   time covers model compile, set-up and the loop; simulated time includes the settling period) with the
   compiled bench loop (the default, sims/engine/bench_tick.py) and with the Python loop (`run_loop`):
   the fastest of 3 runs each after a warm-up, with every run's wall time;
2. bare physics of the same model and timestep with constant commands, both as one `mj_step(nstep=all)`
   call and as one `mj_step(nstep=N)` call per control tick from Python; the run's own physics replayed
   (its recorded commands, one compiled loop on `mj_step`); each loop's cost relative to them;
3. where the time goes per control tick of the Python loop (instrumented run: physics, plant read,
   sensors, controller, the rest of the loop);
4. a cProfile top list of a shorter run (the compiled loop: set-up, the loop's chunks, metrics).

1 and 2 are `orthosim.sims.workflows.perf.closed_loop` (also in `orthosim bench`).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import time

import numpy as np

from orthosim.sims.engine import loop
from orthosim.sims.engine.api import run_scenario
from orthosim.sims.workflows.perf import closed_loop


class Timed:
    """Wrap a method and accumulate its wall time."""

    def __init__(self, fn):
        self.fn, self.total, self.calls = fn, 0.0, 0

    def __call__(self, *args, **kwargs):
        t = time.perf_counter()
        try:
            return self.fn(*args, **kwargs)
        finally:
            self.total += time.perf_counter() - t
            self.calls += 1


def bench_setup(scenario):
    """(plant, refs, controller, sensors, nstep): a bench run built by hand as `loop.simulate` builds it,
    the plant reset at the first tick (for benchmarks that wrap its parts)."""
    model = loop.build_model(scenario)
    nstep = loop.steps_per_tick(model, scenario.control_rate_hz)
    params = loop.PneumaticParams.from_model(model, 0)
    plant = loop.MujocoPlant(model)
    times = loop.tick_times(scenario)
    refs = loop.ReferenceTable(scenario, times)
    controller, sensors = loop.make_controller_and_sensors(scenario, params)
    gauge = loop.desired_mean_pressures(params, refs.mean_force_n, refs.mean_stiffness_n_m, 0.0) \
        - params.supply.atm_pressure
    controller.reset(1)
    plant.reset(float(times[0]), gauge[None, :], refs.load_position_m[0])
    return plant, refs, controller, sensors, nstep


def instrumented(scenario) -> dict[str, float]:
    """Per-tick µs of each part, from a run with the plant, sensors and controller methods wrapped."""
    plant, refs, controller, sensors, nstep = bench_setup(scenario)
    parts = {"physics (plant.advance: the steps)": Timed(plant.advance), "plant read": Timed(plant.read),
             "sensors.measure": Timed(sensors.measure), "controller.step": Timed(controller.step)}
    plant.advance, plant.read = parts["physics (plant.advance: the steps)"], parts["plant read"]
    sensors.measure, controller.step = parts["sensors.measure"], parts["controller.step"]
    t = time.perf_counter()
    loop.run_loop(plant, controller, sensors, refs, nstep, load_commands=refs.load_position_m)
    total = time.perf_counter() - t
    n = len(refs.times_s)
    out = {k: 1e6 * v.total / n for k, v in parts.items()}
    out["loop (reference, apply, record, wrappers)"] = 1e6 * total / n - sum(out.values())
    out["total"] = 1e6 * total / n
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--profile-duration", type=float, default=2.0)
    ap.add_argument("--top", type=int, default=15)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="a scenario override, as for `orthosim run --set` (e.g. world=ideal)")
    args = ap.parse_args()

    c = closed_loop(args.duration, overrides=tuple(args.overrides))
    scenario, result, run, n_ticks = c["scenario"], c["result"], c["run"], c["n_ticks"]
    print(f"paper-fig4{''.join(' ' + o for o in args.overrides)}, {args.duration:g} s (+{scenario.settle_s:g} s settling), {run['integrator']} "
          f"timestep {run['physics_timestep_s']:g} s, {run['physics_steps_per_tick']} steps per "
          f"{1e3 / run['control_rate_hz']:g} ms tick, {n_ticks} ticks"
          f"   (force error {result.metrics['force_rms_error_pct']:.3g} %, passed={result.passed})")
    one_call, per_tick, nstep, sim = c["bare_one_call_s"], c["bare_per_tick_s"], c["nstep"], c["simulated_s"]
    replay = c["replayed_physics_s"]
    for engine, e in c["engines"].items():
        print(f"  {engine} loop: {e['wall_s']:.3f} s wall, real-time factor {e['real_time_factor']:.1f}x; "
              f"fastest of {len(e['walls_s'])} runs after a warm-up, all walls: "
              + " ".join(f"{w:.3f}" for w in e["walls_s"]) + " s")
    print(f"  bare physics, constant commands, one mj_step call: {one_call:.3f} s wall, "
          f"{sim / one_call:.1f}x real time, {1e6 * one_call / (n_ticks * nstep):.2f} µs per step")
    print(f"  bare physics, one mj_step(nstep={nstep}) per tick from Python: {per_tick:.3f} s wall, "
          f"{sim / per_tick:.1f}x real time")
    print(f"  the run's own physics replayed (its commands, compiled mj_step loop): {replay:.3f} s wall, "
          f"{sim / replay:.1f}x real time ({replay / one_call:.2f}x bare physics)")
    for engine, e in c["engines"].items():
        print(f"  {engine} closed-loop cost: {e['over_bare_one_call']:.2f}x bare physics (one call), "
              f"{e['wall_s'] / per_tick:.2f}x (per-tick calls), {e['over_replayed_physics']:.2f}x its own "
              f"physics replayed")

    short = scenario.with_duration(args.profile_duration)
    split = instrumented(short)
    print(f"\nper control tick of the Python loop ({args.profile_duration:g} s instrumented run), µs:")
    for name, us in split.items():
        print(f"  {name:<45} {us:8.1f}  {100 * us / split['total']:5.1f} %")

    prof = cProfile.Profile()
    prof.enable()
    run_scenario(short)
    prof.disable()
    s = io.StringIO()
    pstats.Stats(prof, stream=s).sort_stats("tottime").print_stats(args.top)
    print(f"\ncProfile, {args.profile_duration:g} s run, top {args.top} by own time:")
    print("\n".join(line for line in s.getvalue().splitlines() if line.strip())[:6000])


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
