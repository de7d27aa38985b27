"""Soft tissue under the cuffs ([cuffs], sims/input/soft_tissue.py): the static stiffness of a compliant cuff
against its parameters by hand, validation, rigid by default, and a stable tremor loop at the models'
timestep."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from orthosim.sims.engine.loop import build_model, simulate
from orthosim.sims.input.scenario import ScenarioError, load_scenario
from orthosim.sims.input.soft_tissue import joint_name

SHORT = ["duration_s=0.6", "metrics.lock_on_s=0.2", "metrics.transient_s=0.2", "baseline=none"]


def test_cuffs_are_rigid_unless_compliant():
    rigid = build_model(load_scenario("tremor-severe"))
    assert rigid.nq == 2 and build_model(load_scenario("tremor-severe", ["cuffs.compliant=false"])).nq == 2
    soft = build_model(load_scenario("tremor-severe", ["cuffs.compliant=true"]))
    assert soft.nq == 8 and soft.key("neutral").qpos.shape == (8,) and not soft.key("neutral").qpos.any()


@pytest.mark.parametrize("override, key", [("cuffs.along_n_per_mm=0", "cuffs.along_n_per_mm"),
                                           ("cuffs.rotation_n_m_per_deg=5", "cuffs.rotation_n_m_per_deg"),
                                           ("cuffs.stiff=1", "cuffs.stiff"), ("cuffs.compliant=1", "cuffs.compliant")])
def test_bad_cuff_values_name_the_key(override, key):
    with pytest.raises(ScenarioError) as info:
        load_scenario("tremor-severe", [override])
    assert info.value.key == key
    with pytest.raises(ScenarioError, match="cuffs"):
        load_scenario("paper-fig4", ["cuffs.compliant=true"])  # the bench has no cuffs


@pytest.mark.parametrize("force_n", [0.5, -0.8])
def test_a_compliant_cuffs_static_stiffness_matches_its_parameters(force_n):
    """Bones held (a huge armature, their motion zeroed each step), gravity and the piston's friction off,
    valves vented: a force F along the bone at the hand cuff's rod-end pivot (h = 3 cm dorsal of the cuff's
    joints, 4 cm proximal) settles where the springs balance it. By hand (small angles): along
    F/k_along + F·h²/k_rot (the slide plus the pivot's swing on the rotation), dorsal F·h·0.04/k_rot."""
    s = load_scenario("tremor-severe", ["cuffs.compliant=true", "cuffs.along_n_per_mm=2.5",
                                        "cuffs.rotation_n_m_per_deg=0.25"])
    m = build_model(s)
    m.opt.gravity[:] = 0
    m.tendon_frictionloss[:] = 0
    d = mujoco.MjData(m)
    site, cuff = m.site("cylinder_rod_end").id, m.body("hand_cuff").id
    held = [(m.joint(n).qposadr[0], m.joint(n).dofadr[0]) for n in ("elbow", "wrist")]
    m.dof_armature[[v for _, v in held]] = 1e6
    d.ctrl[[m.actuator(n).id for n in ("chamber_a", "chamber_b")]] = -1.0
    mujoco.mj_forward(m, d)
    p0 = d.site_xpos[site].copy()
    for _ in range(6000):  # 3 s
        mujoco.mj_forward(m, d)
        d.xfrc_applied[cuff, :3] = [force_n, 0.0, 0.0]
        d.xfrc_applied[cuff, 3:] = np.cross(d.site_xpos[site] - d.xipos[cuff], [force_n, 0.0, 0.0])
        mujoco.mj_step(m, d)
        for q, v in held:
            d.qpos[q], d.qvel[v] = 0.0, 0.0
    mujoco.mj_forward(m, d)
    delta = d.site_xpos[site] - p0
    k_along, k_rot, h = 2.5e3, 0.25 * 180 / np.pi, 0.03
    assert delta[0] == pytest.approx(force_n / k_along + force_n * h**2 / k_rot, rel=0.01)
    assert delta[2] == pytest.approx(force_n * h * 0.04 / k_rot, rel=0.01)
    assert abs(d.qpos[m.joint(joint_name("hand_cuff", "across")).qposadr[0]]) < 1e-3 * abs(delta[0])


@pytest.mark.parametrize("overrides", [[], ["cuffs.along_n_per_mm=100", "cuffs.across_n_per_mm=100",
                                            "cuffs.rotation_n_m_per_deg=2", "cuffs.along_damping_n_s_per_m=0",
                                            "cuffs.across_damping_n_s_per_m=0"]])
def test_the_tremor_loop_with_compliant_cuffs_is_stable_and_measures_the_bones(overrides):
    s = load_scenario("tremor-severe", SHORT + ["cuffs.compliant=true", *overrides])
    sim = simulate(s)
    rec = sim.ticks
    assert not rec.unstable and np.all(np.isfinite(rec.plant))
    m = sim.model
    wrist = m.joint("wrist")
    assert int(m.jnt_qposadr[m.actuator("wrist_muscle").trnid[0]]) == int(wrist.qposadr[0])
    # the metrics' joint is the bones' wrist, and the piston moves by more than the bones' motion explains
    from orthosim.sims.engine.loop import ArmGeometry, ForearmPlant

    g = ArmGeometry.from_model(m, ForearmPlant(m))
    tissue = rec.piston_position_m[:, 0] - g.xp_from_wrist(rec.joint_position[:, 0])
    assert np.max(np.abs(tissue)) > 1e-4 if not overrides else np.max(np.abs(tissue)) > 1e-6


def test_a_batch_with_compliant_cuffs_equals_single_runs():
    from orthosim.sims.engine.api import simulation_traces
    from orthosim.sims.engine.batch import simulate_batch

    s = load_scenario("tremor-severe", SHORT + ["cuffs.compliant=true"])
    single = simulation_traces(simulate(s))
    (member,) = simulate_batch([dataclasses.replace(s)])
    batch = simulation_traces(member)
    for name in ("valve_a_command", "pressure_a_pa", "joint_angle_rad", "piston_position_m"):
        assert np.array_equal(single[name], batch[name]), name


def test_cuff_stiffness_is_drawn_per_run_and_needs_compliant_cuffs():
    from orthosim.sims.input import uncertainty as unc

    s = load_scenario("tremor-severe", ["cuffs.compliant=true", "uncertainty.cuff_stiffness=0.3",
                                        "uncertainty.seed=6"])
    f = unc.sample(s).cuff_stiffness
    assert 0.7 <= f <= 1.3 and f != 1.0
    nominal, model = build_model(load_scenario("tremor-severe", ["cuffs.compliant=true"])), build_model(s)
    for coupling in ("along", "across", "rotation"):
        j = model.joint(joint_name("hand_cuff", coupling)).id
        assert model.jnt_stiffness[j] == pytest.approx(nominal.jnt_stiffness[j] * f, rel=1e-12)
        assert model.dof_damping[model.jnt_dofadr[j]] == pytest.approx(nominal.dof_damping[nominal.jnt_dofadr[j]] * f)
    with pytest.raises(ScenarioError, match="cuffs.compliant"):
        build_model(load_scenario("tremor-severe", ["uncertainty.cuff_stiffness=0.3"]))
