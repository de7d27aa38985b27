"""[uncertainty]: validation, a deterministic per-run draw, the perturbed plant in the model, the nominal
parameters in the controller, the scaled sensor noise; a short perturbed run."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from orthosim.actuator import PneumaticParams
from orthosim.sims import uncertainty as unc
from orthosim.sims.api import run_scenario
from orthosim.sims.loop import build_model, make_controller_and_sensors, nominal_params
from orthosim.sims.scenario import ScenarioError, load_scenario

ISSUE = [f"uncertainty.{k}={v}" for k, v in unc.ISSUE_RANGES.items()]


def scenario(*overrides, name="paper-fig4"):
    return load_scenario(name, list(overrides))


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

    from orthosim.sims.montecarlo import main, run_montecarlo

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
