"""Tremor estimators that run inside the loop on a measured motion signal (no access to the tremor torque).

    est = make_estimator("wflc", dt_s=5e-4, batch_size=B)
    e = est.update(wrist_angle_rad)        # (B,) each tick → e.tremor, e.frequency_hz, e.amplitude

The input is sampled at the control rate (1/dt_s, 2 kHz in the loop), e.g. the wrist angle reconstructed
from the piston position; it contains voluntary motion below 2 Hz. Every estimator shares one front end:

1. **Decimation** by `decimation` (default 4: the adaptive part runs at 500 Hz): the mean of the last
   `decimation` input samples, attributed to the newest one (a boxcar, which also averages sensor noise).
2. **Band-limiting**: a Butterworth high-pass (`highpass_hz`, `highpass_order`) removes the voluntary
   motion and the posture offset, a Butterworth low-pass (`lowpass_hz`, `lowpass_order`) the noise;
   both run as one state-space cascade of second-order sections (scipy.signal.butter design, exactly the
   SOS recursions, one compiled loop over the batch). The filter state starts at the steady state of the first
   sample, so a posture offset gives no transient.
3. The **tracker** (below) models the band-limited signal y as a sum of sinusoids. Because the front end
   G(f) (boxcar × filters) is known exactly, every sinusoid is mapped back to the input by 1/G(f): the
   reported `tremor` is the tremor component of the *input* (same unit, phase-compensated, no filter lag
   in steady state), and `amplitude` is the input's tremor amplitude. Between decimated updates the model
   is evaluated ahead on the tick grid (each sinusoid rotated by its frequency), so `tremor` is a fresh
   value on every tick, not a zero-order hold.

Trackers (sources in each class):
* ``"bandpass"`` — `BandpassEstimator`: frequency from upward zero crossings (with hysteresis), amplitude
  √2·RMS over an exponential window, phase from a quadrature (central-difference) estimate at the
  measured frequency.
* ``"wflc"`` — `WFLCEstimator`: weighted-frequency Fourier linear combiner (Riviere, Rader & Thakor 1998).
* ``"bmflc"`` — `BMFLCEstimator`: band-limited multiple Fourier linear combiner (Veluvolu et al. 2007).

Lock-on time, accuracy, lag and cost are measured by `benchmarks/tremor_estimators.py`; docs/tremor.md
("Estimators") has the equations and the table. Each estimator needs a warm-up (its lock-on time, about
1–2 s) before its outputs mean anything; before the first decimated update every output is 0.

The arrays in a returned `TremorEstimate` are never modified afterwards by the estimator (safe to keep).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import scipy.signal

from orthosim.actuator import kernels as _k
from orthosim.control.options import check_option_fields

KINDS = ("bandpass", "wflc", "bmflc")
_CANDIDATE_STEP_HZ = 0.25  # WFLC loss-of-lock check: candidate frequencies across the band


@dataclass
class TremorEstimate:
    """One tick's estimate, each (B,)."""

    tremor: np.ndarray  # estimated tremor component of the input (input unit), for cancellation
    frequency_hz: np.ndarray  # estimated tremor (fundamental) frequency
    amplitude: np.ndarray  # estimated amplitude of the fundamental at the input (input unit)


def _check_front(prefix, opts):
    check_option_fields(prefix, opts, positive=("highpass_hz", "lowpass_hz"),
                        integers=(("decimation", 1, 32), ("highpass_order", 1, 8), ("lowpass_order", 0, 8)))
    if not opts.lowpass_hz > opts.highpass_hz:
        raise ValueError(f"{prefix} option 'lowpass_hz' = {opts.lowpass_hz!r}: expected a value > "
                         f"highpass_hz ({opts.highpass_hz!r})")


def _check_band(prefix, opts):
    check_option_fields(prefix, opts, positive=("min_frequency_hz", "max_frequency_hz"))
    if not opts.max_frequency_hz > opts.min_frequency_hz:
        raise ValueError(f"{prefix} option 'max_frequency_hz' = {opts.max_frequency_hz!r}: expected a "
                         f"value > min_frequency_hz ({opts.min_frequency_hz!r})")


@dataclass(frozen=True)
class BandpassOptions:
    """Band-pass estimator. Band 3–12 Hz: the design band of docs/parameters.md."""

    decimation: int = 4
    highpass_hz: float = 3.0
    highpass_order: int = 4  # 0.5 Hz voluntary motion attenuated (0.5/3)^4 ≈ 8e-4
    lowpass_hz: float = 12.0
    lowpass_order: int = 2
    min_frequency_hz: float = 3.0  # frequency estimate clipped to this band
    max_frequency_hz: float = 12.0
    initial_frequency_hz: float = 7.0
    rms_window_s: float = 0.3  # time constant of the exponential RMS window
    crossing_periods: int = 3  # frequency = mean of the last N periods between upward zero crossings
    hysteresis: float = 0.2  # re-arm a crossing only after y < −hysteresis·amplitude (fraction)

    def __post_init__(self) -> None:
        _check_front("bandpass", self)
        _check_band("bandpass", self)
        check_option_fields("bandpass", self, positive=("initial_frequency_hz", "rms_window_s"),
                            nonnegative=("hysteresis",), integers=(("crossing_periods", 1, 50),))


