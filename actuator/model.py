"""Python reference of the pneumatic plant, eq. 1–15, exactly as the C plugin implements it.

Vectorised functions over arrays of any (broadcastable) shape, numpy in and out: eq. 1, 3, 12–15 are
compiled element loops over the scalar kernels of `orthosim.actuator.kernels` (the one source of those
equations, shared with the controllers' compiled kernels); eq. 5 and 10 are plain numpy. Scalars in give
numpy float64 scalars out. Pressures named `p_*_pa` are absolute unless the name says `gauge`. docs/pneumatic.md states every equation; the plugin's `act_dot`
and `actuator_force` equal these functions to 1e-10 relative (tests/test_plugin_vs_reference.py). The
controller uses them as its internal model (with `Thermo.isothermal()`), so they are public API.
"""

from __future__ import annotations

import functools

import numpy as np

from orthosim.actuator import kernels as _k
from orthosim.actuator.params import PneumaticParams, Thermo


@functools.lru_cache(maxsize=64)
def kernel_constants(params: PneumaticParams, thermo: Thermo | None = None) -> _k.Constants:
    """The scalar kernels' parameter tuples for `params` (computed once per parameter set)."""
    return _k.constants(params, thermo)


_constants = kernel_constants


# ----------------------------------------------------------------------------------------------------
# Chamber volumes (eq. 2–3)


def clipped_position(params: PneumaticParams, xp_m):
    """Piston position used for the volumes, x̂ = clip(xp, −L/2, L/2), m."""
    return _k.broadcast_call(_k.clipped_position_loop, (_constants(params).cyl,), 1, xp_m)


def chamber_volumes(params: PneumaticParams, xp_m):
    """Chamber volumes (Va, Vb) in m³ at piston position xp (eq. 3); xp > 0 is rod out."""
    return _k.broadcast_call(_k.chamber_volumes_loop, (_constants(params).cyl,), 2, xp_m)


def chamber_volume_rates(params: PneumaticParams, xp_m, xp_dot_m_s):
    """(V̇a, V̇b) in m³/s; zero while the piston sits at or past an end-stop and moves further out."""
    return _k.broadcast_call(_k.chamber_volume_rates_loop, (_constants(params).cyl,), 2, xp_m, xp_dot_m_s)


# ----------------------------------------------------------------------------------------------------
# Valve area (eq. 15)


def unsigned_valve_area(coeffs, s):
    """Open-port area F(|z|) in m² of eq. 15 for the seven coefficients (a, b, c, d, f, g, h)."""
    return _k.broadcast_call(_k.unsigned_valve_area_loop, (tuple(float(c) for c in coeffs),), 1, s)


def valve_area(params: PneumaticParams, z):
    """Signed valve area Av(z) in m² (eq. 15); the sign says which port is open (+ supply)."""
    return _k.broadcast_call(_k.valve_area_loop, (_constants(params).coeffs,), 1, z)


def valve_area_derivative(params: PneumaticParams, z):
    """∂Av/∂z in m² per unit z (eq. 15): F′(|z|) inside |z| < 1 (even in z), 0 beyond."""
    return _k.broadcast_call(_k.valve_area_derivative_loop, (_constants(params).coeffs,), 1, z)


# ----------------------------------------------------------------------------------------------------
# Flow function (eq. 14) with the regularised band near equal pressures


def flow_function(params: PneumaticParams, p_up_pa, p_down_pa):
    """µ(Pu, Pd) of eq. 14 in kg/(s·m²): mass flux per unit valve area, upstream Pu ≥ Pd ≥ 0 absolute.

    Sonic for Pd/Pu ≤ Pcr, subsonic above, regularised for Pd/Pu > 0.99 (docs/pneumatic.md).
    """
    return _k.broadcast_call(_k.flow_function_loop, (_constants(params).flow,), 1, p_up_pa, p_down_pa)


def flow_function_partials(params: PneumaticParams, p_up_pa, p_down_pa):
    """(∂µ/∂Pu, ∂µ/∂Pd) of eq. 14 in kg/(s·m²·Pa), finite everywhere thanks to the band."""
    return _k.broadcast_call(_k.flow_function_partials_loop, (_constants(params).flow,), 2,
                             p_up_pa, p_down_pa)


# ----------------------------------------------------------------------------------------------------
# Mass flow through one valve (eq. 13), pressure (eq. 1), spool (eq. 12)


def valve_mass_flow(params: PneumaticParams, p_chamber_pa, z):
    """(ṁ into the chamber, ṁ drawn from the supply) in kg/s through one valve (eq. 13).

    z > 0 connects the chamber to the supply, z < 0 to the exhaust (atmosphere); the flow follows the
    pressure difference in either direction.
    """
    c = _constants(params)
    return _k.broadcast_call(_k.valve_mass_flow_loop, (c.supply, c.coeffs, c.flow), 2, p_chamber_pa, z)


