"""Tremor metrics of a wearer run (forearm_orthosis), against a baseline run of the same scenario and
seed with `orthosis.mode = "off"` (the orthosis worn but vented). Every metric uses the window
t ≥ `metrics.lock_on_s` (default 2 s: the estimator's lock-on is excluded), from traces.csv columns only,
so a baseline can be any earlier run folder.

- Tremor motion: e = joint_angle_rad (the true wrist angle) − voluntary_target_rad.
- `tremor_reduction_fundamental_db`, `tremor_reduction_harmonic2_db`, `tremor_reduction_band_db`:
  10·log10(P_baseline / P_run) of e's power spectral density (Welch, Hann, 2 s segments, 50 % overlap,
  linear detrend) summed over a band: the fundamental band is the range of the generator's frequency in
  the window (`tremor_frequency_hz`) widened by ±0.75 Hz (without that column: the baseline's PSD peak in
  3–12 Hz ± 1 Hz); the 2nd harmonic band is twice it (±0.75 Hz), cut at the fundamental band's upper
  edge; the band metric is 3–12 Hz. Positive = less tremor with the orthosis; exactly 0 for two
  identical runs. `tremor_amplitude_deg` / `tremor_amplitude_baseline_deg`: RMS of e band-passed
  3–12 Hz (zero-phase), deg.
- Resistance to voluntary motion, from the cylinder force `force_n` low-passed below 2 Hz (4th-order
  Butterworth, zero-phase) F and the piston velocity `piston_velocity_m_s` low-passed the same way v
  (the voluntary movement): `resistance_n_rms` = RMS of F where it opposes the movement (F·v < 0) or
  the wrist holds still (|v| < 1 mm/s, about 2 °/s at the wrist: a force to hold against);
  `assistance_n_rms` = RMS of F where it pushes along the movement (the two add in squares to
  `resistance_total_n_rms`, the unsigned RMS of F); `voluntary_power_mw` = mean F·v, mW (positive: the
  orthosis puts energy into the movement).
- `force_tracking_error_pct`: 100·RMS(`force_n` − `force_desired_n`)/RMS(`force_desired_n`), the
  in-loop force tracking of the pressure controller.
- `voluntary_error_deg`: RMS of e low-passed below 2 Hz, deg (the voluntary tracking error; the tremor
  band is excluded); `voluntary_error_baseline_deg` the same in the baseline, and
  `voluntary_error_change_pct` = 100·(run − baseline)/baseline (`voluntary_error_change_abs_pct` its
  magnitude, for a two-sided check); `voluntary_error_pct` = 100·RMS/(the
  voluntary target's amplitude, half its peak-to-peak in the window; null when the target holds still).
- Estimator, in this run's closed loop: `estimator_lock_on_s`, the start of the first 1 s window from
  which on every 1 s window has at least 80 % of its ticks "in lock" to the end of the run (null: never
  so); in lock = the estimated frequency within 0.5 Hz of the generator's (without a known frequency, e.g.
  replay: |estimate − truth| below half the truth, as 1 s moving RMS). `estimator_lag_ms`: the delay of
  the estimate behind the truth that maximises their cross-correlation in the window, searched over
  ±50 ms (null when the maximum is at the edge: no consistent delay); `estimator_error_pct` = 100·RMS(estimate − truth)/RMS(truth). The truth is e band-passed
  3–12 Hz zero-phase (what a perfect, lag-free estimator of the remaining tremor would output).
- Torque observer (the `torque` strategies, column `tremor_torque_estimate_nm`): `observer_error_pct` =
  100·RMS(estimate − true tremor torque)/RMS(true), both band-passed 3–12 Hz zero-phase, and
  `observer_lag_ms`, their cross-correlation delay as above.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.signal as sps

VOLUNTARY_HZ = 2.0
BAND_HZ = (3.0, 12.0)
WELCH_SEGMENT_S = 2.0
BAND_MARGIN_HZ = 0.75
LOCK_TOLERANCE_HZ = 0.5
LOCK_WINDOW_S = 1.0
LOCK_FRACTION = 0.8
MAX_LAG_S = 0.05
HOLD_SPEED_M_S = 1e-3  # below it the voluntary movement counts as holding still

#: Numeric tremor metrics a scenario's [checks] may bound.
TREMOR_METRICS = (
    "tremor_reduction_fundamental_db", "tremor_reduction_harmonic2_db", "tremor_reduction_band_db",
    "tremor_amplitude_deg", "resistance_n_rms", "assistance_n_rms", "resistance_total_n_rms",
    "voluntary_power_mw", "force_tracking_error_pct", "voluntary_error_deg", "voluntary_error_pct",
    "voluntary_error_change_pct", "voluntary_error_change_abs_pct", "estimator_lock_on_s", "estimator_lag_ms",
    "estimator_error_pct", "observer_error_pct", "observer_lag_ms",
)


def _fs(t: np.ndarray) -> float:
    return 1.0 / float(np.median(np.diff(t)))


def _lowpass(x: np.ndarray, fs: float, cutoff_hz: float = VOLUNTARY_HZ) -> np.ndarray:
    sos = sps.butter(4, cutoff_hz, btype="low", fs=fs, output="sos")
    return sps.sosfiltfilt(sos, x)


def _bandpass(x: np.ndarray, fs: float, band=BAND_HZ) -> np.ndarray:
    sos = sps.butter(4, band, btype="band", fs=fs, output="sos")
    return sps.sosfiltfilt(sos, x)


def _rms(x) -> float | None:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if len(x) else None


def tremor_motion(traces) -> np.ndarray:
    """e = true wrist angle − voluntary target (rad), every row."""
    return np.asarray(traces["joint_angle_rad"], dtype=float) - np.asarray(traces["voluntary_target_rad"], dtype=float)


def psd(t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Welch PSD (rad²/Hz) of x sampled at times t."""
    fs = _fs(t)
    n = min(len(x), int(round(WELCH_SEGMENT_S * fs)))
    return sps.welch(x, fs=fs, window="hann", nperseg=n, noverlap=n // 2, detrend="linear")


def tremor_bands(traces, window: np.ndarray, baseline=None, baseline_window=None):
    """(fundamental (lo, hi), 2nd harmonic (lo, hi)) in Hz (see the module docstring)."""
    f = traces["tremor_frequency_hz"][window] if "tremor_frequency_hz" in traces else np.zeros(0)
    f = f[np.isfinite(f) & (f > 0)]
    if len(f):
        lo, hi = float(np.min(f)), float(np.max(f))
        centre = None
    else:
        src, w = (baseline, baseline_window) if baseline is not None else (traces, window)
        freqs, p = psd(np.asarray(src["time_s"])[w], tremor_motion(src)[w])
        inband = (freqs >= BAND_HZ[0]) & (freqs <= BAND_HZ[1])
        centre = float(freqs[inband][np.argmax(p[inband])])
        lo = hi = centre
    margin = BAND_MARGIN_HZ if centre is None else 1.0
    fund = (lo - margin, hi + margin)
    harm = (max(2 * lo - BAND_MARGIN_HZ, fund[1]), 2 * hi + BAND_MARGIN_HZ)
    return fund, harm


def band_power(freqs: np.ndarray, p: np.ndarray, band) -> float:
    m = (freqs >= band[0]) & (freqs <= band[1])
    return float(np.sum(p[m]) * (freqs[1] - freqs[0])) if m.any() else 0.0


def _reduction_db(p_base: float, p_run: float) -> float | None:
    if p_base <= 0 or p_run <= 0:
        return None
    return 10 * math.log10(p_base / p_run)


def _stays_true_from(t: np.ndarray, ok: np.ndarray) -> float | None:
    """The first time from which `ok` holds to the end (None if it does not hold at the end)."""
    if not len(ok) or not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    return float(t[0]) if not len(bad) else float(t[min(bad[-1] + 1, len(t) - 1)])


def estimator_metrics(traces, window: np.ndarray) -> dict[str, Any]:
    """Lock-on time, lag and error of the in-loop estimate (see the module docstring)."""
    out: dict[str, Any] = {"estimator_lock_on_s": None, "estimator_lag_ms": None, "estimator_error_pct": None}
    if "tremor_estimate_rad" not in traces:
        return out
    t = np.asarray(traces["time_s"], dtype=float)
    fs = _fs(t)
    est = np.asarray(traces["tremor_estimate_rad"], dtype=float)
    truth = _bandpass(tremor_motion(traces), fs)
    after = t >= 0
    f_est = np.asarray(traces.columns.get("tremor_frequency_estimate_hz", np.full(len(t), np.nan)), dtype=float)
    f_gen = np.asarray(traces.columns.get("tremor_frequency_hz", np.full(len(t), np.nan)), dtype=float)
    n = max(1, int(round(LOCK_WINDOW_S * fs)))
    kernel = np.ones(n) / n
    if np.any(np.isfinite(f_est[after])) and np.any(np.isfinite(f_gen[after])):
        ok = np.abs(f_est[after] - f_gen[after]) < LOCK_TOLERANCE_HZ
    elif np.all(np.isfinite(est[after])):
        err = np.sqrt(np.convolve((est[after] - truth[after]) ** 2, kernel, mode="full")[: after.sum()])
        ref = np.sqrt(np.convolve(truth[after] ** 2, kernel, mode="full")[: after.sum()])
        ok = err < 0.5 * ref
    else:
        ok = None
    if ok is not None:
        # locked: at least LOCK_FRACTION of the last LOCK_WINDOW_S in tolerance, from then to the end
        frac = np.convolve(ok.astype(float), kernel, mode="full")[: len(ok)]
        frac[: n - 1] = 0.0  # a full window is needed
        out["estimator_lock_on_s"] = _stays_true_from(t[after], frac >= LOCK_FRACTION)
        if out["estimator_lock_on_s"] is not None:
            out["estimator_lock_on_s"] = max(0.0, out["estimator_lock_on_s"] - LOCK_WINDOW_S)
    out["estimator_lag_ms"], out["estimator_error_pct"] = _lag_and_error(est, truth, window, fs)
    return out


def _lag_and_error(est: np.ndarray, truth: np.ndarray, window: np.ndarray, fs: float):
    """(lag in ms, error in %) of an estimate against the truth over the window's finite samples: the
    delay that maximises their cross-correlation (±`MAX_LAG_S`; None at the edge of the search: no
    consistent delay) and 100·RMS(estimate − truth)/RMS(truth); (None, None) without data."""
    w = window & np.isfinite(est)
    if w.sum() <= 10:
        return None, None
    e, y = est[w] - np.mean(est[w]), truth[w] - np.mean(truth[w])
    max_lag = min(int(round(MAX_LAG_S * fs)), len(e) - 1)
    lags = np.arange(-max_lag, max_lag + 1)
    # xc[l] = Σ_i e[i + l]·y[i], by FFT (one BLAS dot per lag waits on the BLAS threads every call)
    xc = sps.correlate(e, y, mode="full", method="fft")[len(e) - 1 - max_lag:len(e) + max_lag]
    best = int(np.argmax(xc))
    lag = 1e3 * float(lags[best]) / fs if 0 < best < len(lags) - 1 else None
    ry = _rms(y)
    return lag, (100 * _rms(est[w] - truth[w]) / ry if ry else None)


def observer_metrics(traces, window: np.ndarray) -> dict[str, Any]:
    """Error and lag of the torque observer's tremor-torque estimate (module docstring)."""
    out: dict[str, Any] = {"observer_error_pct": None, "observer_lag_ms": None}
    est = np.asarray(traces.columns.get("tremor_torque_estimate_nm", ()), dtype=float)
    if not (len(est) and np.any(np.isfinite(est[window]))):
        return out
    fs = _fs(np.asarray(traces["time_s"], dtype=float))
    truth = _bandpass(np.asarray(traces["tremor_torque_nm"], dtype=float), fs)
    out["observer_lag_ms"], out["observer_error_pct"] = _lag_and_error(_bandpass(np.nan_to_num(est), fs), truth,
                                                                       window, fs)
    return out


def resistance_metrics(traces, window: np.ndarray) -> dict[str, Any]:
    """The low-passed force split by the voluntary movement it meets (module docstring)."""
    fs = _fs(np.asarray(traces["time_s"], dtype=float))
    force = _lowpass(np.asarray(traces["force_n"], dtype=float), fs)[window]
    speed = _lowpass(np.asarray(traces["piston_velocity_m_s"], dtype=float), fs)[window]
    assisting = (force * speed > 0) & (np.abs(speed) >= HOLD_SPEED_M_S)
    n = max(len(force), 1)
    desired = np.asarray(traces["force_desired_n"], dtype=float)[window]
    tracking = np.asarray(traces["force_n"], dtype=float)[window] - desired
    rd = _rms(desired)
    return {"resistance_n_rms": math.sqrt(float(np.sum(force[~assisting] ** 2)) / n),
            "assistance_n_rms": math.sqrt(float(np.sum(force[assisting] ** 2)) / n),
            "resistance_total_n_rms": _rms(force),
            "voluntary_power_mw": 1e3 * float(np.mean(force * speed)) if len(force) else None,
            "force_tracking_error_pct": 100 * _rms(tracking) / rd if rd else None}


def compute(traces, scenario, baseline=None) -> dict[str, Any]:
    """The tremor metrics of a run (`baseline`: the traces of its orthosis-off run, or None)."""
    t = np.asarray(traces["time_s"], dtype=float)
    fs = _fs(t)
    start = scenario.lock_on_s
    win = t >= start - 1e-12
    if win.sum() < round(0.5 * fs):
        raise ValueError(f"the run has less than 0.5 s after metrics.lock_on_s = {start:g} s")
    e = tremor_motion(traces)
    out: dict[str, Any] = {"lock_on_s": start, "strategy": scenario.strategy if scenario.orthosis_mode == "active" else None,
                           "estimator": scenario.estimator, "baseline": None}
    out["tremor_amplitude_deg"] = math.degrees(_rms(_bandpass(e, fs)[win]) or 0.0)
    out.update(resistance_metrics(traces, win))
    vol_err = _lowpass(e, fs)
    vol_err_rad = _rms(vol_err[win]) or 0.0
    out["voluntary_error_deg"] = math.degrees(vol_err_rad)
    target = np.asarray(traces["voluntary_target_rad"], dtype=float)[win]
    amp = 0.5 * float(np.ptp(target)) if len(target) else 0.0
    out["voluntary_amplitude_deg"] = math.degrees(amp)
    out["voluntary_error_pct"] = 100 * vol_err_rad / amp if amp > 1e-6 else None
    out.update(estimator_metrics(traces, win))
    out.update(observer_metrics(traces, win))

    keys = ("tremor_reduction_fundamental_db", "tremor_reduction_harmonic2_db", "tremor_reduction_band_db",
            "tremor_amplitude_baseline_deg", "voluntary_error_baseline_deg", "voluntary_error_change_pct",
            "voluntary_error_change_abs_pct",
            "tremor_band_fundamental_hz", "tremor_band_harmonic2_hz")
    out.update({k: None for k in keys})
    if baseline is None:
        return out
    tb = np.asarray(baseline["time_s"], dtype=float)
    wb = tb >= start - 1e-12
    if wb.sum() != win.sum() or not np.allclose(tb[wb], t[win], atol=1e-9):
        raise ValueError("the baseline run does not cover the same ticks as this run (same scenario, "
                         "duration and control rate needed)")
    eb = tremor_motion(baseline)
    fund, harm = tremor_bands(traces, win, baseline, wb)
    f_run, p_run = psd(t[win], e[win])
    _, p_base = psd(tb[wb], eb[wb])
    for name, band in (("fundamental", fund), ("harmonic2", harm), ("band", BAND_HZ)):
        out[f"tremor_reduction_{name}_db"] = _reduction_db(band_power(f_run, p_base, band),
                                                           band_power(f_run, p_run, band))
    out["tremor_band_fundamental_hz"] = list(fund)
    out["tremor_band_harmonic2_hz"] = list(harm)
    out["tremor_amplitude_baseline_deg"] = math.degrees(_rms(_bandpass(eb, fs)[wb]) or 0.0)
    base_err = _rms(_lowpass(eb, fs)[wb]) or 0.0
    out["voluntary_error_baseline_deg"] = math.degrees(base_err)
    out["voluntary_error_change_pct"] = (100 * (vol_err_rad - base_err) / base_err
                                         if base_err > 0 else None)
    change = out["voluntary_error_change_pct"]
    out["voluntary_error_change_abs_pct"] = None if change is None else abs(change)
    return out
