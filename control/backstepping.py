"""The paper's backstepping sliding-mode pressure controller (eq. 18–33), one loop per chamber.

Every array is (B, 2): a leading batch axis and the chamber axis [a, b]; both chambers are computed by
the same vectorised expressions (eq. 18–33 are written for chamber a; chamber b differs only in the sign
of V̇, which `chamber_volume_rates` carries). The controller's plant model is the Python reference
(`orthosim.actuator`) with its own polytropic exponents (default `Thermo.isothermal()`, the paper's α = 1)
while the plant runs its own α's, so the model error is real. docs/control.md derives each step and lists
every deviation from the paper; the short form:

* Step 1 (eq. 20–23): with e1 = P − Pd and s1 = e1 + λ∫e1, the flow must produce the pressure rate
  w = Ṗd − λ·e1 − η1·sat(s1/φ1) + α_v·P·V̇/V, so the virtual valve area is β = V·w/(R·T·α·µ).
  The flow branch (supply if w ≥ 0, exhaust if w < 0) and α (α_in or α_out) follow the sign of w, not
  the estimated spool; µ is floored (µ → 0 as the chamber nears the pressure it fills from); β is
  limited to the valve's largest area (β̇ = 0 while limited).
* Step 2 (eq. 25–28): e2 = Av(ẑ) − β, and u = ẑ + τv/(∂Av/∂z)·(β̇ − η2·sat(e2/φ2) − w×·s1·R·T·α·µ/V).
  ∂Av/∂z is floored in the dead zone (where it is ≈ 0) and exact towards the open end (`slope_floors`); w× (m⁴/Pa²) weights the Lyapunov cross term so that
  V2 = ½s1² + ½e2²/w× is dimensionally consistent (the paper's unit weight is off by ~1e18 in SI).
* β̇ (eq. 32) is the exact time derivative of eq. 23, with Ṗ taken from the controller's model
  (the pressure rate it predicts for the estimated spool), not from differentiating the noisy sensor.
* ẑ is the spool observer's estimate (`SpoolObserver`, eq. 12 exact under ZOH).
* Behind a pneumatic line (options `line_length_m`, `line_diameter_m`: the controller's nominal line)
  every V of eq. 18–33 and of the predictor is the chamber's with the line's volume, V + α·V_l/γ
  (control/line.py; V̇ and V̈ stay the chamber's), and η2 is scaled by V/(V + α·V_l/γ), which keeps the
  inner loop's gain from pressure to command the paper's at the line's acoustic modes. With no line
  (length 0) the law is the paper's, bit for bit.
* With `predict_ticks` = D > 0 (a transport delay of D ticks), every step above runs on the state
  predicted D ticks ahead (control/predictor.py): pressures, piston and reference at t_k + D·dt, where
  the command will act; ẑ already is the spool then (the observer integrates each command as sent).
"""

from __future__ import annotations

import functools
import sys
from dataclasses import dataclass

import numpy as np

from orthosim.actuator import PneumaticParams, Thermo, flow_function, valve_area, valve_area_derivative
from orthosim.actuator import kernels as _k
from orthosim.actuator.model import kernel_constants
from orthosim.actuator.params import DEFAULT_LINE_DIAMETER_M, plant_range_error
from orthosim.control import desired as _desired
from orthosim.control import line as _line
from orthosim.control import observer as _observer
from orthosim.control import predictor as _predictor
from orthosim.control.desired import DesiredPressureMap, desired_one
from orthosim.control.line import effective_volume, line_volume_per_gamma
from orthosim.control.options import check_option_fields
from orthosim.control.observer import SpoolObserver, spool_update
from orthosim.control.predictor import MAX_PREDICT_TICKS, ahead, flow_slope_bound, predicted_pressure
from orthosim.control.types import ControlOutput, Measurement, Reference


# ----------------------------------------------------------------------------------------------------
# Options


