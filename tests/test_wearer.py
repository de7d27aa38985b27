"""The wearer's tremor torque generator, voluntary trajectories and CSV replay (sims/input/wearer.py)."""

from __future__ import annotations

import numpy as np
import pytest

from orthosim.sims.input.wearer import (
    DATA_DIR,
    TremorConfig,
    VoluntaryConfig,
    member_rng,
    ou_process,
    tremor_torque,
    voluntary_trajectory,
)

DT = 5e-4
T20 = np.arange(int(20 / DT)) * DT


def spectrum(x, dt):
    win = np.hanning(len(x))
    mag = np.abs(np.fft.rfft((x - x.mean()) * win))
    return np.fft.rfftfreq(len(x), dt), mag


@pytest.mark.parametrize("f0", [4.0, 6.5, 10.0])
def test_spectrum_peaks_at_f0_and_harmonic(f0):
    cfg = TremorConfig(frequency_hz=f0, amplitude_nm=0.1, harmonic_ratio=0.25, drift_sigma_hz=0.0,
                       modulation_sigma=0.0)
    sig = tremor_torque(cfg, T20, 1, seed=3)
    f, mag = spectrum(sig.torque_nm[:, 0], DT)
    peak = f[np.argmax(mag)]
    assert abs(peak - f0) <= 0.2
    band2 = (f > 2 * f0 - 0.5) & (f < 2 * f0 + 0.5)
    band1 = (f > f0 - 0.5) & (f < f0 + 0.5)
    assert abs(f[band2][np.argmax(mag[band2])] - 2 * f0) <= 0.2
    assert mag[band2].max() / mag[band1].max() == pytest.approx(0.25, rel=0.05)
    np.testing.assert_allclose(sig.frequency_hz, f0)
    np.testing.assert_allclose(sig.amplitude_nm, 0.1)


def test_drift_stays_within_limit_and_modulates():
    cfg = TremorConfig(frequency_hz=6.0, drift_sigma_hz=1.0, drift_limit_hz=1.2)
    sig = tremor_torque(cfg, T20, 4, seed=1)
    dev = sig.frequency_hz - 6.0
    assert np.all(np.abs(dev) <= 1.2 + 1e-12)
    assert dev.std() > 0.3  # it does drift
    assert np.all(sig.amplitude_nm >= 0) and sig.amplitude_nm.std() > 0.01


@pytest.mark.parametrize("times", [np.arange(400) * DT, np.cumsum(np.linspace(1e-4, 1e-3, 400))],
                         ids=["uniform", "non-uniform"])
def test_ou_process_is_the_exact_discretisation(times):
    """x_k = a_k·x_{k−1} + σ·√(1 − a_k²)·n_k with a_k = exp(−Δt_k/τ), x_0 = σ·n_0 (the IIR filter on uniform
    ticks, the loop otherwise), for every column."""
    sigma, tau = 0.7, 0.05
    normals = np.random.default_rng(2).standard_normal((len(times), 3))
    x = ou_process(times, sigma, tau, normals)
    expected = np.empty_like(normals)
    expected[0] = sigma * normals[0]
    for k in range(1, len(times)):
        a = np.exp(-(times[k] - times[k - 1]) / tau)
        expected[k] = a * expected[k - 1] + sigma * np.sqrt(1 - a * a) * normals[k]
    np.testing.assert_allclose(x, expected, rtol=1e-12, atol=1e-12)


def test_seed_repeats_and_members_independent():
    cfg = TremorConfig()
    a = tremor_torque(cfg, T20[:8000], 3, seed=5).torque_nm
    b = tremor_torque(cfg, T20[:8000], 3, seed=5).torque_nm
    c = tremor_torque(cfg, T20[:8000], 3, seed=6).torque_nm
    single = tremor_torque(cfg, T20[:8000], 1, seed=5).torque_nm
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    np.testing.assert_array_equal(single[:, 0], a[:, 0])  # member 0 does not depend on the batch size
    r = np.corrcoef(a.T)
    assert np.all(np.abs(r[np.triu_indices(3, 1)]) < 0.5)


