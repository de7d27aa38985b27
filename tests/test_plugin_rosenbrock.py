"""act_integrator = "rosenbrock": the plugin advances its act over each MuJoCo step with ROS2 sub-steps.

Checked against a second implementation of the same scheme in Python (on the reference rates and the
reference flow partials), against a tight scipy integration (second-order convergence), at the stiffest
state (dead volume, valve wide open, 4× past explicit stability), and for its configuration errors."""

import math

import mujoco
import numpy as np
import pytest
from rigs import (
    STROKE_M,
    bench_integration,
    mujoco_pressures,
    pneumatic_mjcf,
    reference_pressures,
    rig,
)

from orthosim import actuator as pn

GAMMA = 1 + 1 / math.sqrt(2)
P = pn.PneumaticParams()
PATM = P.supply.atm_pressure
GAUGE_SUPPLY = P.supply.supply_pressure - PATM


def _dpdot_dp(params, act, xp, xp_dot):
    """∂ṗ/∂p per chamber from the reference's flow partials (eq. 1, 13, 14)."""
    p = act[:, 0] + PATM
    z = act[:, 1]
    v = np.array(pn.chamber_volumes(params, xp))
    dv = np.array(pn.chamber_volume_rates(params, xp, xp_dot))
    mdot = np.array(pn.valve_mass_flow(params, p, z)[0])
    area = np.abs(np.array(pn.valve_area(params, z)))
    port = np.where(z > 0, params.supply.supply_pressure, PATM)
    inflow = port >= p
    du_in, dd_in = pn.flow_function_partials(params, port, p)      # Pu = port, Pd = chamber
    du_out, dd_out = pn.flow_function_partials(params, p, port)    # Pu = chamber
    dmdot = np.where(inflow, area * np.asarray(dd_in), -area * np.asarray(du_out))
    alpha = np.where(mdot >= 0, params.thermo.alpha_in, params.thermo.alpha_out)
    rt = params.gas.gas_constant * params.gas.temperature
    return rt / v * alpha * dmdot - params.thermo.alpha_volume * dv / v


