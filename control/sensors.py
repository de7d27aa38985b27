"""Sensors and estimation: two chamber pressure sensors, a piston position sensor, and a velocity and
acceleration estimator for the piston, sampled at the control rate.

Each measurement is: true value + Gaussian noise (σ), quantised to the ADC step (round to nearest),
clipped to the sensor's range (its full scale). A pressure reading also carries its sensor's offset and
slow drift (per chamber, default 0): true + offset + drift·(t − t0) + noise, t0 the first sample's time. Noise comes from a seeded `numpy.random.Generator`
and is drawn in blocks, so a run with the same seed, batch size and call sequence repeats exactly.

Estimator: a steady-state Kalman filter on a constant-acceleration model driven by white jerk
(Bar-Shalom, Li & Kirubarajan 2001, §6.3.3, "Wiener process acceleration" model), state [x, ẋ, ẍ],
measurement the quantised position with variance σ² + q²/12. Its gain is solved once (discrete algebraic
Riccati equation), so each tick is one 3×3 matrix product over the batch. It is linear, so its lag is
exact from its transfer function: `SensorSuite.estimator_response(f)` gives gain and phase lag of the
velocity and acceleration estimates against the true derivatives (docs/control.md lists the numbers).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from orthosim.actuator import kernels as _k
from orthosim.control.types import Measurement

_ESTIMATORS = ("kalman",)


@dataclass(frozen=True)
class SensorConfig:
    """Sensor and estimator parameters (SI). Defaults and their sources: docs/control.md §Sensors.

    Pressure: Honeywell ASCX100AN, 0–100 psi absolute (0–6.895 bar), 0.25–4.25 V span, read by an
    NI 9205 (16 bit over ±10 V = 305 µV): one ADC step is 305 µV/(4.0 V/6.895e5 Pa) = 52.6 Pa.
    The noise σ = 300 Pa is an estimate (datasheet not available; the value the DESIGN prototype used).
    Position: Honeywell MLT linear sensor, estimated 0–5 V over the 50.8 mm stroke on the same ADC:
    step 3.1 µm; noise σ = 5 µm [est].
    """

    pressure_min_pa: float = 0.0
    pressure_max_pa: float = 6.895e5
    pressure_noise_pa: float = 300.0  # σ [est]
    pressure_quantum_pa: float = 52.6  # ADC step; 0 = no quantisation
    position_min_m: float = -0.0254
    position_max_m: float = 0.0254
    position_noise_m: float = 5.0e-6  # σ [est]
    position_quantum_m: float = 3.1e-6  # ADC step [est]; 0 = no quantisation
    pressure_offset_pa: tuple[float, float] = (0.0, 0.0)  # each chamber's sensor offset [a, b]
    pressure_drift_pa_s: tuple[float, float] = (0.0, 0.0)  # each sensor's drift rate from the first sample
    estimator: str = "kalman"
    estimator_jerk_psd: float = 1.0e5  # white-jerk spectral density of the Kalman model, m²/s⁵
    noise_block: int = 1024  # ticks of noise drawn at once

    def __post_init__(self) -> None:
        for name in ("pressure_min_pa", "pressure_max_pa", "pressure_noise_pa", "pressure_quantum_pa",
                     "position_min_m", "position_max_m", "position_noise_m", "position_quantum_m",
                     "estimator_jerk_psd"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
                    or not math.isfinite(value):
                raise ValueError(f"sensor option '{name}' = {value!r}: expected a finite number")
            object.__setattr__(self, name, float(value))
        for name in ("pressure_noise_pa", "pressure_quantum_pa", "position_noise_m", "position_quantum_m"):
            if getattr(self, name) < 0:
                raise ValueError(f"sensor option '{name}' = {getattr(self, name)!r}: expected a value >= 0")
        for name in ("pressure_offset_pa", "pressure_drift_pa_s"):
            value = getattr(self, name)
            if isinstance(value, str) or not hasattr(value, "__len__") or len(value) != 2 or not all(
                    isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
                    and math.isfinite(v) for v in value):
                raise ValueError(f"sensor option '{name}' = {value!r}: expected two finite numbers [a, b]")
            object.__setattr__(self, name, tuple(float(v) for v in value))
        span = self.pressure_max_pa - self.pressure_min_pa
        if max(abs(v) for v in self.pressure_offset_pa) > span:
            raise ValueError(f"sensor option 'pressure_offset_pa' = {list(self.pressure_offset_pa)!r}: expected "
                             f"offsets within the sensor's span (|offset| <= {span:g} Pa)")
        if max(abs(v) for v in self.pressure_drift_pa_s) > 1e4:
            raise ValueError(f"sensor option 'pressure_drift_pa_s' = {list(self.pressure_drift_pa_s)!r}: "
                             "expected drift rates within ±1e4 Pa/s")
        if not self.pressure_max_pa > self.pressure_min_pa:
            raise ValueError(f"sensor option 'pressure_max_pa' = {self.pressure_max_pa!r}: expected a value "
                             f"> pressure_min_pa ({self.pressure_min_pa!r})")
        if not self.position_max_m > self.position_min_m:
            raise ValueError(f"sensor option 'position_max_m' = {self.position_max_m!r}: expected a value "
                             f"> position_min_m ({self.position_min_m!r})")
        if self.estimator not in _ESTIMATORS:
            raise ValueError(f"sensor option 'estimator' = {self.estimator!r}: expected one of {_ESTIMATORS}")
        if not self.estimator_jerk_psd > 0:
            raise ValueError(f"sensor option 'estimator_jerk_psd' = {self.estimator_jerk_psd!r}: "
                             "expected a value > 0")
        if isinstance(self.noise_block, bool) or not isinstance(self.noise_block, int) or self.noise_block < 1:
            raise ValueError(f"sensor option 'noise_block' = {self.noise_block!r}: expected an integer >= 1")

    @classmethod
    def ideal(cls) -> "SensorConfig":
        """No noise, no quantisation (the estimator still runs)."""
        return cls(pressure_noise_pa=0.0, pressure_quantum_pa=0.0, position_noise_m=0.0,
                   position_quantum_m=0.0)


def kalman_gain(dt_s: float, jerk_psd: float, measurement_var: float):
    """(F, K): transition and steady-state Kalman gain of the white-jerk constant-acceleration model (fresh
    arrays; the Riccati solution is computed once per (dt, psd, variance))."""
    f, k = _kalman_gain(float(dt_s), float(jerk_psd), float(measurement_var))
    return np.array(f), np.array(k)


@functools.lru_cache(maxsize=16)
def _kalman_gain(dt_s: float, jerk_psd: float, measurement_var: float) -> tuple[tuple, tuple]:
    dt = dt_s
    f = np.array([[1.0, dt, dt * dt / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    q = jerk_psd * np.array([[dt**5 / 20, dt**4 / 8, dt**3 / 6],
                             [dt**4 / 8, dt**3 / 3, dt**2 / 2],
                             [dt**3 / 6, dt**2 / 2, dt]])
    h = np.array([[1.0, 0.0, 0.0]])
    r = np.array([[max(measurement_var, 1e-18)]])
    p_prior = scipy.linalg.solve_discrete_are(f.T, h.T, q, r)
    k = p_prior @ h.T / (h @ p_prior @ h.T + r)
    return tuple(map(tuple, f)), tuple(k[:, 0])


@_k.jitable
def pressure_bias(offset_pa, drift_pa_s, time_s, t0_s):
    """A pressure sensor's offset plus its drift since the first sample at t0_s (Pa); arrays or floats."""
    return offset_pa + drift_pa_s * (time_s - t0_s)


