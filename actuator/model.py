"""Python reference of the pneumatic plant, eq. 1–15, exactly as the C plugin implements it.

Vectorised numpy functions over arrays of any (broadcastable) shape. Pressures named `p_*_pa` are
absolute unless the name says `gauge`. docs/pneumatic.md states every equation; the plugin's `act_dot`
and `actuator_force` equal these functions to 1e-10 relative (tests/test_plugin_vs_reference.py). The
controller uses them as its internal model (with `Thermo.isothermal()`), so they are public API.
"""

from __future__ import annotations

import functools

import numpy as np

from orthosim.actuator.params import REGULARISATION_RATIO, PneumaticParams, Thermo

# ----------------------------------------------------------------------------------------------------
# Chamber volumes (eq. 2–3)


def clipped_position(params: PneumaticParams, xp_m):
    """Piston position used for the volumes, x̂ = clip(xp, −L/2, L/2), m."""
    half = params.cylinder.stroke / 2
    return np.clip(xp_m, -half, half)


def chamber_volumes(params: PneumaticParams, xp_m):
    """Chamber volumes (Va, Vb) in m³ at piston position xp (eq. 3); xp > 0 is rod out."""
    cyl = params.cylinder
    x = clipped_position(params, xp_m)
    va = cyl.dead_volume_a + cyl.area_a_m2 * (cyl.stroke / 2 + x)
    vb = cyl.dead_volume_b + cyl.area_b_m2 * (cyl.stroke / 2 - x)
    return va, vb


def chamber_volume_rates(params: PneumaticParams, xp_m, xp_dot_m_s):
    """(V̇a, V̇b) in m³/s; zero while the piston sits at or past an end-stop and moves further out."""
    cyl = params.cylinder
    half = cyl.stroke / 2
    xp_m = np.asarray(xp_m, dtype=float)
    xp_dot_m_s = np.asarray(xp_dot_m_s, dtype=float)
    blocked = ((xp_m >= half) & (xp_dot_m_s > 0)) | ((xp_m <= -half) & (xp_dot_m_s < 0))
    v = np.where(blocked, 0.0, xp_dot_m_s)
    return cyl.area_a_m2 * v, -cyl.area_b_m2 * v


# ----------------------------------------------------------------------------------------------------
# Valve area (eq. 15)


def unsigned_valve_area(coeffs, s):
    """Open-port area F(|z|) in m² of eq. 15 for the seven coefficients (a, b, c, d, f, g, h)."""
    a, b, c, d, f, g, h = coeffs
    s = np.clip(np.abs(s), 0.0, 1.0)
    poly = a + s * (b + s * (c + s * (d + s * f)))
    return poly * (0.5 * (1.0 - np.tanh(g * s + h)))


def valve_area(params: PneumaticParams, z):
    """Signed valve area Av(z) in m² (eq. 15); the sign says which port is open (+ supply)."""
    return np.sign(z) * unsigned_valve_area(params.valve.valve_area, z)


def valve_area_derivative(params: PneumaticParams, z):
    """∂Av/∂z in m² per unit z (eq. 15): F′(|z|) inside |z| < 1 (even in z), 0 beyond."""
    a, b, c, d, f, g, h = params.valve.valve_area
    s = np.abs(np.asarray(z, dtype=float))
    poly = a + s * (b + s * (c + s * (d + s * f)))
    dpoly = b + s * (2.0 * c + s * (3.0 * d + s * 4.0 * f))
    t = np.tanh(g * s + h)
    slope = dpoly * (0.5 * (1.0 - t)) - poly * (0.5 * g * (1.0 - t * t))
    return np.where(s < 1.0, slope, 0.0)


# ----------------------------------------------------------------------------------------------------
# Flow function (eq. 14) with the regularised band near equal pressures


def _psi(gamma: float, r):
    """Subsonic shape ψ(r) = r^(1/γ)·sqrt(1 − r^k), k = (γ−1)/γ."""
    k = (gamma - 1.0) / gamma
    return r ** (1.0 / gamma) * np.sqrt(1.0 - r**k)


def _psi_slope(gamma: float, r):
    """dψ/dr = r^(1/γ−1)·(s/γ − k·r^k/(2s)), s = sqrt(1 − r^k)."""
    k = (gamma - 1.0) / gamma
    rk = r**k
    s = np.sqrt(1.0 - rk)
    return r ** (1.0 / gamma - 1.0) * (s / gamma - k * rk / (2.0 * s))


@functools.cache
def _shape_constants(gamma: float, critical_ratio: float) -> tuple[float, float, float]:
    """(ψ(Pcr), a, b): the sonic level and the band quadratic φ = a·δ + b·δ², δ = 1 − r."""
    r_eps = REGULARISATION_RATIO
    d_eps = 1.0 - r_eps
    psi_e = float(_psi(gamma, r_eps))
    slope_e = float(_psi_slope(gamma, r_eps))
    a = 2.0 * psi_e / d_eps + slope_e
    b = -(psi_e + slope_e * d_eps) / (d_eps * d_eps)
    return float(_psi(gamma, critical_ratio)), a, b