@dataclass(frozen=True)
class BacksteppingOptions:
    """Gains, boundary layers, floors and the controller's model exponents (SI). docs/control.md §Gains
    explains each default."""

    lambda_1_s: float = 60.0  # λ, integral weight of s1 (eq. 21), 1/s
    eta_1_pa_s: float = 1.5e6  # η1, switching gain of step 1 (eq. 23), Pa/s
    phi_1_pa: float = 5.0e3  # φ1, boundary layer of s1 (eq. 33), Pa
    eta_2_m2_s: float = 3.0e-4  # η2, switching gain of step 2 (eq. 28), m²/s
    phi_2_m2: float = 2.0e-7  # φ2, boundary layer of e2 (eq. 33), m²
    cross_weight_m4_pa2: float = 1.0e-21  # w×, Lyapunov cross-term weight (eq. 26–28), m⁴/Pa²
    area_slope_floor_m2: float = 1.0e-6  # floor of ∂Av/∂z in the dead zone (eq. 28), m² per unit z
    mu_floor_fraction: float = 0.05  # floor of µ as a fraction of the sonic µ at the upstream pressure
    integral_limit_pa: float = 2.0e4  # |λ·∫e1| <= this (anti-windup of eq. 21), Pa
    pressure_margin_pa: float = 0.0  # keep desired pressures this far inside [Patm, Psupply], Pa
    alpha_in: float = 1.0  # controller's α for charging (paper: 1, isothermal)
    alpha_out: float = 1.0  # controller's α for discharging
    alpha_volume: float = 1.0  # controller's α for the piston's compression term
    #: ticks ahead the command is computed for (the delay predictor, control/predictor.py); None: the
    #: scenario's `controller.delay_ticks` (0 outside a scenario); 0: no prediction
    predict_ticks: int | None = None
    #: the pneumatic line between each valve and its chamber as the controller knows it (control/line.py);
    #: in a scenario the `[plant]` line unless given. Length 0: no line
    line_length_m: float = 0.0
    line_diameter_m: float = DEFAULT_LINE_DIAMETER_M  # inner diameter, m

    def __post_init__(self) -> None:
        check_option_fields(
            "controller", self,
            nonnegative=("lambda_1_s", "eta_1_pa_s", "eta_2_m2_s", "cross_weight_m4_pa2", "pressure_margin_pa",
                         "line_length_m"),
            positive=("phi_1_pa", "phi_2_m2", "area_slope_floor_m2", "mu_floor_fraction", "integral_limit_pa",
                      "alpha_in", "alpha_out", "alpha_volume", "line_diameter_m"),
            integers=(() if self.predict_ticks is None else (("predict_ticks", 0, MAX_PREDICT_TICKS),)))
        if self.mu_floor_fraction >= 1:
            raise ValueError(f"mu_floor_fraction = {self.mu_floor_fraction!r}: expected a value in (0, 1)")
        for key, name in (("line_length", "line_length_m"), ("line_diameter", "line_diameter_m")):
            expected = plant_range_error(key, getattr(self, name))  # the plant's line ranges (docs/pneumatic.md)
            if expected is not None:
                raise ValueError(f"controller option '{name}' = {getattr(self, name)!r}: expected {expected}")

    @property
    def thermo(self) -> Thermo:
        return Thermo(self.alpha_in, self.alpha_out, self.alpha_volume)


# ----------------------------------------------------------------------------------------------------
# Equation groups (all arrays broadcast; (B, 2) in the controller)


# The equation groups below are plain numpy functions (arrays broadcast) that the compiled kernels also
# call on floats (`jitable`): one source for both.


@_k.jitable
def sat(y, phi):
    """Saturation within a boundary layer, eq. 33: y/φ inside |y| ≤ φ, sgn(y) outside."""
    return np.minimum(np.maximum(y / phi, -1.0), 1.0)  # eq. 33 (= np.clip, which numba lacks for floats)


def flow_branch(params: PneumaticParams, pressure_pa, requested_rate_pa_s, mu_floor_fraction: float):
    """µ of eq. 19 and ∂µ/∂P for the branch the *requested* flow needs (supply if w ≥ 0, else exhaust).

    Returns (µ, ∂µ/∂P, floored): µ floored at `mu_floor_fraction` of the sonic µ at the upstream
    pressure (µ → 0 as P → Psupply while filling or P → Patm while exhausting); ∂µ/∂P is 0 where floored.
    Arrays broadcast (the element loop of `flow_branch_one`).
    """
    c = kernel_constants(params)
    mu, dmu, floored = _k.broadcast_call(_flow_branch_loop, (c.supply, c.flow, _sonic_flux_per_pa(params),
                                                             float(mu_floor_fraction)),
                                         3, pressure_pa, requested_rate_pa_s)
    return mu, dmu, np.asarray(floored) != 0


