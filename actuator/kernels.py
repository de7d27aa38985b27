"""Scalar kernels of the pneumatic model (eq. 1, 3, 12–15 and partial derivatives), compiled by numba.

This is the one Python source of these equations. Each kernel is a `numba.njit` function over plain
floats, like the C plugin's static functions (`actuator/src/pneumatic.c`); parameters arrive as small
tuples of floats built once per parameter set by `constants`:

    cyl    = (L/2, V0a, V0b, Aa, Ab)                                   m, m³, m², eq. 2–3
    coeffs = (a, b, c, d, f, g, h)                                      eq. 15 (a–f in m²)
    flow   = (Kf, γ, Pcr, rε, ψ(Pcr), band a, band b)                   eq. 14 and its band
    supply = (Psupply, Patm)                                            Pa absolute
    rt     = R·T                                                        J/kg
    thermo = (α_in, α_out, α_volume)                                    eq. 1

Built on them: the element loops behind the vectorised public API of `orthosim.actuator.model`
(`broadcast_call` does the numpy broadcasting), and the controllers' per-tick kernels in
`orthosim.control`, which call these same scalar kernels inside one compiled loop over batch × chamber.

Compilation: `cache=True` (machine code cached beside the source, in `__pycache__`), and
`error_model="numpy"` (division by zero gives inf/nan as numpy does, instead of raising).
numba's cache only notices changes of the file that defines the cached function, not of the files of
the functions it calls (numba issue #1833); kernels that call across files therefore close over
`sources_digest(...)` of every file they inline, which is part of numba's cache key (see
`orthosim.control.backstepping`).

Reference counts: numba increfs a compiled function's array arguments on entry (and every array view it
makes) and decrefs them on return; its pruning pass removes these atomic operations only where every
exit of the function decrefs, and an exit that raises, or that propagates the error status of a call to
a compiled function LLVM did not inline, does not. The per-tick kernels (the controllers' ticks, the
compiled bench loop) are therefore written so that nothing in them can raise: `jit_inline` kernels are
inlined into their callers in numba's IR (no call, no status to check; numba cannot inline a call with
`*args`; inlined code compiles with its caller's options, and every caller is `jit`), and `copy_into`
replaces slice assignment (which raises on a shape mismatch).

Importing this module imports numba: `orthosim.actuator` imports it lazily (only the C plugin's entry
point runs during `import mujoco`, and it must stay cheap).
"""

from __future__ import annotations

import hashlib
from collections import namedtuple

import numba
import numpy as np
from numba.extending import register_jitable

from orthosim.actuator.params import REGULARISATION_RATIO

#: Decorator of every compiled kernel of the project.
jit = numba.njit(cache=True, error_model="numpy")

#: `jit` for a kernel that compiled callers inline in numba's IR (module docstring, "Reference counts").
jit_inline = numba.njit(cache=True, error_model="numpy", inline="always")

#: A plain Python function (numpy arrays in, arrays out) that compiled kernels may also call on floats.
jitable = register_jitable


def sources_digest(*modules) -> str:
    """sha256 over the source files of `modules`: close a cached kernel over it (see module docstring)."""
    h = hashlib.sha256()
    for module in modules:
        with open(module.__file__, "rb") as f:
            h.update(f.read())
    return h.hexdigest()


# ----------------------------------------------------------------------------------------------------
# Parameter constants


Constants = namedtuple("Constants", "cyl coeffs flow supply rt thermo")