def _flow_shape(params: PneumaticParams, r):
    """φ(r) and dφ/dr for r = Pd/Pu in [0, 1]."""
    gamma, pcr = params.gas.gamma, params.valve.critical_ratio
    sonic, a, b = _shape_constants(gamma, pcr)
    r = np.asarray(r, dtype=float)
    delta = 1.0 - r
    band = r > REGULARISATION_RATIO
    subsonic = (r > pcr) & ~band
    rs = np.where(subsonic, r, 0.5)  # evaluate ψ only where it applies (no 0^−x, no 1/0)
    phi = np.where(band, a * delta + b * delta * delta, np.where(subsonic, _psi(gamma, rs), sonic))
    dphi = np.where(band, -(a + 2.0 * b * delta), np.where(subsonic, _psi_slope(gamma, rs), 0.0))
    return phi, dphi


def _flow_gain(params: PneumaticParams) -> float:
    """Kf = Cf·C2/√T of eq. 14."""
    return params.valve.discharge_coeff * params.gas.c2 / np.sqrt(params.gas.temperature)


def flow_function(params: PneumaticParams, p_up_pa, p_down_pa):
    """µ(Pu, Pd) of eq. 14 in kg/(s·m²): mass flux per unit valve area, upstream Pu ≥ Pd ≥ 0 absolute.

    Sonic for Pd/Pu ≤ Pcr, subsonic above, regularised for Pd/Pu > 0.99 (docs/pneumatic.md).
    """
    pu = np.asarray(p_up_pa, dtype=float)
    r = np.clip(np.maximum(p_down_pa, 0.0) / pu, 0.0, 1.0)
    phi, _ = _flow_shape(params, r)
    return _flow_gain(params) * pu * phi


def flow_function_partials(params: PneumaticParams, p_up_pa, p_down_pa):
    """(∂µ/∂Pu, ∂µ/∂Pd) of eq. 14 in kg/(s·m²·Pa), finite everywhere thanks to the band."""
    pu = np.asarray(p_up_pa, dtype=float)
    r = np.clip(np.maximum(p_down_pa, 0.0) / pu, 0.0, 1.0)
    phi, dphi = _flow_shape(params, r)
    k = _flow_gain(params)
    return k * (phi - r * dphi), k * dphi


# ----------------------------------------------------------------------------------------------------
# Mass flow through one valve (eq. 13), pressure (eq. 1), spool (eq. 12)


def valve_mass_flow(params: PneumaticParams, p_chamber_pa, z):
    """(ṁ into the chamber, ṁ drawn from the supply) in kg/s through one valve (eq. 13).

    z > 0 connects the chamber to the supply, z < 0 to the exhaust (atmosphere); the flow follows the
    pressure difference in either direction.
    """
    sup = params.supply
    p = np.maximum(p_chamber_pa, 0.0)
    z = np.asarray(z, dtype=float)
    port = np.where(z > 0, sup.supply_pressure, sup.atm_pressure)
    inflow = port >= p
    mu = flow_function(params, np.where(inflow, port, p), np.where(inflow, p, port))
    area = np.abs(valve_area(params, z))
    mdot = np.where(inflow, area * mu, -area * mu)
    return mdot, np.where(z > 0, mdot, 0.0)


def pressure_rate(params: PneumaticParams, p_chamber_pa, volume_m3, volume_rate_m3_s, mdot_kg_s,
                  thermo: Thermo | None = None):
    """Ṗ in Pa/s (eq. 1 with separate exponents for charging, discharging and compression)."""
    th = params.thermo if thermo is None else thermo
    rt = params.gas.gas_constant * params.gas.temperature
    p = np.maximum(p_chamber_pa, 0.0)
    mdot = np.asarray(mdot_kg_s, dtype=float)
    mass_term = th.alpha_in * np.maximum(mdot, 0.0) - th.alpha_out * np.maximum(-mdot, 0.0)
    return rt / volume_m3 * mass_term - th.alpha_volume * p / volume_m3 * volume_rate_m3_s


def clip_command(u, ctrlrange=(-1.0, 1.0)):
    """Valve command as the plugin applies it: clipped to ctrlrange and to [−1, 1]."""
    lo, hi = ctrlrange
    return np.clip(u, max(lo, -1.0), min(hi, 1.0))


def spool_rate(params: PneumaticParams, z, u):
    """ż = (u − z)/τv (eq. 12) for an already clipped command u."""
    return (np.asarray(u, dtype=float) - z) / params.valve.valve_tau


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


def act_dot(params: PneumaticParams, act, xp_m, xp_dot_m_s, ctrl, ctrlrange=(-1.0, 1.0)):
    """The plugin's act_dot: shape (..., 2, 3) for act (..., 2, 3) and ctrl (..., 2).

    act[..., c, :] = [gauge pressure (Pa), spool z, supply air drawn (kg)] of chamber c (0 = a, 1 = b);
    xp, ẋp (...,) are the piston position and velocity; ctrl the raw valve commands.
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
    mdot, mdot_supply = valve_mass_flow(params, p, z)
    out = np.empty(np.broadcast_shapes(act.shape, ctrl.shape + (3,)))
    out[..., 0] = pressure_rate(params, p, volume, volume_rate, mdot)
    out[..., 1] = spool_rate(params, z, clip_command(ctrl, ctrlrange))
    out[..., 2] = mdot_supply
    return out