@_k.jit_inline
def flow_branch_one(supply, flow, sonic_flux_per_pa, pressure_pa, requested_rate_pa_s, mu_floor_fraction):
    """`flow_branch` for one chamber (floats): (µ, ∂µ/∂P, floored)."""
    ps, patm = supply
    fill = requested_rate_pa_s >= 0.0
    p = np.maximum(pressure_pa, 0.0)
    p_up = ps if fill else np.maximum(p, patm)
    p_down = p if fill else patm
    d_up, d_down = _k.flow_function_partials(flow, p_up, p_down)
    # eq. 14 is homogeneous of degree 1 in (Pu, Pd): µ = Pu·∂µ/∂Pu + Pd·∂µ/∂Pd (one evaluation, not two)
    mu = p_up * d_up + np.minimum(p_down, p_up) * d_down  # eq. 14, 19
    dmu_dp = d_down if fill else d_up
    floor = mu_floor_fraction * sonic_flux_per_pa * p_up
    floored = mu < floor
    return np.maximum(mu, floor), (0.0 if floored else dmu_dp), floored


@_k.jit
def _flow_branch_loop(supply, flow, sonic, frac, p, w, mu, dmu, floored):
    for i in range(p.shape[0]):
        mu[i], dmu[i], f = flow_branch_one(supply, flow, sonic, p[i], w[i], frac)
        floored[i] = 1.0 if f else 0.0


@functools.lru_cache(maxsize=16)
def _sonic_flux_per_pa(params: PneumaticParams) -> float:
    """µ(Pu, 0)/Pu: the sonic mass flux per unit area and upstream pressure (eq. 14)."""
    return float(flow_function(params, 1.0, 0.0))


@_k.jitable
def requested_rate(pd_rate_pa_s, e1_pa, s1_pa, pressure_pa, volume_m3, volume_rate_m3_s,
                   lambda_1_s, eta_1_pa_s, phi_1_pa, alpha_volume):
    """w: the pressure rate the valve flow must produce, the bracket of eq. 23 (Pa/s)."""
    return (pd_rate_pa_s - lambda_1_s * e1_pa - eta_1_pa_s * sat(s1_pa, phi_1_pa)
            + alpha_volume * pressure_pa * volume_rate_m3_s / volume_m3)  # eq. 23


@_k.jitable
def virtual_area(requested_rate_pa_s, volume_m3, mu, rt, alpha):
    """β = V·w/(R·T·α·µ), the valve area that makes eq. 20 track Pd (eq. 23), m² (signed: + supply)."""
    return volume_m3 * requested_rate_pa_s / (rt * alpha * mu)  # eq. 23


@_k.jitable
def area_error(area_m2, beta_m2):
    """e2 = Av(ẑ) − β (eq. 25), m²."""
    return area_m2 - beta_m2  # eq. 25


@_k.jitable
def virtual_area_rate(beta_m2, requested_rate_pa_s, requested_rate_dot, volume_m3, volume_rate_m3_s,
                      mu, mu_rate, rt, alpha):
    """β̇, the exact time derivative of eq. 23 (eq. 32), m²/s:
    β̇ = (V̇·w + V·ẇ)/(R·T·α·µ) − β·µ̇/µ."""
    return ((volume_rate_m3_s * requested_rate_pa_s + volume_m3 * requested_rate_dot) / (rt * alpha * mu)
            - beta_m2 * mu_rate / mu)  # eq. 32