def constants(params, thermo=None) -> Constants:
    """The kernels' parameter tuples for a `PneumaticParams` (and optionally another `Thermo`)."""
    cyl, gas, valve, sup = params.cylinder, params.gas, params.valve, params.supply
    th = params.thermo if thermo is None else thermo
    sonic, band_a, band_b = shape_constants(gas.gamma, valve.critical_ratio, REGULARISATION_RATIO)
    kf = valve.discharge_coeff * gas.c2 / np.sqrt(gas.temperature)  # Kf = Cf·C2/√T, eq. 14
    return Constants(
        (cyl.stroke / 2, cyl.dead_volume_a, cyl.dead_volume_b, cyl.area_a_m2, cyl.area_b_m2),
        tuple(float(c) for c in valve.valve_area),
        (float(kf), gas.gamma, valve.critical_ratio, REGULARISATION_RATIO, sonic, band_a, band_b),
        (sup.supply_pressure, sup.atm_pressure),
        gas.gas_constant * gas.temperature,
        (th.alpha_in, th.alpha_out, th.alpha_volume),
    )


#: Length of the flat array form of `Constants` (for kernels called from Python once per tick).
CONSTANTS_SIZE = 5 + 7 + 7 + 2 + 1 + 3


def constants_array(c: Constants) -> np.ndarray:
    """`Constants` as one float64 array (one argument to unbox instead of six tuples)."""
    out = np.array([*c.cyl, *c.coeffs, *c.flow, *c.supply, c.rt, *c.thermo], dtype=float)
    assert out.shape == (CONSTANTS_SIZE,)
    return out


@jit
def unpack_constants(a):
    """Inverse of `constants_array` inside compiled code: (cyl, coeffs, flow, supply, rt, thermo)."""
    return ((a[0], a[1], a[2], a[3], a[4]),
            (a[5], a[6], a[7], a[8], a[9], a[10], a[11]),
            (a[12], a[13], a[14], a[15], a[16], a[17], a[18]),
            (a[19], a[20]),
            a[21],
            (a[22], a[23], a[24]))


# ----------------------------------------------------------------------------------------------------
# Chamber volumes (eq. 2–3)


@jit
def clipped_position(half, xp):
    """x̂ = clip(xp, −L/2, L/2), m (NaN stays NaN, as with np.clip)."""
    return np.minimum(np.maximum(xp, -half), half)


@jit
def chamber_volumes(cyl, xp):
    """(Va, Vb) in m³ at piston position xp (eq. 3)."""
    half, v0a, v0b, aa, ab = cyl
    x = clipped_position(half, xp)
    return v0a + aa * (half + x), v0b + ab * (half - x)  # eq. 3


@jit
def chamber_volume_rates(cyl, xp, xp_dot):
    """(V̇a, V̇b) in m³/s; zero while the piston is at or past an end-stop and moves further out."""
    half, _, _, aa, ab = cyl
    blocked = (xp >= half and xp_dot > 0) or (xp <= -half and xp_dot < 0)
    v = 0.0 if blocked else xp_dot
    return aa * v, -ab * v


# ----------------------------------------------------------------------------------------------------
# Valve area (eq. 15)


@jit
def _valve_area_terms(coeffs, z):
    """Eq. 15's parts at s = |z| clipped to 1: (polynomial, ½(1 − tanh(g·s + h)), tanh(g·s + h), s)."""
    a, b, c, d, f, g, h = coeffs
    s = np.minimum(np.maximum(np.abs(z), 0.0), 1.0)
    t = np.tanh(g * s + h)
    return a + s * (b + s * (c + s * (d + s * f))), 0.5 * (1.0 - t), t, s


@jit
def unsigned_valve_area(coeffs, s):
    """Open-port area F(|s|) in m² (eq. 15), |s| clipped to 1."""
    poly, gate, _, _ = _valve_area_terms(coeffs, s)
    return poly * gate  # eq. 15


@jit
def valve_area(coeffs, z):
    """Signed valve area Av(z) in m² (eq. 15); + = supply port open."""
    return np.sign(z) * unsigned_valve_area(coeffs, z)


@jit
def valve_area_and_derivative(coeffs, z):
    """(Av(z), ∂Av/∂z) at one spool position from one tanh: `valve_area` and `valve_area_derivative`."""
    poly, gate, t, s = _valve_area_terms(coeffs, z)
    _, b, c, d, f, g, _ = coeffs
    dpoly = b + s * (2.0 * c + s * (3.0 * d + s * 4.0 * f))
    slope = dpoly * gate - poly * (0.5 * g * (1.0 - t * t))  # d/dz of eq. 15
    return np.sign(z) * (poly * gate), (slope if np.abs(z) < 1.0 else 0.0)


