"""Sensors: seeded repeatability, noise statistics, quantisation, range; estimator lag."""

import numpy as np
import pytest

from orthosim.control.sensors import SensorConfig, SensorSuite

DT = 5e-4


def _series(suite, n, p, x):
    return [suite.measure(i * DT, p, x) for i in range(n)]


def test_seeded_repeatability_and_seed_dependence():
    p, x = np.full((3, 2), 2.5e5), np.zeros(3)
    a = _series(SensorSuite(SensorConfig(), DT, 3, seed=7), 50, p, x)
    b = _series(SensorSuite(SensorConfig(), DT, 3, seed=7), 50, p, x)
    c = _series(SensorSuite(SensorConfig(), DT, 3, seed=8), 50, p, x)
    assert all(np.array_equal(u.pressure_pa, v.pressure_pa) and np.array_equal(u.velocity_m_s, v.velocity_m_s)
               for u, v in zip(a, b))
    assert not all(np.array_equal(u.pressure_pa, v.pressure_pa) for u, v in zip(a, c))


def test_noise_statistics_and_quantisation_step():
    cfg = SensorConfig(noise_block=500)
    s = SensorSuite(cfg, DT, 4, seed=1)
    true = 2.345678e5
    ms = _series(s, 3000, np.full((4, 2), true), np.full(4, 1.2345e-3))
    p = np.array([m.pressure_pa for m in ms])
    x = np.array([m.position_m for m in ms])
    q = cfg.pressure_quantum_pa
    np.testing.assert_allclose(p / q, np.round(p / q), atol=1e-6)  # on the ADC grid
    assert np.mean(p) == pytest.approx(true, abs=15.0)
    # σ² of rounded Gaussian ≈ σ² + q²/12
    assert np.std(p) == pytest.approx(np.sqrt(cfg.pressure_noise_pa**2 + q * q / 12), rel=0.03)
    np.testing.assert_allclose(x / cfg.position_quantum_m, np.round(x / cfg.position_quantum_m), atol=1e-6)
    assert np.std(x) == pytest.approx(np.sqrt(cfg.position_noise_m**2 + cfg.position_quantum_m**2 / 12), rel=0.05)


def test_quantisation_without_noise_and_range():
    cfg = SensorConfig(pressure_noise_pa=0.0, position_noise_m=0.0)
    s = SensorSuite(cfg, DT, 1, seed=0)
    q = cfg.pressure_quantum_pa
    m = s.measure(0.0, np.array([[3802 * q + 0.4 * q, 9e5]]), np.array([0.1]))
    assert m.pressure_pa[0, 0] == pytest.approx(3802 * q, rel=1e-12)
    m = s.measure(0.0, np.array([[3802 * q + 0.6 * q, 9e5]]), np.array([0.1]))
    assert m.pressure_pa[0, 0] == pytest.approx(3803 * q, rel=1e-12)
    assert m.pressure_pa[0, 1] <= cfg.pressure_max_pa  # the sensor saturates at its range
    assert m.position_m[0] <= cfg.position_max_m


@pytest.mark.parametrize("freq", [5.0, 20.0])
def test_estimator_lag_on_a_sinusoid_matches_its_transfer_function(freq):
    s = SensorSuite(SensorConfig.ideal(), DT, 1, seed=0)
    w, amp = 2 * np.pi * freq, 1e-3
    t = np.arange(4000) * DT
    ms = [s.measure(ti, np.full((1, 2), 2e5), np.array([amp * np.sin(w * ti)])) for ti in t]
    v = np.array([m.velocity_m_s[0] for m in ms])
    a = np.array([m.acceleration_m_s2[0] for m in ms])
    sel = t > 0.5
    basis = np.stack([np.sin(w * t[sel]), np.cos(w * t[sel])], 1)

    def phase_gain(y, ref):
        cy = np.linalg.lstsq(basis, y[sel], rcond=None)[0]
        cr = np.linalg.lstsq(basis, ref[sel], rcond=None)[0]
        lag = np.degrees(np.arctan2(cr[1], cr[0]) - np.arctan2(cy[1], cy[0]))
        return np.hypot(*cy) / np.hypot(*cr), (lag + 180) % 360 - 180

    gv, lv = phase_gain(v, amp * w * np.cos(w * t))
    ga, la = phase_gain(a, -amp * w * w * np.sin(w * t))
    rgv, rlv, rga, rla = s.estimator_response(freq)
    assert gv == pytest.approx(rgv, rel=1e-3) and lv == pytest.approx(rlv, abs=0.05)
    assert ga == pytest.approx(rga, rel=1e-3) and la == pytest.approx(rla, abs=0.05)
    # documented figures (docs/control.md): velocity lag < 0.1°, acceleration lag < 10° up to 20 Hz
    assert abs(lv) < 0.1 and 0 < la < 10.0