def slope_floors(params: PneumaticParams, dead_zone_floor_m2: float) -> tuple[float, float]:
    """Where eq. 28's ∂Av/∂z floor changes and its value on the open side: (z*, open-end floor).

    Eq. 28 inverts the spool's area dynamics, dAv/dt = F′(z)·(u − z)/τv, so dividing by a slope larger
    than F′ scales the area rate the command achieves by F′/floor (< 1). In the dead zone F′ → 0 and the
    inversion is ill-posed (Av ≈ 0 does not determine z): there the constant floor bounds the gain. On the
    open side of the curve's steepest point z* the slope falls only to F′(1⁻) > 0 as the port saturates and
    the inversion is well-posed, so there the floor is min(constant, F′(1⁻)): the true slope wherever
    F′ ≥ F′(1⁻) (all of z* ≤ |z| < 1 for a curve whose slope falls monotonically after z*), and F′(1⁻)
    at |z| = 1, where eq. 15's derivative is 0. A curve with F′(1⁻) ≤ 0 keeps the constant floor.
    """
    z = np.linspace(0.0, 1.0, 10001)
    z_steep = float(z[np.argmax(valve_area_derivative(params, z))])
    end_slope = float(valve_area_derivative(params, np.nextafter(1.0, 0.0)))
    end_floor = min(dead_zone_floor_m2, end_slope) if end_slope > 0 else dead_zone_floor_m2
    return z_steep, end_floor


@_k.jitable
def floored_slope(slope_m2, z, z_steep, dead_zone_floor_m2, end_floor_m2):
    """∂Av/∂z as eq. 28 divides by it: max(F′, floor), the floor of `slope_floors` for this side of z*."""
    return np.maximum(slope_m2, dead_zone_floor_m2 if np.abs(z) < z_steep else end_floor_m2)


@_k.jitable
def valve_command(z, area_slope_m2, beta_rate_m2_s, e2_m2, s1_pa, mu, volume_m3, rt, alpha, valve_tau_s,
                  eta_2_m2_s, phi_2_m2, cross_weight_m4_pa2):
    """u = z + τv/(∂Av/∂z)·(β̇ − η2·sat(e2/φ2) − w×·s1·R·T·α·µ/V) (eq. 28); ∂Av/∂z already floored."""
    return z + valve_tau_s / area_slope_m2 * (
        beta_rate_m2_s - eta_2_m2_s * sat(e2_m2, phi_2_m2)
        - cross_weight_m4_pa2 * s1_pa * rt * alpha * mu / volume_m3)  # eq. 28


# ----------------------------------------------------------------------------------------------------
# The controller


as_batch = _k.as_batch


_INPUT_NAMES = ("measurement.pressure_pa", "measurement.position_m", "measurement.velocity_m_s",
                "measurement.acceleration_m_s2", "reference.force_n", "reference.force_rate_n_s",
                "reference.force_accel_n_s2", "reference.stiffness_n_m", "reference.stiffness_rate_n_m_s",
                "reference.stiffness_accel_n_m_s2")
_INPUT_SHAPES: dict[int, tuple] = {}


def step_inputs(batch_size: int, measurement: Measurement, reference: Reference) -> tuple:
    """The ten per-tick input arrays of the controller kernels: P (B, 2), xp, ẋp, ẍp, Fd, Ḟd, F̈d, Kd, K̇d,
    K̈d (B,)."""
    shapes = _INPUT_SHAPES.get(batch_size)
    if shapes is None:
        shapes = _INPUT_SHAPES[batch_size] = ((batch_size, 2),) + ((batch_size,),) * 9
    m, r = measurement, reference
    return _k.as_batches((m.pressure_pa, m.position_m, m.velocity_m_s, m.acceleration_m_s2, r.force_n,
                          r.force_rate_n_s, r.force_accel_n_s2, r.stiffness_n_m, r.stiffness_rate_n_m_s,
                          r.stiffness_accel_n_m_s2), shapes, _INPUT_NAMES)


#: Rows of the backstepping diagnostics array (B, 2 per row).
DIAGNOSTICS = ("e1", "s1", "beta", "e2", "z_hat", "mu_floored", "beta_limited")


