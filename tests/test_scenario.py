"""Scenario files: built-ins load; every validation error names the dotted key and what is allowed."""

from __future__ import annotations

import pytest

from orthosim.sims.input.scenario import (
    ScenarioError,
    apply_overrides,
    builtin_names,
    load_scenario,
    parse_override,
    validate,
)

BASE = {"duration_s": 1.0, "reference": {"force": {"amplitude_n": 8.0, "frequency_hz": 5.0}}}


def _err(data=None, overrides=()) -> str:
    with pytest.raises(ScenarioError) as info:
        validate(apply_overrides(BASE if data is None else data, overrides))
    return str(info.value)


def test_builtins_all_load_and_have_descriptions():
    names = builtin_names()
    assert {"paper-fig4", "paper-fig4-moving", "force-sweep"} <= set(names)
    for name in names:
        s = load_scenario(name)
        assert s.name == name
        assert s.description and "\n" not in s.description


def test_paper_fig4_is_the_papers_case():
    s = load_scenario("paper-fig4")
    assert (s.force.kind, s.force.amplitude_n, s.force.frequency_hz, s.force.offset_n) == ("sine", 8, 5, 0)
    assert (s.stiffness.mean_n_per_mm, s.stiffness.amplitude_n_per_mm, s.stiffness.frequency_hz) == (1.1, 0.15, 1)
    assert s.load.mode == "hold" and s.load.position_m == 0
    assert s.control_rate_hz == 2000 and s.controller.type == "backstepping"


def test_force_sweep_covers_1_to_40_hz_and_beyond_within_its_duration():
    s = load_scenario("force-sweep")
    assert s.force.kind == "steps"
    assert min(s.force.frequencies_hz) == 1 and {20.0, 40.0} <= set(s.force.frequencies_hz)
    assert max(s.force.frequencies_hz) >= 100  # the −3 dB bandwidth must lie inside the sweep
    assert s.force.steps_duration_s() <= s.duration_s


def test_unknown_key_names_it_and_suggests():
    msg = _err(overrides=["reference.force.amplitud_n=3"])
    assert "reference.force.amplitud_n" in msg and "did you mean 'reference.force.amplitude_n'" in msg
    msg = _err(overrides=["durations=3"])
    assert "'durations'" in msg and "duration_s" in msg


def test_wrong_type_names_key_and_expected_type():
    msg = _err(overrides=['duration_s="long"'])
    assert "duration_s" in msg and "a number" in msg
    msg = _err(overrides=["seed=1.5"])
    assert "seed" in msg and "integer" in msg
    msg = _err(overrides=["reference.force=3"])
    assert "reference.force" in msg and "table" in msg


@pytest.mark.parametrize("override, key, allowed", [
    ("reference.force.amplitude_n=-1", "reference.force.amplitude_n", "[0, 100]"),
    ("reference.force.frequency_hz=5000", "reference.force.frequency_hz", "(0, 1000)"),
    ("reference.stiffness.amplitude_n_per_mm=2", "reference.stiffness.amplitude_n_per_mm", "below mean"),
    ("duration_s=0", "duration_s", "(0, 3600]"),
    ("control_rate_hz=1", "control_rate_hz", "[10, 1e6]"),
    ("physics.timestep_s=1", "physics.timestep_s", "[1e-7, 1e-2]"),
    ("physics.integrator=\"rk4\"", "physics.integrator", "\"RK4\""),
    ("physics.act_integrator=\"rk4\"", "physics.act_integrator", "\"mujoco\", \"rosenbrock\""),
    ("physics.act_substeps=0", "physics.act_substeps", "[1, 1000]"),
    ("physics.act_tolerance_pa=0", "physics.act_tolerance_pa", "> 0 Pa"),
    ("orthosis.mode=\"on\"", "orthosis.mode", "\"active\", \"off\""),
    ("controller.type=\"lqr\"", "controller.type", "\"backstepping\", \"smc\", \"pi\""),
    ("load.mode=\"sine\"", "load.amplitude_m", "missing"),
    ("plant.bore=-1", "plant.bore", "> 0"),
    ("metrics.transient_s=5", "metrics.transient_s", "[0, duration_s"),
])
def test_out_of_range_names_key_and_allowed_range(override, key, allowed):
    msg = _err(overrides=[override])
    assert key in msg and allowed in msg


def test_kind_specific_keys_are_rejected_for_other_kinds():
    msg = _err(overrides=["reference.force.start_hz=1"])
    assert "reference.force.start_hz" in msg and 'kind = "chirp"' in msg


def test_controller_and_sensor_options_are_validated_by_their_dataclasses():
    msg = _err(overrides=["controller.eta_1_pa_s=\"x\""])
    assert "controller.eta_1_pa_s" in msg and "a number" in msg
    msg = _err(overrides=["controller.no_such_gain=1"])
    assert "controller.no_such_gain" in msg
    msg = _err(overrides=["sensors.pressure_noise_pa=-1"])
    assert "sensors.pressure_noise_pa" in msg and ">= 0" in msg
    s = validate(apply_overrides(BASE, ["controller.eta_1_pa_s=2e6", "sensors.pressure_noise_pa=0"]))
    assert dict(s.controller.options) == {"eta_1_pa_s": 2e6} and dict(s.sensors) == {"pressure_noise_pa": 0}


