"""Pneumatic lines between valve and chamber, and the plant-side valve imperfections (docs/pneumatic.md,
"Plant-side extras"). The references are independent of the plugin's discretisation: the acoustic delay
L/c of a pressure front, the isothermal compressible pipe-flow law for the steady drop, eq. 13–14 of the
Python reference for the leakage equilibrium, and a recording of the plugin before lines."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
from rigs import bench_integration, front_arrival, line_model, rig
from scipy.optimize import brentq

from orthosim import actuator as pn

sys.path.insert(0, str(Path(__file__).resolve().parent / "data"))
import make_golden_plugin as golden  # noqa: E402

P = pn.PneumaticParams()
PATM, PS = P.supply.atm_pressure, P.supply.supply_pressure
RT = P.gas.gas_constant * P.gas.temperature


def _viscosity(t_k: float) -> float:
    """Air, Sutherland's law (Pa s)."""
    return 1.716e-5 * (t_k / 273.15) ** 1.5 * (273.15 + 110.4) / (t_k + 110.4)


@pytest.mark.parametrize("name", sorted(golden.CASES))
def test_zero_length_lines_reproduce_the_plugin_before_lines(name):
    """The recorded trajectories (random commands every step, both act integrators) to 1e-12 of each
    state's range: what moved is rounding of the faster step (measured ~3e-15)."""
    with np.load(golden.OUT) as f:
        recorded = f[name]
    for extra in ({}, {"line_length": "0", "line_diameter": "2e-3"}):
        got = golden.trajectory(*golden.CASES[name], **extra)
        scale = np.abs(recorded).max(axis=0) + 1e-300
        assert np.max(np.abs(got - recorded) / scale) < 1e-12


def test_zero_length_line_keys_change_nothing():
    """line_length = 0 (any diameter) is bit-exact the plugin without the keys."""
    plain = golden.trajectory(*golden.CASES["gliding_rosenbrock"])
    zero = golden.trajectory(*golden.CASES["gliding_rosenbrock"], line_length="0", line_diameter="1e-3",
                             valve_leak_area="0", valve_hysteresis="0")
    np.testing.assert_array_equal(plain, zero)


def test_pressure_front_arrives_after_the_acoustic_delay():
    """A step of sonic mass flow into a 0.3 m, 4 mm line closed at the far end (`rigs.front_arrival`):
    the front arrives L/c later, within 5 % with 24 segments (lumping spreads it: docs/pneumatic.md)."""
    arrival_s, delay_s, peak = front_arrival(0.3, 4e-3, 24)
    assert peak > 1.5  # the reflected front is there
    assert arrival_s == pytest.approx(delay_s, rel=0.05)


@pytest.mark.parametrize(("length_m", "diameter_m", "leak_m2", "regime"), [
    (2.0, 1e-3, 1e-8, "laminar"),
    (1.2, 4e-3, 2e-6, "turbulent"),
])
def test_steady_drop_follows_the_pipe_flow_law(length_m, diameter_m, leak_m2, regime):
    """Valve a open to the supply, the chamber leaking to the atmosphere: in the steady state one mass
    flow runs through valve, line and leak, and the line's drop follows isothermal compressible pipe
    flow, P_in² − P_out² = f(Re)·(L/D)·R·T·ṁ²/A², with f = 64/Re (laminar) or Blasius 0.3164·Re^−¼
    (turbulent), integrated by the plugin's own scheme at the project's default step."""
    segments = 8
    model, data = line_model(length_m, diameter_m, segments, config={"act_integrator": "rosenbrock"},
                              xp_m=0.0, timestep=5e-4, integrator="implicitfast")
    data.plugin_state[0] = leak_m2  # chamber a's leak area (the plugin's fault inputs)
    data.ctrl[:] = [1.0, 0.0]
    mujoco.mj_step(model, data, nstep=4000)  # 2 s
    act = data.act[:3 + 2 * segments]
    flows = act[4::2]
    np.testing.assert_allclose(flows, flows[0], rtol=1e-6)  # steady: one flow all along
    mdot = float(flows[0])
    p_in, p_out = act[3] + PATM, act[0] + PATM
    area_m2 = math.pi * diameter_m**2 / 4
    re = 4 * mdot / (math.pi * diameter_m * _viscosity(P.gas.temperature))
    if regime == "laminar":
        assert re < 1000
        f = 64 / re
    else:
        assert re > 4000
        f = 0.3164 * re**-0.25
    expected_out = math.sqrt(p_in**2 - f * length_m / diameter_m * RT * mdot**2 / area_m2**2)
    assert p_in - p_out > 1e3  # a drop worth measuring
    assert p_in - p_out == pytest.approx(p_in - expected_out, rel=0.02)