def _make_step_kernel(digest: str, predict: bool):
    """The tick kernel; `predict` (a constant of the compiled code) is whether it runs the delay predictor
    (D > 0): numba prunes the untaken branches, so a kernel without it does not compile the predictor."""

    @_k.jit_inline
    def backstepping_step(mc, dc, g, pm, p, x, xd, xdd, f, fr, fa, k, kr, ka, integral, z, pending, z_now, u,
                          pd, clipped, diag):
        """One tick for B cylinders × 2 chambers. mc: model constants (`kernels.constants_array`), dc:
        `DesiredPressureMap.constants`, g: gains (`BacksteppingController._gains`), pm: the predictor's
        model constants (the plant's nominal α's). Updates `integral` and
        `z` in place; writes u, pd (B, 2), clipped (B,), diag (7, B, 2) rows `DIAGNOSTICS`. With `predict`
        (D = pending.shape[1] > 0) the state is predicted D ticks ahead (control/predictor.py): `pending`
        (B, D, 2) holds the commands sent but not yet applied (oldest first), `z_now` (B, 2) the spool
        they start from; both are advanced in place."""
        digest  # noqa: B018  part of numba's cache key: sources of every inlined file
        cyl, coeffs, flow, supply, rt, thermo = _k.unpack_constants(mc)
        lam, eta_1, phi_1, eta_2, phi_2, w_cross = g[0], g[1], g[2], g[3], g[4], g[5]
        slope_floor, mu_frac, lim, dt, tau, area_max = g[6], g[7], g[8], g[9], g[10], g[11]
        sonic, decay, alpha_in, alpha_out, alpha_volume = g[12], g[13], g[14], g[15], g[16]
        z_steep, end_floor, flow_slope, line_vg = g[17], g[18], g[19], g[20]
        npred = pending.shape[1]
        span = npred * dt
        for b in range(p.shape[0]):
            xb, xdb, fb, frb, kb, krb = x[b], xd[b], f[b], fr[b], k[b], kr[b]
            if predict:  # piston and reference at t_k + D·dt (constant second derivatives)
                xb, xdb = ahead(xb, xdb, xdd[b], span)
                fb, frb = ahead(fb, frb, fa[b], span)
                kb, krb = ahead(kb, krb, ka[b], span)
            pad, pbd, rad, rbd, acd, bcd, cl, _ = desired_one(dc, fb, frb, fa[b], kb, krb, ka[b],
                                                              xb, xdb, xdd[b])
            if predict:  # `clipped` is the request of t_k's: its extrapolation may leave the box by a hair
                cl = desired_one(dc, f[b], fr[b], fa[b], k[b], kr[b], ka[b], x[b], xd[b], xdd[b])[6]
            clipped[b] = cl
            va, vb = _k.chamber_volumes(cyl, xb)
            dva, dvb = _k.chamber_volume_rates(cyl, xb, xdb)
            ddva, ddvb = _k.chamber_volume_rates(cyl, xb, xdd[b])  # V̈ = ±A·ẍ (same end-stop rule)
            for c in range(2):
                if c == 0:
                    vol_c, vol_d, vol_dd, p_des, p_des_rate, p_des_accel = va, dva, ddva, pad, rad, acd
                else:
                    vol_c, vol_d, vol_dd, p_des, p_des_rate, p_des_accel = vb, dvb, ddvb, pbd, rbd, bcd
                pc = p[b, c]
                if predict:  # eq. 1, 12–15 over the pending commands
                    pc = predicted_pressure(pm, c, pc, z_now[b, c], pending[b, :, c], decay, tau, dt,
                                            x[b], xd[b], xdd[b], flow_slope, line_vg)
                pd[b, c] = p_des
                # step 1: e1, s1 (eq. 21), requested rate and virtual area (eq. 23)
                e1 = pc - p_des  # eq. 21
                integ = np.minimum(np.maximum(integral[b, c] + e1 * dt, -lim), lim)
                integral[b, c] = integ
                s1 = e1 + lam * integ  # eq. 21
                # the chamber's volume with the line's (control/line.py): the filling branch's decides w's sign
                vol_fill = effective_volume(vol_c, alpha_in, line_vg)
                w = requested_rate(p_des_rate, e1, s1, pc, vol_fill, vol_d, lam, eta_1, phi_1, alpha_volume)
                alpha = alpha_in if w >= 0.0 else alpha_out
                vol = effective_volume(vol_c, alpha, line_vg)
                if vol != vol_fill:
                    w = requested_rate(p_des_rate, e1, s1, pc, vol, vol_d, lam, eta_1, phi_1, alpha_volume)
                mu, dmu_dp, mu_floored = flow_branch_one(supply, flow, sonic, pc, w, mu_frac)
                beta = virtual_area(w, vol, mu, rt, alpha)  # eq. 23
                beta_limited = np.abs(beta) > area_max
                beta = np.minimum(np.maximum(beta, -area_max), area_max)
                # model pressure rate at the estimated spool (eq. 18), for ė1, µ̇ and ẇ
                zc = z[b, c]
                area_z, slope_z = _k.valve_area_and_derivative(coeffs, zc)  # eq. 15 and its derivative
                mdot = _k.spool_mass_flow(supply, flow, pc, zc, np.abs(area_z))  # eq. 13
                p_rate = _line.pressure_rate(rt, thermo, pc, vol_c, vol_d, mdot, line_vg)  # eq. 1, controller's α
                e1_rate = p_rate - p_des_rate
                s1_rate = e1_rate + lam * e1
                inside = np.abs(s1) < phi_1
                w_rate = (p_des_accel - lam * e1_rate - (eta_1 / phi_1 * s1_rate if inside else 0.0)
                          + alpha_volume * (p_rate * vol_d + pc * vol_dd - pc * vol_d * vol_d / vol) / vol)
                beta_rate = virtual_area_rate(beta, w, w_rate, vol, vol_d, mu, dmu_dp * p_rate, rt, alpha)
                if beta_limited:
                    beta_rate = 0.0  # eq. 32
                # step 2: area error (eq. 25) and valve command (eq. 28)
                e2 = area_error(area_z, beta)  # eq. 25
                slope = floored_slope(slope_z, zc, z_steep, slope_floor, end_floor)
                # behind a line the inner loop's rate η2/φ2 is scaled by V/(V + α·V_l/γ) (control/line.py)
                uc = valve_command(zc, slope, beta_rate, e2, s1, mu, vol, rt, alpha, tau, eta_2 * (vol_c / vol),
                                   phi_2, w_cross)  # eq. 28
                uc = np.minimum(np.maximum(uc, -1.0), 1.0)
                u[b, c] = uc
                z[b, c] = spool_update(zc, uc, decay)  # observer, eq. 12
                if predict:  # the oldest pending command reaches the valve now; uc joins the queue
                    z_now[b, c] = spool_update(z_now[b, c], pending[b, 0, c], decay)  # eq. 12
                    for j in range(npred - 1):
                        pending[b, j, c] = pending[b, j + 1, c]
                    pending[b, npred - 1, c] = uc
                diag[0, b, c] = e1
                diag[1, b, c] = s1
                diag[2, b, c] = beta
                diag[3, b, c] = e2
                diag[4, b, c] = zc
                diag[5, b, c] = 1.0 if mu_floored else 0.0
                diag[6, b, c] = 1.0 if beta_limited else 0.0

    return backstepping_step


