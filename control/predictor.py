"""Delay-compensating state predictor of the backstepping controller (a Smith-predictor-like observer).

With D ticks of transport delay the command u_k computed from the sample at t_k acts from t_{k+D} to
t_{k+D+1}, so the controller should compute it from the state at t_{k+D}, not t_k. The D commands sent
but not yet applied, u_{k−D} … u_{k−1}, are known to the controller, so the state at t_{k+D} follows
from the sample at t_k and the controller's own nominal model (docs/control.md, "Delay compensation"):

* spool (eq. 12, exact under ZOH): over tick j the spool moves from z_j towards the held command u_j,
  z(t) = u_j + (z_j − u_j)·exp(−(t − t_j)/τv); z_k is the spool now (the commands already applied);
* piston: the sensor's estimator is a constant-acceleration model, so over Δ = D·dt
  x̂(t_k + τ) = x + ẋ·τ + ½ẍ·τ², ẋ̂ = ẋ + ẍ·τ, ẍ̂ = ẍ; volumes and their rates by eq. 3;
* chamber pressures: eq. 1 (Ṗ = (RT/V)·α·ṁ − α_v·P·V̇/V with the plant's nominal α's; behind a line the
  chamber's volume V + α·V_l/γ, control/line.py) with the valve mass flow of eq. 13–15 at the spool and
  volumes above, integrated from the measured P_k by classical RK4, `SUBSTEPS` sub-steps per tick or
  more where the chamber is stiff: |∂Ṗ/∂P| ≤ R·T·α·Av·µ′/V + α_v·|V̇|/V (a line's volume only lowers
  it), with µ′ the largest slope of eq. 14 in either pressure (at Pd/Pu → 1, in the regularised
  band), reaches 9/dt in a dead-volume-only chamber next to the supply with the valve open; the sub-step
  h keeps |∂Ṗ/∂P|·h ≤ `STABLE_STEP` = 2, inside RK4's real stability interval (2.78);
* the reference: Fd, Kd extended by their rates, Fd(t_k + Δ) = Fd + Ḟd·Δ + ½F̈d·Δ² (likewise Kd).

The compiled functions here work on floats inside the controller kernel (`backstepping_step`);
`flow_slope_bound` is computed once per controller.
"""

from __future__ import annotations

import functools

import numpy as np

from orthosim.actuator import kernels as _k
from orthosim.control import line as _line
from orthosim.control.observer import spool_update

#: RK4 sub-steps per predicted control tick (at least).
SUBSTEPS = 2
#: The largest |∂Ṗ/∂P|·h a sub-step may take (RK4 is stable on the real axis down to −2.78).
STABLE_STEP = 2.0
#: The longest prediction the option accepts, in control ticks (the loop's longest delay).
MAX_PREDICT_TICKS = 100


@_k.jit
def ahead(value, rate, accel, span_s):
    """(value, rate) `span_s` ahead on a constant second derivative: v + v̇·τ + ½v̈·τ², v̇ + v̈·τ."""
    return value + rate * span_s + 0.5 * accel * span_s * span_s, rate + accel * span_s


@functools.lru_cache(maxsize=16)
def flow_slope_bound(params) -> float:
    """The largest |∂µ/∂Pu| and |∂µ/∂Pd| of eq. 14 over every pressure ratio, kg/(s·m²·Pa) (µ is
    homogeneous of degree 1, so its partials depend on Pd/Pu only; the largest is ∂µ/∂Pd at Pd/Pu = 1,
    the regularised band's end)."""
    flow = _k.constants(params).flow
    ratios = np.linspace(0.0, 1.0, 2001)
    return float(max(max(abs(d) for d in _k.flow_function_partials(flow, 1.0, r)) for r in ratios))


@_k.jit
def _substeps(mc, chamber, x0, x1, xd, area_m2, flow_slope, dt_s):
    """Sub-steps for one predicted tick, the piston from x0 to x1: |∂Ṗ/∂P|·h ≤ STABLE_STEP."""
    cyl, _, _, _, rt, thermo = _k.unpack_constants(mc)
    (va0, vb0), (va1, vb1) = _k.chamber_volumes(cyl, x0), _k.chamber_volumes(cyl, x1)
    vol = min(va0, va1) if chamber == 0 else min(vb0, vb1)  # no tuple index: nothing here can raise
    piston_area = cyl[3] if chamber == 0 else cyl[4]
    bound = (rt * max(thermo[0], thermo[1]) * area_m2 * flow_slope + thermo[2] * piston_area * abs(xd)) / vol
    return max(SUBSTEPS, int(np.ceil(bound * dt_s / STABLE_STEP)))


