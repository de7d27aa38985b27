"""Metrics of a run, computed from its traces after the transient (`metrics.transient_s`, default 0.5 s
after t = 0), and `metrics.json`.

- `force_rms_error_n`, `force_rms_error_pct` (of `reference.force.amplitude_n`),
  `stiffness_rms_error_n_per_mm`: RMS of (true − desired) over the window.
- `force_amplitude_ratio`, `force_phase_lag_deg` (positive = the force lags the reference) at the
  reference frequency, and the same for stiffness: least-squares fit, at the known frequencies, of
  offset + sine + cosine terms (one pair per known frequency of the run: force, stiffness, load motion),
  over the longest whole number of periods of the analysed frequency in the window. Not FFT bins.
- stepped-sine force references: `bode` (one row per completed step, measured on its last `cycles`
  periods) and `force_bandwidth_3db_hz`, the first frequency where the amplitude ratio falls below
  −3 dB (log-interpolated between steps; null if it never does within the sweep).
- `clipped_fraction`: ticks whose (Fd, Kd) request was outside the reachable pressures.
- `air_mean_slpm` (standard litres per minute at 20 °C, 1 atm: ρ = 101325/(287·293.15) kg/m³) and
  `air_total_g`: net air drawn from the supply over the window; `peak_force_n`: max |F| in the window.
- tremor runs (models with a wearer) add the metrics of `sims/output/tremor_metrics.py` (reductions in dB
  against the orthosis-off baseline, resistance to voluntary motion, voluntary tracking error, the
  estimator's lock-on time and lag); `run_scenario` adds them and re-evaluates the checks.
- `checks`: the scenario's `[checks]` (`metric = "OP NUMBER"`, sims/input/thresholds.py), one entry per bound
  (named by the metric, `<metric>[<op> <number>]` for a metric with several) with `metric`, `threshold`
  (as written), `op`, `limit`, `value` and `passed`; `passed`: the run was stable and every bound held.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from orthosim.sims.input import thresholds
from orthosim.sims.input.reference import N_PER_MM, force_steps
from orthosim.sims.output.traces import Traces, atomic_write_text

STANDARD_AIR_DENSITY_KG_M3 = 101325.0 / (287.0 * 293.15)  # 20 °C, 1 atm
MINUS_3DB = 10 ** (-3 / 20)

#: Numeric metrics a scenario's `[checks]` may bound.
CHECKABLE_METRICS = (
    "force_rms_error_n", "force_rms_error_pct", "force_amplitude_ratio", "force_phase_lag_deg",
    "stiffness_rms_error_n_per_mm", "stiffness_amplitude_ratio", "stiffness_phase_lag_deg",
    "clipped_fraction", "air_mean_slpm", "air_total_g", "peak_force_n", "force_bandwidth_3db_hz",
    # tremor runs (models with a wearer; sims/output/tremor_metrics.py)
    "tremor_reduction_fundamental_db", "tremor_reduction_harmonic2_db", "tremor_reduction_band_db",
    "tremor_amplitude_deg", "resistance_n_rms", "voluntary_error_deg", "voluntary_error_pct",
    "voluntary_error_change_pct", "estimator_lock_on_s", "estimator_lag_ms", "estimator_error_pct",
)


def sine_fit(t: np.ndarray, y: np.ndarray, frequency_hz: float,
             other_frequencies_hz: Sequence[float] = ()) -> tuple[float, float]:
    """(amplitude, phase rad) of y ≈ c + A·sin(2πf·t + φ) + Σ other sines, by linear least squares."""
    freqs = [frequency_hz] + [f for f in other_frequencies_hz
                              if f is not None and not math.isclose(f, frequency_hz)]
    cols = [np.ones_like(t)]
    for f in freqs:
        w = 2 * math.pi * f * t
        cols += [np.sin(w), np.cos(w)]
    coef, *_ = np.linalg.lstsq(np.column_stack(cols), y, rcond=None)
    a, b = coef[1], coef[2]
    return float(math.hypot(a, b)), float(math.atan2(b, a))


def dynamic_stiffness(t: np.ndarray, force_n: np.ndarray, position_m: np.ndarray, frequency_hz: float) -> complex:
    """−ΔF/Δx at `frequency_hz` (N/m, complex): the ratio of the fundamentals of force and position, each
    by `sine_fit`. A spring gives a positive real value; a phase > 0 means the force leads (damping)."""
    amp_f, ph_f = sine_fit(t, force_n, frequency_hz)
    amp_x, ph_x = sine_fit(t, position_m, frequency_hz)
    return -amp_f / amp_x * complex(math.cos(ph_f - ph_x), math.sin(ph_f - ph_x))


def whole_periods(t: np.ndarray, start_s: float, end_s: float, frequency_hz: float) -> np.ndarray:
    """Mask of samples in [start, start + n/f) for the largest whole n of periods inside [start, end]."""
    n = math.floor((end_s - start_s) * frequency_hz + 1e-9)
    if n < 1:
        return np.zeros_like(t, dtype=bool)
    return (t >= start_s - 1e-12) & (t < start_s + n / frequency_hz - 1e-12)


def tracking(t: np.ndarray, actual: np.ndarray, desired: np.ndarray, frequency_hz: float,
             other_frequencies_hz: Sequence[float] = ()) -> tuple[float | None, float | None]:
    """(amplitude ratio, phase lag in degrees) of `actual` relative to `desired` at `frequency_hz`."""
    amp_d, ph_d = sine_fit(t, desired, frequency_hz, other_frequencies_hz)
    amp_a, ph_a = sine_fit(t, actual, frequency_hz, other_frequencies_hz)
    if amp_d <= 1e-12:
        return None, None
    lag = math.degrees(ph_d - ph_a)
    lag = (lag + 180.0) % 360.0 - 180.0
    return amp_a / amp_d, lag


def _rms(x: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(x * x))) if len(x) else None


def bandwidth_3db(freqs: Sequence[float], ratios: Sequence[float]) -> float | None:
    """First frequency where the ratio drops below −3 dB, log-interpolated; None if it never does."""
    for i, (f, r) in enumerate(zip(freqs, ratios)):
        if r is not None and r < MINUS_3DB:
            if i == 0:
                return float(f)
            f0, r0 = freqs[i - 1], ratios[i - 1]
            d0, d1 = 20 * math.log10(r0), 20 * math.log10(r)
            frac = (-3 - d0) / (d1 - d0) if d1 != d0 else 0.0
            return float(10 ** (math.log10(f0) + frac * (math.log10(f) - math.log10(f0))))
    return None


def compute(traces: Traces, scenario, *, stable: bool = True) -> dict[str, Any]:
    """The metrics of one run (see the module docstring)."""
    t = np.asarray(traces["time_s"])
    dt = scenario.control_dt_s
    end = float(t[-1] + dt) if len(t) else 0.0
    start = scenario.transient_s
    win = t >= start - 1e-12
    tw = t[win]
    f, fd = traces["force_n"][win], traces["force_desired_n"][win]
    k, kd = traces["stiffness_n_m"][win], traces["stiffness_desired_n_m"][win]
    fr, st, load = scenario.force, scenario.stiffness, scenario.load
    known = [fr.frequency_hz if fr.kind == "sine" else None, st.frequency_hz,
             load.frequency_hz if load.mode == "sine" else None]

    out: dict[str, Any] = {
        "scenario": scenario.name,
        "orthosis_mode": scenario.orthosis_mode,
        "controller": scenario.controller.type if scenario.orthosis_mode == "active" else None,
        "stable": bool(stable),
        "duration_s": scenario.duration_s,
        "transient_s": start,
        "window_s": [start, end],
        "samples": int(win.sum()),
    }
    err_f = _rms(f - fd)
    out["force_rms_error_n"] = err_f
    out["force_rms_error_pct"] = (100 * err_f / fr.amplitude_n) if err_f is not None and fr.amplitude_n > 0 else None
    err_k = _rms(k - kd)
    out["stiffness_rms_error_n_per_mm"] = err_k / N_PER_MM if err_k is not None else None

    for name, actual, desired, freq in (("force", f, fd, known[0]), ("stiffness", k, kd, known[1])):
        ratio = lag = None
        if freq is not None and len(tw):
            m = whole_periods(tw, start, end, freq)
            if m.sum() > 4:
                others = [x for x in known if x is not None and x != freq]
                ratio, lag = tracking(tw[m], actual[m], desired[m], freq, others)
        out[f"{name}_frequency_hz"] = freq
        out[f"{name}_amplitude_ratio"] = ratio
        out[f"{name}_phase_lag_deg"] = lag

    if fr.kind == "steps":
        rows = []
        ft, fdt = traces["force_n"], traces["force_desired_n"]
        for step in force_steps(fr):
            if step.end_s > end + 1e-9:
                break
            m = whole_periods(t, step.measure_start_s, step.end_s, step.frequency_hz)
            others = [x for x in known[1:] if x is not None]
            ratio, lag = tracking(t[m], ft[m], fdt[m], step.frequency_hz, others)
            rows.append({"frequency_hz": step.frequency_hz, "amplitude_ratio": ratio,
                         "amplitude_db": 20 * math.log10(ratio) if ratio else None, "phase_lag_deg": lag,
                         "rms_error_pct": 100 * _rms(ft[m] - fdt[m]) / fr.amplitude_n if fr.amplitude_n else None})
        out["bode"] = rows
        out["force_bandwidth_3db_hz"] = bandwidth_3db([r["frequency_hz"] for r in rows],
                                                      [r["amplitude_ratio"] for r in rows])
        out["force_bandwidth_sweep_max_hz"] = rows[-1]["frequency_hz"] if rows else None
    else:
        out["force_bandwidth_3db_hz"] = None

    clipped = traces["clipped"][win] if "clipped" in traces else np.zeros(0)
    out["clipped_fraction"] = float(np.mean(clipped > 0.5)) if len(clipped) else None
    mass = traces["supply_mass_kg"][win]
    if len(mass) > 1:
        span = float(tw[-1] - tw[0])
        drawn = float(mass[-1] - mass[0])
        out["air_total_g"] = 1e3 * drawn
        out["air_mean_slpm"] = drawn / span / STANDARD_AIR_DENSITY_KG_M3 * 1e3 * 60 if span > 0 else None
    else:
        out["air_total_g"] = out["air_mean_slpm"] = None
    out["peak_force_n"] = float(np.max(np.abs(f))) if len(f) else None
    return apply_checks(out, scenario, stable=stable)


def apply_checks(out: dict[str, Any], scenario, *, stable: bool = True) -> dict[str, Any]:
    """Evaluate the scenario's `[checks]` on the metrics in `out` (sets `checks` and `passed`)."""
    checks: dict[str, Any] = {}
    for name, t in zip(thresholds.names(scenario.checks), scenario.checks):
        value = out.get(t.metric)
        checks[name] = {"metric": t.metric, "threshold": t.spec, "op": t.op, "limit": t.value, "value": value,
                        "passed": t.holds(value)}
    if not stable:
        checks["stable"] = {"metric": "stable", "threshold": "== true", "op": "==", "limit": True, "value": False,
                            "passed": False}
    out["checks"] = checks
    out["passed"] = all(c["passed"] for c in checks.values())
    return out


def json_safe(x: Any) -> Any:
    """JSON-safe: NaN/inf → null, numpy scalars → Python."""
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def write_json(metrics: dict[str, Any], path) -> None:
    """Write metrics.json atomically."""
    atomic_write_text(path, json.dumps(json_safe(metrics), indent=2, allow_nan=False) + "\n")