def ros2_step(params, act, xp, xp_dot, ctrl, h, n):
    """One MuJoCo step of the plugin's scheme with n fixed sub-steps, written from docs/pneumatic.md."""
    y = act.copy()
    s = h / n
    u = pn.clip_command(ctrl)
    decay = math.exp(-s / params.valve.valve_tau)
    for k in range(n):
        x1 = xp + xp_dot * k * s
        f1 = pn.act_dot(params, y, x1, xp_dot, ctrl)
        w = 1 - GAMMA * s * np.minimum(_dpdot_dp(params, y, x1, xp_dot), 0)
        k1 = f1[:, 0] / w
        y2 = y.copy()
        y2[:, 0] += s * k1
        y2[:, 1] = u + (y[:, 1] - u) * decay
        f2 = pn.act_dot(params, y2, xp + xp_dot * (k + 1) * s, xp_dot, ctrl)
        k2 = (f2[:, 0] - 2 * k1) / w
        y = np.stack([y[:, 0] + s * (1.5 * k1 + 0.5 * k2), y2[:, 1],
                      y[:, 2] + 0.5 * s * (f1[:, 2] + f2[:, 2])], axis=1)
    return y


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_one_step_equals_a_python_implementation_of_the_scheme(seed):
    rng = np.random.default_rng(seed)
    model, data = rig("gliding", integrator="Euler", timestep=5e-4,
                      config={"act_integrator": "rosenbrock", "act_substeps": 3, "act_tolerance": 1e12})
    for _ in range(40):
        mujoco.mj_resetData(model, data)
        act = np.stack([rng.uniform(-0.5e5, 5.5e5, 2), rng.uniform(-1, 1, 2), np.zeros(2)], axis=1)
        data.act[:] = act.ravel()
        data.qpos[0] = rng.uniform(-0.02, 0.02)
        data.qvel[0] = rng.uniform(-0.2, 0.2)
        data.ctrl[:] = rng.uniform(-1, 1, 2)
        mujoco.mj_forward(model, data)
        xp = float(data.ten_length[0] - model.tendon_range[0].mean())
        want = ros2_step(P, act, xp, float(data.ten_velocity[0]), data.ctrl.copy(), 5e-4, 3)
        mujoco.mj_step(model, data)
        got = data.act.reshape(2, 3)
        np.testing.assert_allclose(got[:, 0], want[:, 0], rtol=1e-9, atol=1e-6)
        np.testing.assert_allclose(got[:, 1], want[:, 1], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(got[:, 2], want[:, 2], rtol=1e-9, atol=1e-18)


def test_second_order_convergence_against_scipy():
    """Gliding piston, both valves swept through both ports and the dead zone under a 2 kHz hold."""
    ref = reference_pressures(P)
    errors = [np.abs(mujoco_pressures(mujoco.mjtIntegrator.mjINT_EULER, 5e-4,
                                      {"act_integrator": "rosenbrock", "act_substeps": n,
                                       "act_tolerance": 1e12}) - ref).max()
              for n in (4, 8, 16)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 1.7) and np.all(orders < 2.3), (errors, orders)


def test_bench_settings_meet_the_accuracy_target():
    """The project's default (models/bench.xml): < 0.1 % of the supply gauge pressure, one step per tick."""
    b = bench_integration()
    assert b["config"].get("act_integrator") == "rosenbrock"
    integrator = getattr(mujoco.mjtIntegrator, "mjINT_" + b["integrator"].upper())
    error = np.abs(mujoco_pressures(integrator, b["timestep"], b["config"]) - reference_pressures(P)).max()
    assert error / GAUGE_SUPPLY < 1e-3


@pytest.mark.parametrize("timestep", [5e-4, 2e-3])
def test_stiffest_state_fills_monotonically_far_beyond_explicit_stability(timestep):
    """Chamber a at its dead volume alone with the supply wide open: λ ≈ 1.9e4 1/s, so λh ≈ 10 and 38
    (explicit RK4 is stable below 2.8). Even from one sub-step per step the error control stops the
    sonic fill from stepping across the supply pressure, and the fill settles exactly."""

    def fill(**config):
        model, data = rig("blocked", xp_m=-STROKE_M / 2, integrator="Euler", timestep=timestep,
                          config=config)
        data.ctrl[:] = [1.0, -1.0]
        history = []
        for _ in range(int(round(0.3 / timestep))):
            mujoco.mj_step(model, data)
            history.append(data.act[0])
        return np.array(history)

    history = fill(act_integrator="rosenbrock", act_substeps=1)
    assert np.all(np.diff(history) >= -1e-9 * GAUGE_SUPPLY), "filling overshoots or oscillates"
    assert history[-1] == pytest.approx(GAUGE_SUPPLY, rel=1e-9)
    # explicit rates at the same step oscillate, and at the longer step the same sub-step without the
    # error control lands on a spurious fixed point (the test can fail)
    uncontrolled = {"act_integrator": "rosenbrock", "act_substeps": 1, "act_tolerance": 1e12}
    for config in ({}, uncontrolled) if timestep > 1e-3 else ({},):
        bad = fill(**config)
        assert np.diff(bad).min() < -1e-3 * GAUGE_SUPPLY or abs(bad[-1] - GAUGE_SUPPLY) > 1e-3 * GAUGE_SUPPLY


def test_rate_mode_is_the_default_and_unchanged():
    model, data = rig("gliding", integrator="Euler", timestep=1e-4)
    data.act[:] = [2e5, 0.3, 0, 1e5, -0.4, 0]
    data.ctrl[:] = [0.7, -0.2]
    mujoco.mj_forward(model, data)
    xp = float(data.ten_length[0] - model.tendon_range[0].mean())
    ref = pn.act_dot(P, data.act.reshape(2, 3), xp, float(data.ten_velocity[0]), data.ctrl.copy())
    np.testing.assert_allclose(data.act_dot.reshape(2, 3), ref, rtol=1e-10)


def _compile_error(**kwargs) -> str:
    with pytest.raises(ValueError) as info:
        mujoco.MjModel.from_xml_string(pneumatic_mjcf(**kwargs))
    return str(info.value)


@pytest.mark.parametrize("value", ["rk4", "rosenbrock mujoco", "1"])
def test_unknown_act_integrator_is_named(value):
    msg = _compile_error(act_integrator=value)
    assert "act_integrator" in msg and "'mujoco'" in msg and "'rosenbrock'" in msg


@pytest.mark.parametrize("value", ["0", "1.5", "1001", "-2", "many", "nan"])
def test_bad_act_substeps_is_named_with_its_range(value):
    msg = _compile_error(act_integrator="rosenbrock", act_substeps=value)
    assert "act_substeps" in msg
    assert "[1, 1000]" in msg or "finite number" in msg


@pytest.mark.parametrize("value", ["0", "-1", "inf", "x"])
def test_bad_act_tolerance_is_named_with_its_range(value):
    msg = _compile_error(act_integrator="rosenbrock", act_tolerance=value)
    assert "act_tolerance" in msg
    assert "> 0 (Pa)" in msg or "finite number" in msg


def test_rosenbrock_with_rk4_is_refused_with_the_integrators_it_needs():
    msg = _compile_error(act_integrator="rosenbrock", integrator="RK4")
    assert "act_integrator" in msg and "RK4" in msg and "implicitfast" in msg


def test_whitespace_around_the_value_is_accepted():
    model = mujoco.MjModel.from_xml_string(pneumatic_mjcf(act_integrator=" rosenbrock ", act_substeps=" 4 "))
    assert pn.model_config(model)["act_integrator"].strip() == "rosenbrock"
