"""Desired chamber pressures from desired force and stiffness (eq. 16–17), their time derivatives, and
the projection of requests the cylinder cannot reach onto what it can.

Notation (SI, pressures absolute):

    la = La + x̂,  lb = Lb − x̂,  S = La + Lb = la + lb,  G = Fd + Patm·Ar
    qa = Aa·Pad,  qb = Ab·Pbd                      (chamber forces, N)

Eq. 16 is qa − qb = G (force, eq. 5) and qa/la + qb/lb = Kd (stiffness, eq. 10); eq. 17 solves it:

    qa = la·(lb·Kd + G)/S,   qb = lb·(la·Kd − G)/S                                            # eq. 17

Time derivatives are exact (product rule on eq. 17) in Ḟd, F̈d, K̇d, K̈d, ẋp, ẍp; the controller's
β̇ (eq. 32) needs Ṗd and P̈d.

Projection (force first). The reachable set is the box Pmin ≤ Pa, Pb ≤ Pmax with Pmin = Patm + margin,
Pmax = Psupply − margin (a 3-way valve cannot push a chamber below atmosphere or above supply; the margin,
default 0, keeps the target off the bounds where the valve flow µ vanishes). In the (qa, qb) plane the
force is a line qa = qb + G and, along it, stiffness K = (qb + G)/la + qb/lb increases strictly with qb.
So, with priority to force:

1. G is clipped to [Gmin, Gmax] = [Aa·Pmin − Ab·Pmax, Aa·Pmax − Ab·Pmin], the forces the box can make.
   If clipped, the nearest reachable force is made at a corner of the box.
2. On the force line, qb is clipped to the interval the box allows,
   [max(Ab·Pmin, Aa·Pmin − G), min(Ab·Pmax, Aa·Pmax − G)], which is the reachable stiffness nearest Kd
   (K is monotonic in qb on the line). qa = qb + G.

Derivatives of the projected trajectory (what the controller actually tracks) are the derivatives of the
active piece: where a pressure bound is active that pressure's Ṗd and P̈d are 0 and the other chamber
carries the whole force change (e.g. Pbd = Pmin ⇒ q̇a = Ġ); where the force is clipped both are 0. They
are one-sided at the instants a bound switches on or off (the projected trajectory has corners there).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from orthosim.actuator import PneumaticParams, force, stiffness
from orthosim.actuator import kernels as _k


@dataclass
class DesiredPressures:
    """Eq. 17 after projection. Arrays (..., 2) are [a, b]; pressures absolute."""

    pressure_pa: np.ndarray  # (..., 2) Pd
    rate_pa_s: np.ndarray  # (..., 2) Ṗd
    accel_pa_s2: np.ndarray  # (..., 2) P̈d
    clipped: np.ndarray  # (...,) bool: the request was outside the reachable box
    force_clipped: np.ndarray  # (...,) bool: even the force could not be met (step 1 active)


class DesiredPressureMap:
    """Precomputed constants of eq. 17 for one parameter set; `__call__` is the vectorised path (numpy
    arrays in and out, broadcast), `constants` feeds the compiled kernel `desired_one` that the
    controllers' kernels call per batch member."""

    def __init__(self, params: PneumaticParams, margin_pa: float = 0.0):
        cyl, sup = params.cylinder, params.supply
        if not 0.0 <= margin_pa < 0.5 * (sup.supply_pressure - sup.atm_pressure):
            raise ValueError(f"margin_pa = {margin_pa!r}: expected 0 <= margin < (Psupply - Patm)/2")
        self.params = params
        self.aa, self.ab = cyl.area_a_m2, cyl.area_b_m2
        self.la0, self.lb0 = cyl.length_a_m, cyl.length_b_m
        self.half_stroke = cyl.stroke / 2
        self.inv_s = 1.0 / (self.la0 + self.lb0)
        self.patm_ar = sup.atm_pressure * cyl.area_rod_m2
        self.p_min = sup.atm_pressure + margin_pa
        self.p_max = sup.supply_pressure - margin_pa
        self.g_min = self.aa * self.p_min - self.ab * self.p_max
        self.g_max = self.aa * self.p_max - self.ab * self.p_min
        self.inv_area = np.array([1.0 / self.aa, 1.0 / self.ab])
        #: the kernel's constants, in the order `desired_one` unpacks them
        self.constants = np.array([self.half_stroke, self.la0, self.lb0, self.inv_s, self.patm_ar,
                                   self.g_min, self.g_max, self.aa, self.ab, self.p_min, self.p_max,
                                   self.inv_area[0], self.inv_area[1]])

    def __call__(self, force_n, force_rate, force_accel, stiffness_n_m, stiffness_rate,
                 stiffness_accel, xp_m, xp_dot_m_s, xp_ddot_m_s2) -> DesiredPressures:
        pa, pb, ra, rb, aa, ab, clipped, force_clipped = _k.broadcast_call(
            _desired_loop, (self.constants,), 8, force_n, force_rate, force_accel, stiffness_n_m,
            stiffness_rate, stiffness_accel, xp_m, xp_dot_m_s, xp_ddot_m_s2)
        return DesiredPressures(np.stack((pa, pb), axis=-1), np.stack((ra, rb), axis=-1),
                                np.stack((aa, ab), axis=-1), np.asarray(clipped) != 0,
                                np.asarray(force_clipped) != 0)