def test_rosenbrock_with_a_line_converges_to_the_fine_integration():
    """The plugin's own scheme at the project's step against RK4 at 1 µs of the same rates, filling a
    0.3 m line and the chamber behind it through the valve while the line's acoustics ring: the
    error control keeps the pressures within 0.2 % of supply gauge throughout (5e-4 measured)."""
    length_m, diameter_m, segments = 0.3, 4e-3, 24  # the suggested forearm line
    traces = {}
    for name, kw in {"fine": dict(timestep=1e-6, integrator="RK4"),
                     "ros2": dict(timestep=5e-4, integrator="implicitfast",
                                  config={"act_integrator": "rosenbrock"})}.items():
        model, data = line_model(length_m, diameter_m, segments, xp_m=-0.01, **kw)
        data.ctrl[:] = [0.6, -0.4]
        out = []
        for _ in range(40):  # 20 ms in 0.5 ms ticks
            mujoco.mj_step(model, data, nstep=int(round(5e-4 / model.opt.timestep)))
            out.append(data.act[[0, 3 + 2 * segments, 3, 6 + 2 * segments]].copy())
        traces[name] = np.array(out)
    err = np.abs(traces["ros2"] - traces["fine"]).max(axis=1) / (PS - PATM)
    assert np.all(np.isfinite(traces["ros2"]))
    assert err.max() < 2e-3


def test_null_leakage_holds_a_closed_valve_between_supply_and_exhaust():
    """Spool centred, both ports leaking by the same area: the chamber settles where the inflow from the
    supply equals the outflow to the exhaust (eq. 13–14 of the Python reference, solved by brentq)."""
    leak_m2 = 2e-8
    integration = bench_integration()
    integration["config"] = {**integration.get("config", {}), "valve_leak_area": leak_m2}
    model, data = rig("blocked", xp_m=0.0, **integration)
    data.ctrl[:] = [0.0, 0.0]
    mujoco.mj_step(model, data, nstep=8000)  # 4 s
    balance = lambda p: float(pn.flow_function(P, PS, p)) - float(pn.flow_function(P, p, PATM))  # noqa: E731
    p_eq = brentq(balance, PATM * 1.0001, PS * 0.9999, xtol=1e-6)
    np.testing.assert_allclose(data.act[[0, 3]] + PATM, p_eq, rtol=1e-4)
    # the supply feeds it: air drawn through the closed valve
    assert data.act[2] > 0 and data.act[5] > 0


@pytest.mark.parametrize("integrator", ["mujoco", "rosenbrock"])
def test_spool_hysteresis_stops_half_the_backlash_short(integrator):
    """With a backlash of width b the spool settles b/2 short of a held command, and does not move for
    a command change smaller than b/2."""
    b = 0.1
    config = {"valve_hysteresis": b} | ({"act_integrator": "rosenbrock"} if integrator == "rosenbrock" else {})
    model, data = rig("blocked", config=config, xp_m=0.0, timestep=5e-4, integrator="implicitfast")
    data.ctrl[:] = [0.5, -0.5]
    mujoco.mj_step(model, data, nstep=200)  # 0.1 s = 67 valve_tau
    np.testing.assert_allclose(data.act[[1, 4]], [0.5 - b / 2, -0.5 + b / 2], atol=1e-9)
    z = data.act[[1, 4]].copy()
    data.ctrl[:] = [0.5 - b / 2 - 0.04, -0.5 + b / 2 + 0.04]  # inside the band: the spool stays
    mujoco.mj_step(model, data, nstep=200)
    np.testing.assert_allclose(data.act[[1, 4]], z, atol=1e-12)