_DIGEST = _k.sources_digest(_k, _desired, _line, _observer, _predictor, sys.modules[__name__])
#: The tick kernels without and with the delay predictor (indexed by predict_ticks > 0).
_STEP_KERNELS = (_make_step_kernel(_DIGEST, False), _make_step_kernel(_DIGEST, True))


class SlidingPressureController:
    """What the two sliding-mode pressure controllers (backstepping-SMC here, the valve-blind SMC of
    control/baselines.py) set up alike: the options, the nominal model with the options' α's, RT, the
    eq. 17 desired-pressure map, the kernel's model constants, the anti-windup bound of λ∫e1 (eq. 21) as a
    bound on ∫e1, and the integrator state (B, 2)."""

    def __init__(self, params: PneumaticParams, dt_s: float, options):
        if not dt_s > 0:
            raise ValueError(f"dt_s = {dt_s!r}: expected a control period > 0")
        self.options = o = options
        self.params = params
        self.model = params.with_values(alpha_in=o.alpha_in, alpha_out=o.alpha_out, alpha_volume=o.alpha_volume)
        self.dt_s = dt_s
        self.rt = params.gas.gas_constant * params.gas.temperature
        self.desired = DesiredPressureMap(params, o.pressure_margin_pa)
        self._model_constants = _k.constants_array(kernel_constants(self.model))
        self._integral_limit = o.integral_limit_pa / o.lambda_1_s if o.lambda_1_s > 0 else np.inf

    def reset(self, batch_size: int) -> None:
        self.batch_size = batch_size
        self.integral = np.zeros((batch_size, 2))  # ∫e1 dt per chamber (eq. 21), Pa·s


