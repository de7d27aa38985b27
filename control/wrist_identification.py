"""Identification of the wearer's wrist impedance Z(s) = I s² + c s + k by a short probe (docs/tremor.md,
"Identifying the wrist").

During a calibration window the orthosis adds a small multisine force at a few probe frequencies f_p to
whatever it commands. Lock-in (Hann-windowed single-bin DFTs) of the measured wrist angle θ and of the
measured orthosis torque τo = r·F at each f_p give the phasors Θ_p and T_p; the tremor and the voluntary
motion sit at other frequencies and leak in only through the window's sidelobes, and the tremor torque
does not enter T_p (it is not the orthosis's). Since Z θ = τo + d,

    Z(f_p) = T_p / Θ_p,     Re Z = k − I ω_p²,  Im Z = c ω_p

and (I, c, k) is the least-squares fit of these 2P equations, each scaled by 1/|Z(f_p)| (relative
errors). The probe frequencies are chosen when the window opens from the tremor's estimated
fundamental f̂: the middles of the gaps between its harmonics, f_p = (j + ½)·f̂ for j = 0, 1, …, those
below `min_probe_hz` skipped (a voluntary movement's own harmonics sit there). Each is ½ f̂ from the
nearest harmonic (3.6 bins of the 1.2 s window at f̂ = 6 Hz, where Hann sidelobes are more than 40 dB
down), and they straddle the wrist's resonance: the lowest sets k, the highest I. At the window's end
a probe is not fitted when the tremor's harmonics (at the f̂ of then and the amplitudes the observer
sees) leak more than `max_leak` of the probe's own motion into its lock-in (`clear_of_tremor`), the fit
leaves out the one probe that fits worst when more than three remain, and a member whose fit is not
accepted probes again (`ProbeIdentifier`).

Everything is over a batch of B members (numpy; a few complex multiply-adds a tick). SI units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.optimize

from orthosim.control.options import check_option_fields


@dataclass(frozen=True)
class IdentificationOptions:
    """`[orthosis.torque]` keys of the calibration probe (prefixed `identify_` there)."""

    start_s: float = 0.2  # the first window opens (the estimator has a first frequency by then)
    duration_s: float = 1.2  # of each window
    probe_force_n: float = 1.5  # amplitude of each probe sinusoid at the piston
    probes: int = 4  # how many gap middles are used (more than 3: the worst may be left out)
    min_probe_hz: float = 2.0  # gap middles below this are skipped
    attempts: int = 3  # windows at most, back to back, until a member's fit is accepted
    max_residual: float = 0.25  # accepted fits match their probes' impedances this well (RMS relative)
    prior_factor: float = 4.0  # … and are within this factor of the prior
    max_leak: float = 0.1  # a probe is fitted when the tremor leaks less than this fraction of its motion into it
    settle_hz: float = 0.2  # the first window waits until f̂ moved less than this over 0.1 s …
    settle_max_s: float = 0.4  # … or this long after start_s

    def __post_init__(self) -> None:
        check_option_fields("orthosis.torque identify", self,
                            positive=("duration_s", "min_probe_hz", "max_residual", "prior_factor", "max_leak",
                                      "settle_hz"),
                            nonnegative=("start_s", "probe_force_n", "settle_max_s"),
                            integers=(("probes", 2, 8), ("attempts", 1, 10)))
        if not self.prior_factor > 1.0:
            raise ValueError(f"orthosis.torque option 'identify_prior_factor' = {self.prior_factor!r}: "
                             "expected a value > 1")


def choose_probes(tremor_hz, count: int, min_probe_hz: float, default_hz: float = 6.0) -> np.ndarray:
    """(B, count) probe frequencies, ascending: per member the first `count` gap middles (j + ½)·f̂ at or
    above `min_probe_hz`, f̂ the tremor fundamental `tremor_hz` (B,) (`default_hz` where it is not known)."""
    f0 = np.asarray(tremor_hz, dtype=float)
    f0 = np.where(np.isfinite(f0) & (f0 > 0), f0, default_hz)
    skip = np.maximum(np.ceil(min_probe_hz / f0 - 0.5), 0.0)  # gap middles below min_probe_hz
    return (skip[:, None] + np.arange(count)[None, :] + 0.5) * f0[:, None]


def fit_impedance(frequency_hz: np.ndarray, z: np.ndarray, use: np.ndarray | None = None, stiffness=None):
    """(I, c, k, residual) (each (B,)) fitting Z(f) = k − I ω² + j c ω to complex z (B, P) at frequency_hz
    (B, P), each equation scaled by 1/|z| (least squares on relative errors), over the probes where `use`
    (B, P) bool (default all); `residual` is the RMS relative misfit |Z_fit − z|/|z| over them (inf with
    fewer than 2). Where `stiffness` (B,) is finite, k is that value and only I and c are fitted."""
    w = 2 * np.pi * np.asarray(frequency_hz, dtype=float)
    z = np.asarray(z, dtype=complex)
    use = np.ones(z.shape, dtype=bool) if use is None else np.asarray(use, dtype=bool)
    fixed = np.full(z.shape[0], np.nan) if stiffness is None else np.broadcast_to(stiffness, z.shape[:1])
    out = np.full((z.shape[0], 4), np.nan)
    out[:, 3] = np.inf
    for b in range(z.shape[0]):
        wb, zb = w[b][use[b]], z[b][use[b]]
        if len(zb) < 2:
            continue
        scale = 1.0 / np.maximum(np.abs(zb), 1e-12)
        rows_re = np.c_[-wb ** 2, np.zeros_like(wb), np.ones_like(wb)] * scale[:, None]
        rows_im = np.c_[np.zeros_like(wb), wb, np.zeros_like(wb)] * scale[:, None]
        a = np.vstack([rows_re, rows_im])
        y = np.r_[zb.real * scale, zb.imag * scale]
        if np.isfinite(fixed[b]):  # k given: fit I and c to what is left
            out[b, 2] = fixed[b]
            out[b, :2] = np.linalg.lstsq(a[:, :2], y - a[:, 2] * fixed[b], rcond=None)[0]
        else:
            out[b, :3] = np.linalg.lstsq(a, y, rcond=None)[0]
        out[b, 3] = math.sqrt(np.sum((a @ out[b, :3] - y) ** 2) / len(wb))
    return out[:, 0], out[:, 1], out[:, 2], out[:, 3]


def series_impedance(params, frequency_hz):
    """The impedance at the piston of a wrist Z = I s² + c s + k behind a soft interface K = k_t + c_t s with
    an inertia M on the piston's side: M s² + Z·K/(Z + K). `params` (..., 6) = (I, c, k, k_t, c_t, M)."""
    p = np.asarray(params, dtype=float)
    s = 2j * np.pi * np.asarray(frequency_hz, dtype=float)
    z = p[..., 0, None] * s * s + p[..., 1, None] * s + p[..., 2, None]
    k = p[..., 3, None] + p[..., 4, None] * s
    return p[..., 5, None] * s * s + z * k / (z + k)