@_k.jit
def _adc(value, noise, quantum, lo, hi):
    """true + noise, rounded to the ADC step (half to even, as np.round) when quantum > 0, clipped to the
    sensor's range."""
    v = value + noise
    if quantum > 0:
        v = np.rint(v / quantum) * quantum
    return np.minimum(np.maximum(v, lo), hi)  # full scale of the sensor


@_k.jit_inline
def _measure_kernel(c, a, gain, p_true, x_true, noise_p, noise_x, first, state, p, x, v, acc):
    """One sample for B cylinders. c = (pressure quantum, min, max, position quantum, min, max); a (3, 3)
    and gain (3,): the estimator's row form x⁺ = x·a + y·gain; `state` (B, 3) updated in place (set to
    [x, 0, 0] when `first`)."""
    for b in range(p_true.shape[0]):
        for j in range(2):
            p[b, j] = _adc(p_true[b, j], noise_p[b, j], c[0], c[1], c[2])
        xb = _adc(x_true[b], noise_x[b], c[3], c[4], c[5])
        x[b] = xb
        if first:
            state[b, 0], state[b, 1], state[b, 2] = xb, 0.0, 0.0
        else:
            s0, s1, s2 = state[b, 0], state[b, 1], state[b, 2]
            for j in range(3):
                state[b, j] = (s0 * a[0, j] + s1 * a[1, j] + s2 * a[2, j]) + xb * gain[j]
        v[b] = state[b, 1]
        acc[b] = state[b, 2]


