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


@dataclass
class DesiredPressures:
    """Eq. 17 after projection. Arrays (..., 2) are [a, b]; pressures absolute."""

    pressure_pa: np.ndarray  # (..., 2) Pd
    rate_pa_s: np.ndarray  # (..., 2) Ṗd
    accel_pa_s2: np.ndarray  # (..., 2) P̈d
    clipped: np.ndarray  # (...,) bool: the request was outside the reachable box
    force_clipped: np.ndarray  # (...,) bool: even the force could not be met (step 1 active)


class DesiredPressureMap:
    """Precomputed constants of eq. 17 for one parameter set; `__call__` is the lean per-tick path."""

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

    def __call__(self, force_n, force_rate, force_accel, stiffness_n_m, stiffness_rate,
                 stiffness_accel, xp_m, xp_dot_m_s, xp_ddot_m_s2) -> DesiredPressures:
        x = np.clip(xp_m, -self.half_stroke, self.half_stroke)
        inside = np.abs(xp_m) < self.half_stroke  # at an end-stop x̂ is constant
        v = np.where(inside, xp_dot_m_s, 0.0)
        acc = np.where(inside, xp_ddot_m_s2, 0.0)
        la = self.la0 + x
        lb = self.lb0 - x
        lab = la * lb
        lab_d = v * (lb - la)  # d(la·lb)/dt
        lab_dd = acc * (lb - la) - 2.0 * v * v
        g = force_n + self.patm_ar
        # eq. 17 (unprojected) and its derivatives, chamber b only; qa = qb + G
        qb = (lab * stiffness_n_m - lb * g) * self.inv_s
        qb_d = (lab_d * stiffness_n_m + lab * stiffness_rate + v * g - lb * force_rate) * self.inv_s
        qb_dd = (lab_dd * stiffness_n_m + 2.0 * lab_d * stiffness_rate + lab * stiffness_accel
                 + acc * g + 2.0 * v * force_rate - lb * force_accel) * self.inv_s
        # projection, step 1: force
        gc = np.clip(g, self.g_min, self.g_max)
        force_ok = gc == g
        # step 2: stiffness along the force line
        lo_b = self.ab * self.p_min  # Pb >= Pmin
        lo_a = self.aa * self.p_min - gc  # Pa >= Pmin
        hi_b = self.ab * self.p_max
        hi_a = self.aa * self.p_max - gc
        lo = np.maximum(lo_b, lo_a)
        hi = np.minimum(hi_b, hi_a)
        qbc = np.minimum(np.maximum(qb, lo), hi)  # lo <= hi whenever G is reachable
        free = qbc == qb
        # derivatives of the tracked piece: bound on Pb → q̇b = 0; bound on Pa → q̇a = 0 → q̇b = −Ġ
        on_a = ~free & np.where(qb < lo, lo_a >= lo_b, hi_a <= hi_b)
        gd = np.where(force_ok, force_rate, 0.0)
        gdd = np.where(force_ok, force_accel, 0.0)
        qb_d = np.where(free, qb_d, np.where(on_a, -gd, 0.0))
        qb_dd = np.where(free, qb_dd, np.where(on_a, -gdd, 0.0))
        qb_d = np.where(force_ok, qb_d, 0.0)
        qb_dd = np.where(force_ok, qb_dd, 0.0)
        q = np.stack((qbc + gc, qbc), axis=-1)
        q_d = np.stack((qb_d + gd, qb_d), axis=-1)
        q_dd = np.stack((qb_dd + gdd, qb_dd), axis=-1)
        inv = self.inv_area
        clipped = ~(force_ok & free)
        return DesiredPressures(q * inv, q_d * inv, q_dd * inv, clipped, ~force_ok)


def desired_pressures(params: PneumaticParams, force_n, stiffness_n_m, xp_m, *, force_rate_n_s=0.0,
                      force_accel_n_s2=0.0, stiffness_rate_n_m_s=0.0, stiffness_accel_n_m_s2=0.0,
                      xp_dot_m_s=0.0, xp_ddot_m_s2=0.0, margin_pa: float = 0.0) -> DesiredPressures:
    """Desired chamber pressures (eq. 17) and their first two time derivatives, projected onto
    [Patm + margin, Psupply − margin]² with force priority (module docstring). Inputs broadcast; the
    result's arrays have shape (..., 2) [a, b] and (...,) for the flags.
    """
    f = np.asarray(force_n, dtype=float)
    args = np.broadcast_arrays(f, *(np.asarray(a, dtype=float) for a in (
        force_rate_n_s, force_accel_n_s2, stiffness_n_m, stiffness_rate_n_m_s, stiffness_accel_n_m_s2,
        xp_m, xp_dot_m_s, xp_ddot_m_s2)))
    return DesiredPressureMap(params, margin_pa)(*args)


def force_stiffness(params: PneumaticParams, pressure_pa, xp_m):
    """(F, K) of eq. 5 and eq. 10 (the left-hand sides of eq. 16) for pressures (..., 2) [a, b]."""
    pressure_pa = np.asarray(pressure_pa, dtype=float)
    pa, pb = pressure_pa[..., 0], pressure_pa[..., 1]
    return force(params, pa, pb), stiffness(params, pa, pb, xp_m)