def fit_series(frequency_hz: np.ndarray, z: np.ndarray, use: np.ndarray, prior) -> np.ndarray:
    """(B, 7): per member (I, c, k, k_t, c_t, M, residual) of `series_impedance` fitted to the complex z
    (B, P) at frequency_hz (B, P) over the probes where `use` (B, P), by least squares on the relative
    errors (scipy's trust-region reflective, the parameters positive); residual as in `fit_impedance`
    (inf with fewer than 4 probes: six parameters). `prior` (I, c, k) starts the wrist; the interface
    starts from the lowest probe's |z| (a soft interface takes most of the static compliance)."""
    out = np.full((z.shape[0], 7), np.nan)
    out[:, 6] = np.inf
    for b in range(z.shape[0]):
        fb, zb = np.asarray(frequency_hz[b], dtype=float)[use[b]], np.asarray(z[b])[use[b]]
        if len(zb) < 4 or not np.all(np.isfinite(zb)):
            continue
        scale = 1.0 / np.maximum(np.abs(zb), 1e-12)

        def misfit(log_p):
            e = (series_impedance(np.exp(log_p), fb) - zb) * scale
            return np.r_[e.real, e.imag]

        lo = fb.argmin()
        kt0 = abs(zb[lo])
        start = np.log([prior[0], prior[1], prior[2], kt0, 0.01 * kt0, 1e-3 * prior[0]])
        fit = scipy.optimize.least_squares(misfit, start, method="trf", x_scale=1.0, max_nfev=400)
        out[b, :6] = np.exp(fit.x)
        out[b, 6] = math.sqrt(2.0 * np.mean(fit.fun ** 2))
    return out