def test_overrides_parse_toml_literals_and_bare_words():
    assert parse_override("reference.force.amplitude_n=10") == (["reference", "force", "amplitude_n"], 10)
    assert parse_override('controller.type="smc"') == (["controller", "type"], "smc")
    assert parse_override("controller.type=smc") == (["controller", "type"], "smc")  # shell-stripped quotes
    assert parse_override("x=[1, 2.5]") == (["x"], [1, 2.5])
    s = load_scenario("paper-fig4", ["reference.force.amplitude_n=10", "controller.type=smc"])
    assert s.force.amplitude_n == 10 and s.controller.type == "smc"


@pytest.mark.parametrize("bad", ["noequals", "=3", "a..b=1", "a b=1"])
def test_bad_override_syntax(bad):
    with pytest.raises(ScenarioError) as info:
        parse_override(bad)
    assert "--set" in str(info.value) and "KEY=VALUE" in str(info.value)


def test_override_errors_say_they_came_from_set():
    with pytest.raises(ScenarioError) as info:
        load_scenario("paper-fig4", ["reference.force.amplitude_n=-3"])
    assert str(info.value).startswith("--set reference.force.amplitude_n=-3:")


def test_malformed_toml_and_missing_files(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("duration_s = 1\nseed = = 2\n")
    with pytest.raises(ScenarioError) as info:
        load_scenario(bad)
    assert "malformed TOML" in str(info.value) and "line 2" in str(info.value) and "bad.toml" in str(info.value)
    with pytest.raises(ScenarioError) as info:
        load_scenario("no-such-scenario")
    assert "paper-fig4" in str(info.value)


def test_missing_required_key_is_named():
    msg = _err(data={"reference": {"force": {"amplitude_n": 1.0, "frequency_hz": 1.0}}})
    assert "duration_s is missing" in msg
    msg = _err(overrides=["reference.force.kind=\"steps\""])  # frequency_hz belongs to sine
    assert "reference.force.frequency_hz" in msg


def test_file_scenario_resolves_relative_model_path(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text('description = "x"\nmodel = "m/bench.xml"\nduration_s = 1.0\n')
    s = load_scenario(f)
    assert s.name == "mine" and s.model_path() == tmp_path / "m" / "bench.xml"


def test_rk4_needs_the_plugins_rate_mode():
    """The models integrate their chambers themselves (act_integrator = rosenbrock), which RK4 cannot
    run: the scenario error names physics.integrator and the way out; with the rate mode it compiles,
    and physics.act_* reach the plugin's config."""
    import mujoco

    from orthosim.actuator import model_config
    from orthosim.sims.engine.loop import build_model
    from orthosim.sims.input.scenario import load_scenario

    with pytest.raises(ScenarioError) as info:
        build_model(load_scenario("paper-fig4", ["physics.integrator=\"RK4\""]))
    assert "physics.integrator" in str(info.value) and 'physics.act_integrator = "mujoco"' in str(info.value)
    msg = _err(overrides=["physics.integrator=\"RK4\"", "physics.act_integrator=\"rosenbrock\""])
    assert "physics.act_integrator" in msg and "RK4" in msg
    model = build_model(load_scenario("paper-fig4", ["physics.integrator=\"RK4\"", "physics.timestep_s=1.25e-4",
                                                     "physics.act_integrator=\"mujoco\""]))
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert model_config(model)["act_integrator"] == "mujoco"
    model = build_model(load_scenario("paper-fig4", ["physics.act_substeps=4", "physics.act_tolerance_pa=2.5"]))
    cfg = model_config(model)
    assert (cfg["act_integrator"], cfg["act_substeps"], float(cfg["act_tolerance"])) == ("rosenbrock", "4", 2.5)


def test_checks_are_threshold_strings():
    s = validate(apply_overrides(BASE, ['checks.force_rms_error_pct="<= 2"',
                                        'checks.force_phase_lag_deg=[">= -3", "<= 3"]']))
    assert [(t.metric, t.op, t.value, t.source) for t in s.checks] == [
        ("force_rms_error_pct", "<=", 2.0, "scenario"), ("force_phase_lag_deg", ">=", -3.0, "scenario"),
        ("force_phase_lag_deg", "<=", 3.0, "scenario")]


@pytest.mark.parametrize(("override", "fixed"), [
    ("checks.force_rms_error_pct_max=2.0", 'write checks.force_rms_error_pct = "<= 2.0"'),
    ("checks.force_phase_lag_deg_min=-3", 'write checks.force_phase_lag_deg = ">= -3"'),
])
def test_a_bound_in_the_key_is_refused_with_the_threshold_string(override, fixed):
    msg = _err(overrides=[override])
    assert msg.startswith(override.split("=")[0] + " = ") and fixed in msg


@pytest.mark.parametrize(("override", "named", "expected"), [
    ("checks.force_rms_error_pct=2", "checks.force_rms_error_pct = 2", '"<= 2"'),
    ('checks.force_rms_error_pct="== 2"', "checks.force_rms_error_pct", "OP NUMBER"),
    ('checks.force_rms_error_pct="<= lots"', "checks.force_rms_error_pct", "a finite number"),
    ('checks.force_phase_lag_deg=["<= 3", 3]', "checks.force_phase_lag_deg[1]", '"<= 3"'),
    ("checks.force_phase_lag_deg=[]", "checks.force_phase_lag_deg", "non-empty list"),
    ('checks.force_rms_eror_pct="<= 2"', "checks.force_rms_eror_pct", "did you mean 'checks.force_rms_error_pct'"),
])
def test_a_bad_check_names_the_key(override, named, expected):
    msg = _err(overrides=[override])
    assert named in msg and expected in msg
