"""[uncertainty]: validation, a deterministic per-run draw, the perturbed plant in the model, the nominal
parameters in the controller, the scaled sensor noise; a short perturbed run."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from orthosim.actuator import PneumaticParams, model_config
from orthosim.sims.input import uncertainty as unc
from orthosim.sims.engine.api import run_scenario
from orthosim.sims.engine.loop import build_model, make_controller_and_sensors, nominal_params
from orthosim.sims.input.scenario import ScenarioError, builtin_names, load_scenario, read_toml, resolve, validate

ISSUE = [f"uncertainty.{k}={v}" for k, v in unc.ISSUE_RANGES.items()]


def scenario(*overrides, name="paper-fig4"):
    """The built-in in the ideal world unless an override says otherwise (its own keys only)."""
    return load_scenario(name, ['world="ideal"', *overrides])


@pytest.mark.parametrize("override, key", [
    ("uncertainty.dead_volumes=0.3", "uncertainty.dead_volumes"),
    ("uncertainty.dead_volume=1.5", "uncertainty.dead_volume"),
    ("uncertainty.friction=0.5", "uncertainty.friction"),
    ("uncertainty.sensor_noise=true", "uncertainty.sensor_noise"),
    ("uncertainty.seed=-1", "uncertainty.seed"),
    ("uncertainty=3", "uncertainty"),
])
def test_bad_values_name_the_key(override, key):
    with pytest.raises(ScenarioError) as info:
        scenario(override)
    assert info.value.key == key and key in str(info.value)


def test_the_draw_is_deterministic_and_keys_are_independent():
    a = unc.sample(scenario(*ISSUE, "uncertainty.seed=5"))
    assert a == unc.sample(scenario(*ISSUE, "uncertainty.seed=5"))
    assert a != unc.sample(scenario(*ISSUE, "uncertainty.seed=6"))
    only_dv = unc.sample(scenario("uncertainty.dead_volume=0.3", "uncertainty.seed=5"))
    assert only_dv.dead_volume_a == a.dead_volume_a and only_dv.alpha_in == 1.0 and only_dv.friction == 1.0
    assert unc.sample(scenario("uncertainty.seed=5")) is None  # nothing perturbed
    # within the ranges
    draws = [unc.sample(scenario(*ISSUE, f"uncertainty.seed={i}")) for i in range(200)]
    dv = np.array([d.dead_volume_a for d in draws])
    fr = np.array([d.friction for d in draws])
    sn = np.array([d.sensor_noise for d in draws])
    assert 0.7 <= dv.min() < 0.75 and 1.25 < dv.max() <= 1.3
    assert 1 / 3 <= fr.min() < 0.4 and 2.5 < fr.max() <= 3 and 1 <= sn.min() and sn.max() <= 3


def test_the_model_carries_the_perturbed_plant_and_the_controller_the_nominal_one():
    s = scenario(*ISSUE, "uncertainty.seed=3", "plant.supply_pressure=5.5e5")
    d = unc.sample(s)
    nominal_model = build_model(scenario("plant.supply_pressure=5.5e5"))
    nominal = PneumaticParams.from_model(nominal_model, 0)
    model = build_model(s)
    true = PneumaticParams.from_model(model, 0)
    assert true.cylinder.dead_volume_a == pytest.approx(nominal.cylinder.dead_volume_a * d.dead_volume_a, rel=1e-12)
    assert true.supply.supply_pressure == pytest.approx(5.5e5 * d.supply_pressure, rel=1e-12)
    assert true.thermo.alpha_in == pytest.approx(nominal.thermo.alpha_in * d.alpha_in, rel=1e-12)
    assert true.valve.discharge_coeff == pytest.approx(nominal.valve.discharge_coeff * d.discharge_coeff, rel=1e-12)
    t = int(model.actuator_trnid[0, 0])
    assert model.tendon_frictionloss[t] == pytest.approx(nominal_model.tendon_frictionloss[t] * d.friction)
    assert model.tendon_damping[t] == pytest.approx(nominal_model.tendon_damping[t] * d.friction)
    assert nominal_params(s, true) == nominal
    _, sensors = make_controller_and_sensors(s, nominal)
    assert sensors.config.pressure_noise_pa == pytest.approx(300.0 * d.sensor_noise)
    assert sensors.config.position_noise_m == pytest.approx(5e-6 * d.sensor_noise)


def test_a_perturbed_run_reports_its_draw():
    s = scenario(*ISSUE, "uncertainty.seed=11")
    s = dataclasses.replace(s, duration_s=0.7, settle_s=0.05, transient_s=0.2, checks=())
    r = run_scenario(s, rrd=False)
    m = r.metrics
    assert m["stable"]
    assert m["uncertainty"]["seed"] == 11
    assert m["uncertainty"]["dead_volume_a_factor"] == unc.sample(s).dead_volume_a
    assert m["uncertainty"]["plant"]["supply_pressure"] == pytest.approx(6e5 * unc.sample(s).supply_pressure)
    assert m["force_rms_error_n"] < 5.0  # the nominal controller still tracks the perturbed plant


def test_montecarlo_writes_per_run_rows_and_a_summary(tmp_path):
    import json

    from orthosim.sims.cli import main
    from orthosim.sims.workflows.montecarlo import run_montecarlo

    s = dataclasses.replace(scenario(), duration_s=0.6, settle_s=0.05, transient_s=0.2, checks=())
    rows, summary = run_montecarlo(s, 3, jobs=1, out_dir=tmp_path / "mc")
    assert [r["draw"] for r in rows] == [0, 1, 2] and all(r["status"] == "ok" for r in rows)
    assert len({r["dead_volume_a_factor"] for r in rows}) == 3
    assert summary["failures"] == 0 and summary["metrics"]["force_rms_error_n"]["n"] == 3
    saved = json.loads((tmp_path / "mc" / "summary.json").read_text())
    assert saved["runs"] == 3 and not saved["interrupted"]
    lines = (tmp_path / "mc" / "runs.csv").read_text().splitlines()
    assert len(lines) == 4 and lines[0].startswith("draw,seed,")
    # a run that blows up is counted as a failure with its message; exit status 1
    code = main(["montecarlo", "paper-fig4", "--runs", "1", "--jobs", "1", "--duration", "0.7", "--out",
                 str(tmp_path / "bad"), "--set", "physics.timestep_s=0.01", "control_rate_hz=100"])
    assert code == 1
    bad = json.loads((tmp_path / "bad" / "summary.json").read_text())
    assert bad["failures"] == 1 and "simulation diverged at t = " in bad["failed_runs"][0]["error"]


# ----------------------------------------------------------------------------------------------------
# The wearer

WEARER = [f"uncertainty.{k}=0.3" for k in unc.WEARER_KEYS]


def test_existing_draws_are_unchanged_by_the_appended_slots():
    # the first nine slots, re-derived from the documented laws (a second implementation of the draw)
    s = scenario(*ISSUE, *[f"uncertainty.{k}=0.3" for k in unc.WEARER_KEYS], "uncertainty.seed=7",
                 name="tremor-severe")
    x = np.random.default_rng([7, 0x756E63]).random(9)
    d = unc.sample(s)
    expected = [1 + 0.15 * (2 * x[0] - 1), 1 + 0.15 * (2 * x[1] - 1), 1 + 0.15 * (2 * x[2] - 1),
                1 + 0.3 * (2 * x[3] - 1), 1 + 0.3 * (2 * x[4] - 1), 1 + 0.2 * (2 * x[5] - 1),
                1 + 0.1 * (2 * x[6] - 1), 3.0 ** (2 * x[7] - 1), 1 + 2 * x[8]]
    got = [getattr(d, name) for name in unc.FIELD_NAMES[:9]]
    assert got == pytest.approx(expected, rel=1e-14, abs=0)
    # turning the wearer keys off leaves the plant's factors as they were
    plant_only = unc.sample(scenario(*ISSUE, "uncertainty.seed=7", name="tremor-severe"))
    assert [getattr(plant_only, n) for n in unc.FIELD_NAMES[:9]] == got and plant_only.wrist_inertia == 1.0
    w = [getattr(d, n) for n in unc.FIELD_NAMES[9:17]]
    assert all(0.7 <= f <= 1.3 for f in w) and len(set(w)) == len(w)


@pytest.mark.parametrize("override", ["uncertainty.wrist_inertia=0.95", "uncertainty.muscle_gain=-0.1",
                                      "uncertainty.elbow_damping=true"])
def test_bad_wearer_ranges_name_the_key(override):
    key = override.split("=")[0]
    with pytest.raises(ScenarioError) as info:
        scenario(override, name="tremor-severe")
    assert info.value.key == key and ("[0, 0.9]" in str(info.value) or "a number" in str(info.value))


def test_wearer_keys_need_a_wearer():
    with pytest.raises(ScenarioError) as info:
        build_model(scenario("uncertainty.wrist_stiffness=0.3"))  # the bench has no wearer
    assert "uncertainty" in info.value.key and "wearer" in str(info.value)


@pytest.mark.parametrize("seed", [2, 9])
def test_the_compiled_wearer_changes_by_the_drawn_factors(seed):
    nominal = build_model(scenario(name="tremor-severe"))
    s = scenario(*WEARER, f"uncertainty.seed={seed}", name="tremor-severe")
    d = unc.sample(s)
    model = build_model(s)
    wrist, elbow = (int(nominal.joint(n).id) for n in ("wrist", "elbow"))
    # joint-space inertia from MuJoCo's composite-rigid-body algorithm (mj_fullM), at two postures: the
    # wrist's scales by the factor exactly (the hand carries the change, the cuff and rod keep theirs)
    for q in (nominal.qpos0, np.array([0.4, -0.6])):
        assert unc.joint_space_inertia(model, wrist, q) == pytest.approx(
            d.wrist_inertia * unc.joint_space_inertia(nominal, wrist, q), rel=1e-12)
    for name in ("hand_cuff", "cylinder_rod", "forearm_cuff"):
        assert model.body(name).mass[0] == nominal.body(name).mass[0]
    # the forearm segment: mass and inertia x the elbow factor
    fore = nominal.body("forearm").id
    assert model.body_mass[fore] == pytest.approx(1.18 * d.elbow_inertia, rel=1e-12)
    assert model.body_inertia[fore] == pytest.approx(nominal.body_inertia[fore] * d.elbow_inertia, rel=1e-12)
    # stiffness, damping and muscle gains
    for j, side in ((wrist, "wrist"), (elbow, "elbow")):
        dof = nominal.jnt_dofadr[j]
        assert model.jnt_stiffness[j] == pytest.approx(nominal.jnt_stiffness[j] * getattr(d, f"{side}_stiffness"))
        assert model.dof_damping[dof] == pytest.approx(nominal.dof_damping[dof] * getattr(d, f"{side}_damping"))
        a = nominal.actuator(f"{side}_muscle").id
        g = getattr(d, f"{side}_muscle_gain")
        assert model.actuator_gainprm[a, 0] == pytest.approx(nominal.actuator_gainprm[a, 0] * g)
        assert model.actuator_biasprm[a, 1:3] == pytest.approx(nominal.actuator_biasprm[a, 1:3] * g)


def test_the_elbow_factor_moves_the_elbow_inertia_by_the_forearm_term():
    nominal = build_model(scenario(name="tremor-severe"))
    s = scenario("uncertainty.elbow_inertia=0.3", "uncertainty.seed=4", name="tremor-severe")
    f = unc.sample(s).elbow_inertia
    model = build_model(s)
    elbow, fore = int(nominal.joint("elbow").id), int(nominal.body("forearm").id)
    own = 6.0e-3 + 1.18 * 0.123**2  # the forearm's term about the elbow, by hand (parallel axes)
    assert unc.segment_axis_inertia(nominal, fore, elbow) == pytest.approx(own, rel=1e-12)
    change = unc.joint_space_inertia(model, elbow) - unc.joint_space_inertia(nominal, elbow)
    assert change == pytest.approx((f - 1) * own, rel=1e-9)
    wrist = int(nominal.joint("wrist").id)
    assert unc.joint_space_inertia(model, wrist) == pytest.approx(unc.joint_space_inertia(nominal, wrist),
                                                                  rel=1e-12)


def test_a_run_with_a_drawn_wearer_reports_it_and_the_controller_keeps_the_nominal_plant():
    s = scenario(*WEARER, "uncertainty.seed=3", name="tremor-severe")
    s = dataclasses.replace(s, duration_s=1.0, settle_s=0.05, lock_on_s=0.5, transient_s=0.5, baseline="none",
                            checks=())
    d = unc.sample(s)
    r = run_scenario(s, rrd=False)
    m = r.metrics
    assert m["stable"]
    nominal = unc.wearer_values(build_model(scenario(name="tremor-severe")))
    wearer = m["uncertainty"]["wearer"]
    assert wearer["wrist_inertia_kg_m2"] == pytest.approx(nominal["wrist_inertia_kg_m2"] * d.wrist_inertia)
    assert wearer["wrist_muscle_kp_n_m_per_rad"] == pytest.approx(2.0 * d.wrist_muscle_gain)
    assert m["uncertainty"]["wrist_inertia_factor"] == d.wrist_inertia
    model = build_model(s)
    assert nominal_params(s, PneumaticParams.from_model(model, 0)) == PneumaticParams.from_model(model, 0)


# ----------------------------------------------------------------------------------------------------
# Valves, geometry, sensors and delay the controller does not know

WORLD = ["uncertainty.valve_tau=0.3", "uncertainty.valve_area=0.15", "uncertainty.valve_dead_zone=0.02",
         "uncertainty.pressure_offset_pa=2000", "uncertainty.pressure_drift_pa_s=20", "uncertainty.delay_ticks=2"]


def test_the_plant_valve_differs_and_the_controller_keeps_the_nominal_one():
    from orthosim.actuator.model import unsigned_valve_area

    s = scenario(*WORLD, "uncertainty.seed=5")
    d = unc.sample(s)
    assert 0.7 <= d.valve_tau <= 1.3 and 0.85 <= d.valve_area <= 1.15 and abs(d.valve_dead_zone_shift) <= 0.02
    nominal = PneumaticParams.from_model(build_model(scenario()), 0)
    true = PneumaticParams.from_model(build_model(s), 0)
    assert true.valve.valve_tau == pytest.approx(1.5e-3 * d.valve_tau, rel=1e-12)
    a, b, c, dd, f, g, h = nominal.valve.valve_area
    poly = lambda z: a + b * z + c * z**2 + dd * z**3 + f * z**4  # noqa: E731
    # eq. 15 (with the plugin's window (1 - tanh(g|z| + h))/2, docs/pneumatic.md): the polynomial scaled,
    # the window's centre -h/g (the dead zone's edge) moved by the shift
    z = np.linspace(0.0, 1.0, 41)
    shift = d.valve_dead_zone_shift
    expected = d.valve_area * poly(z) * 0.5 * (1 - np.tanh(g * (z - shift) + h))
    assert unsigned_valve_area(true.valve.valve_area, z) == pytest.approx(expected, rel=1e-12, abs=1e-20)
    assert nominal_params(s, true) == nominal


def test_the_moment_arm_differs_and_the_orthosis_keeps_the_nominal_geometry():
    from orthosim.sims.engine.loop import ArmGeometry, ForearmPlant, orthosis_geometry

    s = scenario("uncertainty.moment_arm=0.1", "uncertainty.seed=5", name="tremor-severe")
    f = unc.sample(s).moment_arm
    nominal_model, model = build_model(scenario(name="tremor-severe")), build_model(s)
    nominal = ArmGeometry.from_model(nominal_model, ForearmPlant(nominal_model))
    true = ArmGeometry.from_model(model, ForearmPlant(model))
    assert nominal.arm_at(0.0) == pytest.approx(0.030, rel=1e-5)
    assert true.arm_at(0.0) == pytest.approx(nominal.arm_at(0.0) * f, rel=1e-6)  # both pivots 3 cm x f dorsal
    assert true.xp_from_wrist(0.0) == pytest.approx(0.0, abs=1e-12)  # still mid-stroke at neutral
    believed = orthosis_geometry(s, true)
    assert np.array_equal(believed.moment_arm_m, nominal.moment_arm_m) and np.array_equal(believed.xp_m, nominal.xp_m)
    with pytest.raises(ScenarioError, match="moment_arm"):
        build_model(scenario("uncertainty.moment_arm=0.1"))  # the bench has no cuffs


def test_sensor_offsets_drifts_and_delay_are_drawn_per_run():
    from orthosim.sims.engine.loop import run_delay_ticks

    draws = [unc.sample(scenario(*WORLD, f"uncertainty.seed={i}")) for i in range(60)]
    offsets = np.array([(d.pressure_offset_a_pa, d.pressure_offset_b_pa) for d in draws])
    assert np.all(np.abs(offsets) <= 2000) and offsets.min() < -1500 and offsets.max() > 1500
    assert {d.delay_ticks for d in draws} == {0, 1, 2}
    s = scenario(*WORLD, "uncertainty.seed=3", "controller.delay_ticks=1", "sensors.pressure_offset_pa=[100, 0]")
    d = unc.sample(s)
    config = unc.sensor_config(s)
    assert config.pressure_offset_pa == (100 + d.pressure_offset_a_pa, d.pressure_offset_b_pa)
    assert config.pressure_drift_pa_s == (d.pressure_drift_a_pa_s, d.pressure_drift_b_pa_s)
    assert run_delay_ticks(s) == 1 + d.delay_ticks


@pytest.mark.parametrize("override", ["uncertainty.delay_ticks=1.5", "uncertainty.delay_ticks=101",
                                      "uncertainty.valve_dead_zone=0.6", "uncertainty.pressure_offset_pa=-1"])
def test_bad_world_ranges_name_the_key(override):
    with pytest.raises(ScenarioError) as info:
        scenario(override)
    assert info.value.key == override.split("=")[0]


def test_a_batch_runs_each_draw_as_its_single_run():
    from orthosim.sims.engine.api import simulation_traces
    from orthosim.sims.engine.batch import simulate_batch
    from orthosim.sims.engine.loop import simulate

    short = ["duration_s=0.6", "metrics.lock_on_s=0.2", "metrics.transient_s=0.2"]
    members = [scenario(*short, *WORLD, *WEARER, "uncertainty.moment_arm=0.1", f"uncertainty.seed={i}",
                        name="tremor-severe") for i in (4, 5, 4)]
    assert unc.sample(members[0]) != unc.sample(members[1])
    for s, sim in zip(members, simulate_batch(members)):
        single, batch = simulation_traces(simulate(s)), simulation_traces(sim)
        for name in ("valve_a_command", "pressure_a_pa", "joint_angle_rad"):
            assert np.array_equal(single[name], batch[name]), name


def test_draws_of_the_realistic_world_share_one_batch_and_montecarlo_gives_their_single_runs(monkeypatch):
    """Each draw its own compiled model in one `mujoco.batch.Batch` (set_models; the plugin reads each
    member's valve), and `orthosim montecarlo`'s rows (runs batched) are those of `orthosim run` of the
    same draw, bit for bit."""
    from orthosim.sims.engine import batch
    from orthosim.sims.workflows.montecarlo import METRICS, draw_scenario, run_montecarlo

    plants, real = [], batch.BatchForearmPlant

    def counted(model, batch_size, nthread=0):
        plants.append(batch_size)
        return real(model, batch_size, nthread)

    monkeypatch.setattr(batch, "BatchForearmPlant", counted)
    s = scenario("world=\"realistic\"", "duration_s=0.8", "metrics.lock_on_s=0.2", "metrics.transient_s=0.2",
                 name="tremor-severe")
    rows, summary = run_montecarlo(s, 3, jobs=1)
    assert plants == [3, 3]  # the baselines and the runs: one batch each
    # the issue's ranges draw the sensor noise (the piston-rate estimator's gain follows it): one by one
    assert batch.draws_share_a_loop(s.uncertainty)
    assert not batch.draws_share_a_loop(draw_scenario(scenario(name="tremor-severe"), 0).uncertainty)
    assert len({r["valve_tau_factor"] for r in rows}) == 3 and summary["failures"] == 0
    for i, row in enumerate(rows):
        single = run_scenario(draw_scenario(s, i), rrd=False).metrics
        assert row["passed"] == single["passed"]
        for key in METRICS:
            assert row.get(key) == single.get(key), key


# ----------------------------------------------------------------------------------------------------
# world = "ideal" | "realistic"


def test_the_built_ins_run_in_the_realistic_world_and_ideal_is_the_file_without_it():
    for name in builtin_names():
        built_in = load_scenario(name)
        assert built_in.world == "realistic" and built_in.uncertainty is not None
        assert built_in.controller.delay_ticks == unc.REALISTIC_DELAY_TICKS
        path = resolve(name)
        data = read_toml(path)
        del data["world"]  # a file without the key: the ideal world, the model as built
        plain = validate(data, default_name=name, source=str(path))
        assert plain.world == "ideal" and plain.uncertainty is None and plain.controller.delay_ticks == 0
        assert load_scenario(name, ['world="ideal"']) == plain
    with pytest.raises(ScenarioError) as info:
        scenario('world="real"')
    assert info.value.key == "world" and '"ideal", "realistic"' in str(info.value)


def test_the_realistic_world_draws_its_set_under_the_files_own_keys():
    bench = scenario('world="realistic"')
    assert bench.controller.delay_ticks == unc.REALISTIC_DELAY_TICKS == 1
    assert all(getattr(bench.uncertainty, k) == v for k, v in unc.REALISTIC_RANGES.items())
    assert not bench.uncertainty.wearer  # the bench has no wearer
    assert bench.plant_extras == unc.REALISTIC_PLANT and bench.plant_params == {}
    leaky = scenario('world="realistic"', "plant.valve_leak_area=0", "plant.valve_tau=2e-3")
    assert leaky.plant_extras == {"valve_leak_area": 0.0} and leaky.plant_params == {"valve_tau": 2e-3}
    assert float(model_config(build_model(bench))["valve_leak_area"]) == unc.REALISTIC_PLANT["valve_leak_area"]
    arm = scenario('world="realistic"', "uncertainty.valve_tau=0.05", "controller.delay_ticks=0",
                   name="tremor-severe")
    assert arm.uncertainty.valve_tau == 0.05 and arm.uncertainty.valve_area == unc.REALISTIC_RANGES["valve_area"]
    assert arm.controller.delay_ticks == 0
    assert all(getattr(arm.uncertainty, k) == 0.3 for k in unc.WEARER_KEYS)
    s = dataclasses.replace(scenario('world="realistic"', name="tremor-severe"), duration_s=1.0, settle_s=0.05,
                            lock_on_s=0.5, transient_s=0.5, baseline="none", checks=())
    m = run_scenario(s, rrd=False).metrics
    assert m["stable"] and m["scenario_config"]["world"] == "realistic"
    assert m["uncertainty"]["seed"] == s.seed and "wearer" in m["uncertainty"]


def test_montecarlo_of_a_fault_scenario_batches_its_draws_with_the_fault(monkeypatch):
    """`orthosim montecarlo fault-supply-drop`: the draws run as one batch, each with the supply drop, and
    each row is `orthosim run` of the same draw (which has the fault)."""
    from orthosim.sims.engine import batch
    from orthosim.sims.workflows.montecarlo import METRICS, draw_scenario, run_montecarlo

    sizes, real = [], batch.BatchForearmPlant

    def counted(model, batch_size, nthread=0):
        sizes.append(batch_size)
        return real(model, batch_size, nthread)

    monkeypatch.setattr(batch, "BatchForearmPlant", counted)
    short = ['world="realistic"', "duration_s=0.8", "metrics.lock_on_s=0.2", "metrics.transient_s=0.2"]
    s = scenario(*short, 'faults=[{kind="supply_drop", start_s=0.3, end_s=0.7, pressure_pa=4e5}]',
                 name="fault-supply-drop")
    rows, summary = run_montecarlo(s, 2, jobs=1)
    assert sizes == [2, 2] and summary["failures"] == 0  # the baselines and the runs: one batch each
    free = run_scenario(draw_scenario(scenario(*short, "faults=[]", name="fault-supply-drop"), 0), rrd=False).metrics
    for i, row in enumerate(rows):
        single = run_scenario(draw_scenario(s, i), rrd=False).metrics
        for key in METRICS:
            assert row.get(key) == single.get(key), key
    assert rows[0]["air_mean_slpm"] != free["air_mean_slpm"]
