"""µs per tick of the backstepping tick kernel alone, on a recorded paper-fig4 run's inputs.

    python benchmarks/tick_kernel.py [--duration 4] [--set KEY=VALUE ...]

The Python loop runs the scenario once with `controller.step` wrapped to record each tick's ten kernel
inputs (`backstepping.step_inputs`); one compiled loop then replays them through the tick kernel from a
fresh controller state (the run's own commands, bit for bit), best of 6 replays after a first one. It
prints µs per tick and a hash of the commands (equal hashes: equal commands, to check that a change of
the kernel leaves its results alone). `--set world=ideal`: no command delay, so the kernel without the
delay predictor. `benchmarks/controller_step.py` measures the Python `step` call instead.
"""

from __future__ import annotations

import argparse
import hashlib
import time

import numba
import numpy as np

from orthosim.control import backstepping
from orthosim.sims.engine import loop
from orthosim.sims.input.scenario import load_scenario

from closed_loop import bench_setup  # this folder's closed-loop benchmark (the script's folder is on sys.path)

REPLAYS = 7


def _make_replay(kernel):
    """A compiled loop over the recorded ticks that calls `kernel` as the bench loop does (inlined)."""

    @numba.njit(error_model="numpy")
    def replay(mc, dc, g, pm, p, x, xd, xdd, f, fr, fa, k, kr, ka, integral, z, pending, z_now, u, pd, clipped,
               diag, commands):
        for i in range(p.shape[0]):
            kernel(mc, dc, g, pm, p[i], x[i], xd[i], xdd[i], f[i], fr[i], fa[i], k[i], kr[i], ka[i], integral, z,
                   pending, z_now, u, pd, clipped, diag)
            commands[i] = u[0]

    return replay


def recorded_inputs(scenario):
    """(controller, the ten per-tick input arrays stacked over the run's ticks)."""
    plant, refs, controller, sensors, nstep = bench_setup(scenario)
    rows, step = [], controller.step

    def recording_step(measurement, reference):
        rows.append([a.copy() for a in backstepping.step_inputs(1, measurement, reference)])
        return step(measurement, reference)

    controller.step = recording_step
    loop.run_loop(plant, controller, sensors, refs, nstep, load_commands=refs.load_position_m)
    controller.step = step
    return controller, [np.ascontiguousarray(np.stack([r[i] for r in rows])) for i in range(10)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=4.0)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    scenario = load_scenario("paper-fig4", list(args.overrides)).with_duration(args.duration)
    controller, inputs = recorded_inputs(scenario)
    replay = _make_replay(backstepping._STEP_KERNELS[controller.predict_ticks > 0])
    n = inputs[0].shape[0]
    walls = []
    for _ in range(REPLAYS):
        controller.reset(1)
        constants, state, diag = controller.kernel_arguments()
        commands = np.empty((n, 2))
        t = time.perf_counter()
        replay(*constants, *inputs, *state, np.empty((1, 2)), np.empty((1, 2)), np.empty(1, dtype=bool),
                diag, commands)
        walls.append(time.perf_counter() - t)
    print(f"paper-fig4{''.join(' ' + o for o in args.overrides)}: predict_ticks {controller.predict_ticks}, "
          f"{n} ticks; kernel {min(walls[1:]) / n * 1e6:.3f} µs per tick (best of {REPLAYS - 1} replays), "
          f"commands sha256 {hashlib.sha256(commands.tobytes()).hexdigest()[:16]}")


if __name__ == "__main__":
    main()
