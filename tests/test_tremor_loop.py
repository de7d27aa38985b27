"""The forearm tremor loop: wearer wiring, venting, the baseline and the 0 dB identity, a short active run
that suppresses tremor, scenario validation. Short runs (whole file well under a minute)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from orthosim.sims.engine.api import run_scenario
from orthosim.sims.engine.loop import ArmGeometry, ForearmPlant, build_model
from orthosim.sims.input.scenario import ScenarioError, load_scenario, validate
from orthosim.sims.output.traces import TRACE_COLUMNS


def short(name="tremor-severe", duration=2.0, lock_on=1.0, *overrides):
    """The built-in shortened, in the ideal world (the wearer and the plant exactly as built)."""
    s = load_scenario(name, ["world=ideal", *overrides])
    return dataclasses.replace(s, duration_s=duration, settle_s=0.1, transient_s=lock_on, lock_on_s=lock_on,
                               checks=())


@pytest.fixture(scope="module")
def off_run():
    return run_scenario(dataclasses.replace(short(), orthosis_mode="off"))


def test_gravity_offsets_reproduce_the_keyframe():
    model = build_model(load_scenario("tremor-severe", ["world=ideal"]))
    g = ArmGeometry.from_model(model, ForearmPlant(model))
    key = model.key_ctrl[0]
    assert np.interp(0.0, g.wrist_rad, g.elbow_target_rad) == pytest.approx(key[2], abs=2e-5)
    assert np.interp(0.0, g.wrist_rad, g.wrist_target_rad) == pytest.approx(key[3], abs=2e-5)
    assert np.interp(0.0, g.wrist_rad, g.moment_arm_m) == pytest.approx(0.030, abs=1e-4)
    assert g.wrist_from_xp(g.xp_from_wrist(0.3)) == pytest.approx(0.3, abs=1e-6)


def test_orthosis_off_vents_the_cylinder_and_the_wearer_is_wired(off_run):
    tr = off_run.traces
    assert tuple(tr.names[: len(TRACE_COLUMNS)]) == TRACE_COLUMNS
    assert np.all(tr["valve_a_command"] == -1) and np.all(tr["valve_b_command"] == -1)
    assert np.all(np.isnan(tr["pressure_a_desired_pa"])) and np.all(np.isnan(tr["force_desired_n"]))
    assert np.all(np.abs(tr["pressure_a_pa"] - 101325) < 2e3) and np.all(np.abs(tr["pressure_b_pa"] - 101325) < 2e3)
    t = tr["time_s"]
    torque = tr["tremor_torque_nm"]
    assert np.all(torque[t < 0] == 0) and np.max(np.abs(torque)) > 0.2  # severe tremor from t = 0
    # the wrist shakes by degrees, the posture is held against gravity (mean near the voluntary target)
    wrist = tr["joint_angle_rad"][t > 0.5]
    assert 1.0 < math.degrees(np.std(wrist)) < 6.0 and abs(math.degrees(np.mean(wrist))) < 0.5
    # the estimator sees the wrist angle reconstructed from the piston position sensor, not the joint
    err = tr["wrist_angle_measured_rad"] - tr["joint_angle_rad"]
    assert 0 < np.std(err) < 1e-3
    assert off_run.metrics["orthosis_mode"] == "off" and off_run.metrics["air_total_g"] == pytest.approx(0, abs=1e-3)


def test_reduction_is_0_db_when_the_orthosis_is_off_in_both_runs(off_run, tmp_path):
    m = off_run.metrics  # baseline "auto" with mode off: the run is its own baseline
    for key in ("tremor_reduction_fundamental_db", "tremor_reduction_harmonic2_db", "tremor_reduction_band_db"):
        assert m[key] == 0.0
    assert m["voluntary_error_change_pct"] == 0.0
    # a second, separately simulated off run as the given baseline: the same seed gives exactly 0 dB
    again = run_scenario(dataclasses.replace(short(), orthosis_mode="off"), baseline=off_run, out_dir=tmp_path,
                         rrd=False)
    assert again.metrics["tremor_reduction_fundamental_db"] == 0.0
    assert again.metrics["tremor_reduction_band_db"] == 0.0
    # ... and read back from its folder (what `--baseline DIR` does)
    third = run_scenario(dataclasses.replace(short(), orthosis_mode="off"), baseline=tmp_path)
    assert abs(third.metrics["tremor_reduction_fundamental_db"]) < 1e-6  # CSV round trip (10 digits)


def test_active_orthosis_suppresses_the_tremor(off_run):
    r = run_scenario(short(duration=3.0, lock_on=1.5), baseline="auto")
    m = r.metrics
    assert m["stable"] and m["baseline"].startswith("auto")
    assert m["tremor_reduction_fundamental_db"] > 10 and m["tremor_reduction_band_db"] > 10
    assert m["tremor_amplitude_deg"] < 0.5 * m["tremor_amplitude_baseline_deg"]
    assert m["resistance_n_rms"] < 0.7 and m["peak_force_n"] < 30
    assert 0 <= m["clipped_fraction"] < 0.05 and m["air_mean_slpm"] > 0
    tr = r.traces
    assert np.all(np.isfinite(tr["force_desired_n"])) and np.all(np.isfinite(tr["stiffness_desired_n_m"]))


def test_a_different_seed_gives_a_different_tremor(off_run):
    other = run_scenario(dataclasses.replace(short(duration=1.5), orthosis_mode="off", seed=7))
    n = len(other.traces)
    assert not np.allclose(other.traces["tremor_torque_nm"], off_run.traces["tremor_torque_nm"][:n])


@pytest.mark.parametrize("data, key", [
    ({"reference": {"force": {"amplitude_n": 3}}}, "reference"),
    ({"orthosis": {"strategy": "brace"}}, "orthosis.strategy"),
    ({"orthosis": {"profile": {"kind": "constant", "voluntary_speed_deg_s": 5.0}}}, "orthosis.profile.voluntary_speed_deg_s"),
    ({"orthosis": {"cancel": {"damping_n_s_per_m": -1}}}, "orthosis.cancel.damping_n_s_per_m"),
    ({"orthosis": {"estimator": {"kind": "wflc", "mu9": 1}}}, "orthosis.estimator.mu9"),
    ({"tremor": {"amplitude_nm": "big"}}, "tremor.amplitude_nm"),
    ({"voluntary": {"kind": "dance"}}, "voluntary.kind"),
])
def test_wearer_keys_are_validated_with_the_key_named(data, key):
    base = {"model": "forearm_orthosis", "duration_s": 3.0}
    for k, v in data.items():
        base[k] = v
    with pytest.raises(ScenarioError) as exc:
        validate(base)
    assert key in str(exc.value)


def test_wearer_keys_are_rejected_on_the_bench():
    with pytest.raises(ScenarioError, match="tremor"):
        validate({"model": "bench", "duration_s": 1.0, "tremor": {"amplitude_nm": 0.1}})
    with pytest.raises(ScenarioError, match="orthosis.strategy"):
        validate({"model": "bench", "duration_s": 1.0, "orthosis": {"strategy": "cancel"}})