@jit
def valve_area_derivative(coeffs, z):
    """∂Av/∂z in m² per unit z: F′(|z|) for |z| < 1 (even in z), 0 beyond."""
    return valve_area_and_derivative(coeffs, z)[1]


# ----------------------------------------------------------------------------------------------------
# Flow function (eq. 14) with the regularised band near equal pressures


@jit
def psi(gamma, r):
    """Subsonic shape ψ(r) = r^(1/γ)·sqrt(1 − r^k), k = (γ−1)/γ."""
    k = (gamma - 1.0) / gamma
    return r ** (1.0 / gamma) * np.sqrt(1.0 - r**k)


@jit
def psi_slope(gamma, r):
    """dψ/dr = r^(1/γ−1)·(s/γ − k·r^k/(2s)), s = sqrt(1 − r^k)."""
    k = (gamma - 1.0) / gamma
    rk = r**k
    s = np.sqrt(1.0 - rk)
    return r ** (1.0 / gamma - 1.0) * (s / gamma - k * rk / (2.0 * s))


@jit
def shape_constants(gamma, critical_ratio, r_eps):
    """(ψ(Pcr), a, b): the sonic level and the band quadratic φ = a·δ + b·δ², δ = 1 − r, that matches
    ψ's value and slope at rε and vanishes at δ = 0."""
    d_eps = 1.0 - r_eps
    psi_e = psi(gamma, r_eps)
    slope_e = psi_slope(gamma, r_eps)
    a = 2.0 * psi_e / d_eps + slope_e
    b = -(psi_e + slope_e * d_eps) / (d_eps * d_eps)
    return psi(gamma, critical_ratio), a, b


@jit
def flow_shape(flow, r):
    """(φ(r), dφ/dr) for r = Pd/Pu in [0, 1]: sonic, subsonic (eq. 14) or the band."""
    _, gamma, pcr, r_eps, sonic, a, b = flow
    delta = 1.0 - r
    if r > r_eps:
        return a * delta + b * delta * delta, -(a + 2.0 * b * delta)
    if r > pcr:
        return psi(gamma, r), psi_slope(gamma, r)
    return sonic, 0.0


@jit
def pressure_ratio(p_up, p_down):
    """r = clip(max(Pd, 0)/Pu, 0, 1)."""
    return np.minimum(np.maximum(np.maximum(p_down, 0.0) / p_up, 0.0), 1.0)


@jit
def flow_function(flow, p_up, p_down):
    """µ(Pu, Pd) of eq. 14 in kg/(s·m²)."""
    phi, _ = flow_shape(flow, pressure_ratio(p_up, p_down))
    return flow[0] * p_up * phi  # eq. 14


@jit
def flow_function_partials(flow, p_up, p_down):
    """(∂µ/∂Pu, ∂µ/∂Pd) of eq. 14 in kg/(s·m²·Pa)."""
    r = pressure_ratio(p_up, p_down)
    phi, dphi = flow_shape(flow, r)
    k = flow[0]
    return k * (phi - r * dphi), k * dphi


# ----------------------------------------------------------------------------------------------------
# Mass flow (eq. 13), pressure (eq. 1), spool (eq. 12)


@jit
def orifice_mass_flow(flow, port, p_chamber, area):
    """ṁ into the chamber in kg/s through an opening of `area` m² to a port at absolute pressure `port`
    (eq. 13 with a fixed area): a leak to the atmosphere, a vented chamber."""
    p = np.maximum(p_chamber, 0.0)
    if port >= p:
        return area * flow_function(flow, port, p)
    return -(area * flow_function(flow, p, port))


