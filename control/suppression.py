"""Suppression strategies: turn the tremor estimate and the cylinder's own sensors into the desired force
Fd and stiffness Kd of the force/stiffness controller, once per control tick, over a batch of B.

Why the stiffness appears in the force (docs/tremor.md, "Suppression strategies"): the backstepping
controller tracks the desired pressures of eq. 17 at the *current* piston position with a pressure-loop
bandwidth of ~90 Hz, so in closed loop the cylinder delivers Fd whatever the piston does. The air-spring
stiffness Kd (eq. 10, a function of the sum of the chamber pressures) only resists motion faster than the
pressure loop or while a valve saturates; against a 4–12 Hz tremor it does nothing. A stiffness or a
damping that the wrist should feel must therefore be *commanded as force*:

* `cancel` — active cancellation of the tremor band from the estimator's output (narrowband and
  phase-compensated, so voluntary motion below 2 Hz never enters it): Fd = −(Kc·x̂_tr + Cc·dx̂_tr/dt),
  x̂_tr = the estimated tremor motion at the piston (estimated wrist tremor angle × moment arm). The
  wrist's tremor impedance near its 5 Hz resonance is mostly damping, so Cc carries the suppression.
  Kd = `cancel.stiffness_n_per_mm` (0: the softest air spring), clipped to what the cylinder can reach.
* `stiffness` — a virtual spring–damper about the wearer's voluntary position: Fd = −K·HP(xp) − C·HP(v̂)
  with HP a 2nd-order high-pass at `profile.lowpass_hz` (xp − HP(xp) is the voluntary position) and v̂
  the low-passed velocity estimate; Kd = K. K and C come from the stiffness profile (constant, or
  scheduled up with the estimated tremor amplitude and down with the voluntary speed); K is clipped to
  the air-spring stiffness the cylinder can reach at the requested force, so the commanded spring and
  the chambers' physical spring agree.
* `cancel+stiffness` — the sum of both forces; Kd from the profile.

Rates are differences over `rate_ticks` ticks, (y_k − y_{k−N})/(N·dt): the estimators update their model
every `decimation` (4) ticks and evaluate it ahead in between, so their output carries a small step every
4 ticks; a 4-tick difference cancels that pattern exactly with a lag of only N·dt/2 (1 ms). dx̂_tr/dt, Ḟd
and K̇d are such differences; F̈d = K̈d = 0 (the backstepping β̇ uses them only as feed-forward). Units: SI inside; scenario keys name their unit (N/mm, N·s/m, Hz, deg).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from orthosim.actuator import PneumaticParams
from orthosim.control.types import Measurement, Reference

STRATEGIES = ("cancel", "stiffness", "cancel+stiffness")
PROFILE_KINDS = ("constant", "scheduled")
N_PER_MM = 1000.0


def _finite(name: str, value, lo: float = -math.inf, hi: float = math.inf, *, open_lo=False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"'{name}' = {value!r}: expected a number")
    value = float(value)
    ok = math.isfinite(value) and (value > lo if open_lo else value >= lo) and value <= hi
    if not ok:
        lo_text = f"{'>' if open_lo else '>='} {lo:g}" if lo > -math.inf else ""
        hi_text = f"<= {hi:g}" if hi < math.inf else ""
        raise ValueError(f"'{name}' = {value!r}: expected a finite number {lo_text}"
                         f"{' and ' if lo_text and hi_text else ''}{hi_text}")
    return value


@dataclass(frozen=True)
class StiffnessProfile:
    """The stiffness the orthosis presents about the voluntary position (`[orthosis.profile]`).

    Force: F = −K·HP(xp) − C·HP(v̂), clipped to ±`max_force_n`: HP = 2nd-order Butterworth high-pass at
    `lowpass_hz` (so x_vol = xp − HP(xp) is the voluntary position; 1 − HP falls as (f/fc)² below fc, far
    less voluntary leak than referencing a lagging low-pass), v̂ = the sensors' piston velocity through a
    first-order low-pass at `velocity_lowpass_hz` (it keeps the damper's loop gain down where the
    pressure loop lags; docs/tremor.md). The voluntary speed for the schedule is a 2nd-order low-pass of
    v̂ at `lowpass_hz`.

    `constant`: K = `stiffness_n_per_mm`, C = `damping_n_s_per_m`.
    `scheduled`: g = 1/(1 + (v/v0)²), v the voluntary speed (deg/s at the wrist, from x_vol),
    v0 = `voluntary_speed_deg_s` (None: g = 1); K = clip(stiffness_n_per_mm + per_tremor_deg_n_per_mm·Â,
    min, max)·g with Â the estimated tremor amplitude (deg at the wrist); C = damping_n_s_per_m·g.
    Either way K is then clipped to the air-spring stiffness the cylinder can reach at the requested force
    and position (and the spring force scaled down with it), and Kd = K.
    """

    kind: str = "constant"
    stiffness_n_per_mm: float = 0.0
    damping_n_s_per_m: float = 600.0
    min_stiffness_n_per_mm: float = 0.0
    max_stiffness_n_per_mm: float = 2.0
    per_tremor_deg_n_per_mm: float = 0.0
    voluntary_speed_deg_s: float | None = None
    lowpass_hz: float = 1.5
    velocity_lowpass_hz: float = 17.0
    max_force_n: float = 25.0

    def __post_init__(self) -> None:
        if self.kind not in PROFILE_KINDS:
            raise ValueError(f"'kind' = {self.kind!r}: expected one of {', '.join(PROFILE_KINDS)}")
        for name, lo in (("stiffness_n_per_mm", 0.0), ("damping_n_s_per_m", 0.0),
                         ("min_stiffness_n_per_mm", 0.0), ("per_tremor_deg_n_per_mm", 0.0)):
            object.__setattr__(self, name, _finite(name, getattr(self, name), lo, 100.0 if "n_per_mm" in name else 1e5))
        object.__setattr__(self, "max_stiffness_n_per_mm",
                           _finite("max_stiffness_n_per_mm", self.max_stiffness_n_per_mm, 0.0, 100.0, open_lo=True))
        if self.min_stiffness_n_per_mm > self.max_stiffness_n_per_mm:
            raise ValueError(f"'min_stiffness_n_per_mm' = {self.min_stiffness_n_per_mm!r}: expected a value "
                             f"<= max_stiffness_n_per_mm ({self.max_stiffness_n_per_mm!r})")
        if self.voluntary_speed_deg_s is not None:
            object.__setattr__(self, "voluntary_speed_deg_s",
                               _finite("voluntary_speed_deg_s", self.voluntary_speed_deg_s, 0.0, 1e4, open_lo=True))
        object.__setattr__(self, "lowpass_hz", _finite("lowpass_hz", self.lowpass_hz, 0.0, 50.0, open_lo=True))
        object.__setattr__(self, "velocity_lowpass_hz",
                           _finite("velocity_lowpass_hz", self.velocity_lowpass_hz, 0.0, 1000.0, open_lo=True))
        object.__setattr__(self, "max_force_n", _finite("max_force_n", self.max_force_n, 0.0, 100.0, open_lo=True))
        if self.kind == "constant":
            for name in ("per_tremor_deg_n_per_mm", "voluntary_speed_deg_s"):
                default = next(f.default for f in fields(self) if f.name == name)
                if getattr(self, name) != default:
                    raise ValueError(f"'{name}' is only used with kind = \"scheduled\" (kind is \"constant\")")


@dataclass(frozen=True)
class CancelGains:
    """Active cancellation of the tremor band (`[orthosis.cancel]`): Fd = −(Kc·x̂_tr + Cc·dx̂_tr/dt)
    clipped to ±`max_force_n`; Kd = `stiffness_n_per_mm` (air-spring level) with the `cancel` strategy."""

    damping_n_s_per_m: float = 500.0
    stiffness_gain_n_per_mm: float = 0.0
    max_force_n: float = 25.0
    stiffness_n_per_mm: float = 0.0  # 0: the softest air spring the chambers allow at the force

    def __post_init__(self) -> None:
        object.__setattr__(self, "damping_n_s_per_m", _finite("damping_n_s_per_m", self.damping_n_s_per_m, 0.0, 1e5))
        object.__setattr__(self, "stiffness_gain_n_per_mm",
                           _finite("stiffness_gain_n_per_mm", self.stiffness_gain_n_per_mm, -100.0, 100.0))
        object.__setattr__(self, "max_force_n", _finite("max_force_n", self.max_force_n, 0.0, 100.0, open_lo=True))
        object.__setattr__(self, "stiffness_n_per_mm",
                           _finite("stiffness_n_per_mm", self.stiffness_n_per_mm, 0.0, 100.0))


def reachable_stiffness(params: PneumaticParams, force_n, xp_m, margin_pa: float = 0.0):
    """(Kmin, Kmax) in N/m: the air-spring stiffness (eq. 10) the chambers can hold at force Fd and
    piston position xp, with both pressures inside [Patm + margin, Psupply − margin]; the force is first
    clipped to what the box can make (as eq. 17's projection does). Arrays broadcast."""
    cyl, sup = params.cylinder, params.supply
    aa, ab = cyl.area_a_m2, cyl.area_b_m2
    half = cyl.stroke / 2
    x = np.clip(np.asarray(xp_m, dtype=float), -half, half)
    la, lb = cyl.length_a_m + x, cyl.length_b_m - x
    p_min, p_max = sup.atm_pressure + margin_pa, sup.supply_pressure - margin_pa
    g = np.clip(np.asarray(force_n, dtype=float) + sup.atm_pressure * cyl.area_rod_m2,
                aa * p_min - ab * p_max, aa * p_max - ab * p_min)
    lo = np.maximum(ab * p_min, aa * p_min - g)
    hi = np.minimum(ab * p_max, aa * p_max - g)
    return (lo + g) / la + lo / lb, (hi + g) / la + hi / lb


class _Biquad:
    """Second-order Butterworth low-pass or high-pass (bilinear transform), direct form II transposed,
    over (B,). Primed on its first input (a low-pass starts at it, a high-pass at 0)."""

    def __init__(self, cutoff_hz, dt_s: float, batch_size: int, highpass: bool = False):
        """`cutoff_hz` a number, or one per member (B,): the coefficients are then (B,) arrays, each
        computed with the same scalar arithmetic as a single filter's (so member b equals a single run)."""
        if np.ndim(cutoff_hz) == 0:
            self.b, self.a = self._coefficients(float(cutoff_hz), dt_s, highpass)
        else:
            per = [self._coefficients(float(c), dt_s, highpass) for c in np.asarray(cutoff_hz, dtype=float)]
            self.b = tuple(np.array([m[0][i] for m in per]) for i in range(3))
            self.a = tuple(np.array([m[1][i] for m in per]) for i in range(2))
        self.highpass = highpass
        self.reset(batch_size)

    @staticmethod
    def _coefficients(cutoff_hz: float, dt_s: float, highpass: bool):
        k = math.tan(math.pi * cutoff_hz * dt_s)
        q = 1 / math.sqrt(2)
        norm = 1 / (1 + k / q + k * k)
        if highpass:
            b = (norm, -2 * norm, norm)
        else:
            b = (k * k * norm, 2 * k * k * norm, k * k * norm)
        return b, (2 * (k * k - 1) * norm, (1 - k / q + k * k) * norm)

    def reset(self, batch_size: int, value=None) -> None:
        self.z1 = np.zeros(batch_size)
        self.z2 = np.zeros(batch_size)
        self.primed = value is not None
        if value is not None:
            self.prime(value)

    def prime(self, x) -> None:
        """Start at steady state on x (so the output starts at x, not at 0)."""
        x = np.asarray(x, dtype=float)
        b0, b1, b2 = self.b
        a1, a2 = self.a
        y = np.zeros_like(x) if self.highpass else x
        self.z1 = b1 * x - a1 * y + (b2 * x - a2 * y)
        self.z2 = b2 * x - a2 * y
        self.primed = True

    def __call__(self, x):
        if not self.primed:
            self.prime(x)
        b0, b1, b2 = self.b
        a1, a2 = self.a
        y = b0 * x + self.z1
        self.z1 = b1 * x - a1 * y + self.z2
        self.z2 = b2 * x - a2 * y
        return y


class Suppressor:
    """One strategy for B cylinders. `step` is called once per tick, after the estimator.

    Inputs per tick: the sensors' `Measurement` (piston position and velocity), the estimated tremor
    motion at the piston `tremor_m` (B,) (estimated wrist tremor angle × moment arm) and its amplitude
    `tremor_amplitude_m` (B,), and `m_per_rad` (B,) (the moment arm, to express the profile's wrist
    degrees at the piston).

    `profile` and `cancel` are one set for every member, or a sequence of B (one per member, for a
    batch that compares profiles: `sims/batch.py`); per-member values become (B,) arrays and member b
    then computes exactly what a single run with its own profile and gains computes."""

    def __init__(self, strategy: str, params: PneumaticParams, dt_s: float, batch_size: int = 1, *,
                 profile: StiffnessProfile | None = None, cancel: CancelGains | None = None,
                 rate_ticks: int = 4, margin_pa: float = 0.0):
        if strategy not in STRATEGIES:
            raise ValueError(f"strategy '{strategy}': expected one of {', '.join(STRATEGIES)}")
        self.strategy = strategy
        self.params = params
        self.dt_s = dt_s
        profiles = _members(profile, StiffnessProfile, batch_size, "profile")
        cancels = _members(cancel, CancelGains, batch_size, "cancel")
        self.per_member = isinstance(profiles, list) or isinstance(cancels, list)
        self.profiles = profiles if isinstance(profiles, list) else None
        self.cancels = cancels if isinstance(cancels, list) else None
        self.profile = profiles[0] if isinstance(profiles, list) else profiles
        self.cancel = cancels[0] if isinstance(cancels, list) else cancels
        self._set_gains(profiles, cancels)
        self.use_cancel = "cancel" in strategy
        self.use_spring = "stiffness" in strategy
        if isinstance(rate_ticks, bool) or not isinstance(rate_ticks, int) or rate_ticks < 1:
            raise ValueError(f"rate_ticks = {rate_ticks!r}: expected an integer >= 1")
        self.rate_ticks = rate_ticks
        self.margin_pa = margin_pa
        g = self._g
        self._hp_x = _Biquad(g["lowpass_hz"], dt_s, batch_size, highpass=True)  # x − x_vol
        self._hp_v = _Biquad(g["lowpass_hz"], dt_s, batch_size, highpass=True)  # v − v_vol
        self._lp_v = _Biquad(g["lowpass_hz"], dt_s, batch_size)  # v_vol, for the speed schedule
        self.vel_alpha = _each(lambda f: 1 - math.exp(-2 * math.pi * f * dt_s), g["velocity_lowpass_hz"])
        self.reset(batch_size)

    def _set_gains(self, profiles, cancels) -> None:
        """The profile's and the gains' numbers as floats (one set) or (B,) arrays (per member)."""
        def get(items, name, convert=float):
            if isinstance(items, list):
                return np.array([convert(getattr(i, name)) for i in items])
            return convert(getattr(items, name))

        def speed(v):
            return math.inf if v is None else float(v)

        self._g = {name: get(profiles, name) for name in (
            "stiffness_n_per_mm", "damping_n_s_per_m", "min_stiffness_n_per_mm", "max_stiffness_n_per_mm",
            "per_tremor_deg_n_per_mm", "lowpass_hz", "velocity_lowpass_hz", "max_force_n")}
        self._g["scheduled"] = get(profiles, "kind", lambda k: k == "scheduled")
        # v0 = inf gives the speed factor 1/(1 + 0) = 1.0 exactly: the unscheduled case
        self._g["voluntary_speed_deg_s"] = get(profiles, "voluntary_speed_deg_s", speed)
        for name in ("damping_n_s_per_m", "stiffness_gain_n_per_mm", "max_force_n", "stiffness_n_per_mm"):
            self._g["cancel_" + name] = get(cancels, name)

    @property
    def base_stiffness_n_m(self):
        """Kd at rest (no tremor, no motion): the initial request (a float, or (B,) per member)."""
        k = self._g["stiffness_n_per_mm" if self.use_spring else "cancel_stiffness_n_per_mm"]
        return k * N_PER_MM

    def reset(self, batch_size: int) -> None:
        if self.per_member and batch_size != len(self.profiles or self.cancels):
            raise ValueError(f"batch_size = {batch_size}: this suppressor has per-member gains for "
                             f"{len(self.profiles or self.cancels)} members")
        self.batch_size = batch_size
        for f in (self._hp_x, self._hp_v, self._lp_v):
            f.reset(batch_size)
        self._hist = {}  # name -> (ring buffer (N, B), index, filled)
        self._vel = None
        self.clipped = np.zeros(batch_size, dtype=bool)
        zeros = np.zeros(batch_size)
        self.last = {"voluntary_m": zeros, "spring_stiffness_n_m": zeros}

    def _rate(self, name: str, value):
        """(value_k − value_{k−N})/(N·dt); 0 until N past values exist."""
        n = self.rate_ticks
        ring, i, filled = self._hist.get(name, (None, 0, 0))
        if ring is None:
            ring = np.zeros((n, len(value)))
        old = ring[i].copy()
        ring[i] = value
        rate = (value - old) / (n * self.dt_s) if filled >= n else np.zeros_like(value)
        self._hist[name] = (ring, (i + 1) % n, min(filled + 1, n))
        return rate

    def step(self, meas: Measurement, tremor_m, tremor_amplitude_m, m_per_rad) -> Reference:
        g = self._g
        force = np.zeros(self.batch_size)
        x = meas.position_m
        if self.use_cancel:
            tr = np.asarray(tremor_m, dtype=float)
            force = force - (g["cancel_stiffness_gain_n_per_mm"] * N_PER_MM * tr
                             + g["cancel_damping_n_s_per_m"] * self._rate("tremor", tr))
            force = np.clip(force, -g["cancel_max_force_n"], g["cancel_max_force_n"])
        if self.use_spring:
            v = meas.velocity_m_s
            self._vel = v.copy() if self._vel is None else self._vel + self.vel_alpha * (v - self._vel)
            dx = self._hp_x(x)  # deviation from the voluntary position (high-passed position)
            dv = self._hp_v(self._vel)  # deviation from the voluntary velocity
            vol_rate = self._lp_v(self._vel)
            k = np.full(self.batch_size, g["stiffness_n_per_mm"]) if np.ndim(g["stiffness_n_per_mm"]) == 0 \
                else g["stiffness_n_per_mm"].copy()
            speed_factor = 1.0
            sched = g["scheduled"]
            if np.any(sched):
                with np.errstate(invalid="ignore", divide="ignore"):
                    amp_deg = np.degrees(np.asarray(tremor_amplitude_m, dtype=float) / m_per_rad)
                    k_s = np.clip(k + g["per_tremor_deg_n_per_mm"] * amp_deg, g["min_stiffness_n_per_mm"],
                                  g["max_stiffness_n_per_mm"])
                    v0 = g["voluntary_speed_deg_s"]
                    if np.any(np.isfinite(v0) & sched):
                        speed = np.degrees(np.abs(vol_rate) / m_per_rad)
                        factor = 1.0 / (1.0 + (speed / v0) ** 2)
                        speed_factor = np.where(sched, factor, 1.0) if np.ndim(sched) else factor
                        k_s = k_s * factor
                k = np.where(sched, k_s, k) if np.ndim(sched) else k_s
            k = k * N_PER_MM
            raw_k = k
            spring = -k * dx - g["damping_n_s_per_m"] * speed_factor * dv
            # the commanded spring must be one the chambers can hold at this force
            k_lo, k_hi = reachable_stiffness(self.params, force + spring, x, self.margin_pa)
            k_clip = np.clip(k, k_lo, k_hi)
            scale = np.where(k > 0, np.minimum(k_clip / np.maximum(k, 1e-12), 1.0), 1.0)
            force = np.clip(force + spring * scale, -g["max_force_n"], g["max_force_n"])
            kd = k_clip
            self.last = {"voluntary_m": x - dx, "spring_stiffness_n_m": k_clip}
        else:
            kd = np.zeros(self.batch_size) + g["cancel_stiffness_n_per_mm"] * N_PER_MM
        k_lo, k_hi = reachable_stiffness(self.params, force, x, self.margin_pa)
        request = raw_k if self.use_spring else kd
        # stay a hair inside the reachable interval so that eq. 17's projection does not flag rounding
        kd = np.clip(kd, k_lo * (1 + 1e-9), k_hi * (1 - 1e-9))
        max_f = g["max_force_n"] if self.use_spring else g["cancel_max_force_n"]
        # a zero stiffness request means "the softest air spring" and does not count as clipped
        self.clipped = (((request > k_hi) | ((request > 0) & (request < k_lo)))
                        | (np.abs(force) >= max_f))
        zero = np.zeros(self.batch_size)
        return Reference(force, self._rate("force", force), zero, kd, self._rate("stiffness", kd), zero.copy())


def _members(value, cls, batch_size: int, name: str):
    """None → the defaults; one instance → itself; a sequence → a list of B instances."""
    if value is None:
        return cls()
    if isinstance(value, cls):
        return value
    items = list(value)
    if len(items) != batch_size or not all(isinstance(i, cls) for i in items):
        raise ValueError(f"{name}: expected one {cls.__name__} or a sequence of {batch_size} "
                         f"(one per member), got {len(items)} items")
    return items


def _each(fn, value):
    """fn on a float, or on each element of a (B,) array with the same scalar arithmetic."""
    if np.ndim(value) == 0:
        return fn(float(value))
    return np.array([fn(float(v)) for v in value])


__all__ = ["CancelGains", "PROFILE_KINDS", "STRATEGIES", "StiffnessProfile", "Suppressor",
           "reachable_stiffness"]