class SensorSuite:
    """Noisy, quantised sensors and the piston-rate estimator for a batch of B cylinders. Noise comes
    from numpy's generator in blocks; the rest of a sample is one compiled kernel over the batch."""

    def __init__(self, config: SensorConfig, dt_s: float, batch_size: int = 1, seed: int | None = 0):
        if not dt_s > 0:
            raise ValueError(f"dt_s = {dt_s!r}: expected a sample period > 0")
        self.config = c = config
        self.dt_s = dt_s
        self.batch_size = batch_size
        var = c.position_noise_m**2 + c.position_quantum_m**2 / 12
        self.transition, self.gain = kalman_gain(dt_s, c.estimator_jerk_psd, var)
        # row-vector form of predict + update: x⁺ = x·Fᵀ(I − h·Kᵀ) + y·Kᵀ
        h = np.array([1.0, 0.0, 0.0])
        self._a = np.ascontiguousarray(self.transition.T @ (np.eye(3) - np.outer(h, self.gain)))
        self._gain = np.ascontiguousarray(self.gain, dtype=float)
        self._adc = np.array([c.pressure_quantum_pa, c.pressure_min_pa, c.pressure_max_pa,
                              c.position_quantum_m, c.position_min_m, c.position_max_m])
        self._offset = np.array(c.pressure_offset_pa)
        self._drift = np.array(c.pressure_drift_pa_s)
        self._biased = bool(self._offset.any() or self._drift.any())
        self._rng = np.random.default_rng(seed)
        self._block_p = np.zeros((0, batch_size, 2))
        self._block_x = np.zeros((0, batch_size))
        self._i = 0
        self._state = None
        self._t0 = None

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._block_p = np.zeros((0, self.batch_size, 2))
        self._i = 0
        self._state = None
        self._t0 = None

    def pressure_bias(self, time_s: float) -> np.ndarray:
        """(2,) Pa: each pressure sensor's offset plus its drift since the first sample."""
        if self._t0 is None:
            self._t0 = time_s
        return pressure_bias(self._offset, self._drift, time_s, self._t0)

    def _draw_block(self) -> None:
        n, b, c = self.config.noise_block, self.batch_size, self.config
        self._block_p = self._rng.standard_normal((n, b, 2)) * c.pressure_noise_pa
        self._block_x = self._rng.standard_normal((n, b)) * c.position_noise_m
        self._i = 0

    def _noise(self):
        if self._i >= len(self._block_p):
            self._draw_block()
        i = self._i
        self._i += 1
        return self._block_p[i], self._block_x[i]

    def noise_table(self, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
        """The noise of the next `n_samples` samples, pressure (n, B, 2) and position (n, B) (σ applied), taken
        from the stream as that many `measure` calls take it (a compiled loop measures from this table)."""
        b = self.batch_size
        p, x = np.empty((n_samples, b, 2)), np.empty((n_samples, b))
        k = 0
        while k < n_samples:
            if self._i >= len(self._block_p):
                self._draw_block()
            m = min(n_samples - k, len(self._block_p) - self._i)
            p[k:k + m], x[k:k + m] = self._block_p[self._i:self._i + m], self._block_x[self._i:self._i + m]
            self._i += m
            k += m
        return p, x

    def kernel_arguments(self, time_s: float, n_samples: int) -> tuple[tuple, bool]:
        """(arguments, first) for a loop compiled around `_measure_kernel` that takes the next `n_samples`
        samples from `time_s` on, each as `measure` would: arguments = (ADC constants, estimator a and gain,
        pressure offsets (2,), drifts (2,), biased, t0 of the drift, pressure noise (n, B, 2), position noise
        (n, B), estimator state (B, 3), updated in place); `first`: the first of them starts the estimator.
        The suite's stream and drift clock advance as after those `measure` calls (sims/engine/bench_tick.py)."""
        first = self._state is None
        if first:
            self._state = np.zeros((self.batch_size, 3))
        if self._t0 is None:
            self._t0 = time_s
        noise_p, noise_x = self.noise_table(n_samples)
        return ((self._adc, self._a, self._gain, self._offset, self._drift, self._biased, float(self._t0),
                 noise_p, noise_x, self._state), first)

    def measure(self, time_s: float, pressure_pa, position_m) -> Measurement:
        """One sample: true absolute pressures (B, 2) and piston position (B,) → `Measurement`."""
        noise_p, noise_x = self._noise()
        b = self.batch_size
        p = np.empty((b, 2))
        x, v, acc = np.empty(b), np.empty(b), np.empty(b)
        first = self._state is None
        if first:
            self._state = np.zeros((b, 3))
        pressure_pa, position_m = _k.as_batches((pressure_pa, position_m), ((b, 2), (b,)),
                                                ("pressure_pa", "position_m"))
        if self._biased:
            pressure_pa = pressure_pa + self.pressure_bias(time_s)
        _measure_kernel(self._adc, self._a, self._gain, pressure_pa, position_m, noise_p, noise_x, first,
                        self._state, p, x, v, acc)
        return Measurement(time_s, p, x, v, acc)

    def estimator_response(self, frequency_hz):
        """Exact steady-state response of the estimator to a sinusoidal position at `frequency_hz`:
        (velocity gain, velocity lag in degrees, acceleration gain, acceleration lag in degrees), each
        against the true derivative (lag > 0 = estimate behind)."""
        f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
        w = 2 * np.pi * f
        a_col = self._a.T  # column form x⁺ = A x + K y
        out = []
        for wi in w:
            zinv = np.exp(-1j * wi * self.dt_s)
            tf = np.linalg.solve(np.eye(3) - a_col * zinv, self.gain.astype(complex))
            hv, ha = tf[1] / (1j * wi), tf[2] / (-(wi**2))
            out.append((abs(hv), -np.degrees(np.angle(hv)), abs(ha), -np.degrees(np.angle(ha))))
        return np.array(out).T if len(out) > 1 else np.array(out[0])