class BacksteppingController(SlidingPressureController):
    """Backstepping-SMC force/stiffness controller (implements `orthosim.control.types.Controller`).

    `params` is the plant's nominal parameter set; the controller replaces its α's by the options'.
    `diagnostics` holds the last tick's internal signals (B, 2) for traces: e1, s1, beta, e2, z_hat,
    mu_floored, beta_limited. A tick is one compiled kernel (`backstepping_step`) over batch × chamber;
    `step` returns fresh output arrays every tick, the integrator and the observer's ẑ are updated in place.
    `predict_ticks` (option) = D > 0: the commands are computed for the state D ticks ahead, assuming the
    loop applies each one D ticks after its sample and holds the valves centred before the first
    (`sims.engine.loop.CommandDelay`).
    """

    def __init__(self, params: PneumaticParams, dt_s: float, options: BacksteppingOptions | None = None,
                 batch_size: int = 1):
        super().__init__(params, dt_s, options or BacksteppingOptions())
        o = self.options
        self.predict_ticks = o.predict_ticks or 0
        self.tau = params.valve.valve_tau
        self.area_max = float(valve_area(params, 1.0))
        z_steep, end_floor = slope_floors(params, o.area_slope_floor_m2)
        self.observer = SpoolObserver(self.tau, dt_s, batch_size)
        self._gains = np.array([o.lambda_1_s, o.eta_1_pa_s, o.phi_1_pa, o.eta_2_m2_s, o.phi_2_m2,
                                o.cross_weight_m4_pa2, o.area_slope_floor_m2, o.mu_floor_fraction,
                                self._integral_limit, dt_s, self.tau, self.area_max,
                                _sonic_flux_per_pa(self.model), self.observer.decay, o.alpha_in, o.alpha_out,
                                o.alpha_volume, z_steep, end_floor, flow_slope_bound(params),
                                line_volume_per_gamma(o.line_length_m, o.line_diameter_m, params.gas.gamma)])
        # the predictor's model: the plant's nominal α's, not the control law's (docs/control.md)
        self._predictor_constants = _k.constants_array(kernel_constants(params))
        self.reset(batch_size)

    def reset(self, batch_size: int) -> None:
        super().reset(batch_size)
        self.observer.reset(batch_size)
        self._pending = np.zeros((batch_size, self.predict_ticks, 2))  # sent, not yet applied (oldest first)
        self._z_now = np.zeros((batch_size, 2))  # the spool the pending commands start from
        self._diag = None

    @property
    def diagnostics(self) -> dict[str, np.ndarray]:
        """The last tick's e1, s1 (Pa), beta, e2 (m²), z_hat, mu_floored, beta_limited (bool), each (B, 2)."""
        d = self._diag
        if d is None:
            return {}
        out = {name: d[i] for i, name in enumerate(DIAGNOSTICS)}
        out["mu_floored"] = d[5] != 0
        out["beta_limited"] = d[6] != 0
        return out

    def kernel_arguments(self) -> tuple[tuple, tuple, np.ndarray]:
        """(constants, state, diag): the tick kernel's arguments before and after its ten per-tick inputs, so
        that `_STEP_KERNELS[predict_ticks > 0](*constants, *step_inputs(…), *state, u, pd, clipped, diag)` is
        one `step`. The state arrays are the controller's own, updated in place; `diag` (7, B, 2) becomes
        `diagnostics`. A loop compiled around the kernel (sims/engine/bench_tick.py) makes the same call."""
        b = self.batch_size
        z = self.observer.z = as_batch(self.observer.z, (b, 2), "observer.z")
        self._diag = np.empty((len(DIAGNOSTICS), b, 2))
        return ((self._model_constants, self.desired.constants, self._gains, self._predictor_constants),
                (self.integral, z, self._pending, self._z_now), self._diag)

    def step(self, measurement: Measurement, reference: Reference) -> ControlOutput:
        b = self.batch_size
        u, pd = np.empty((b, 2)), np.empty((b, 2))
        clipped = np.empty(b, dtype=bool)
        constants, state, diag = self.kernel_arguments()
        _STEP_KERNELS[self.predict_ticks > 0](*constants, *step_inputs(b, measurement, reference), *state,
                                              u, pd, clipped, diag)
        return ControlOutput(valve_command=u, pressure_desired_pa=pd, clipped=clipped)