@dataclass(frozen=True)
class WFLCOptions:
    """WFLC (Riviere, Rader & Thakor 1998). Step sizes are per internal sample (1/(dt_s·decimation))."""

    decimation: int = 4
    highpass_hz: float = 2.5
    highpass_order: int = 4
    lowpass_hz: float = 14.0
    lowpass_order: int = 2
    harmonics: int = 1  # M
    mu0: float = 2e-4  # frequency step, normalised by the band-limited signal power (see class docs)
    mu1: float = 0.04  # Fourier-weight step
    mub: float = 0.0  # bias-weight step (the high-pass already removes the offset)
    min_frequency_hz: float = 3.0  # ω0 clipped to this band
    max_frequency_hz: float = 12.0
    initial_frequency_hz: float = 7.0
    power_window_s: float = 0.5  # time constant of the power estimate that normalises µ0
    # Loss of lock (see class docs): ω0 within `relock_edge_hz` of a band edge for `relock_hold_s` → a
    # band-energy check over the last `relock_window_s` of y; if its strongest frequency is at least
    # `relock_min_jump_hz` from ω0, ω0 restarts there with the weights cleared. relock_hold_s = 0: off.
    relock_edge_hz: float = 0.75
    relock_hold_s: float = 0.25
    relock_window_s: float = 1.0
    relock_min_jump_hz: float = 1.0
    relock_freeze_s: float = 1.0  # after a re-initialisation ω0 is held there this long (weights adapt)

    def __post_init__(self) -> None:
        _check_front("wflc", self)
        _check_band("wflc", self)
        check_option_fields("wflc", self,
                            positive=("initial_frequency_hz", "power_window_s", "mu1", "relock_window_s",
                                      "relock_min_jump_hz"),
                            nonnegative=("mu0", "mub", "relock_edge_hz", "relock_hold_s", "relock_freeze_s"),
                            integers=(("harmonics", 1, 5),))


@dataclass(frozen=True)
class BMFLCOptions:
    """BMFLC (Veluvolu et al. 2007; Veluvolu & Ang 2011). Step size per internal sample."""

    decimation: int = 4
    highpass_hz: float = 2.5
    highpass_order: int = 4
    lowpass_hz: float = 14.0
    lowpass_order: int = 2
    min_frequency_hz: float = 3.0  # the band of fixed frequencies f_k = min, min + Δf, …, max
    max_frequency_hz: float = 12.0
    spacing_hz: float = 0.1  # Δf (Veluvolu & Ang 2011 use 0.1 Hz)
    mu: float = 0.01  # LMS step for every weight
    frequency_window_hz: float = 1.0  # frequency from the bins within ± this of the strongest
    amplitude_smoothing_s: float = 0.25  # time constant of an exponential average of the envelope

    def __post_init__(self) -> None:
        _check_front("bmflc", self)
        _check_band("bmflc", self)
        check_option_fields("bmflc", self, positive=("spacing_hz", "mu", "frequency_window_hz"),
                            nonnegative=("amplitude_smoothing_s",))


# ----------------------------------------------------------------------------------------------------
# Front end


def _state_space(sos: np.ndarray):
    """(A, Bv, C, D) of a cascade of transposed direct-form-II sections, composed without expanding the
    polynomial (the same arithmetic as the cascade)."""
    a = np.zeros((0, 0))
    bv = np.zeros(0)
    c = np.zeros(0)
    d = 1.0
    for b0, b1, b2, _, a1, a2 in sos:
        ai = np.array([[-a1, 1.0], [-a2, 0.0]])
        bi = np.array([b1 - a1 * b0, b2 - a2 * b0])
        ci = np.array([1.0, 0.0])
        n = len(bv)
        a_new = np.zeros((n + 2, n + 2))
        a_new[:n, :n] = a
        a_new[n:, :n] = np.outer(bi, c)
        a_new[n:, n:] = ai
        bv = np.r_[bv, bi * d]
        c = np.r_[b0 * c, ci]
        d = b0 * d
        a = a_new
    return a, bv, c, d


