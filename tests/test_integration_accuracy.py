"""The bench's default integrator and timestep keep the pressure error below 0.1 % of supply gauge."""

from pathlib import Path

import mujoco
import numpy as np
from rigs import bench_integration, mujoco_pressures, reference_pressures

from orthosim import actuator as pn

BENCH = Path(__file__).resolve().parents[1] / "models" / "bench.xml"


def test_default_integrator_and_timestep_meet_the_pressure_accuracy_target():
    bench = mujoco.MjModel.from_xml_path(str(BENCH))
    integrator = mujoco.mjtIntegrator(bench.opt.integrator)
    params = pn.PneumaticParams.from_model(bench)
    ref = reference_pressures(params)
    got = mujoco_pressures(integrator, bench.opt.timestep, bench_integration()["config"])
    gauge_supply = params.supply.supply_pressure - params.supply.atm_pressure
    swing = ref.max(axis=0) - ref.min(axis=0)
    assert np.all(swing > 0.3 * gauge_supply), "the trajectory must exercise the pressure range"
    error = np.abs(got - ref).max() / gauge_supply
    assert error < 1e-3, f"{integrator.name} at {bench.opt.timestep} s: {error:.2e} of supply gauge"
