"""The compiled bench loop (sims/engine/bench_tick.py) against `run_loop`: the same traces and metrics bit
for bit (paper-fig4 realistic and ideal, RK4's staging, a pneumatic line, faults), the same poses, progress, divergence
diagnosis and controller state; and the dispatch of `engine`."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from orthosim.sims.engine import loop
from orthosim.sims.engine.api import run_scenario
from orthosim.sims.engine.loop import RunError, SimulationDiverged
from orthosim.sims.input.scenario import load_scenario

from test_loop import ConstantController, PassThroughSensors

ALL_FAULTS = ('{kind = "vented", start_s = 0.3, end_s = 0.5, chamber = "b"}, '
              '{kind = "sensor_stuck", start_s = 0.4, end_s = 0.8, chamber = "b"}, '
              '{kind = "sensor_dropout", start_s = 0.5, end_s = 0.6, reading = "max"}, '
              '{kind = "valve_stuck", start_s = 0.7, end_s = 0.9, command = -0.5}, '
              '{kind = "supply_drop", start_s = 0.45, end_s = 1.0, pressure_pa = 2e5}')


def assert_same_run(scenario, **kwargs):
    """Both loops on `scenario`: every trace column and every metric (but the wall times) equal."""
    a = run_scenario(scenario, engine="python", rrd=False, **kwargs)
    b = run_scenario(scenario, engine="compiled", rrd=False, **kwargs)
    assert a.traces.names == b.traces.names
    for name in a.traces.names:
        np.testing.assert_array_equal(np.asarray(a.traces[name]), np.asarray(b.traces[name]), err_msg=name)
    ma, mb = dict(a.metrics), dict(b.metrics)
    ma.pop("run"), mb.pop("run")
    assert ma == mb
    return b


@pytest.mark.parametrize("overrides", [[], ["world=ideal"]], ids=["realistic", "ideal"])
def test_paper_fig4_is_the_python_loop_bit_for_bit(overrides):
    r = assert_same_run(load_scenario("paper-fig4", overrides))
    assert r.passed


def test_rk4_staging_of_four_steps_per_tick_is_the_same():
    s = load_scenario("paper-fig4", ["world=ideal", "physics.integrator=RK4", "physics.act_integrator=mujoco",
                                     "physics.timestep_s=1.25e-4"])
    assert_same_run(dataclasses.replace(s, duration_s=0.3, settle_s=0.05, transient_s=0.1, checks=()))


def test_a_line_and_the_line_aware_controller_are_the_same():
    s = load_scenario("paper-fig4", ["plant.line_length=0.3", "plant.line_diameter=0.004"])
    assert s.controller.make_options["line_length_m"] == 0.3  # the controller knows the line (control/line.py)
    assert_same_run(dataclasses.replace(s, duration_s=0.4, settle_s=0.05, transient_s=0.1, checks=()))


def test_a_bench_run_with_every_fault_kind_is_the_same():
    s = load_scenario("paper-fig4", [f"faults=[{ALL_FAULTS}]"])
    r = assert_same_run(dataclasses.replace(s, duration_s=1.4, settle_s=0.05, transient_s=0.3, checks=()))
    assert len(r.metrics["faults"]) == 5


def test_poses_progress_and_the_controller_state_are_the_same():
    s = dataclasses.replace(load_scenario("paper-fig4"), duration_s=0.4, settle_s=0.05, transient_s=0.1)
    sims, calls = {}, {}
    for engine in ("python", "compiled"):
        controller, sensors = loop.make_controller_and_sensors(s, loop.nominal_params(
            s, loop.PneumaticParams.from_model(loop.build_model(s), 0)))
        seen = calls[engine] = []
        sims[engine] = (loop.simulate(s, controller=controller, sensors=sensors, poses=True, engine=engine,
                                      progress=lambda k, n: seen.append((k, n))), controller)
    (a, ca), (b, cb) = sims["python"], sims["compiled"]
    for field in ("times_s", "xpos", "xquat", "tendon_points", "tendon_npoints", "tendon_obj"):
        np.testing.assert_array_equal(getattr(a.poses.poses(), field), getattr(b.poses.poses(), field))
    assert len(a.poses.poses().times_s) == len(b.poses.poses().times_s) > 1
    np.testing.assert_array_equal(a.ticks.plant, b.ticks.plant)
    assert a.ticks.plant_time_error_s == b.ticks.plant_time_error_s
    for x, y in zip(ca.kernel_arguments()[1], cb.kernel_arguments()[1]):  # integrator, observer, predictor
        np.testing.assert_array_equal(x, y)
    n = len(a.refs.times_s)
    assert calls["compiled"][-1] == calls["python"][-1] == (n, n)
    assert len(calls["compiled"]) > 100


def test_a_diverging_run_stops_with_the_same_diagnosis():
    s = load_scenario("paper-fig4", ["physics.timestep_s=0.01", "control_rate_hz=100"])
    s = dataclasses.replace(s, duration_s=1.0, settle_s=0.05, transient_s=0.0)
    messages = []
    for engine in ("python", "compiled"):
        with pytest.raises(SimulationDiverged) as info:
            run_scenario(s, engine=engine, rrd=False)
        messages.append(str(info.value))
    assert messages[0] == messages[1]


def test_dispatch_runs_stand_ins_in_python_and_names_why_compiled_cannot():
    s = dataclasses.replace(load_scenario("paper-fig4", ["world=ideal"]), duration_s=0.05, settle_s=0.01,
                            transient_s=0.0, checks=())
    controller = ConstantController()
    run_scenario(s, controller=controller, sensors=PassThroughSensors(), rrd=False)  # auto
    assert len(controller.seen) == round(0.06 * s.control_rate_hz)
    with pytest.raises(RunError, match="ConstantController, not the backstepping controller"):
        run_scenario(s, controller=ConstantController(), sensors=PassThroughSensors(), rrd=False,
                     engine="compiled")
    with pytest.raises(RunError, match="the orthosis is off"):
        run_scenario(dataclasses.replace(s, orthosis_mode="off"), rrd=False, engine="compiled")
    with pytest.raises(ValueError, match="engine = 'numba'"):
        run_scenario(s, rrd=False, engine="numba")


def test_orthosim_run_takes_the_engine(tmp_path):
    from orthosim.sims import cli

    parser = cli._build_parser()
    run = next(a for a in parser._subparsers._group_actions[0].choices["run"]._actions if a.dest == "engine")
    assert tuple(run.choices) == loop.ENGINES and run.default == "auto"
    codes = [cli.main(["run", "paper-fig4", "--engine", engine, "--duration", "0.6", "--no-rrd", "--out",
                       str(tmp_path / engine)]) for engine in ("python", "compiled")]
    assert codes[0] == codes[1] in (0, 1)  # (the checks of so short a run may fail, alike)
    assert (tmp_path / "python" / "traces.csv").read_bytes() == (tmp_path / "compiled" / "traces.csv").read_bytes()
