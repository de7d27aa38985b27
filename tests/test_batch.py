"""The batched closed loop (sims/engine/batch.py) reproduces single runs: same traces to 1e-12 (in fact bit for
bit), member by member, with per-member seeds, profiles, gains and scenario variants."""

from __future__ import annotations

import numpy as np
import pytest

from orthosim.control.sensors import SensorConfig, SensorSuite
from orthosim.sims.engine.api import run_scenario, simulation_traces
from orthosim.sims.engine.batch import MemberSeededSensors, simulate_batch, run_batch, check_batchable
from orthosim.sims.engine.loop import simulate
from orthosim.sims.input.scenario import ScenarioError, load_scenario

SHORT = ["duration_s=0.8", "metrics.lock_on_s=0.2", "metrics.transient_s=0.2"]


def _assert_same(a, b, tol=1e-12):
    assert a.names == b.names
    for name in a.names:
        x, y = np.asarray(a[name]), np.asarray(b[name])
        assert np.array_equal(np.isnan(x), np.isnan(y)), name
        ok = ~np.isnan(x)
        err = np.max(np.abs(x[ok] - y[ok]) / np.maximum(1.0, np.abs(x[ok]))) if ok.any() else 0.0
        assert err <= tol, f"{name}: {err:g}"


def test_copies_of_one_scenario_equal_single_runs():
    s = load_scenario("tremor-severe", SHORT)
    single = simulation_traces(simulate(s))
    sims = simulate_batch([s] * 4)
    assert len(sims) == 4
    for sim in sims:
        _assert_same(single, simulation_traces(sim))


def test_members_with_their_own_seed_profile_and_scenario():
    damper = SHORT + ["orthosis.strategy=cancel+stiffness", "orthosis.profile.kind=scheduled"]
    members = [
        load_scenario("tremor-severe", damper),
        load_scenario("tremor-severe", damper + ["seed=7", "orthosis.cancel.damping_n_s_per_m=300"]),
        load_scenario("tremor-voluntary", damper + ["orthosis.profile.damping_n_s_per_m=800",
                                                    "orthosis.profile.lowpass_hz=1.2",
                                                    "orthosis.profile.voluntary_speed_deg_s=45"]),
        load_scenario("tremor-mild", damper + ["seed=3"]),
    ]
    sims = simulate_batch(members)
    for s, sim in zip(members, sims):
        _assert_same(simulation_traces(simulate(s)), simulation_traces(sim))


def test_members_with_their_own_seed_and_tremor_equal_single_runs():
    """Members grouped by their wearer (one tremor call per tremor config, the groups interleaved) still
    reproduce their single runs."""
    quick = ["duration_s=0.2", "metrics.lock_on_s=0.1", "metrics.transient_s=0.1"]
    members = [load_scenario("tremor-severe", quick + [f"seed={seed}", f"tremor.frequency_hz={f0}"])
               for seed, f0 in ((1, 5.0), (2, 8.0), (3, 5.0), (1, 8.0), (4, 5.0))]
    sims = simulate_batch(members)
    singles = [simulation_traces(simulate(s)) for s in members]
    for single, sim in zip(singles, sims):
        _assert_same(single, simulation_traces(sim))
    torque = [np.asarray(single["tremor_torque_nm"]) for single in singles]
    assert not np.allclose(torque[0], torque[3])  # same seed, other frequency
    assert not np.allclose(torque[1], torque[3])  # same frequency, other seed


def test_off_batch_and_metrics_match_run_scenario():
    """run_batch (baselines as a batch of their own) gives orthosim run's metrics."""
    s = load_scenario("tremor-severe", ["duration_s=1.0", "metrics.lock_on_s=0.4"])
    (traces, metrics), = run_batch([s])
    ref = run_scenario(s, rrd=False)
    _assert_same(ref.traces, traces)
    for key in ("tremor_reduction_fundamental_db", "resistance_n_rms", "air_mean_slpm", "voluntary_error_deg"):
        assert metrics[key] == pytest.approx(ref.metrics[key], rel=1e-9, abs=1e-12), key


def test_a_fault_scenarios_baseline_is_the_same_in_orthosim_run_and_run_batch(tmp_path):
    """Both paths run `Scenario.orthosis_off()` (faults cleared) as the automatic baseline: the traces.csv
    `orthosim run` writes to DIR/baseline/ is byte for byte that of run_batch's baseline, and the metrics
    taken from the baseline are equal."""
    import json

    from orthosim.sims.cli import main

    sets = ["duration_s=1.0", "metrics.lock_on_s=0.4",  # a plant fault and a sensor fault inside the run
            'faults=[{kind="vented", start_s=0.5, end_s=0.8}, {kind="sensor_dropout", chamber="b", start_s=0.5}]']
    out = tmp_path / "run"
    assert main(["run", "fault-vented", "--set", *sets, "--no-rrd", "--out", str(out)]) == 0
    cache = {}
    (_, metrics), = run_batch([load_scenario("fault-vented", sets)], baselines=cache)
    (base,) = cache.values()
    base.write_csv(tmp_path / "batch-baseline.csv")
    assert (tmp_path / "batch-baseline.csv").read_bytes() == (out / "baseline" / "traces.csv").read_bytes()
    ran = json.loads((out / "metrics.json").read_text())
    config = json.loads((out / "baseline" / "metrics.json").read_text())["scenario_config"]
    assert config["faults"] == [] and config["orthosis_mode"] == "off" and ran["scenario_config"]["faults"]
    for key in ("tremor_amplitude_baseline_deg", "voluntary_error_baseline_deg"):
        assert metrics[key] == ran[key], key


