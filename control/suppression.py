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
* `torque`, `torque+stiffness` — the force of the tremor-torque canceller
  (`orthosim.control.torque_observer`, passed in as `feedforward_n`), alone or plus the profile's spring
  and damper; Kd as for `cancel` / `cancel+stiffness`, with the softest spring's hand-over (`handover_n`).

The softest air spring at a force puts the lower chamber on its floor Pmin, and at each force reversal the
floor passes from one chamber to the other: a corner in the desired pressures (eq. 17), where one chamber
must stop exhausting and the other start filling at once, which a valve with a spool lag and a dead zone
cannot follow. With `handover_n` = w > 0 the floor max(Ab·Pmin, Aa·Pmin − G) of chamber b's force is the
hyperbola ½(fb + fa + √((fa − fb)² + w²)): smooth, both chambers w/2 of chamber force above their floors
at the reversal, within w²/(4|fa − fb|) of the corner away from it.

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
from orthosim.actuator import kernels as _k
from orthosim.control.types import Measurement, Reference

STRATEGIES = ("cancel", "stiffness", "cancel+stiffness", "torque", "torque+stiffness")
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


def _reach_constants(params: PneumaticParams, margin_pa: float, handover_n: float = 0.0) -> np.ndarray:
    """The constants of `_reachable_one`: L/2, La, Lb, Patm·Ar, the force box [Gmin, Gmax], the bounds
    of the chamber forces Ab·Pmin, Aa·Pmin, Ab·Pmax, Aa·Pmax (Pmin = Patm + margin, Pmax = Psupply − margin)
    and the hand-over width (N)."""
    cyl, sup = params.cylinder, params.supply
    aa, ab = cyl.area_a_m2, cyl.area_b_m2
    p_min, p_max = sup.atm_pressure + margin_pa, sup.supply_pressure - margin_pa
    return np.array([cyl.stroke / 2, cyl.length_a_m, cyl.length_b_m, sup.atm_pressure * cyl.area_rod_m2,
                     aa * p_min - ab * p_max, aa * p_max - ab * p_min, ab * p_min, aa * p_min, ab * p_max,
                     aa * p_max, handover_n])


@_k.jit
def _handover_floor(floor_b, floor_a, width_n):
    """The lowest qb on the force line: max(Ab·Pmin, Aa·Pmin − G), the floor passing from chamber b to
    chamber a as G rises, rounded over `width_n` of chamber force by the hyperbola
    ½(fb + fa + √((fa − fb)² + w²)) (each chamber w/2 above its floor where they cross; w = 0: the max)."""
    if width_n == 0.0:
        return np.maximum(floor_b, floor_a)
    d = floor_a - floor_b
    return 0.5 * (floor_b + floor_a + np.sqrt(d * d + width_n * width_n))


@_k.jit
def _reachable_one(c, force_n, xp_m):
    """`reachable_stiffness` for one cylinder (floats; c = `_reach_constants`): (Kmin, Kmax) in N/m."""
    half = c[0]
    x = np.minimum(np.maximum(xp_m, -half), half)
    la = c[1] + x
    lb = c[2] - x
    g = np.minimum(np.maximum(force_n + c[3], c[4]), c[5])  # G = Fd + Patm·Ar, clipped to the box (eq. 5)
    # qb on the force line qa = qb + G (eq. 5) with both pressures in the box
    lo = _handover_floor(c[6], c[7] - g, c[10])
    hi = np.minimum(c[8], c[9] - g)
    return (lo + g) / la + lo / lb, (hi + g) / la + hi / lb  # eq. 10: K = qa/la + qb/lb


@_k.jit
def _reachable_loop(c, force_n, xp_m, k_min, k_max):
    for i in range(force_n.shape[0]):
        k_min[i], k_max[i] = _reachable_one(c, force_n[i], xp_m[i])


