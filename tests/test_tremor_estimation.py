"""Tremor estimators (control/tremor_estimation.py): lock-on within the documented time on synthetic
tremor with voluntary motion and sensor noise, accuracy after lock, batch consistency, option errors."""

from __future__ import annotations

import numpy as np
import pytest

from orthosim.control.tremor_estimation import KINDS, estimator_options, make_estimator

DT = 5e-4
F0 = np.array([4.0, 6.0, 9.0])
AMP = np.radians([1.0, 2.0, 0.75])  # mild to moderate wrist tremor
#: documented lock-on times (docs/tremor.md, "Estimators"), with the default options
LOCK_S = {"bandpass": 1.5, "wflc": 3.0, "bmflc": 1.5}
#: residual of `tremor` against the true tremor (fundamental + 20 % harmonic), relative to the fundamental:
#: the band-pass's quadrature is exact only at the fundamental, so an in-band harmonic distorts it
RESIDUAL = {"bandpass": 0.6, "wflc": 0.45, "bmflc": 0.45}


def signal(duration_s=5.0, seed=0):
    t = np.arange(int(duration_s / DT)) * DT
    rng = np.random.default_rng(seed)
    phase = rng.uniform(0, 2 * np.pi, F0.size)
    arg = 2 * np.pi * F0 * t[:, None] + phase
    tremor = AMP * (np.sin(arg) + 0.2 * np.sin(2 * arg + 1.0))
    voluntary = 0.05 + np.radians(20) * np.sin(2 * np.pi * 0.5 * t)  # posture offset + 0.5 Hz ±20°
    x = voluntary[:, None] + tremor + 1.7e-4 * rng.standard_normal(tremor.shape)
    return t, np.round(x / 1.03e-4) * 1.03e-4, tremor


def run(kind, x, **options):
    est = make_estimator(kind, DT, x.shape[1], **options)
    out = np.empty((3,) + x.shape)
    for k in range(len(x)):
        e = est.update(x[k])
        out[:, k] = e.tremor, e.frequency_hz, e.amplitude
    return out


@pytest.fixture(scope="module")
def synthetic():
    return signal()


@pytest.mark.parametrize("kind", KINDS)
def test_locks_within_documented_time(kind, synthetic):
    t, x, tremor = synthetic
    tr, f, a = run(kind, x)
    n1 = int(1.0 / DT)
    for m in range(F0.size):
        ok = (np.abs(f[:, m] - F0[m]) < 0.3) & (np.abs(a[:, m] / AMP[m] - 1) < 0.2)
        held = np.convolve(ok, np.ones(n1), "valid") == n1
        lock = t[np.argmax(held)] if held.any() else np.inf
        assert lock <= LOCK_S[kind], f"{kind} at {F0[m]} Hz locked at {lock:.2f} s"
        after = t >= lock
        assert np.all(np.abs(f[after, m] - F0[m]) < 0.3)
        fund = AMP[m] * np.sin(2 * np.pi * F0[m] * t)
        resid = np.sqrt(np.mean((tr[after, m] - tremor[after, m]) ** 2) / np.mean(fund[after] ** 2))
        assert resid < RESIDUAL[kind], f"{kind} at {F0[m]} Hz: residual {resid:.2f}"


@pytest.mark.parametrize("kind, options", [(k, {}) for k in KINDS] + [
    ("wflc", {"highpass_order": 6, "lowpass_order": 4, "harmonics": 2}),  # an 8-state front end, 2 harmonics
    ("bandpass", {"highpass_order": 5, "lowpass_order": 3})])
def test_batch_of_identical_inputs_equals_single(kind, options, synthetic):
    """Member b computes the bits it computes alone (sims/engine/batch.py relies on it)."""
    _, x, _ = synthetic
    single = run(kind, x[:3000, 1:2], **options)
    batch = run(kind, np.repeat(x[:3000, 1:2], 4, axis=1), **options)
    for m in range(4):
        np.testing.assert_array_equal(batch[:, :, m], single[:, :, 0])


@pytest.mark.parametrize("kind", KINDS)
def test_a_member_with_nan_input_does_not_disturb_the_others(kind, synthetic):
    _, x, _ = synthetic
    x = np.repeat(x[:1200, 1:2], 2, axis=1)
    x[600:, 1] = np.nan
    tr, f, a = run(kind, x)
    single = run(kind, x[:, :1])
    np.testing.assert_array_equal(np.stack([tr, f, a])[:, :, 0], single[:, :, 0])
    assert np.isnan(tr[-1, 1])


