"""The closed loop: trace layout, zero-order hold with N physics steps per tick, one consistent stage,
venting, determinism; then the real controllers against the issue's targets on paper-fig4."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from orthosim.control.types import ControlOutput, Measurement
from orthosim.sims.engine.api import run_scenario
from orthosim.sims.engine.loop import MujocoPlant, build_model, run_loop, steps_per_tick, tick_times
from orthosim.sims.input.reference import ReferenceTable
from orthosim.sims.input.scenario import ScenarioError, load_scenario
from orthosim.sims.output.traces import TRACE_COLUMNS, Traces


class ConstantController:
    """Stand-in: fixed valve commands, or a different command every tick (`pattern`)."""

    def __init__(self, command=(0.0, 0.0), pattern=None):
        self.command = np.asarray(command, dtype=float)
        self.pattern = pattern
        self.k = 0
        self.seen = []

    def reset(self, batch_size):
        self.k = 0
        self.b = batch_size

    def step(self, m: Measurement, r) -> ControlOutput:
        self.seen.append((m.time_s, m.pressure_pa.copy(), m.position_m.copy()))
        u = self.command if self.pattern is None else self.pattern(self.k)
        self.k += 1
        return ControlOutput(np.broadcast_to(u, (self.b, 2)).copy(), np.full((self.b, 2), 2e5),
                             np.zeros(self.b, bool))


class PassThroughSensors:
    def measure(self, time_s, pressure_pa, position_m):
        zero = np.zeros_like(position_m)
        return Measurement(time_s, pressure_pa.copy(), position_m.copy(), zero, zero)


def short(name="paper-fig4", duration=0.05, settle=0.01, *overrides):
    """The built-in shortened, in the ideal world (the model exactly as built, no delay unless asked)."""
    s = load_scenario(name, ["world=ideal", *overrides])
    return dataclasses.replace(s, duration_s=duration, settle_s=settle, transient_s=0.0)


def test_traces_have_the_contract_columns_one_row_per_tick():
    s = short()
    r = run_scenario(s, controller=ConstantController(), sensors=PassThroughSensors())
    assert tuple(r.traces.names[: len(TRACE_COLUMNS)]) == TRACE_COLUMNS
    n = round((s.settle_s + s.duration_s) * s.control_rate_hz)
    assert len(r.traces) == n
    t = r.traces["time_s"]
    assert t[0] == pytest.approx(-s.settle_s) and np.allclose(np.diff(t), 1 / s.control_rate_hz)
    assert np.any(t == 0.0)  # a tick falls exactly on t = 0
    for col in ("voluntary_target_rad", "tremor_torque_nm"):
        assert np.all(r.traces[col] == 0)
    for name in TRACE_COLUMNS:
        assert np.all(np.isfinite(r.traces[name])), name


def test_zero_order_hold_and_n_steps_per_tick():
    """A new command every tick; the spool (ż = (u − z)/τ) must follow the held command for exactly
    dt = N·timestep between ticks."""
    s = short(duration=0.02, settle=0.0)
    model = build_model(s)
    n = steps_per_tick(model, s.control_rate_hz)
    assert n >= 1 and n * model.opt.timestep == pytest.approx(1 / s.control_rate_hz, rel=1e-12)
    rng = np.random.default_rng(0)
    commands = rng.uniform(-0.8, 0.8, size=(200, 2))
    r = run_scenario(s, controller=ConstantController(pattern=lambda k: commands[k]),
                     sensors=PassThroughSensors())
    tau = 1.5e-3
    dt = 1 / s.control_rate_hz
    z = np.column_stack([r.traces["spool_a"], r.traces["spool_b"]])
    u = np.column_stack([r.traces["valve_a_command"], r.traces["valve_b_command"]])
    assert np.allclose(u, commands[: len(u)])
    predicted = u[:-1] + (z[:-1] - u[:-1]) * math.exp(-dt / tau)
    assert np.max(np.abs(z[1:] - predicted)) < 1e-6
    # a hold of half the tick must fail the same check (the test can fail)
    wrong = u[:-1] + (z[:-1] - u[:-1]) * math.exp(-dt / 2 / tau)
    assert np.max(np.abs(z[1:] - wrong)) > 1e-2


def test_control_rate_must_divide_into_timesteps():
    s = dataclasses.replace(short(), control_rate_hz=3000.0)
    with pytest.raises(ScenarioError, match="control_rate_hz"):
        run_scenario(s, controller=ConstantController(), sensors=PassThroughSensors())


def test_state_is_read_at_one_consistent_stage():
    """Moving load: on the bench xp = load slide qpos; tendon length read straight after mj_step would
    lag qpos by one physics step (~v·h, up to 10 µm here)."""
    s = short("paper-fig4-moving", duration=0.3, settle=0.0)
    r = run_scenario(s, controller=ConstantController(), sensors=PassThroughSensors())
    xp, q = r.traces["piston_position_m"], r.traces["joint_angle_rad"]
    assert np.max(np.abs(r.traces["piston_velocity_m_s"])) > 0.05  # it does move
    assert np.max(np.abs(xp - q)) < 1e-9
    v, qd = r.traces["piston_velocity_m_s"], r.traces["joint_velocity_rad_s"]
    assert np.max(np.abs(v - qd)) < 1e-9


def test_initial_pressures_are_the_desired_means():
    s = short()
    ctrl = ConstantController()
    run_scenario(s, controller=ctrl, sensors=PassThroughSensors())
    from orthosim.actuator import force, stiffness, PneumaticParams

    p0 = ctrl.seen[0][1][0]
    params = PneumaticParams.from_model(build_model(s), 0)
    assert force(params, p0[0], p0[1]) == pytest.approx(s.force.offset_n, abs=1e-6)
    assert stiffness(params, p0[0], p0[1], 0.0) == pytest.approx(s.stiffness.mean_n_per_mm * 1e3, rel=1e-9)


def test_orthosis_off_vents_both_chambers():
    s = short(duration=0.2)
    s = dataclasses.replace(s, orthosis_mode="off")
    r = run_scenario(s)  # no controller or sensors needed
    assert np.all(r.traces["valve_a_command"] == -1) and np.all(r.traces["valve_b_command"] == -1)
    assert np.all(np.isnan(r.traces["pressure_a_desired_pa"]))
    # from pressurised chambers, venting brings both to atmosphere
    model = build_model(s)
    plant = MujocoPlant(model)
    times = tick_times(s)
    refs = ReferenceTable(s, times)
    plant.reset(float(times[0]), np.array([[3e5, 2e5]]), np.zeros(1))
    rec = run_loop(plant, None, None, refs, steps_per_tick(model, s.control_rate_hz), vent=True)
    p = rec.pressure_pa[:, 0]
    assert p[0, 0] > 3.5e5 and np.all(np.abs(p[-1] - 101325) < 500)


def test_runs_repeat_exactly_with_the_same_seed():
    s = short(duration=0.1)
    a = run_scenario(s, controller=ConstantController((0.2, -0.1)))  # the real seeded sensors
    b = run_scenario(s, controller=ConstantController((0.2, -0.1)))
    c = run_scenario(dataclasses.replace(s, seed=s.seed + 1), controller=ConstantController((0.2, -0.1)))
    assert np.array_equal(a.traces.as_array(), b.traces.as_array(), equal_nan=True)
    assert not np.array_equal(a.traces["pressure_a_measured_pa"], c.traces["pressure_a_measured_pa"])


def test_csv_round_trip_and_atomic_outputs(tmp_path):
    s = short()
    r = run_scenario(s, out_dir=tmp_path / "out", controller=ConstantController(), sensors=PassThroughSensors())
    back = Traces.read_csv(tmp_path / "out" / "traces.csv")
    assert back.names == r.traces.names
    assert np.allclose(back.as_array(), r.traces.as_array(), rtol=1e-9, equal_nan=True)
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        "metrics.json", "recording.rrd", "traces.csv"]  # whole files only: no partial names left
    run_scenario(s, out_dir=tmp_path / "bare", rrd=False, controller=ConstantController(),
                 sensors=PassThroughSensors())
    assert sorted(p.name for p in (tmp_path / "bare").iterdir()) == ["metrics.json", "traces.csv"]


# ----------------------------------------------------------------------------------------------------
# The real controllers and sensors (each a few seconds)


@pytest.fixture(scope="module")
def fig4():
    return run_scenario("paper-fig4", duration_s=1.5)


def test_paper_fig4_meets_the_issue_targets(fig4):
    m = fig4.metrics
    assert m["stable"]
    assert m["force_rms_error_pct"] < 2.0
    assert m["stiffness_rms_error_n_per_mm"] < 0.005
    assert abs(m["force_phase_lag_deg"]) < 3.0
    assert m["clipped_fraction"] == 0
    assert 0.98 < m["force_amplitude_ratio"] < 1.02


def test_force_at_20_hz_meets_the_issue_targets():
    r = run_scenario("paper-fig4", duration_s=1.0, overrides=["reference.force.frequency_hz=20"])
    m = r.metrics
    assert abs(m["force_amplitude_ratio"] - 1) < 0.05
    assert m["force_phase_lag_deg"] < 15


def test_metrics_detect_a_bad_controller():
    """The same metrics on a run with valves shut must fail the paper-fig4 checks (exit status 1)."""
    s = short(duration=0.6)
    s = dataclasses.replace(s, transient_s=0.1)
    r = run_scenario(s, controller=ConstantController((0.0, 0.0)))
    assert r.metrics["force_rms_error_pct"] > 20 and not r.passed


def test_metrics_fit_sign_and_bandwidth_on_synthetic_signals():
    from orthosim.sims.output.metrics import bandwidth_3db, tracking

    t = np.arange(0, 2, 5e-4)
    w = 2 * math.pi * 5
    desired = 8 * np.sin(w * t)
    lagging = 0.9 * 8 * np.sin(w * t - math.radians(10)) + 0.5 * np.sin(2 * math.pi * 1 * t) + 0.3
    ratio, lag = tracking(t, lagging, desired, 5.0, [1.0])
    assert ratio == pytest.approx(0.9, rel=1e-9) and lag == pytest.approx(10.0, abs=1e-9)
    assert bandwidth_3db([1, 10, 100], [1.0, 1.0, 0.5]) == pytest.approx(
        10 ** (1 + (-3) / (20 * math.log10(0.5))), rel=1e-9)
    assert bandwidth_3db([1, 10], [1.0, 0.9]) is None


@pytest.mark.parametrize("delay", [1, 3])
def test_a_command_step_reaches_the_valves_exactly_delay_ticks_later(delay):
    """controller.delay_ticks = N: the command computed at tick k drives the valves from tick k + N (the
    recorded command is what the valves got); the plant's spool, at rest before, first moves at the
    tick after that."""
    k0 = 7
    step = lambda k: np.array([0.6, -0.4]) if k >= k0 else np.zeros(2)  # noqa: E731
    runs = {}
    for n in (0, delay):
        s = short("paper-fig4", 0.01, 0.0, f"controller.delay_ticks={n}")
        runs[n] = run_scenario(s, controller=ConstantController(pattern=step), sensors=PassThroughSensors()).traces
    now, late = runs[0], runs[delay]
    u_now, u_late = now["valve_a_command"], late["valve_a_command"]
    assert np.array_equal(u_late[delay:], u_now[:-delay]) and np.all(u_late[:delay] == 0)
    assert np.flatnonzero(u_late)[0] == k0 + delay
    z_now, z_late = now["spool_a"], late["spool_a"]
    assert np.flatnonzero(z_now)[0] == k0 + 1 and np.flatnonzero(z_late)[0] == k0 + delay + 1
    assert z_late[k0 + delay + 1] == z_now[k0 + 1]  # the same response, N ticks later


def test_delay_ticks_is_validated():
    for bad in ("-1", "101", "1.5"):
        with pytest.raises(ScenarioError) as info:
            load_scenario("paper-fig4", [f"controller.delay_ticks={bad}"])
        assert info.value.key == "controller.delay_ticks"