def reachable_stiffness(params: PneumaticParams, force_n, xp_m, margin_pa: float = 0.0, handover_n: float = 0.0):
    """(Kmin, Kmax) in N/m: the air-spring stiffness (eq. 10) the chambers can hold at force Fd and
    piston position xp, with both pressures inside [Patm + margin, Psupply − margin]; the force is first
    clipped to what the box can make (as eq. 17's projection does). With `handover_n` > 0, Kmin is the
    softest spring whose lower pressure passes from one chamber's floor to the other's smoothly
    (`_handover_floor`). Arrays broadcast."""
    return _k.broadcast_call(_reachable_loop, (_reach_constants(params, margin_pa, handover_n),), 2, force_n,
                             xp_m)


def _butterworth2(cutoff_hz: float, dt_s: float, highpass: bool) -> tuple[float, ...]:
    """(b0, b1, b2, a1, a2) of the second-order Butterworth low-pass or high-pass at `cutoff_hz`
    (bilinear transform)."""
    k = math.tan(math.pi * cutoff_hz * dt_s)
    q = 1 / math.sqrt(2)
    norm = 1 / (1 + k / q + k * k)
    b = (norm, -2 * norm, norm) if highpass else (k * k * norm, 2 * k * k * norm, k * k * norm)
    return b + (2 * (k * k - 1) * norm, (1 - k / q + k * k) * norm)


@_k.jit
def _section(cf, z, b, x, first, rest):
    """One sample of member b through a second-order section, direct form II transposed: cf (5, B) the
    coefficients b0, b1, b2, a1, a2, z (2, B) its state, primed on the first sample at steady state on x,
    where the output is `rest` (a low-pass's x, a high-pass's 0). `rest` is a float, not a flag: numba
    compiles a function once per literal argument."""
    b0, b1, b2, a1, a2 = cf[0, b], cf[1, b], cf[2, b], cf[3, b], cf[4, b]
    if first:
        y = rest
        z[0, b] = b1 * x - a1 * y + (b2 * x - a2 * y)
        z[1, b] = b2 * x - a2 * y
    y = b0 * x + z[0, b]
    z[0, b] = b1 * x - a1 * y + z[1, b]
    z[1, b] = b2 * x - a2 * y
    return y


@_k.jit
def _rate(ring, slot, full, b, value, span_s):
    """(value_k − value_{k−N})/(N·dt) of member b from the ring buffer `ring` (N, B), where `value`
    replaces value_{k−N} at `slot`; 0 until the ring is `full` (N past values)."""
    old = ring[slot, b]
    ring[slot, b] = value
    return (value - old) / span_s if full else 0.0


#: Rows of the suppressor's per-member gain table (`Suppressor._gains`, (len, B)): `Suppressor._g` keys.
_GAINS = ("cancel_stiffness_gain_n_per_mm", "cancel_damping_n_s_per_m", "cancel_max_force_n",
          "cancel_stiffness_n_per_mm", "stiffness_n_per_mm", "damping_n_s_per_m", "min_stiffness_n_per_mm",
          "max_stiffness_n_per_mm", "per_tremor_deg_n_per_mm", "voluntary_speed_deg_s", "scheduled",
          "max_force_n", "velocity_alpha")
_RAD_TO_DEG = 180.0 / math.pi