@jit
def spool_mass_flow(supply, flow, p_chamber, z, open_area):
    """ṁ into the chamber in kg/s through the valve at spool z of open area |Av(z)| = `open_area` m²
    (eq. 13): the supply port for z > 0, else the exhaust."""
    ps, patm = supply
    return orifice_mass_flow(flow, ps if z > 0 else patm, p_chamber, open_area)  # eq. 13


@jit
def valve_mass_flow(supply, coeffs, flow, p_chamber, z):
    """(ṁ into the chamber, ṁ drawn from the supply) in kg/s through one valve (eq. 13)."""
    mdot = spool_mass_flow(supply, flow, p_chamber, z, np.abs(valve_area(coeffs, z)))  # eq. 13
    return mdot, (mdot if z > 0 else 0.0)


@jit
def chamber_mass_flow(supply, coeffs, flow, p_chamber, z, leak_area, supply_change):
    """(ṁ into the chamber, ṁ drawn from the supply) in kg/s with the plugin's runtime fault inputs
    (docs/pneumatic.md, "Extras, default off"): a leak of `leak_area` m² to the atmosphere (≤ 0 or NaN:
    none) and the supply pressure changed by `supply_change` Pa (the port stays at or above atmosphere).
    With both 0 it is `valve_mass_flow`."""
    ps, patm = supply
    leak = leak_area if leak_area > 0 else 0.0
    port = ps + supply_change
    if not port > patm:
        port = patm
    mdot, mdot_supply = valve_mass_flow((port, patm), coeffs, flow, p_chamber, z)
    if leak > 0:
        mdot += orifice_mass_flow(flow, patm, p_chamber, leak)
    return mdot, mdot_supply


@jit
def pressure_rate(rt, thermo, p_chamber, volume, volume_rate, mdot):
    """Ṗ in Pa/s (eq. 1 with separate exponents for charging, discharging and compression)."""
    alpha_in, alpha_out, alpha_volume = thermo
    p = np.maximum(p_chamber, 0.0)
    mass_term = alpha_in * np.maximum(mdot, 0.0) - alpha_out * np.maximum(-mdot, 0.0)
    return rt / volume * mass_term - alpha_volume * p / volume * volume_rate  # eq. 1


@jit
def spool_rate(valve_tau, z, u):
    """ż = (u − z)/τv (eq. 12) for an already clipped command u."""
    return (u - z) / valve_tau


# ----------------------------------------------------------------------------------------------------
# Element loops behind the vectorised API (1-D contiguous inputs of equal length, outputs preallocated)


@jit
def clipped_position_loop(cyl, xp, out):
    for i in range(xp.shape[0]):
        out[i] = clipped_position(cyl[0], xp[i])


@jit
def chamber_volumes_loop(cyl, xp, va, vb):
    for i in range(xp.shape[0]):
        va[i], vb[i] = chamber_volumes(cyl, xp[i])


@jit
def chamber_volume_rates_loop(cyl, xp, xp_dot, dva, dvb):
    for i in range(xp.shape[0]):
        dva[i], dvb[i] = chamber_volume_rates(cyl, xp[i], xp_dot[i])


@jit
def unsigned_valve_area_loop(coeffs, s, out):
    for i in range(s.shape[0]):
        out[i] = unsigned_valve_area(coeffs, s[i])


@jit
def valve_area_loop(coeffs, z, out):
    for i in range(z.shape[0]):
        out[i] = valve_area(coeffs, z[i])


@jit
def valve_area_derivative_loop(coeffs, z, out):
    for i in range(z.shape[0]):
        out[i] = valve_area_derivative(coeffs, z[i])


@jit
def flow_function_loop(flow, p_up, p_down, out):
    for i in range(p_up.shape[0]):
        out[i] = flow_function(flow, p_up[i], p_down[i])


@jit
def flow_function_partials_loop(flow, p_up, p_down, d_up, d_down):
    for i in range(p_up.shape[0]):
        d_up[i], d_down[i] = flow_function_partials(flow, p_up[i], p_down[i])