def chamber_mass_flow(params: PneumaticParams, p_chamber_pa, z, leak_area_m2=0.0, supply_change_pa=0.0):
    """(ṁ into the chamber, ṁ drawn from the supply) in kg/s with the plugin's runtime fault inputs
    (the instance's plugin_state: per chamber the leak area to the atmosphere, m², and the supply
    pressure change, Pa; docs/pneumatic.md "Extras, default off"). With both 0 it equals `valve_mass_flow`."""
    c = _constants(params)
    return _k.broadcast_call(_k.chamber_mass_flow_loop, (c.supply, c.coeffs, c.flow), 2, p_chamber_pa, z,
                             leak_area_m2, supply_change_pa)


def pressure_rate(params: PneumaticParams, p_chamber_pa, volume_m3, volume_rate_m3_s, mdot_kg_s,
                  thermo: Thermo | None = None):
    """Ṗ in Pa/s (eq. 1 with separate exponents for charging, discharging and compression)."""
    c = _constants(params, thermo)
    return _k.broadcast_call(_k.pressure_rate_loop, (c.rt, c.thermo), 1, p_chamber_pa, volume_m3,
                             volume_rate_m3_s, mdot_kg_s)


def clip_command(u, ctrlrange=(-1.0, 1.0)):
    """Valve command as the plugin applies it: clipped to ctrlrange and to [−1, 1]."""
    lo, hi = ctrlrange
    return np.clip(u, max(lo, -1.0), min(hi, 1.0))


def spool_rate(params: PneumaticParams, z, u):
    """ż = (u − z)/τv (eq. 12) for an already clipped command u."""
    return _k.broadcast_call(_k.spool_rate_loop, (params.valve.valve_tau,), 1, z, u)


# ----------------------------------------------------------------------------------------------------
# Force (eq. 5) and stiffness (eq. 10)


def force(params: PneumaticParams, p_a_pa, p_b_pa):
    """Cylinder force F = Pa·Aa − Pb·Ab − Patm·Ar in N (eq. 5); positive extends the rod."""
    cyl = params.cylinder
    return (p_a_pa * cyl.area_a_m2 - p_b_pa * cyl.area_b_m2
            - params.supply.atm_pressure * cyl.area_rod_m2)


def actuator_forces(params: PneumaticParams, gauge_a_pa, gauge_b_pa):
    """The two plugin actuators' forces (+p_a·Aa, −p_b·Ab) in N; their sum is eq. 5."""
    cyl = params.cylinder
    return gauge_a_pa * cyl.area_a_m2, -gauge_b_pa * cyl.area_b_m2


def stiffness(params: PneumaticParams, p_a_pa, p_b_pa, xp_m):
    """Cylinder stiffness K = Aa·Pa/(La + x̂) + Ab·Pb/(Lb − x̂) in N/m (eq. 10)."""
    cyl = params.cylinder
    x = clipped_position(params, xp_m)
    return (cyl.area_a_m2 * p_a_pa / (cyl.length_a_m + x)
            + cyl.area_b_m2 * p_b_pa / (cyl.length_b_m - x))


# ----------------------------------------------------------------------------------------------------
# The whole plugin state derivative


def act_dot(params: PneumaticParams, act, xp_m, xp_dot_m_s, ctrl, ctrlrange=(-1.0, 1.0),
            leak_area_m2=0.0, supply_change_pa=0.0):
    """The plugin's act_dot: shape (..., 2, 3) for act (..., 2, 3) and ctrl (..., 2).

    act[..., c, :] = [gauge pressure (Pa), spool z, supply air drawn (kg)] of chamber c (0 = a, 1 = b);
    xp, ẋp (...,) are the piston position and velocity; ctrl the raw valve commands. `leak_area_m2` and
    `supply_change_pa` (..., 2) are the runtime fault inputs, the instance's plugin_state
    (`chamber_mass_flow`).
    """
    act = np.asarray(act, dtype=float)
    ctrl = np.asarray(ctrl, dtype=float)
    xp_m = np.asarray(xp_m, dtype=float)[..., None]
    xp_dot_m_s = np.asarray(xp_dot_m_s, dtype=float)[..., None]
    p = act[..., 0] + params.supply.atm_pressure
    z = act[..., 1]
    va, vb = chamber_volumes(params, xp_m)
    dva, dvb = chamber_volume_rates(params, xp_m, xp_dot_m_s)
    volume = np.concatenate(np.broadcast_arrays(va, vb), axis=-1)
    volume_rate = np.concatenate(np.broadcast_arrays(dva, dvb), axis=-1)
    mdot, mdot_supply = chamber_mass_flow(params, p, z, leak_area_m2, supply_change_pa)
    out = np.empty(np.broadcast_shapes(act.shape, ctrl.shape + (3,)))
    out[..., 0] = pressure_rate(params, p, volume, volume_rate, mdot)
    out[..., 1] = spool_rate(params, z, clip_command(ctrl, ctrlrange))
    out[..., 2] = mdot_supply
    return out