def robust_fit(frequency_hz: np.ndarray, z: np.ndarray, use: np.ndarray | None = None, stiffness=None):
    """`fit_impedance` on the probes in `use` and on each set that leaves one of them out (a probe the
    tremor fell on), per member the fit with the least residual; with 3 probes or fewer, all of them."""
    use = np.ones(z.shape, dtype=bool) if use is None else np.asarray(use, dtype=bool)
    best = np.stack(fit_impedance(frequency_hz, z, use, stiffness), axis=1)
    for drop in range(z.shape[1]):
        keep = use.copy()
        keep[:, drop] = False
        fit = np.stack(fit_impedance(frequency_hz, z, keep, stiffness), axis=1)
        better = (use.sum(axis=1) > 3) & use[:, drop] & (fit[:, 3] < best[:, 3])
        best[better] = fit[better]
    return best[:, 0], best[:, 1], best[:, 2], best[:, 3]


def hann_leakage(offset_bins):
    """Upper bound of the Hann window's response to a tone `offset_bins` window bins away, relative to
    its response at the tone's own bin: the sidelobe envelope 1/(π Δ (Δ² − 1)) from 1.5 bins on (a
    drifting tone fills the nulls between sidelobes), 1 closer in."""
    d = np.asarray(offset_bins, dtype=float)
    with np.errstate(divide="ignore"):
        return np.where(d >= 1.5, 1.0 / (np.pi * d * (d * d - 1.0)), 1.0)


def clear_of_tremor(frequency_hz, probe_rad, tremor_hz, tremor_rad, duration_s, max_leak: float) -> np.ndarray:
    """(B, P) bool: the probes at `frequency_hz` (B, P), whose lock-in measured the motion amplitudes
    `probe_rad` (B, P), into which the tremor's harmonics r = 1 … M, at r·`tremor_hz` (B,) with motion
    amplitudes `tremor_rad` (B, M), leak at most `max_leak` of that motion over a Hann window of
    `duration_s` (the leakage summed over the harmonics, each at `hann_leakage` of its offset)."""
    f = np.asarray(frequency_hz, dtype=float)[:, :, None]
    amp = np.asarray(tremor_rad, dtype=float)
    harmonic = np.asarray(tremor_hz, dtype=float)[:, None, None] * np.arange(1, amp.shape[1] + 1)[None, None, :]
    leak = np.sum(amp[:, None, :] * hann_leakage(np.abs(f - harmonic) * duration_s), axis=2)
    return leak <= max_leak * np.asarray(probe_rad, dtype=float)  # (NaN: not clear)


_SETTLE_LAG_S = 0.1  # the first window's f̂-settling check compares f̂ with its value this long ago