@_k.jit
def _suppress_step(use_cancel, use_spring, first, slot, full, span_s, g, cf, rc, x, v, tremor, amp, arm, feed,
                   filters, vel, ring, out, clipped):
    """One tick of the strategy for B cylinders (the module docstring and `StiffnessProfile`, member by member).
    g: gain table (rows `_GAINS`); cf (2, 5, B): high-pass and low-pass coefficients; rc: `_reach_constants`;
    x, v: measured piston position and velocity; tremor, amp: the estimated tremor motion and amplitude at
    the piston; arm: the moment arm (m/rad). State, updated in place: filters (3, 2, B) [HP(x), HP(v̂),
    LP(v̂)], vel (B,) v̂, ring (3, N, B) the rate histories [x̂_tr, Fd, Kd]. Writes out (6, B) = Fd, Ḟd, F̈d,
    Kd, K̇d, K̈d and clipped (B,). `first`: the first tick since reset; `slot`, `full`: the rings' state."""
    for b in range(x.shape[0]):
        xb = x[b]
        force = feed[b]  # the torque canceller's force (`orthosim.control.torque_observer`), else 0
        if use_cancel:
            tr = tremor[b]
            force = force - (g[0, b] * N_PER_MM * tr + g[1, b] * _rate(ring[0], slot, full, b, tr, span_s))
            force = np.minimum(np.maximum(force, -g[2, b]), g[2, b])
        if use_spring:
            vb = v[b]
            vb = vb if first else vel[b] + g[12, b] * (vb - vel[b])  # first-order low-pass of v̂
            vel[b] = vb
            dx = _section(cf[0], filters[0], b, xb, first, 0.0)  # deviation from the voluntary position
            dv = _section(cf[0], filters[1], b, vb, first, 0.0)  # deviation from the voluntary velocity
            vol_rate = _section(cf[1], filters[2], b, vb, first, vb)  # voluntary velocity, for the schedule
            k = g[4, b]
            speed_factor = 1.0
            if g[10, b] != 0.0:  # scheduled: up with the tremor amplitude, down with the voluntary speed
                amp_deg = amp[b] / arm[b] * _RAD_TO_DEG
                k = np.minimum(np.maximum(k + g[8, b] * amp_deg, g[6, b]), g[7, b])
                if np.isfinite(g[9, b]):
                    ratio = np.abs(vol_rate) / arm[b] * _RAD_TO_DEG / g[9, b]
                    speed_factor = 1.0 / (1.0 + ratio * ratio)
                    k = k * speed_factor
            k = k * N_PER_MM
            request = k
            spring = -k * dx - g[5, b] * speed_factor * dv
            # the commanded spring must be one the chambers can hold at this force
            k_lo, k_hi = _reachable_one(rc, force + spring, xb)
            kd = np.minimum(np.maximum(k, k_lo), k_hi)
            scale = np.minimum(kd / np.maximum(k, 1e-12), 1.0) if k > 0 else 1.0
            max_f = g[11, b]
            force = np.minimum(np.maximum(force + spring * scale, -max_f), max_f)
        else:
            kd = 0.0 + g[3, b] * N_PER_MM
            request = kd
            max_f = g[2, b]
        k_lo, k_hi = _reachable_one(rc, force, xb)
        # stay a hair inside the reachable interval so that eq. 17's projection does not flag rounding
        kd = np.minimum(np.maximum(kd, k_lo * (1 + 1e-9)), k_hi * (1 - 1e-9))
        # a zero stiffness request means "the softest air spring" and does not count as clipped
        clipped[b] = request > k_hi or (request > 0 and request < k_lo) or np.abs(force) >= max_f
        out[0, b] = force
        out[1, b] = _rate(ring[1], slot, full, b, force, span_s)
        out[2, b] = 0.0
        out[3, b] = kd
        out[4, b] = _rate(ring[2], slot, full, b, kd, span_s)
        out[5, b] = 0.0


_INPUTS = ("measurement.position_m", "measurement.velocity_m_s", "tremor_m", "tremor_amplitude_m", "m_per_rad",
           "feedforward_n")