def test_batch_refuses_members_that_cannot_share_a_loop():
    a = load_scenario("tremor-severe", SHORT)
    b = load_scenario("tremor-severe", SHORT + ["orthosis.estimator=bandpass"])
    with pytest.raises(ScenarioError, match="estimator"):
        check_batchable([a, b])


def test_member_seeded_sensors_draw_each_members_single_run_stream():
    """Member b's noise, block after block, is what `SensorSuite(seed=seeds[b])` draws (more members than
    one drawing chunk, blocks shorter than the run)."""
    config = SensorConfig(noise_block=7)
    seeds = list(range(40, 59))
    batch = MemberSeededSensors(config, 5e-4, seeds)
    singles = [SensorSuite(config, 5e-4, 1, seed) for seed in seeds]
    p_true, x_true = np.full((len(seeds), 2), 2e5), np.zeros(len(seeds))
    for k in range(20):
        m = batch.measure(k * 5e-4, p_true, x_true)
        for i, single in enumerate(singles):
            s = single.measure(k * 5e-4, p_true[:1], x_true[:1])
            np.testing.assert_array_equal(m.pressure_pa[i], s.pressure_pa[0])
            assert m.position_m[i] == s.position_m[0]


def test_a_delayed_batch_equals_delayed_single_runs():
    s = load_scenario("tremor-severe", SHORT + ["controller.delay_ticks=2"])
    single = simulation_traces(simulate(s))
    undelayed = simulation_traces(simulate(load_scenario("tremor-severe", SHORT)))
    assert not np.array_equal(single["valve_a_command"], undelayed["valve_a_command"])
    for sim in simulate_batch([s] * 2):
        _assert_same(single, simulation_traces(sim))


def test_torque_members_equal_single_runs():
    """The torque strategies' observer, probe and identification run per member in a batch as alone."""
    short = ["duration_s=1.6", "metrics.lock_on_s=0.2", "metrics.transient_s=0.2", "orthosis.strategy=torque"]
    members = [load_scenario("tremor-severe", short), load_scenario("tremor-severe", short + ["seed=5"])]
    sims = simulate_batch(members)
    for m, sim in zip(members, sims):
        single = simulate(m)
        _assert_same(simulation_traces(single), simulation_traces(sim))
        assert single.wearer.observer == sim.wearer.observer
        assert single.wearer.observer[0]["identified"]


def test_members_with_their_own_faults_and_draws_equal_single_runs(monkeypatch):
    """`[[faults]]` and `[uncertainty]` per member in one batch: each member runs on its draw's model
    with its own faults (plant, sensor and valve kinds: per-simulation fault inputs, not the shared
    model), and member i is the single run of its scenario. Members 0 and 3 are one draw on one model,
    one with a supply drop and one without."""
    from orthosim.sims.engine import batch

    sizes, real = [], batch.BatchForearmPlant

    def counted(model, batch_size, nthread=0):
        sizes.append(batch_size)
        return real(model, batch_size, nthread)

    monkeypatch.setattr(batch, "BatchForearmPlant", counted)
    faults = ['faults=[{kind="supply_drop", start_s=0.3, end_s=0.6, pressure_pa=4e5}]',
              'faults=[{kind="vented", chamber="b", start_s=0.2}, {kind="sensor_stuck", start_s=0.4, end_s=0.6}]',
              'faults=[{kind="valve_stuck", start_s=0.3, end_s=0.5, command=-1.0}, '
              '{kind="sensor_dropout", chamber="b", start_s=0.5}]',
              "faults=[]"]
    members = [load_scenario("tremor-severe", SHORT + ['world="realistic"', f"seed={seed}", fault])
               for seed, fault in zip((1, 2, 3, 1), faults)]
    sims = simulate_batch(members)
    assert sizes == [4]  # one batch
    assert sims[0].model is sims[3].model and sims[0].model is not sims[1].model
    for s, sim in zip(members, sims):
        _assert_same(simulation_traces(simulate(s)), simulation_traces(sim))
    drop, plain = (simulation_traces(sims[i]) for i in (0, 3))
    t = np.asarray(drop["time_s"])
    pa_drop, pa_plain = np.asarray(drop["pressure_a_pa"]), np.asarray(plain["pressure_a_pa"])
    np.testing.assert_array_equal(pa_drop[t <= 0.3], pa_plain[t <= 0.3])  # the same run until the drop
    assert np.max(np.abs(pa_drop - pa_plain)[t > 0.3]) > 1e3  # Pa
