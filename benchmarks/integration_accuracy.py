"""Pressure error of MuJoCo's integrators against a tight scipy integration of the Python reference.

The gliding rig of tests/rigs.py: the piston moves at 50 mm/s across the stroke while both valves follow
5 Hz + 23 Hz commands under a 2 kHz zero-order hold, for 0.4 s; the reference is solve_ivp (Radau,
rtol 1e-9) of the same equations. Prints a markdown table of the maximum pressure error as a fraction
of the supply gauge pressure, and µs per mj_step, for Euler, implicitfast and RK4 integrating the plugin's
rates (act_integrator = mujoco) and for the plugin's own integration (act_integrator = rosenbrock, its
default sub-steps and tolerance, under implicitfast: the bench's setting). A second table is the
stiffest case: the piston blocked at the end-stop (chamber a is its dead volume alone) with the supply
wide open, where the pressure must settle at supply pressure; it shows the error of the settled value
(or the peak-to-peak of a limit cycle) after 0.3 s.

    python benchmarks/integration_accuracy.py
"""

import sys
import time
from pathlib import Path

import mujoco

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import rigs  # noqa: E402

from orthosim import actuator as pn  # noqa: E402

TIMESTEPS = (1e-5, 2.5e-5, 5e-5, 1e-4, 1.25e-4, 5e-4 / 3, 2.5e-4, 5e-4)
_I = mujoco.mjtIntegrator
ROSENBROCK = {"act_integrator": "rosenbrock"}
#: (column label, integrator, plugin config)
SCHEMES = (("Euler", _I.mjINT_EULER, None), ("implicitfast", _I.mjINT_IMPLICITFAST, None),
           ("RK4", _I.mjINT_RK4, None), ("rosenbrock (implicitfast)", _I.mjINT_IMPLICITFAST, ROSENBROCK))


def end_stop_fill_error(integrator, config, dt: float, gauge_supply: float) -> float:
    """Largest deviation from supply pressure over the last 50 ms of a 0.3 s fill at the end-stop."""
    model, data = rigs.rig("blocked", xp_m=-rigs.STROKE_M / 2, config=config,
                           integrator="implicitfast" if config else "RK4")
    model.opt.integrator = int(integrator)
    model.opt.timestep = dt
    data.ctrl[:] = [1.0, -1.0]
    mujoco.mj_step(model, data, nstep=int(round(0.25 / dt)))
    worst = 0.0
    for _ in range(int(round(0.05 / dt))):
        mujoco.mj_step(model, data)
        worst = max(worst, abs(data.act[0] - gauge_supply))
    return worst / gauge_supply


def main() -> None:
    params = pn.PneumaticParams()
    gauge_supply = params.supply.supply_pressure - params.supply.atm_pressure
    ref = rigs.reference_pressures(params)
    names = [label for label, _, _ in SCHEMES]
    print("| timestep (s) | " + " | ".join(f"{n} error" for n in names) + " |")
    print("|---" * (len(names) + 1) + "|")
    for dt in TIMESTEPS:
        cells = []
        for _, integrator, config in SCHEMES:
            got = rigs.mujoco_pressures(integrator, dt, config)
            err = abs(got - ref).max() / gauge_supply
            cells.append("unstable" if err != err or err > 1 else f"{err:.1e}")
        print(f"| {dt:.4g} | " + " | ".join(cells) + " |")
    print()
    print("| timestep (s) | " + " | ".join(f"{n} end-stop fill error" for n in names) + " |")
    print("|---" * (len(names) + 1) + "|")
    for dt in TIMESTEPS:
        cells = [f"{end_stop_fill_error(i, c, dt, gauge_supply):.1e}" for _, i, c in SCHEMES]
        print(f"| {dt:.4g} | " + " | ".join(cells) + " |")
    print()
    print("| scheme | µs per mj_step (gliding rig) |")
    print("|---|---|")
    for name, integrator, config in SCHEMES:
        model, data = rigs.rig("gliding", config=config, integrator="implicitfast" if config else "RK4")
        model.opt.integrator = int(integrator)
        t0 = time.perf_counter()
        mujoco.mj_step(model, data, nstep=20000)
        print(f"| {name} | {(time.perf_counter() - t0) / 20000 * 1e6:.2f} |")


if __name__ == "__main__":
    main()
