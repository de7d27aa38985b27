"""The C plugin's act_dot and actuator_force equal the Python reference on thousands of random states."""

import mujoco
import numpy as np
import pytest
from rigs import bench_model

from orthosim import actuator as pn

# act_dot as the rates of eq. 1 and 12: the bench in the plugin's rate mode (its default
# act_integrator="rosenbrock" reports the step's mean rate instead: tests/test_plugin_rosenbrock.py)
RATE_MODE = {"act_integrator": "mujoco"}


def _random_states(model, data, rng, n):
    """Yield n random (act, xp, xp_dot, ctrl) states written into `data`, after mj_forward."""
    params = pn.PneumaticParams.from_model(model)
    atm, supply = params.supply.atm_pressure, params.supply.supply_pressure
    tendon = model.actuator_trnid[0, 0]
    centre = model.tendon_range[tendon].mean()
    for _ in range(n):
        act = np.empty((2, 3))
        act[:, 0] = rng.uniform(-atm, 1.2 * supply - atm, 2)  # vacuum … above supply (gauge)
        # spool across the dead zone, both ports, exactly closed, and saturated
        act[:, 1] = rng.choice([rng.uniform(-1, 1), rng.uniform(-0.15, 0.15), 0.0, 1.0, -1.0],
                               size=2, p=[0.5, 0.3, 0.05, 0.075, 0.075])
        act[:, 2] = rng.uniform(-1e-3, 1e-3, 2)
        if rng.random() < 0.1:  # equal pressures with a port: the regularised band and its edge
            act[:, 0] = rng.choice([supply - atm, 0.0]) * rng.uniform(0.985, 1.0)
        data.act[:] = act.ravel()
        data.qpos[0] = rng.uniform(-0.03, 0.03)  # across the stroke and past both end-stops
        data.qvel[0] = rng.uniform(-0.5, 0.5)
        data.ctrl[:2] = rng.uniform(-2.0, 2.0, 2)  # beyond ctrlrange too
        mujoco.mj_forward(model, data)
        xp = data.ten_length[tendon] - centre
        yield act, xp, data.ten_velocity[tendon], data.ctrl[:2].copy(), params


def _pressure_rate_scale(params, act, xp, xp_dot):
    """Sum of the magnitudes of the terms of eq. 1: the scale against which 1e-10 relative is meant."""
    p = act[:, 0] + params.supply.atm_pressure
    v = np.array(pn.chamber_volumes(params, xp))
    dv = np.array(pn.chamber_volume_rates(params, xp, xp_dot))
    mdot, _ = pn.valve_mass_flow(params, p, act[:, 1])
    rt = params.gas.gas_constant * params.gas.temperature
    th = params.thermo
    return (rt / v * max(th.alpha_in, th.alpha_out) * np.abs(mdot)
            + th.alpha_volume * np.maximum(p, 0) / v * np.abs(dv))


