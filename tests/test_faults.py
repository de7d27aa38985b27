"""[[faults]]: validation naming the key, the per-tick schedule (plant inputs, sensors, valve), short
bench runs with each fault (finite, reported in metrics, tracking recovers), the built-in fault scenarios."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from orthosim.control.types import ControlOutput, Measurement
from orthosim.sims.engine.api import run_scenario
from orthosim.sims.input.faults import FaultSchedule, parse_faults
from orthosim.sims.engine.loop import MujocoPlant, build_model
from orthosim.sims.input.scenario import ScenarioError, builtin_names, load_scenario


def fig4(fault: str, duration=1.4):
    s = load_scenario("paper-fig4", [f"faults=[{{{fault}}}]"])
    return dataclasses.replace(s, duration_s=duration, settle_s=0.05, transient_s=0.3, checks=())


@pytest.mark.parametrize("fault, key", [
    ('kind = "leak"', "faults[0].kind"),
    ('kind = "vented", start_s = 0.5, end_s = 0.4', "faults[0].end_s"),
    ('kind = "vented", start_s = 9.0', "faults[0].start_s"),
    ('kind = "vented", start_s = 0.5, chamber = "c"', "faults[0].chamber"),
    ('kind = "vented", start_s = 0.5, pressure_pa = 1e5', "faults[0].pressure_pa"),
    ('kind = "supply_drop", start_s = 0.5', "faults[0].pressure_pa"),
    ('kind = "supply_drop", start_s = 0.5, pressure_pa = -1.0', "faults[0].pressure_pa"),
    ('kind = "valve_stuck", start_s = 0.5, command = 2.0', "faults[0].command"),
    ('kind = "sensor_dropout", start_s = 0.5, reading = "nan"', "faults[0].reading"),
    ('kind = "sensor_stuck", start_s = 0.5, colour = 1', "faults[0].colour"),
])
def test_bad_faults_name_the_key(fault, key):
    with pytest.raises(ScenarioError) as info:
        fig4(fault)
    assert info.value.key == key and key in str(info.value)


def test_faults_must_be_an_array_of_tables():
    with pytest.raises(ScenarioError) as info:
        load_scenario("paper-fig4", ["faults=3"])
    assert info.value.key == "faults"


def _meas(p):
    return Measurement(0.0, np.array([p], dtype=float), np.zeros(1), np.zeros(1), np.zeros(1))


def test_schedule_applies_each_kind_in_its_window_only():
    model = build_model(load_scenario("paper-fig4"))
    plant = MujocoPlant(model)
    times = np.arange(10) * 0.1
    faults = parse_faults([
        {"kind": "supply_drop", "start_s": 0.2, "end_s": 0.4, "pressure_pa": 2e5},
        {"kind": "vented", "start_s": 0.3, "end_s": 0.5, "chamber": "b", "leak_area_m2": 1e-5},
        {"kind": "sensor_dropout", "start_s": 0.5, "end_s": 0.6, "chamber": "a"},
        {"kind": "sensor_stuck", "start_s": 0.6, "end_s": 0.8, "chamber": "b"},
        {"kind": "valve_stuck", "start_s": 0.8, "end_s": 0.9, "chamber": "a", "command": -0.5},
    ], 1.0)
    sched = FaultSchedule([faults], times, plant, (0.0, 6.895e5))
    inputs = plant.data.plugin_state.reshape(2, 2)  # per chamber: leak area, supply change
    seen = []
    for k in range(10):
        m = sched.measurement(k, _meas([3e5 + k, 2e5 + k]))
        out = sched.command(k, ControlOutput(np.array([[0.1, 0.2]]), np.zeros((1, 2)), np.zeros(1, bool)))
        seen.append((inputs[:, 0].copy(), inputs[:, 1].copy(), m.pressure_pa[0].copy(),
                     out.valve_command[0].copy()))
    assert np.all(model.actuator_dynprm[:2, 1:3] == 0)  # nothing is written into the model
    leak = np.array([s[0] for s in seen])
    dps = np.array([s[1] for s in seen])
    p = np.array([s[2] for s in seen])
    u = np.array([s[3] for s in seen])
    np.testing.assert_array_equal(dps[:, 0], [0, 0, -2e5, -2e5, 0, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(dps[:, 1], dps[:, 0])  # both chambers by default
    np.testing.assert_array_equal(leak[:, 1], [0, 0, 0, 1e-5, 1e-5, 0, 0, 0, 0, 0])
    assert np.all(leak[:, 0] == 0)
    assert p[5, 0] == 0.0 and p[4, 0] == 3e5 + 4 and p[6, 0] == 3e5 + 6  # dropout: the range minimum
    assert p[6, 1] == p[7, 1] == 2e5 + 5 and p[8, 1] == 2e5 + 8  # stuck at the last sample before
    np.testing.assert_array_equal(u[8], [-0.5, 0.2])
    np.testing.assert_array_equal(u[7], [0.1, 0.2])
    assert np.all(np.isfinite(p))


FAULTS = {
    "supply_drop": 'kind = "supply_drop", start_s = 0.6, end_s = 0.9, pressure_pa = 4e5',  # 6 -> 2 bar
    "sensor_dropout": 'kind = "sensor_dropout", start_s = 0.6, end_s = 0.9',
    "sensor_stuck": 'kind = "sensor_stuck", start_s = 0.6, end_s = 0.9',
    "valve_stuck": 'kind = "valve_stuck", start_s = 0.6, end_s = 0.9, command = 1.0',
    "vented": 'kind = "vented", start_s = 0.6, end_s = 0.9',
}


@pytest.fixture(scope="module")
def nominal():
    s = load_scenario("paper-fig4")
    return run_scenario(dataclasses.replace(s, duration_s=1.4, settle_s=0.05, transient_s=0.3, checks=()), rrd=False)


@pytest.mark.parametrize("kind", list(FAULTS))
def test_each_fault_runs_finite_is_reported_and_tracking_recovers(kind, nominal):
    r = run_scenario(fig4(FAULTS[kind]), rrd=False)
    tr, m = r.traces, r.metrics
    assert m["stable"]
    for col in ("pressure_a_pa", "pressure_b_pa", "force_n", "valve_a_command", "pressure_a_measured_pa"):
        assert np.all(np.isfinite(tr[col])), col
    assert np.all(np.abs(tr["valve_a_command"]) <= 1) and np.all(np.abs(tr["valve_b_command"]) <= 1)
    (f,) = m["faults"]
    assert f["kind"] == kind and f["start_s"] == 0.6 and f["end_s"] == 0.9
    assert f["during"]["force_rms_error_n"] > f["before"]["force_rms_error_n"]  # the fault has an effect
    assert f["recovered"] is True and f["force_recovery_s"] < 0.4
    t = tr["time_s"]
    late = t >= 1.2  # 0.3 s after the fault cleared: back to the nominal run's error
    err = tr["force_n"] - tr["force_desired_n"]
    err0 = nominal.traces["force_n"] - nominal.traces["force_desired_n"]
    assert np.sqrt(np.mean(err[late] ** 2)) < 2 * np.sqrt(np.mean(err0[late] ** 2)) + 0.05
    during = (t >= 0.6) & (t < 0.9)
    if kind == "sensor_dropout":
        assert np.all(tr["pressure_a_measured_pa"][during] == 0.0)
    if kind == "vented":
        assert tr["pressure_a_pa"][during][-100:].max() < 1.05e5  # at atmosphere: the hose is off
        assert np.all(tr["valve_a_command"][during] == 0.0)  # the valve no longer reaches the chamber
    if kind == "supply_drop":
        # nothing much above the dropped supply (the moving piston compresses a little beyond it)
        end = during & (t >= 0.8)
        assert tr["pressure_a_pa"][end].max() < 2.05e5 < nominal.traces["pressure_a_pa"][end].max()
    if kind == "valve_stuck":
        assert np.all(tr["valve_a_command"][during] == 1.0)
    # before the fault the run is the nominal one
    before = t < 0.6
    np.testing.assert_array_equal(tr["force_n"][before], nominal.traces["force_n"][before])


def test_plant_faults_are_per_simulation_data_never_written_into_the_model():
    """A vent and a supply drop that last to the end of the run leave the model as compiled: the next run
    on the same model is the run without faults, bit for bit."""
    from orthosim.sims.engine.api import simulation_traces
    from orthosim.sims.engine.loop import simulate, simulate_wearer

    short = ["duration_s=0.3", "metrics.lock_on_s=0.1", "metrics.transient_s=0.1"]
    plain = load_scenario("tremor-severe", short)
    faulty = load_scenario("tremor-severe", short + [
        'faults=[{kind="vented", start_s=0.1}, {kind="supply_drop", start_s=0.2, pressure_pa=3e5}]'])
    model = build_model(plain)
    compiled = {name: getattr(model, name).copy() for name in ("actuator_dynprm", "plugin_attr", "actuator_gainprm")}
    hit = simulation_traces(simulate_wearer(faulty, model))
    for name, value in compiled.items():
        np.testing.assert_array_equal(getattr(model, name), value, err_msg=name)
    again, fresh = simulation_traces(simulate_wearer(plain, model)), simulation_traces(simulate(plain))
    for name in ("pressure_a_pa", "pressure_b_pa", "joint_angle_rad"):
        np.testing.assert_array_equal(again[name], fresh[name], err_msg=name)
    late = np.asarray(hit["time_s"]) >= 0.25
    assert np.max(np.asarray(hit["pressure_a_pa"])[late]) < 1.05e5  # the vent acted in the faulty run


def test_builtin_fault_scenarios_load():
    names = [n for n in builtin_names() if n.startswith("fault-")]
    assert sorted(names) == ["fault-sensor-dropout", "fault-sensor-stuck", "fault-supply-drop",
                             "fault-valve-stuck", "fault-vented"]
    for n in names:
        s = load_scenario(n)
        assert s.has_wearer and len(s.faults) == 1 and s.faults[0].start_s == 4.0 and s.faults[0].end_s == 5.0


def test_a_duration_that_ends_before_a_fault_exits_2_naming_it(tmp_path, capsys):
    from orthosim.sims.cli import main

    assert main(["run", "fault-supply-drop", "--duration", "3", "--no-rrd", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "duration_s = 3.0: expected a duration beyond faults[0].start_s = 4 s" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()
    (f,) = load_scenario("fault-supply-drop").with_duration(4.5).faults
    assert (f.start_s, f.end_s) == (4.0, 4.5)  # a fault that would outlast the run ends with it