class _FrontEnd:
    """Decimating boxcar + Butterworth high-pass/low-pass cascade, and its exact frequency response.
    `input_response(f)` (complex, optional): the response of whatever made the input signal from the
    quantity to be estimated (e.g. the torque observer's low-pass); the 1/G table then includes it."""

    def __init__(self, opts, dt_s: float, input_response=None):
        self.dec = opts.decimation
        self.inv_dec = 1.0 / opts.decimation
        self.dt_tick = dt_s
        self.dt = dt_s * opts.decimation  # internal sample period
        fs = 1.0 / self.dt
        if not opts.lowpass_hz < 0.45 * fs:
            raise ValueError(f"option 'lowpass_hz' = {opts.lowpass_hz!r}: expected a value below 0.45× the "
                             f"internal sample rate {fs:g} Hz (1/(dt_s·decimation))")
        sos = [scipy.signal.butter(opts.highpass_order, opts.highpass_hz, "highpass", fs=fs, output="sos")]
        if opts.lowpass_order:
            sos.append(scipy.signal.butter(opts.lowpass_order, opts.lowpass_hz, "lowpass", fs=fs, output="sos"))
        self.sos = np.vstack(sos)
        a, bv, c, d = _state_space(self.sos)
        self.a_t = np.ascontiguousarray(a.T)
        self.bv, self.c, self.d = bv, c, d
        self.n = len(bv)
        # (I − A)⁻¹·B: state at rest under a constant input of 1
        self.rest = np.linalg.solve(np.eye(self.n) - a, bv)
        # response table 0 … 40 Hz, step 0.0025 Hz (nearest-neighbour look-up of 1/G)
        self.table_df = 0.0025
        self.inv_df = 1.0 / self.table_df
        f = np.arange(0.0, 40.0 + self.table_df, self.table_df)
        f = np.maximum(f, 1e-3)
        g = self.response(f) if input_response is None else self.response(f) * input_response(f)
        self.inverse_gain = 1.0 / g

    def response(self, f_hz):
        """G(f): complex gain from the input (at the newest tick of a window) to the band-limited signal."""
        f = np.asarray(f_hz, dtype=float)
        _, h = scipy.signal.sosfreqz(self.sos, worN=f, fs=1.0 / self.dt)
        w = 2 * np.pi * f * self.dt_tick
        box = np.exp(-1j * w[..., None] * np.arange(self.dec)).mean(axis=-1)
        return h * box

    def inverse(self, f_hz: np.ndarray) -> np.ndarray:
        """1/G(f), table look-up (any shape; `_gain_index`)."""
        f = np.asarray(f_hz, dtype=float)
        i = np.empty(f.shape, dtype=np.intp)
        _gain_indices(np.ravel(f), self.inv_df, len(self.inverse_gain) - 1, i.reshape(-1))
        return self.inverse_gain[i]

    def reset(self, batch_size: int) -> None:
        self.acc = np.zeros(batch_size)
        self.count = 0
        self.x = np.zeros((batch_size, self.n))  # the cascade's state, at rest on the first window's mean
        self.started = False
        self._scratch = np.empty(self.n)
        self._shape = (batch_size,)

    def push(self, u) -> np.ndarray | None:
        """Add one tick (B,); returns the band-limited internal sample (a fresh (B,) array) when a window
        completes, else None."""
        u = _k.as_batch(u, self._shape, "signal")
        self.count += 1
        if self.count < self.dec:
            np.add(self.acc, u, out=self.acc)
            return None
        self.count = 0
        y = np.empty(self._shape)
        _front_sample(u, self.acc, self.inv_dec, self.started, self.x, self.rest, self.c, self.d, self.a_t,
                      self.bv, self._scratch, y)
        self.started = True
        return y


@_k.jit
def _gain_index(f_hz, inv_df, last):
    """Nearest-neighbour index of f_hz in the 1/G table of step 1/inv_df from 0 Hz; `last` (the table's
    end, 40 Hz) above it and for NaN."""
    q = f_hz * inv_df + 0.5
    return int(q) if q < last else last


@_k.jit
def _gain_indices(f_hz, inv_df, last, out):
    for i in range(f_hz.shape[0]):
        out[i] = _gain_index(f_hz[i], inv_df, last)


@_k.jit
def _row_sum_of_products(x, b, c):
    """Σ_j x[b, j]·c[j] in the order numpy's `(x * c).sum(axis=1)` sums a row: in order below 8 terms, else
    pairwise (eight running sums, combined as a tree, then the rest in order; up to 128 terms, the cascade
    has at most 16 states)."""
    n = c.shape[0]
    if n < 8:
        s = 0.0
        for j in range(n):
            s += x[b, j] * c[j]
        return s
    r0, r1, r2, r3 = x[b, 0] * c[0], x[b, 1] * c[1], x[b, 2] * c[2], x[b, 3] * c[3]
    r4, r5, r6, r7 = x[b, 4] * c[4], x[b, 5] * c[5], x[b, 6] * c[6], x[b, 7] * c[7]
    j = 8
    while j < n - n % 8:
        r0 += x[b, j] * c[j]
        r1 += x[b, j + 1] * c[j + 1]
        r2 += x[b, j + 2] * c[j + 2]
        r3 += x[b, j + 3] * c[j + 3]
        r4 += x[b, j + 4] * c[j + 4]
        r5 += x[b, j + 5] * c[j + 5]
        r6 += x[b, j + 6] * c[j + 6]
        r7 += x[b, j + 7] * c[j + 7]
        j += 8
    s = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while j < n:
        s += x[b, j] * c[j]
        j += 1
    return 0.0 + s