@pytest.mark.parametrize("kind", ["model", "noise", "replay"])
def test_streams_give_each_member_its_single_run(kind):
    """streams = [member_rng(s, 0) for s in seeds]: member i is the single run with seed seeds[i], bit for bit
    (an odd tick count, so members do not start at a vector boundary); one stream per member or an error."""
    cfg = TremorConfig(kind=kind, path="tremor-replay.csv" if kind == "replay" else None)
    t = T20[:1001]
    seeds = [5, 0, 123456, 5, 7]
    batch = tremor_torque(cfg, t, len(seeds), streams=[member_rng(s, 0) for s in seeds])
    for i, seed in enumerate(seeds):
        single = tremor_torque(cfg, t, 1, seed)
        for name in ("torque_nm", "frequency_hz", "amplitude_nm"):
            np.testing.assert_array_equal(getattr(batch, name)[:, i], getattr(single, name)[:, 0])
    with pytest.raises(ValueError, match=r"one per member \(batch_size = 5\), got 4"):
        tremor_torque(cfg, t, 5, streams=[member_rng(s, 0) for s in seeds[:4]])
    with pytest.raises(ValueError, match="exactly one of"):
        tremor_torque(cfg, t, 1, 3, streams=[member_rng(3, 0)])


def test_noise_kind_band_and_rms():
    cfg = TremorConfig(kind="noise", band_hz=(5.0, 8.0), amplitude_nm=0.05)
    sig = tremor_torque(cfg, T20, 2, seed=2)
    assert sig.torque_nm.std(axis=0) == pytest.approx([0.05, 0.05], rel=0.15)
    f, mag = spectrum(sig.torque_nm[:, 0], DT)
    power = mag**2
    assert power[(f > 5) & (f < 8)].sum() / power.sum() > 0.85
    assert np.all(np.isnan(sig.frequency_hz))


@pytest.mark.parametrize("field,value", [("frequency_hz", 2.0), ("frequency_hz", 13.0), ("amplitude_nm", -1.0),
                                          ("harmonic_ratio", 1.5), ("kind", "sine"), ("drift_correlation_s", 0.0),
                                          ("band_hz", (8.0, 5.0))])
def test_tremor_config_errors_name_field(field, value):
    with pytest.raises(ValueError, match=field):
        TremorConfig(**{field: value})


def test_voluntary_kinds():
    t = np.arange(0, 6, DT)
    a, v = voluntary_trajectory(VoluntaryConfig(kind="hold", angle_rad=0.2), t)
    assert np.all(a == 0.2) and np.all(v == 0)
    a, v = voluntary_trajectory(VoluntaryConfig(kind="sine", offset_rad=0.1, amplitude_rad=0.3, frequency_hz=0.5), t)
    assert a.max() == pytest.approx(0.4, abs=1e-6) and a.min() == pytest.approx(-0.2, abs=1e-6)
    np.testing.assert_allclose(v[1:-1], np.gradient(a, DT)[1:-1], atol=2e-3)
    with pytest.raises(ValueError, match="frequency_hz"):
        VoluntaryConfig(kind="sine", frequency_hz=3.0)


def test_min_jerk_boundary_conditions_and_return():
    t = np.arange(-0.5, 5, DT)
    cfg = VoluntaryConfig(kind="min_jerk", start_rad=-0.1, end_rad=0.4, start_s=0.5, duration_s=1.0, dwell_s=0.5)
    a, v = voluntary_trajectory(cfg, t)
    acc = np.gradient(v, DT)
    for ts, angle in ((0.5, -0.1), (1.5, 0.4), (2.0, 0.4), (3.0, -0.1)):
        k = int(round((ts + 0.5) / DT))
        assert a[k] == pytest.approx(angle, abs=1e-9)
        assert abs(v[k]) < 1e-6
        assert abs(acc[k]) < 5e-3 * 60 * 0.5  # ≈ 0 at the ends (finite-difference estimate)
    assert a[int(round(1.5 / DT))] == pytest.approx(-0.1 + 0.5 * 0.5)  # halfway
    assert v.max() == pytest.approx(1.875 * 0.5, rel=1e-3)  # peak speed 15/8 · Δθ/T
    assert np.all(a[t > 3.0] == pytest.approx(-0.1))
    np.testing.assert_allclose(v[1:-1], np.gradient(a, DT)[1:-1], atol=2e-3)
    rep, _ = voluntary_trajectory(VoluntaryConfig(kind="min_jerk", start_rad=0, end_rad=1, duration_s=1,
                                                  dwell_s=0.5, repeat=True), np.array([0.25, 3.25]))
    assert rep[0] == pytest.approx(rep[1])