class ProbeIdentifier:
    """The calibration probe and its lock-in for B members (module docstring), in windows of
    `duration_s` back to back from `start_s`, up to `attempts` of them. A member's fit is accepted when
    it is physical (I, c, k > 0), within a factor `prior_factor` of the prior and fits its probes to
    `max_residual` (a probe that the tremor drifted onto does not fit the others), k fitted only when a
    probe clear of the tremor lies below the resonance (else the prior's); a member that is not
    accepted probes again in the next window, at frequencies chosen from the f̂ of then.

    Per tick: `probe_force(t_s, tremor_hz)` (B,) to add to the command, then `observe(t_s, theta_rad,
    tau_nm, tremor_rad)`, `tremor_rad` a callable giving the motion amplitudes (B, M) of the tremor's
    harmonics, called when a window closes. `settled` (B,) turns True for a member once it is accepted or
    out of attempts; `accepted` (B,) says which, `attempts` (B,) in how many windows each probed, `result` (B, 3) holds
    their (I, c, k) (the prior elsewhere),
    `frequency_hz`, `impedance` and `used` (B, P) the probes, impedances and which of them were clear of
    the tremor (`clear_of_tremor` about the f̂ at the window's end) in each member's last window. Each
    member keeps its own windows (its first opens once its own f̂ has settled), so a member of a batch
    probes exactly as it would alone."""

    def __init__(self, options: IdentificationOptions, dt_s: float, prior, batch_size: int = 1):
        self.options = options
        self.dt_s = float(dt_s)
        self.n = max(8, int(round(options.duration_s / self.dt_s)))
        self.n_settle = max(1, int(round(_SETTLE_LAG_S / self.dt_s)))
        self.prior = np.asarray(prior, dtype=float)  # (I, c, k)
        self.reset(batch_size)

    def reset(self, batch_size: int) -> None:
        b, p = batch_size, self.options.probes
        self.batch_size = b
        self.attempts = np.zeros(b, dtype=int)  # windows each member has opened
        self._open = np.zeros(b, dtype=bool)
        self._k = np.zeros(b, dtype=int)
        self._t0 = np.zeros(b)
        self._f_end = np.full(b, np.nan)
        self._f_past = np.full((self.n_settle, b), np.nan)  # f̂ over the last _SETTLE_LAG_S, a ring
        self._tick = 0
        self.frequency_hz = np.full((b, p), np.nan)
        self.impedance = np.full((b, p), np.nan, dtype=complex)
        self.used = np.zeros((b, p), dtype=bool)
        self._theta = np.zeros((b, p), dtype=complex)
        self._tau = np.zeros((b, p), dtype=complex)
        self.searching = np.ones(b, dtype=bool)
        self.accepted = np.zeros(b, dtype=bool)
        self.result = np.repeat(self.prior[None], b, axis=0)
        self.interface = np.zeros((b, 3))  # (k_t, c_t, M) identified; 0: rigid
        self.too_soft = np.zeros(b, dtype=bool)  # the probe saw a cuff on soft tissue rather than the wrist
        self.residual = np.full(b, np.nan)

    @property
    def settled(self) -> np.ndarray:
        """(B,): accepted, or out of attempts."""
        return ~self.searching | ((self.attempts >= self.options.attempts) & ~self._open)

    @property
    def active(self) -> bool:
        return bool(self._open.any())

    def probe_force(self, t_s: float, tremor_hz) -> np.ndarray | float:
        o = self.options
        if not (self._open.any() or (self.searching & (self.attempts < o.attempts)).any()):
            return 0.0  # every member accepted or out of attempts: nothing is probed again
        f_now = np.broadcast_to(np.asarray(tremor_hz, dtype=float), (self.batch_size,))
        f_now = np.where(np.isfinite(f_now) & (f_now > 0), f_now, np.nan)
        past = self._f_past[self._tick % self.n_settle].copy()  # f̂ _SETTLE_LAG_S ago
        self._f_past[self._tick % self.n_settle] = f_now
        self._tick += 1
        if t_s < o.start_s:
            return 0.0
        # a member opens its first window once its f̂ has settled (or `settle_max_s` after start_s),
        # the next ones right after the previous closes
        steady = np.abs(f_now - past) < o.settle_hz
        first_ok = steady | (t_s >= o.start_s + o.settle_max_s)
        opening = (self.searching & ~self._open & (self.attempts < o.attempts)
                   & ((self.attempts > 0) | first_ok))
        if opening.any():
            f = choose_probes(f_now, o.probes, o.min_probe_hz)
            self.frequency_hz = np.where(opening[:, None], f, self.frequency_hz)
            self._t0 = np.where(opening, t_s, self._t0)
            self._k = np.where(opening, 0, self._k)
            self._theta[opening] = 0.0
            self._tau[opening] = 0.0
            self._open |= opening
            self.attempts += opening
        self._f_end = np.where(np.isfinite(f_now), f_now, self._f_end)  # the latest estimate
        if not self._open.any():
            return 0.0
        phase = 2 * np.pi * self.frequency_hz * (t_s - self._t0)[:, None]
        return np.where(self._open, o.probe_force_n * np.sin(phase).sum(axis=1), 0.0)

    def observe(self, t_s: float, theta_rad, tau_nm, tremor_rad) -> np.ndarray | None:
        """Accumulate one tick for the members with a window open; when some close, the members
        accepted by them ((B,) bool), else None."""
        if not self._open.any():
            return None
        op = self._open
        window = np.where(op, 0.5 - 0.5 * np.cos(2 * np.pi * (self._k + 0.5) / self.n), 0.0)
        rot = np.exp(-2j * np.pi * self.frequency_hz * (t_s - self._t0)[:, None]) * window[:, None]
        self._theta += np.asarray(theta_rad, dtype=float)[:, None] * rot
        self._tau += np.asarray(tau_nm, dtype=float)[:, None] * rot
        self._k = self._k + op
        closing = op & (self._k >= self.n)
        if not closing.any():
            return None
        self._open &= ~closing
        z = np.where(closing[:, None], self._tau / np.where(closing[:, None], self._theta, 1.0), self.impedance)
        self.impedance = z
        probe_rad = 4.0 * np.abs(self._theta) / self.n  # the Hann window's sum is n/2
        use = clear_of_tremor(self.frequency_hz, probe_rad, self._f_end, tremor_rad(), self.options.duration_s,
                              self.options.max_leak)
        self.used = np.where(closing[:, None], use, self.used)
        # k is measured where it dominates, below the resonance (Re Z > 0); from probes above it only I and
        # c are, and k is the prior's (there it is the small difference of two large terms)
        below = np.any(use & (z.real > 0), axis=1)
        i, c, kk, res = robust_fit(self.frequency_hz, z, use & closing[:, None],
                                   np.where(below, np.nan, self.prior[2]))
        lo, hi = self.prior / self.options.prior_factor, self.prior * self.options.prior_factor
        fit = np.stack([i, c, kk], axis=1)
        new = (closing & np.all((fit > lo) & (fit < hi), axis=1)  # (NaN: too few probes clear)
               & (res <= self.options.max_residual))
        # what moves with the piston at the probes is a cuff on soft tissue, not the hand (too soft to fit a
        # series model to, and to cancel through): a wrist-alone fit that matches with far less inertia
        # than any wrist (below the prior's range by its factor again), or at the highest probe clear of
        # the tremor an impedance below the least damping any wrist has there (|Z| ≥ Im Z = c ω)
        top = np.where(use, np.arange(z.shape[1]), -1).max(axis=1)
        rows = np.arange(z.shape[0])
        under = (top >= 0) & (np.abs(z[rows, top]) < lo[1] * 2 * np.pi * self.frequency_hz[rows, top])
        self.too_soft |= closing & ~new & (under | ((res <= self.options.max_residual) & (i > 0)
                                                    & (i < lo[0] / self.options.prior_factor)
                                                    & (kk > 0) & (c > 0)))
        # where the wrist alone does not fit, the wrist behind a soft interface (cuff tissue and straps)
        series = closing & ~new & ~self.too_soft
        if series.any():
            sf = fit_series(self.frequency_hz, z, use & series[:, None], self.prior)
            soft = (series & np.all((sf[:, :3] > lo) & (sf[:, :3] < hi), axis=1)
                    & (sf[:, 6] <= self.options.max_residual))
            fit[soft], res[soft] = sf[soft, :3], sf[soft, 6]
            self.interface[soft] = sf[soft, 3:6]
            new |= soft
        self.residual = np.where(closing, res, self.residual)
        self.result[new] = fit[new]
        self.accepted |= new
        self.searching &= ~(new | self.too_soft)
        return new


__all__ = ["IdentificationOptions", "ProbeIdentifier", "choose_probes", "clear_of_tremor", "fit_impedance",
           "fit_series", "hann_leakage", "robust_fit", "series_impedance"]