@_k.jit
def _front_sample(u, acc, inv_dec, started, x, rest, c, d, a_t, bv, scratch, y):
    """The tick that completes a window: its mean (acc + u)/dec through the cascade, state x (B, n) in
    place (set to the rest state of the mean first unless `started`), y = c·x + d·mean; acc cleared.
    Explicit sums in one fixed order, so that member b computes the same bits in a batch of any size as
    alone (sims/engine/batch.py); they are numpy's (its row sum and `_row_dot`'s), so the results are those of
    the array expressions y = (x·c).sum(axis=1) + d·mean, x ← `_row_dot`(x, Aᵀ) + mean·Bv bit for bit."""
    n = x.shape[1]
    for b in range(u.shape[0]):
        mean = (acc[b] + u[b]) * inv_dec
        acc[b] = 0.0
        if not started:
            for j in range(n):
                x[b, j] = mean * rest[j]
        y[b] = _row_sum_of_products(x, b, c) + d * mean
        for i in range(n):  # x ← A·x + Bv·mean, as the row product x·Aᵀ
            s = x[b, 0] * a_t[0, i]
            for j in range(1, n):
                s = s + x[b, j] * a_t[j, i]
            scratch[i] = s + mean * bv[i]
        for i in range(n):
            x[b, i] = scratch[i]


def _row_dot(x: np.ndarray, m: np.ndarray) -> np.ndarray:
    """x (B, n) times m (n,) or (n, k), each row summed in the same order whatever B is (a batch member
    gives the bits it gives alone; `@` goes through BLAS, whose kernels depend on the shape)."""
    if m.ndim == 1:
        return (x * m).sum(axis=1)
    out = x[:, 0, None] * m[0]
    for j in range(1, m.shape[0]):
        out = out + x[:, j, None] * m[j]
    return out


class _Base:
    options_type: type = None
    kind = ""

    def __init__(self, dt_s: float, batch_size: int = 1, options=None, input_response=None):
        if isinstance(dt_s, bool) or not isinstance(dt_s, (int, float)) or not dt_s > 0:
            raise ValueError(f"dt_s = {dt_s!r}: expected a sample period > 0")
        self.options = options if options is not None else self.options_type()
        if not isinstance(self.options, self.options_type):
            raise ValueError(f"options: expected {self.options_type.__name__}, got {type(self.options).__name__}")
        self.dt_s = float(dt_s)
        self.front = _FrontEnd(self.options, self.dt_s, input_response)
        self.dec = self.front.dec
        # tick offsets 0 … dec−1 after an internal update, in seconds
        self.ahead_s = np.arange(self.dec) * self.dt_s
        self.reset(batch_size)

    def reset(self, batch_size: int) -> None:
        if isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer)) or batch_size < 1:
            raise ValueError(f"batch_size = {batch_size!r}: expected an integer >= 1")
        self.batch_size = int(batch_size)
        self.front.reset(self.batch_size)
        zero = np.zeros(self.batch_size)
        self._table = np.zeros((self.dec, self.batch_size))  # tremor on the next ticks
        self._i = 0
        self._freq = zero
        self._amp = zero
        self._reset_tracker()

    def update(self, signal) -> TremorEstimate:
        """One tick of the measured signal (B,) → the estimate at this tick."""
        y = self.front.push(signal)
        if y is not None:
            self._table = self._track(y)  # (dec, B): tremor at this tick and the next dec − 1
            self._i = 0
        i = self._i
        self._i = i + 1 if i + 1 < self.dec else i
        return TremorEstimate(self._table[i], self._freq, self._amp)

    def _reset_tracker(self) -> None:
        raise NotImplementedError

    def _track(self, y: np.ndarray) -> np.ndarray:
        raise NotImplementedError


# ----------------------------------------------------------------------------------------------------
# Band-pass