def write(tmp_path, text, name="trace.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_csv_errors_name_the_problem(tmp_path):
    t = np.arange(0, 1, 0.01)
    ok = "time_s,torque_nm\n" + "".join(f"{x:.2f},0.1\n" for x in np.arange(0, 1.01, 0.01))
    with pytest.raises(ValueError, match="column 'torque_nm' missing"):
        tremor_torque(TremorConfig(kind="replay", path=str(write(tmp_path, "time_s,x\n0,1\n1,2\n"))), t, 1, 0)
    with pytest.raises(ValueError, match=r"line 3, column 'torque_nm'.*nan"):
        tremor_torque(TremorConfig(kind="replay", path=str(write(tmp_path, "time_s,torque_nm\n0,1\n0.5,nan\n1,2\n"))),
                      t, 1, 0)
    with pytest.raises(ValueError, match=r"line 4, column 'time_s'.*strictly increasing"):
        tremor_torque(TremorConfig(kind="replay", path=str(write(tmp_path, "time_s,torque_nm\n0,1\n0.5,1\n0.4,2\n"))),
                      t, 1, 0)
    with pytest.raises(ValueError, match="longer than the file"):
        tremor_torque(TremorConfig(kind="replay", path=str(write(tmp_path, ok))), np.arange(0, 2, 0.01), 1, 0)
    with pytest.raises(ValueError, match="not found"):
        tremor_torque(TremorConfig(kind="replay", path="no-such.csv"), t, 1, 0)
    with pytest.raises(ValueError, match="path"):
        TremorConfig(kind="replay")


def test_replay_round_trip(tmp_path):
    # generator → CSV → replay gives the same torque at the ticks (linear interpolation of a fine file)
    cfg = TremorConfig(frequency_hz=5.0)
    t_file = np.arange(0, 3.0001, 1e-3)
    sig = tremor_torque(cfg, t_file, 1, seed=9).torque_nm[:, 0]
    angle = np.radians(20) * np.sin(2 * np.pi * 0.3 * t_file)
    lines = ["# a comment\n", "time_s,angle_rad,torque_nm\n"] + [f"{a:.6f},{b:.9f},{c:.9f}\n" for a, b, c in
                                                                 zip(t_file, angle, sig)]
    path = write(tmp_path, "".join(lines))
    t = np.arange(0, 3.0, DT)
    out = tremor_torque(TremorConfig(kind="replay", path=path.name), t, 2, 0, base_dir=tmp_path).torque_nm
    assert out.shape == (len(t), 2)
    np.testing.assert_allclose(out[:, 0], np.interp(t, t_file, sig), atol=1e-8)
    a, v = voluntary_trajectory(VoluntaryConfig(kind="replay", path=str(path)), t)
    np.testing.assert_allclose(a, np.radians(20) * np.sin(2 * np.pi * 0.3 * t), atol=1e-6)
    np.testing.assert_allclose(v, np.radians(20) * 2 * np.pi * 0.3 * np.cos(2 * np.pi * 0.3 * t), atol=1e-4)


def test_shipped_example_and_angle_replay():
    path = DATA_DIR / "tremor-replay.csv"
    assert path.stat().st_size < 200e3
    assert "SYNTHETIC" in path.read_text().splitlines()[0]
    t = np.arange(1.0, 19.0, DT)
    torque = tremor_torque(TremorConfig(kind="replay", path="tremor-replay.csv"), t, 1, 0).torque_nm[:, 0]
    from_angle = tremor_torque(TremorConfig(kind="replay", path="tremor-replay.csv", column="angle_rad"),
                               t, 1, 0).torque_nm[:, 0]
    assert np.corrcoef(torque, from_angle)[0, 1] > 0.99
    assert np.std(from_angle - torque) < 0.1 * np.std(torque)