@pytest.mark.parametrize("kind", KINDS)
def test_reset_repeats(kind, synthetic):
    _, x, _ = synthetic
    est = make_estimator(kind, DT, 1)
    first = [est.update(x[k, :1]).tremor.copy() for k in range(800)]
    est.reset(1)
    second = [est.update(x[k, :1]).tremor.copy() for k in range(800)]
    np.testing.assert_array_equal(np.array(first), np.array(second))


@pytest.mark.parametrize("kind,field,value", [
    ("wflc", "mu0", -1.0), ("wflc", "harmonics", 0), ("bmflc", "spacing_hz", 0.0), ("bmflc", "mu", float("nan")),
    ("bandpass", "lowpass_hz", 2.0), ("bandpass", "decimation", 0), ("wflc", "max_frequency_hz", 1.0),
])
def test_bad_options_name_the_field(kind, field, value):
    with pytest.raises(ValueError, match=field):
        make_estimator(kind, DT, 1, **{field: value})


def test_unknown_kind_and_option():
    with pytest.raises(ValueError, match="bandpass, wflc, bmflc"):
        make_estimator("kalman", DT)
    with pytest.raises(ValueError, match="'mu7'"):
        make_estimator("wflc", DT, mu7=1.0)
    with pytest.raises(ValueError, match="lowpass_hz"):
        make_estimator("bmflc", 0.01, decimation=4)  # a 25 Hz internal rate cannot hold a 14 Hz low-pass
    assert estimator_options("bmflc")().spacing_hz > 0


#: documented re-lock time of the WFLC after a disturbance that dragged it to the band edge (docs/tremor.md)
RELOCK_S = 0.5


def test_wflc_relocks_after_a_disturbance():
    """6 Hz tremor, then 1 s of a large 2.5 Hz disturbance (below the band: it drags ω0 to the 3 Hz edge),
    then tremor again: the loss-of-lock check restarts ω0 at the strongest band, within RELOCK_S of the
    disturbance's end; without it (relock_hold_s = 0) the WFLC is still off 1 s later."""
    t = np.arange(int(8.0 / DT)) * DT
    rng = np.random.default_rng(0)
    tremor = np.radians(1.0) * (np.sin(2 * np.pi * 6.0 * t) + 0.2 * np.sin(4 * np.pi * 6.0 * t + 1.0))
    during = (t >= 4.0) & (t < 5.0)
    x = 0.05 + tremor + np.where(during, np.radians(1.5) * np.sin(2 * np.pi * 2.5 * (t - 4.0)), 0.0)
    x = np.repeat((x + 1.7e-4 * rng.standard_normal(t.size))[:, None], 2, axis=1)
    _, f, a = run("wflc", x)
    _, f_off, _ = run("wflc", x, relock_hold_s=0.0)
    np.testing.assert_array_equal(f[:, 0], f[:, 1])
    assert f[during, 0].min() < 4.0  # the disturbance did drag the estimate
    after = t >= 5.0 + RELOCK_S
    assert np.all(np.abs(f[after, 0] - 6.0) < 0.3)
    assert np.all(np.abs(a[t >= 6.0, 0] / np.radians(1.0) - 1) < 0.2)
    assert np.abs(f_off[(t >= 5.5) & (t < 6.0), 0] - 6.0).max() > 1.0  # the check is what re-locks it


@pytest.mark.parametrize("shift", [-37, 0, 20])
def test_the_lag_metric_finds_a_known_delay_as_the_direct_cross_correlation(shift):
    """`tremor_metrics._lag_and_error` (the FFT cross-correlation) against the lag a direct sum over every
    candidate delay picks, on a noisy 6 Hz tremor delayed by `shift` samples."""
    from orthosim.sims.output import tremor_metrics

    fs, n = 2000.0, 3000
    rng = np.random.default_rng(5)
    truth = np.sin(2 * np.pi * 6 * np.arange(n + 100) / fs) + 0.1 * rng.standard_normal(n + 100)
    est = truth[50 - shift:50 - shift + n] + 0.05 * rng.standard_normal(n)
    truth = truth[50:50 + n]
    lag_ms, error_pct = tremor_metrics._lag_and_error(est, truth, np.ones(n, bool), fs)
    e, y = est - est.mean(), truth - truth.mean()
    lags = np.arange(-100, 101)
    direct = [np.sum(e[max(0, lag):n + min(0, lag)] * y[max(0, -lag):n - max(0, lag)]) for lag in lags]
    assert lag_ms == 1e3 * lags[int(np.argmax(direct))] / fs == 1e3 * shift / fs
    assert error_pct == pytest.approx(100 * np.sqrt(np.mean((est - truth) ** 2) / np.mean(y ** 2)))