@_k.jit_inline
def desired_one(c, force_n, force_rate, force_accel, stiffness_n_m, stiffness_rate, stiffness_accel,
                xp_m, xp_dot_m_s, xp_ddot_m_s2):
    """Eq. 17 with projection for one cylinder (floats; `c` = `DesiredPressureMap.constants`):
    (Pad, Pbd, Ṗad, Ṗbd, P̈ad, P̈bd, clipped, force_clipped), Pa, Pa/s, Pa/s²."""
    half, la0, lb0, inv_s, patm_ar = c[0], c[1], c[2], c[3], c[4]
    g_min, g_max, aa, ab, p_min, p_max, inv_aa, inv_ab = c[5], c[6], c[7], c[8], c[9], c[10], c[11], c[12]
    x = np.minimum(np.maximum(xp_m, -half), half)
    inside = np.abs(xp_m) < half  # at an end-stop x̂ is constant
    v = xp_dot_m_s if inside else 0.0
    acc = xp_ddot_m_s2 if inside else 0.0
    la = la0 + x
    lb = lb0 - x
    lab = la * lb
    lab_d = v * (lb - la)  # d(la·lb)/dt
    lab_dd = acc * (lb - la) - 2.0 * v * v
    g = force_n + patm_ar
    # eq. 17 (unprojected) and its derivatives, chamber b only; qa = qb + G
    qb = (lab * stiffness_n_m - lb * g) * inv_s
    qb_d = (lab_d * stiffness_n_m + lab * stiffness_rate + v * g - lb * force_rate) * inv_s
    qb_dd = (lab_dd * stiffness_n_m + 2.0 * lab_d * stiffness_rate + lab * stiffness_accel
             + acc * g + 2.0 * v * force_rate - lb * force_accel) * inv_s
    # projection, step 1: force
    gc = np.minimum(np.maximum(g, g_min), g_max)
    force_ok = gc == g
    # step 2: stiffness along the force line
    lo_b = ab * p_min  # Pb >= Pmin
    lo_a = aa * p_min - gc  # Pa >= Pmin
    hi_b = ab * p_max
    hi_a = aa * p_max - gc
    lo = np.maximum(lo_b, lo_a)
    hi = np.minimum(hi_b, hi_a)
    qbc = np.minimum(np.maximum(qb, lo), hi)  # lo <= hi whenever G is reachable
    free = qbc == qb
    # derivatives of the tracked piece: bound on Pb → q̇b = 0; bound on Pa → q̇a = 0 → q̇b = −Ġ
    on_a = (not free) and ((lo_a >= lo_b) if qb < lo else (hi_a <= hi_b))
    gd = force_rate if force_ok else 0.0
    gdd = force_accel if force_ok else 0.0
    if not free:
        qb_d = -gd if on_a else 0.0
        qb_dd = -gdd if on_a else 0.0
    if not force_ok:
        qb_d = 0.0
        qb_dd = 0.0
    return ((qbc + gc) * inv_aa, qbc * inv_ab, (qb_d + gd) * inv_aa, qb_d * inv_ab,
            (qb_dd + gdd) * inv_aa, qb_dd * inv_ab, not (force_ok and free), not force_ok)


@_k.jit
def _desired_loop(c, f, fr, fa, k, kr, ka, x, xd, xdd, pa, pb, ra, rb, aa, ab, clipped, force_clipped):
    for i in range(f.shape[0]):
        (pa[i], pb[i], ra[i], rb[i], aa[i], ab[i], cl, fc) = desired_one(
            c, f[i], fr[i], fa[i], k[i], kr[i], ka[i], x[i], xd[i], xdd[i])
        clipped[i] = 1.0 if cl else 0.0
        force_clipped[i] = 1.0 if fc else 0.0


def desired_pressures(params: PneumaticParams, force_n, stiffness_n_m, xp_m, *, force_rate_n_s=0.0,
                      force_accel_n_s2=0.0, stiffness_rate_n_m_s=0.0, stiffness_accel_n_m_s2=0.0,
                      xp_dot_m_s=0.0, xp_ddot_m_s2=0.0, margin_pa: float = 0.0) -> DesiredPressures:
    """Desired chamber pressures (eq. 17) and their first two time derivatives, projected onto
    [Patm + margin, Psupply − margin]² with force priority (module docstring). Inputs broadcast; the
    result's arrays have shape (..., 2) [a, b] and (...,) for the flags.
    """
    return DesiredPressureMap(params, margin_pa)(force_n, force_rate_n_s, force_accel_n_s2, stiffness_n_m,
                                                 stiffness_rate_n_m_s, stiffness_accel_n_m_s2, xp_m, xp_dot_m_s,
                                                 xp_ddot_m_s2)


def force_stiffness(params: PneumaticParams, pressure_pa, xp_m):
    """(F, K) of eq. 5 and eq. 10 (the left-hand sides of eq. 16) for pressures (..., 2) [a, b]."""
    pressure_pa = np.asarray(pressure_pa, dtype=float)
    pa, pb = pressure_pa[..., 0], pressure_pa[..., 1]
    return force(params, pa, pb), stiffness(params, pa, pb, xp_m)