class BandpassEstimator(_Base):
    """Band-pass estimator: the front end with a 3–12 Hz band (a fixed linear filter), then

    * frequency: periods between upward zero crossings of y (linear interpolation between samples for the
      crossing instant; a crossing counts only after y fell below −`hysteresis`·amplitude, so noise near
      zero does not double-count), the mean of the last `crossing_periods`, clipped to the band;
    * amplitude: √(2·⟨y²⟩) with ⟨·⟩ an exponential window of time constant `rms_window_s`, divided by
      |G(f̂)| to refer it to the input;
    * tremor: the analytic signal at the measured frequency from a central-difference quadrature,
      q = (y[n] − y[n−2]) / (2 sin ω̂T) (exact for a sinusoid at ω̂), z = y[n−1] + j·(−q), rotated one
      sample ahead, mapped to the input by 1/G(f̂) and evaluated on the ticks ahead.

    Classic envelope/zero-crossing analysis of band-passed tremor (e.g. Elble & McNames 2016, "Using
    portable transducers to measure tremor severity", Tremor Other Hyperkinet Mov 6:375).
    """

    options_type = BandpassOptions
    kind = "bandpass"

    def _reset_tracker(self) -> None:
        b, o = self.batch_size, self.options
        self.y1 = np.zeros(b)
        self.y2 = np.zeros(b)
        self.ms = np.zeros(b)
        self.armed = np.zeros(b, dtype=bool)
        self.last_cross = np.full(b, np.nan)
        self.periods = np.full((o.crossing_periods, b), 1.0 / o.initial_frequency_hz)
        self.n = 0
        self.alpha = 1.0 - math.exp(-self.front.dt / o.rms_window_s)
        self._f = np.full(b, o.initial_frequency_hz)

    def _track(self, y):
        o, dt = self.options, self.front.dt
        self.n += 1
        self.ms = self.ms + self.alpha * (y * y - self.ms)
        amp_y = np.sqrt(2.0 * self.ms)
        # zero crossings (upward, armed by a dip below −hysteresis·amplitude)
        self.armed = self.armed | (y < -o.hysteresis * amp_y)
        cross = self.armed & (self.y1 < 0) & (y >= 0)
        if cross.any():
            frac = self.y1 / np.where(cross, self.y1 - y, 1.0)  # fraction of a sample after n−1
            t_cross = (self.n - 1 + frac) * dt
            period = t_cross - self.last_cross
            ok = cross & np.isfinite(period)
            if ok.any():
                p = np.clip(period, 1.0 / o.max_frequency_hz, 1.0 / o.min_frequency_hz)
                rolled = np.roll(self.periods, 1, axis=0)
                rolled[0] = p
                self.periods = np.where(ok, rolled, self.periods)
                self._f = 1.0 / self.periods.mean(axis=0)
            self.last_cross = np.where(cross, t_cross, self.last_cross)
            self.armed = self.armed & ~cross
        f = self._f
        w = 2 * np.pi * f
        wt = w * dt
        q = (y - self.y2) / (2.0 * np.sin(wt))
        z = (self.y1 - 1j * q) * np.exp(1j * wt) * self.front.inverse(f)  # analytic signal at the input, now
        self.y2, self.y1 = self.y1, y
        self._freq = f
        self._amp = amp_y * np.abs(self.front.inverse(f))
        return (z * np.exp(1j * np.outer(self.ahead_s, w))).real


# ----------------------------------------------------------------------------------------------------
# WFLC