@_k.jit_inline
def _tick_point(mc, chamber, u, z_j, tau_s, x, xd, xdd, t_j, t_in):
    """What Ṗ depends on besides the pressure at time t_in into tick j (which starts t_j after now, spool
    z_j, held command u): (spool, open area |Av|, V, V̇) of the chamber."""
    cyl, coeffs = _k.unpack_constants(mc)[:2]
    z_t = u + (z_j - u) * np.exp(-t_in / tau_s)  # eq. 12, exact under ZOH
    x_t, xd_t = ahead(x, xd, xdd, t_j + t_in)
    va, vb = _k.chamber_volumes(cyl, x_t)  # eq. 3
    dva, dvb = _k.chamber_volume_rates(cyl, x_t, xd_t)
    vol, vol_d = (va, dva) if chamber == 0 else (vb, dvb)
    return z_t, np.abs(_k.valve_area(coeffs, z_t)), vol, vol_d  # eq. 15


@_k.jit_inline
def _rate(mc, point, p, line_vg):
    """Ṗ of the chamber at pressure p and the `_tick_point` `point` (eq. 1, 13–14), behind a line of
    V_l/γ = `line_vg` (0: none)."""
    _, _, flow, supply, rt, thermo = _k.unpack_constants(mc)
    z_t, open_area, vol, vol_d = point
    mdot = _k.spool_mass_flow(supply, flow, p, z_t, open_area)  # eq. 13–14
    return _line.pressure_rate(rt, thermo, p, vol, vol_d, mdot, line_vg)  # eq. 1


@_k.jit_inline
def predicted_pressure(mc, chamber, p, z_now, pending, decay, tau_s, dt_s, x, xd, xdd, flow_slope, line_vg):
    """The chamber's pressure after the pending commands `pending` (1-D, oldest first, as the valve
    will get them) have acted for one tick each, from pressure `p` and spool `z_now` now, the piston
    on x + ẋ·t + ½ẍ·t² (RK4 on eq. 1 with eq. 12's exact spool path inside each tick). `flow_slope`:
    `flow_slope_bound` of the model; `line_vg`: the line's V_l/γ (control/line.py; 0: none)."""
    coeffs = _k.unpack_constants(mc)[1]
    z = z_now
    for j in range(pending.shape[0]):
        u = np.minimum(np.maximum(pending[j], -1.0), 1.0)
        t_j = j * dt_s
        x0, xd0 = ahead(x, xd, xdd, t_j)
        x1, _ = ahead(x, xd, xdd, t_j + dt_s)
        area = _k.unsigned_valve_area(coeffs, max(abs(z), abs(u)))  # the spool moves monotonically to u
        n = _substeps(mc, chamber, x0, x1, max(abs(xd0), abs(xd0 + xdd * dt_s)), area, flow_slope, dt_s)
        h = dt_s / n
        # k2 and k3 share their time point, and a sub-step's end is the next one's start whenever
        # s·h + h rounds to (s + 1)·h: each point's spool, area and volumes are evaluated once
        t_end = 0.0
        end = _tick_point(mc, chamber, u, z, tau_s, x, xd, xdd, t_j, t_end)
        for s in range(n):
            t0 = s * h
            start = end if t0 == t_end else _tick_point(mc, chamber, u, z, tau_s, x, xd, xdd, t_j, t0)
            mid = _tick_point(mc, chamber, u, z, tau_s, x, xd, xdd, t_j, t0 + 0.5 * h)
            t_end = t0 + h
            end = _tick_point(mc, chamber, u, z, tau_s, x, xd, xdd, t_j, t_end)
            k1 = _rate(mc, start, p, line_vg)
            k2 = _rate(mc, mid, p + 0.5 * h * k1, line_vg)
            k3 = _rate(mc, mid, p + 0.5 * h * k2, line_vg)
            k4 = _rate(mc, end, p + h * k3, line_vg)
            p = p + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)  # RK4
        z = spool_update(z, u, decay)  # eq. 12 at the tick's end
    return p


__all__ = ["MAX_PREDICT_TICKS", "STABLE_STEP", "SUBSTEPS", "ahead", "flow_slope_bound", "predicted_pressure"]