def test_config_validation_names_the_field():
    with pytest.raises(ValueError, match="pressure_noise_pa"):
        SensorConfig(pressure_noise_pa=-1.0)
    with pytest.raises(ValueError, match="estimator"):
        SensorConfig(estimator="magic")
    with pytest.raises(ValueError, match="position_max_m"):
        SensorConfig(position_min_m=0.1, position_max_m=0.0)


def test_pressure_offset_and_drift_from_the_first_sample():
    cfg = SensorConfig(pressure_noise_pa=0.0, pressure_quantum_pa=0.0, pressure_offset_pa=(1500.0, -800.0),
                       pressure_drift_pa_s=(200.0, 0.0))
    s = SensorSuite(cfg, DT, 2, seed=0)
    true = np.array([[3.0e5, 2.0e5], [4.0e5, 1.5e5]])
    t0 = -0.2
    for i in range(0, 2000, 250):
        t = t0 + i * DT
        m = s.measure(t, true, np.zeros(2))
        expected = true + np.array([1500.0 + 200.0 * (t - t0), -800.0])
        np.testing.assert_allclose(m.pressure_pa, expected, rtol=0, atol=1e-9)
    s.reset()  # a new run: the drift restarts
    np.testing.assert_allclose(s.measure(5.0, true, np.zeros(2)).pressure_pa, true + [1500.0, -800.0], atol=1e-9)
    # the offset reads before the ADC: quantised and clipped as any reading
    q = SensorSuite(SensorConfig(pressure_noise_pa=0.0, pressure_offset_pa=(1e5, 0.0)), DT, 1)
    m = q.measure(0.0, np.array([[6.5e5, 2e5]]), np.zeros(1))
    assert m.pressure_pa[0, 0] == SensorConfig().pressure_max_pa


@pytest.mark.parametrize("field, value", [("pressure_offset_pa", (1.0,)), ("pressure_offset_pa", (1e6, 0.0)),
                                          ("pressure_drift_pa_s", (0.0, float("nan"))),
                                          ("pressure_drift_pa_s", "ab")])
def test_bias_options_are_validated(field, value):
    with pytest.raises(ValueError, match=field):
        SensorConfig(**{field: value})


def test_a_pressure_offset_biases_the_closed_loop_force_by_offset_times_area():
    """The controller tracks the measured pressures: a sensor reading 5 kPa high on chamber a leaves the
    true chamber 5 kPa low, so the cylinder's force falls by 5 kPa × Aa (eq. 5) on average."""
    import dataclasses

    from orthosim.actuator import PneumaticParams
    from orthosim.sims.engine.api import run_scenario
    from orthosim.sims.input.scenario import load_scenario

    base = ["sensors.pressure_noise_pa=0", "sensors.position_noise_m=0"]
    runs = {}
    for off in (0.0, 5000.0):
        s = load_scenario("paper-fig4", base + [f"sensors.pressure_offset_pa=[{off}, 0.0]"])
        s = dataclasses.replace(s, duration_s=1.0, transient_s=0.2)
        runs[off] = run_scenario(s, rrd=False).traces
    area_a = PneumaticParams().cylinder.area_a_m2
    after = runs[0.0]["time_s"] >= 0.2
    shift = np.mean(runs[5000.0]["force_n"][after] - runs[0.0]["force_n"][after])
    assert shift == pytest.approx(-5000.0 * area_a, rel=0.01)  # -0.340 N