class WFLCEstimator(_Base):
    """Weighted-frequency Fourier linear combiner (Riviere, Rader & Thakor, "Adaptive canceling of
    physiological tremor for improved precision in microsurgery", IEEE TBME 45(7):839–846, 1998; built on
    the FLC of Vaz & Thakor, IEEE TBME 1994). On the band-limited internal signal y:

        x_r = sin(r Σ ω0),  x_{M+r} = cos(r Σ ω0),  r = 1 … M
        ε = y − wᵀx − w_b
        ω0 ← ω0 + 2 µ0' ε Σ_r r (w_r x_{M+r} − w_{M+r} x_r)
        w ← w + 2 µ1 ε x,   w_b ← w_b + 2 µb ε

    One change from the paper: µ0' = µ0 / (P + P_floor), with P an exponential average (time constant
    `power_window_s`) of y², so that one µ0 works from mild to severe tremor (the ω0 gradient scales with
    the square of the amplitude; Riviere's µ0 is in the signal's absolute units). ω0 is clipped to the band.
    frequency = ω0/(2π T), amplitude = |w_1 + j w_{M+1}|·|1/G(f)|; tremor = Σ_r of the harmonics, each
    mapped to the input by 1/G(r f) and evaluated on the ticks ahead.
    """

    options_type = WFLCOptions
    kind = "wflc"

    def _reset_tracker(self) -> None:
        b, o = self.batch_size, self.options
        m = o.harmonics
        self.r = np.arange(1, m + 1, dtype=float)
        self.phi = np.zeros(b)
        self.w0 = np.full(b, 2 * np.pi * o.initial_frequency_hz * self.front.dt)
        self.ws = np.zeros((b, m))
        self.wc = np.zeros((b, m))
        self.wb = np.zeros(b)
        self.p = np.zeros(b)
        self.alpha = 1.0 - math.exp(-self.front.dt / o.power_window_s)
        self.w_lo = 2 * np.pi * o.min_frequency_hz * self.front.dt
        self.w_hi = 2 * np.pi * o.max_frequency_hz * self.front.dt
        self.p_floor = 1e-12
        # loss-of-lock detector: consecutive internal samples with ω0 near a band edge, and a ring buffer
        # of y for the band-energy check (Hann window, candidates every 0.25 Hz across the band)
        dt = self.front.dt
        self.edge_lo = 2 * np.pi * (o.min_frequency_hz + o.relock_edge_hz) * dt
        self.edge_hi = 2 * np.pi * (o.max_frequency_hz - o.relock_edge_hz) * dt
        self.hold_n = max(1, int(round(o.relock_hold_s / dt))) if o.relock_hold_s > 0 else 0
        self.edge_n = np.zeros(b, dtype=np.int64)
        nbuf = max(8, int(round(o.relock_window_s / dt)))
        self.buf = np.zeros((nbuf, b))  # tick-major: one internal sample of every member is one row
        self.n = 0
        self.f_cand = np.arange(o.min_frequency_hz, o.max_frequency_hz + 1e-9, _CANDIDATE_STEP_HZ)
        arg = 2 * np.pi * np.outer(np.arange(nbuf) * dt, self.f_cand)  # (nbuf, K), oldest sample first
        hann = 0.5 - 0.5 * np.cos(2 * np.pi * (np.arange(nbuf) + 0.5) / nbuf)
        self.dft_c = hann[:, None] * np.cos(arg)
        self.dft_s = hann[:, None] * np.sin(arg)
        self.relocks = np.zeros(b, dtype=np.int64)  # number of re-initialisations (diagnostic)
        self.freeze_n = np.zeros(b, dtype=np.int64)  # internal samples left with ω0 held
        self.freeze_len = int(round(o.relock_freeze_s / dt))
        self._consts = np.array([2 * o.mu0, 2 * o.mu1, 2 * o.mub, self.alpha, self.p_floor, self.w_lo, self.w_hi,
                                 self.edge_lo, self.edge_hi, o.relock_min_jump_hz, 1.0 / (2 * np.pi * dt), dt,
                                 self.front.inv_df, _CANDIDATE_STEP_HZ])

    def _track(self, y):
        out = np.empty((self.dec + 2, self.batch_size))
        _wflc_track(self._consts, self.hold_n, self.freeze_len, self.n, self.r, y, self.phi, self.w0, self.ws,
                    self.wc, self.wb, self.p, self.edge_n, self.freeze_n, self.relocks, self.buf, self.dft_c,
                    self.dft_s, self.f_cand, self.front.inverse_gain, self.ahead_s, out)
        if self.hold_n:
            self.n += 1
        self._freq, self._amp = out[self.dec], out[self.dec + 1]
        return out[:self.dec]


@_k.jit
def _log_power(pc, ps, i):
    return math.log(np.maximum(pc[i] * pc[i] + ps[i] * ps[i], 1e-300))