@jit
def valve_mass_flow_loop(supply, coeffs, flow, p, z, mdot, mdot_supply):
    for i in range(p.shape[0]):
        mdot[i], mdot_supply[i] = valve_mass_flow(supply, coeffs, flow, p[i], z[i])


@jit
def chamber_mass_flow_loop(supply, coeffs, flow, p, z, leak, dps, mdot, mdot_supply):
    for i in range(p.shape[0]):
        mdot[i], mdot_supply[i] = chamber_mass_flow(supply, coeffs, flow, p[i], z[i], leak[i], dps[i])


@jit
def pressure_rate_loop(rt, thermo, p, volume, volume_rate, mdot, out):
    for i in range(p.shape[0]):
        out[i] = pressure_rate(rt, thermo, p[i], volume[i], volume_rate[i], mdot[i])


@jit
def spool_rate_loop(valve_tau, z, u, out):
    for i in range(z.shape[0]):
        out[i] = spool_rate(valve_tau, z[i], u[i])


@jit_inline
def copy_into(dst, src):
    """dst[...] = src element by element, for arrays of one shape (unchecked): a compiled loop's slice
    assignment may raise (shape mismatch), and that keeps numba from pruning the loop's reference counts
    (module docstring)."""
    for i in np.ndindex(src.shape):
        dst[i] = src[i]


_F8 = np.dtype(float)


def as_batch(a, shape: tuple[int, ...], what: str) -> np.ndarray:
    """`a` as a float64 array of `shape` (broadcast into a fresh writable C-contiguous array if it is not a
    float64 array of that shape already), the form the per-tick kernels take. Arrays that already are pass
    through untouched (the fast path; a non-contiguous view is fine: numba compiles that layout once); a
    shape that does not broadcast raises ValueError naming `what`. The copy is never the read-only view
    `broadcast_to` makes (at B = 1 that view is contiguous): a read-only argument is another signature,
    which numba would compile a second time."""
    if type(a) is np.ndarray and a.dtype is _F8 and a.shape == shape:
        return a
    arr = np.asarray(a, dtype=float)
    try:
        return np.array(np.broadcast_to(arr, shape), order="C")
    except ValueError:
        raise ValueError(f"{what}: shape {arr.shape} does not fit the batch shape {shape} "
                         "(reset(batch_size) sets a controller's batch)") from None


def as_batches(arrays: tuple, shapes: tuple, names: tuple) -> tuple:
    """`as_batch` over several arrays: the tuple itself when every one already is a float64 array of its
    shape (one tight check per tick instead of a call per array)."""
    for a, shape in zip(arrays, shapes):
        if type(a) is not np.ndarray or a.dtype is not _F8 or a.shape != shape:
            return tuple(as_batch(a, shape, name) for a, shape, name in zip(arrays, shapes, names))
    return arrays


def broadcast_call(loop, consts: tuple, nout: int, *args):
    """Run an element loop over the numpy broadcast of `args` (anything array-like, as float64).

    `consts` are passed first, then the flattened inputs, then `nout` fresh outputs. Returns one
    array (or a tuple of `nout`) of the broadcast shape; a numpy float64 scalar for 0-d inputs.
    """
    arrays = [np.asarray(a, dtype=float) for a in args]
    shape = arrays[0].shape if len(arrays) == 1 else np.broadcast_shapes(*(a.shape for a in arrays))
    flat = []
    for a in arrays:
        if a.shape != shape:
            a = np.broadcast_to(a, shape)
        a = a.ravel()
        if not a.flags.writeable or a.dtype != _F8:  # one compiled signature: writable C float64
            a = a.copy()
        flat.append(a)
    n = flat[0].shape[0]
    outs = [np.empty(n) for _ in range(nout)]
    loop(*consts, *flat, *outs)
    res = [o[0] if shape == () else o.reshape(shape) for o in outs]
    return res[0] if nout == 1 else tuple(res)