class Suppressor:
    """One strategy for B cylinders. `step` is called once per tick, after the estimator.

    Inputs per tick: the sensors' `Measurement` (piston position and velocity), the estimated tremor
    motion at the piston `tremor_m` (B,) (estimated wrist tremor angle × moment arm) and its amplitude
    `tremor_amplitude_m` (B,), and `m_per_rad` (B,) (the moment arm, to express the profile's wrist
    degrees at the piston).

    `profile` and `cancel` are one set for every member, or a sequence of B (one per member, for a
    batch that compares profiles: `sims/engine/batch.py`); per-member values become (B,) arrays and member b
    then computes exactly what a single run with its own profile and gains computes.

    A tick is one compiled kernel (`_suppress_step`) over the batch, on state arrays updated in place;
    `step` returns a fresh `Reference` (rows of one (6, B) array) and a fresh `clipped` every tick."""

    def __init__(self, strategy: str, params: PneumaticParams, dt_s: float, batch_size: int = 1, *,
                 profile: StiffnessProfile | None = None, cancel: CancelGains | None = None,
                 rate_ticks: int = 4, margin_pa: float = 0.0, handover_n: float = 0.0):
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
        self.canceller = None  # the `torque` strategies' `TorqueCanceller`, set by the run's set-up
        self.use_spring = "stiffness" in strategy
        if isinstance(rate_ticks, bool) or not isinstance(rate_ticks, int) or rate_ticks < 1:
            raise ValueError(f"rate_ticks = {rate_ticks!r}: expected an integer >= 1")
        self.rate_ticks = rate_ticks
        self._span_s = rate_ticks * dt_s
        self.margin_pa = margin_pa
        if not (math.isfinite(handover_n) and handover_n >= 0):
            raise ValueError(f"handover_n = {handover_n!r}: expected a finite width >= 0 (N)")
        self._reach = _reach_constants(params, margin_pa, handover_n)
        # HP(x) = x − x_vol and HP(v̂) = v̂ − v_vol share the high-pass; v_vol (the schedule's voluntary
        # speed) is the low-pass; each a (5,) tuple, or (B, 5) with per-member cutoffs
        self._sections = tuple(_each(lambda f, hp=hp: _butterworth2(f, dt_s, hp), self._g["lowpass_hz"])
                               for hp in (True, False))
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
        self._g["scheduled"] = get(profiles, "kind", lambda k: float(k == "scheduled"))
        # v0 = inf: the unscheduled speed factor 1
        self._g["voluntary_speed_deg_s"] = get(profiles, "voluntary_speed_deg_s", speed)
        # the velocity estimate's first-order low-pass: v̂ ← v̂ + α·(v − v̂)
        self._g["velocity_alpha"] = _each(lambda f: 1 - math.exp(-2 * math.pi * f * self.dt_s),
                                          self._g["velocity_lowpass_hz"])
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
        b = self.batch_size = batch_size
        self._gains = np.array([np.broadcast_to(self._g[name], (b,)) for name in _GAINS])
        self._coef = np.stack([np.broadcast_to(np.reshape(s, (-1, 5)).T, (5, b)) for s in self._sections])
        self._filters = np.zeros((3, 2, b))
        self._vel = np.zeros(b)
        self._ring = np.zeros((3, self.rate_ticks, b))
        self._count = 0
        self._shapes = ((b,),) * len(_INPUTS)
        self.clipped = np.zeros(b, dtype=bool)

    def step(self, meas: Measurement, tremor_m, tremor_amplitude_m, m_per_rad, feedforward_n=0.0) -> Reference:
        b, n, count = self.batch_size, self.rate_ticks, self._count
        x, v, tremor, amp, arm, feed = _k.as_batches(
            (meas.position_m, meas.velocity_m_s, tremor_m, tremor_amplitude_m, m_per_rad, feedforward_n),
            self._shapes, _INPUTS)
        out = np.empty((6, b))
        clipped = np.empty(b, dtype=bool)
        _suppress_step(self.use_cancel, self.use_spring, count == 0, count % n, count >= n, self._span_s,
                       self._gains, self._coef, self._reach, x, v, tremor, amp, arm, feed, self._filters, self._vel,
                       self._ring, out, clipped)
        self._count = count + 1
        self.clipped = clipped
        return Reference(out[0], out[1], out[2], out[3], out[4], out[5])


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