@_k.jit
def _wflc_track(k, hold_n, freeze_len, n, r, y, phi, w0, ws, wc, wb, p, edge_n, freeze_n, relocks, buf, dft_c,
                dft_s, f_cand, inverse_gain, ahead_s, out):
    """One internal sample y (B,) of the WFLC (the class docstring's update, then the loss-of-lock check),
    member by member; the state arrays are updated in place. k = `WFLCEstimator._consts`; n: internal
    samples so far (the ring buffer `buf` (nbuf, B) gets row n mod nbuf when hold_n > 0). Writes out
    (dec + 2, B): the tremor on this tick and the dec − 1 ahead, the frequency, the amplitude. Real
    arithmetic throughout (the complex products written out, |c| = hypot): member b's bits depend neither on
    B nor on numpy's SIMD kernels (whose complex product fuses a multiply-add: last-bit differences)."""
    mu0_2, mu1_2, mub_2, alpha, p_floor, w_lo, w_hi = k[0], k[1], k[2], k[3], k[4], k[5], k[6]
    edge_lo, edge_hi, min_jump, f_per_w, dt, inv_df, cand_step = k[7], k[8], k[9], k[10], k[11], k[12], k[13]
    two_pi = 2 * np.pi
    m_count, dec, nbuf, n_cand = r.shape[0], ahead_s.shape[0], buf.shape[0], f_cand.shape[0]
    last = inverse_gain.shape[0] - 1
    sn, cs = np.empty(m_count), np.empty(m_count)
    cr_re, cr_im = np.empty(m_count), np.empty(m_count)
    pc, ps = np.empty(n_cand), np.empty(n_cand)
    for b in range(y.shape[0]):
        yb = y[b]
        if hold_n:
            buf[n % nbuf, b] = yb
        fit = 0.0
        grad = 0.0
        for m in range(m_count):
            sn[m] = math.sin(phi[b] * r[m])
            cs[m] = math.cos(phi[b] * r[m])
            fit += ws[b, m] * sn[m] + wc[b, m] * cs[m]
            grad += r[m] * (ws[b, m] * cs[m] - wc[b, m] * sn[m])
        e = yb - fit - wb[b]  # ε = y − wᵀx − w_b
        p[b] = p[b] + alpha * (yb * yb - p[b])
        w0_new = np.minimum(np.maximum(w0[b] + mu0_2 * e * grad / (p[b] + p_floor), w_lo), w_hi)
        if hold_n and freeze_n[b] > 0:
            freeze_n[b] -= 1  # ω0 held after a re-initialisation
        else:
            w0[b] = w0_new
        gain = mu1_2 * e
        for m in range(m_count):
            ws[b, m] = ws[b, m] + gain * sn[m]
            wc[b, m] = wc[b, m] + gain * cs[m]
        if mub_2 != 0.0:
            wb[b] = wb[b] + mub_2 * e
        if hold_n:
            # loss of lock: ω0 near a band edge for hold_n samples → the strongest band of the last nbuf
            # samples of y (Hann-windowed DFT at the candidates, parabolic interpolation of log power)
            near = (w0[b] <= edge_lo or w0[b] >= edge_hi) and freeze_n[b] == 0
            edge_n[b] = edge_n[b] + 1 if near else 0
            if n + 1 >= nbuf and edge_n[b] >= hold_n:
                edge_n[b] = 0
                for j in range(nbuf):  # oldest sample first; each candidate's sum in sample order
                    v = buf[(j + n + 1) % nbuf, b]
                    for i in range(n_cand):
                        if j == 0:
                            pc[i] = v * dft_c[0, i]
                            ps[i] = v * dft_s[0, i]
                        else:
                            pc[i] = pc[i] + v * dft_c[j, i]
                            ps[i] = ps[i] + v * dft_s[j, i]
                best = 0
                top = pc[0] * pc[0] + ps[0] * ps[0]
                for i in range(1, n_cand):  # argmax (the first NaN wins)
                    if np.isnan(top):
                        break
                    power = pc[i] * pc[i] + ps[i] * ps[i]
                    if not power <= top:
                        best, top = i, power
                best = min(max(best, 1), n_cand - 2)
                lp0 = _log_power(pc, ps, best - 1)
                lp1 = _log_power(pc, ps, best)
                lp2 = _log_power(pc, ps, best + 1)
                den = lp0 - 2 * lp1 + lp2
                off = 0.5 * (lp0 - lp2) / den if den < 0 else 0.0
                f_peak = f_cand[best] + cand_step * np.minimum(np.maximum(off, -0.5), 0.5)
                if np.abs(f_peak - w0[b] * f_per_w) >= min_jump:
                    w0[b] = two_pi * f_peak * dt
                    for m in range(m_count):
                        ws[b, m] = 0.0
                        wc[b, m] = 0.0
                    wb[b] = 0.0
                    relocks[b] += 1
                    freeze_n[b] = freeze_len
        f = w0[b] * f_per_w
        # complex amplitudes c_r = (w_c − j w_s)·(1/G(r f)) (Re(c e^{jθ}) = w_c cos θ + w_s sin θ at the
        # band-limited signal), referred to the input
        for m in range(m_count):
            g = inverse_gain[_gain_index(f * r[m], inv_df, last)]
            cr_re[m] = wc[b, m] * g.real + ws[b, m] * g.imag
            cr_im[m] = wc[b, m] * g.imag - ws[b, m] * g.real
        out[dec, b] = f
        out[dec + 1, b] = math.hypot(cr_re[0], cr_im[0])
        w_tick = two_pi * f
        for i in range(dec):  # phase on the ticks ahead: r(φ + ω·τ_i)
            tremor = 0.0
            for m in range(m_count):
                theta = (phi[b] + w_tick * ahead_s[i]) * r[m]
                tremor += cr_re[m] * math.cos(theta) - cr_im[m] * math.sin(theta)
            out[i, b] = tremor
        phi[b] = (phi[b] + w0[b]) % two_pi


# ----------------------------------------------------------------------------------------------------
# BMFLC