@pytest.mark.parametrize("seed", [0, 1])
def test_act_dot_and_force_equal_the_reference(seed):
    model = bench_model(**RATE_MODE)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(seed)
    n = 0
    for act, xp, xp_dot, ctrl, params in _random_states(model, data, rng, 2500):
        ref = pn.act_dot(params, act, xp, xp_dot, ctrl, ctrlrange=tuple(model.actuator_ctrlrange[0]))
        got = data.act_dot.reshape(2, 3)
        scale = _pressure_rate_scale(params, act, xp, xp_dot)
        np.testing.assert_allclose(got[:, 0], ref[:, 0], rtol=1e-10, atol=1e-10 * scale.max() + 1e-300)
        np.testing.assert_allclose(got[:, 1], ref[:, 1], rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(got[:, 2], ref[:, 2], rtol=1e-10, atol=1e-22)
        fa, fb = pn.actuator_forces(params, act[0, 0], act[1, 0])
        np.testing.assert_allclose(data.actuator_force[:2], [fa, fb], rtol=1e-10, atol=1e-12)
        n += 1
    assert n == 2500


def test_random_states_cover_every_regime():
    """The sample above reaches every branch: both ports, both directions, sonic, subsonic, the band."""
    model = bench_model(**RATE_MODE)
    data = mujoco.MjData(model)
    seen = set()
    for act, xp, _, _, params in _random_states(model, data, np.random.default_rng(0), 2500):
        atm, supply = params.supply.atm_pressure, params.supply.supply_pressure
        for p_gauge, z in act[:, :2]:
            p = p_gauge + atm
            port = supply if z > 0 else atm
            if z == 0:
                seen.add("closed")
                continue
            r = min(p, port) / max(p, port)
            branch = ("sonic" if r <= params.valve.critical_ratio
                      else "band" if r > 0.99 else "subsonic")
            seen.add(("supply" if z > 0 else "exhaust", "in" if port >= p else "out", branch))
            seen.add("dead zone" if abs(z) < 0.09 else "open")
        seen.add("beyond stroke" if abs(xp) > params.cylinder.stroke / 2 else "inside stroke")
    for port in ("supply", "exhaust"):
        for direction in ("in", "out"):
            assert (port, direction, "subsonic") in seen
            assert (port, direction, "band") in seen
    assert ("supply", "in", "sonic") in seen and ("exhaust", "out", "sonic") in seen
    assert {"closed", "dead zone", "open", "beyond stroke", "inside stroke"} <= seen


@pytest.mark.parametrize("seed", [0, 1])
def test_act_dot_with_the_fault_inputs_equals_the_reference(seed):
    """The fault inputs in plugin_state (per chamber: leak area to the atmosphere, supply pressure change)
    nonzero, including a vented chamber, a supply at or below atmosphere, and negative/NaN areas (= no
    leak)."""
    model = bench_model(**RATE_MODE)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(100 + seed)
    n = 0
    for act, xp, xp_dot, ctrl, params in _random_states(model, data, rng, 1500):
        leak = rng.choice([0.0, rng.uniform(0, 2e-6), 5e-5, -1e-6, np.nan], size=2, p=[0.2, 0.4, 0.2, 0.1, 0.1])
        dps = rng.choice([0.0, rng.uniform(-6e5, 1e5), -1e6], size=2, p=[0.2, 0.7, 0.1])
        data.plugin_state[:] = np.stack([leak, dps], axis=1).ravel()  # [leak a, change a, leak b, change b]
        mujoco.mj_forward(model, data)
        ref = pn.act_dot(params, act, xp, xp_dot, ctrl, ctrlrange=tuple(model.actuator_ctrlrange[0]),
                         leak_area_m2=leak, supply_change_pa=dps)
        got = data.act_dot.reshape(2, 3)
        p = act[:, 0] + params.supply.atm_pressure
        rt = params.gas.gas_constant * params.gas.temperature
        v = np.array(pn.chamber_volumes(params, xp))
        leak_ok = np.where(leak > 0, leak, 0.0)
        mdot_leak, _ = pn.valve_mass_flow(params, p, -np.ones(2))  # exhaust flow per unit of full area
        area = np.abs(np.asarray(pn.valve_area(params, -1.0)))
        scale = _pressure_rate_scale(params, act, xp, xp_dot) + rt / v * 1.4 * np.abs(mdot_leak) / area * leak_ok
        np.testing.assert_allclose(got[:, 0], ref[:, 0], rtol=1e-10, atol=1e-10 * scale.max() + 1e-300)
        np.testing.assert_allclose(got[:, 1], ref[:, 1], rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(got[:, 2], ref[:, 2], rtol=1e-10, atol=1e-22)
        n += 1
    assert n == 1500


def test_fault_inputs_at_zero_change_nothing_and_a_vent_drains_the_chamber():
    model = bench_model(**RATE_MODE)
    data = mujoco.MjData(model)
    assert model.plugin_statenum[0] == 4 and np.all(data.plugin_state == 0)  # no fault after mj_makeData
    data.act[:] = [3e5, 0.0, 0.0, 2e5, 0.5, 0.0]
    mujoco.mj_forward(model, data)
    before = data.act_dot.copy()
    data.plugin_state[0] = 1e-5  # chamber a vented
    data.plugin_state[3] = -2e5  # chamber b's supply 2 bar lower
    mujoco.mj_forward(model, data)
    assert data.act_dot[0] < before[0] - 1e6  # chamber a loses pressure fast
    assert 0 < data.act_dot[3] < before[3]  # chamber b fills more slowly
    assert data.act_dot[5] < before[5]
    np.testing.assert_array_equal(data.act_dot[[1, 2, 4]], before[[1, 2, 4]])
    data.plugin_state[:] = 0
    mujoco.mj_forward(model, data)
    np.testing.assert_array_equal(data.act_dot, before)
    data.plugin_state[:] = 1e-5
    mujoco.mj_resetData(model, data)  # a reset clears the faults
    assert np.all(data.plugin_state == 0)
