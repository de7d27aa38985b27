"""Physics of the plugin that can be computed by hand, run through MuJoCo's own integration."""

from pathlib import Path

import mujoco
import numpy as np
import pytest
from rigs import bench_integration, chamber_state, piston_position, rig

from orthosim import actuator as pn

BENCH = Path(__file__).resolve().parents[1] / "models" / "bench.xml"
P = pn.PneumaticParams()
PATM, PS = P.supply.atm_pressure, P.supply.supply_pressure


def _run(model, data, seconds, ctrl):
    data.ctrl[:] = ctrl
    mujoco.mj_step(model, data, nstep=int(round(seconds / model.opt.timestep)))


def test_closed_valves_and_fixed_piston_hold_pressure():
    model, data = rig("blocked", xp_m=0.01)
    data.act[:] = [2.5e5, 0.0, 0.0, 1.0e5, 0.0, 0.0]
    _run(model, data, 0.5, [0.0, 0.0])
    np.testing.assert_array_equal(chamber_state(data)[:, 0], [2.5e5, 1.0e5])
    np.testing.assert_array_equal(chamber_state(data)[:, 2], [0.0, 0.0])


@pytest.mark.parametrize("xp_m", [-0.01, -0.0254])
def test_blocked_piston_with_supply_open_rises_to_supply_pressure_and_stops(xp_m):
    """At −0.0254 m chamber a is its dead volume alone: the stiffest the pressure ODE gets (its
    eigenvalue near equal pressures is ≈ 1.9e4 1/s with the valve wide open), integrated at the bench's
    default integrator and timestep."""
    model, data = rig("blocked", xp_m=xp_m, **bench_integration())
    data.ctrl[:] = [1.0, -1.0]  # a: supply open; b: vented
    nstep = int(round(2.5e-3 / model.opt.timestep))
    history = []
    for _ in range(200):  # 0.5 s
        mujoco.mj_step(model, data, nstep=nstep)
        history.append(chamber_state(data)[:, 0] + PATM)
    history = np.array(history)
    assert np.all(np.diff(history[:, 0]) >= 0), "filling overshoots or oscillates"
    assert np.all(history[:, 0] <= PS * (1 + 1e-12))
    assert history[-1, 0] == pytest.approx(PS, abs=1.0)  # within 1 Pa of supply
    assert history[-1, 1] == pytest.approx(PATM, abs=1e-9)
    # and stops: the supply draw no longer changes
    drawn = chamber_state(data)[0, 2]
    mujoco.mj_step(model, data, nstep=10 * nstep)
    assert chamber_state(data)[0, 2] == pytest.approx(drawn, rel=1e-9)
    # the air drawn is the air that now sits in the chamber (isothermal start, adiabatic charging:
    # mass = ∫ṁ, independent of how the gas heated)
    va, _ = pn.chamber_volumes(P, xp_m)
    m0 = PATM * va / (P.gas.gas_constant * P.gas.temperature)
    assert drawn > 0 and drawn < 3 * m0 * PS / PATM


def test_isothermal_settings_conserve_pv_over_rt_against_integrated_flow():
    iso = {"alpha_in": 1.0, "alpha_out": 1.0, "alpha_volume": 1.0}
    model, data = rig("gliding", config=iso, timestep=2e-5)
    data.qpos[0] = -0.015
    data.qvel[0] = 0.05  # moves 30 mm over 0.6 s: compression and expansion with flow both ways
    rt = P.gas.gas_constant * P.gas.temperature

    def chamber_mass():
        mujoco.mj_forward(model, data)
        va, vb = pn.chamber_volumes(P, piston_position(model, data))
        p = chamber_state(data)[:, 0] + PATM
        return p * np.array([va, vb]) / rt

    m0 = chamber_mass()
    t = 0.0
    for k in range(1200):  # 2 kHz zero-order hold, supply port only (z ≥ 0) so act[2] is all the flow
        data.ctrl[:] = [0.5 + 0.5 * np.sin(2 * np.pi * 7 * t), 0.5 + 0.5 * np.cos(2 * np.pi * 3 * t)]
        mujoco.mj_step(model, data, nstep=25)
        t += 5e-4
    m1 = chamber_mass()
    drawn = chamber_state(data)[:, 2]
    assert np.all(np.abs(drawn) > 0.3 * m0)  # a real exchange of air happened
    np.testing.assert_allclose(m1 - m0, drawn, rtol=1e-6)


def test_moving_piston_with_closed_valves_follows_polytropic_law():
    model, data = rig("gliding", timestep=1e-4)
    data.qpos[0] = -0.02
    data.qvel[0] = 0.08  # −20 mm → +20 mm in 0.5 s
    data.act[:] = [2.0e5, 0.0, 0.0, 1.5e5, 0.0, 0.0]
    alpha = P.thermo.alpha_volume

    def invariant():
        mujoco.mj_forward(model, data)
        va, vb = pn.chamber_volumes(P, piston_position(model, data))
        p = chamber_state(data)[:, 0] + PATM
        return p * np.array([va, vb]) ** alpha

    c0 = invariant()
    _run(model, data, 0.5, [0.0, 0.0])
    assert piston_position(model, data) == pytest.approx(0.02, abs=1e-6)
    np.testing.assert_allclose(invariant(), c0, rtol=1e-8)


@pytest.mark.parametrize("port", ["supply", "exhaust"])
def test_sonic_and_subsonic_branches_meet_continuously_in_the_plugin(port):
    """At Pd/Pu = Pcr the plugin's pressure rate has no jump (filling from supply, venting to atm)."""
    model, data = rig("blocked")
    pcr = P.valve.critical_ratio
    rates = []
    for eps in (-1e-9, 1e-9):
        if port == "supply":
            p_abs, z = (pcr + eps) * PS, 1.0
        else:
            p_abs, z = PATM / (pcr + eps), -1.0
        data.act[:] = [p_abs - PATM, z, 0.0, 0.0, 0.0, 0.0]
        data.ctrl[:] = [z, 0.0]
        mujoco.mj_forward(model, data)
        rates.append(data.act_dot[0])
    assert rates[0] == pytest.approx(rates[1], rel=1e-7)