class BMFLCEstimator(_Base):
    """Band-limited multiple Fourier linear combiner (Veluvolu, Tan, Latt, Shee & Ang, "Bandlimited
    multiple Fourier linear combiner for real-time tremor compensation", IEEE EMBS 2007; Veluvolu & Ang,
    "Estimation of physiological tremor from accelerometers for real-time applications", Sensors
    11:3020–3036, 2011). A fixed band of frequencies f_k = f_min, f_min + Δf, …, f_max with LMS weights:

        ŷ = Σ_k a_k sin ω_k t + b_k cos ω_k t,   ε = y − ŷ,   a_k ← a_k + 2µ ε sin ω_k t,  b_k ← … cos

    (implemented with complex weights w_k = b_k − j a_k and phasors e^{jω_k t} rotated by a fixed step,
    shared by the batch). Frequency: the |w_k|²-weighted mean of f_k over the bins within
    ±`frequency_window_hz` of the strongest bin (Veluvolu & Ang weight the whole band; the window keeps the
    2nd harmonic from biasing the fundamental). Amplitude: an exponential average (time constant
    `amplitude_smoothing_s`; the raw envelope ripples with the harmonic and the voluntary residue) of the
    envelope of
    the bins below 1.5 f̂ (the fundamental's region) at the input, |Σ w_k e^{jω_k t}|·|1/G(f̂)|. Tremor:
    Re of the fundamental bins' sum times 1/G(f̂) plus the other bins' sum times 1/G(2 f̂), on the ticks
    ahead (one gain per group: per-bin gains would break the cancellation between neighbouring bins).
    """

    options_type = BMFLCOptions
    kind = "bmflc"

    def _reset_tracker(self) -> None:
        o = self.options
        n = int(math.floor((o.max_frequency_hz - o.min_frequency_hz) / o.spacing_hz + 1e-9)) + 1
        self.f_k = o.min_frequency_hz + o.spacing_hz * np.arange(n)
        w = 2 * np.pi * self.f_k
        self.step = np.exp(1j * w * self.front.dt)
        self.z = np.ones(n, dtype=complex)
        self._harm = np.array([1.0, 2.0])
        self.ahead = np.exp(1j * np.outer(self.ahead_s, w))  # (dec, K)
        self.w = np.zeros((self.batch_size, n), dtype=complex)
        self.count = 0
        tau = o.amplitude_smoothing_s
        self.alpha = 1.0 - math.exp(-self.front.dt / tau) if tau > 0 else 1.0

    def _track(self, y):
        o = self.options
        z = self.z
        e = y - _row_dot(self.w, z).real
        self.w = self.w + (2 * o.mu) * e[:, None] * z.conj()
        p = self.w.real**2 + self.w.imag**2
        peak = self.f_k[np.argmax(p, axis=1)]
        near = np.abs(self.f_k - peak[:, None]) <= o.frequency_window_hz
        pw = np.where(near, p, 0.0)
        self._freq = _row_dot(pw, self.f_k) / np.maximum(pw.sum(axis=1), 1e-300)
        # analytic reconstruction of the fundamental's bins (below 1.5 f̂) and of the rest (harmonic), each
        # referred to the input with one gain, 1/G(f̂) and 1/G(2 f̂): per-bin gains would break the
        # cancellation between neighbouring bins' (nearly collinear) weights
        fundamental = self.f_k < 1.5 * self._freq[:, None]
        w_f = np.where(fundamental, self.w, 0.0)
        g = self.front.inverse(self._freq[:, None] * self._harm)  # (B, 2)
        zt = (z * self.ahead).T  # (K, dec)
        y_f = _row_dot(w_f, zt) * g[:, :1]
        y_h = _row_dot(self.w - w_f, zt) * g[:, 1:]
        self._amp = self._amp + self.alpha * (np.abs(y_f[:, 0]) - self._amp)
        table = (y_f + y_h).real.T  # (dec, B)
        self.z = z * self.step
        self.count += 1
        if self.count % 1024 == 0:
            self.z = self.z / np.abs(self.z)
        return np.ascontiguousarray(table)


_KINDS = {"bandpass": BandpassEstimator, "wflc": WFLCEstimator, "bmflc": BMFLCEstimator}


def estimator_options(kind: str) -> type:
    """The frozen options dataclass of estimator `kind` (its fields are the valid option keys)."""
    try:
        return _KINDS[kind].options_type
    except KeyError:
        raise ValueError(f"tremor estimator kind '{kind}': expected one of {', '.join(_KINDS)}") from None


def make_estimator(kind: str, dt_s: float, batch_size: int = 1, *, input_response=None, **options):
    """An estimator of `kind` (bandpass | wflc | bmflc) for a signal sampled every `dt_s` seconds. Keyword
    options are fields of `estimator_options(kind)`; an unknown key or a bad value raises ValueError
    naming it. `input_response(f)`: see `_FrontEnd` (the estimate then refers to what the input measures)."""
    opts_cls = estimator_options(kind)
    known = {f.name for f in dataclasses.fields(opts_cls)}
    for key in options:
        if key not in known:
            raise ValueError(f"tremor estimator option '{key}' is not an option of '{kind}'; "
                             f"expected one of {', '.join(sorted(known))}")
    return _KINDS[kind](dt_s, batch_size, opts_cls(**options), input_response)


__all__ = [
    "BMFLCEstimator", "BMFLCOptions", "BandpassEstimator", "BandpassOptions", "KINDS", "TremorEstimate",
    "WFLCEstimator", "WFLCOptions", "estimator_options", "make_estimator",
]
