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
  ∂Av/∂z is floored (it is ≈ 0 in the dead zone); w× (m⁴/Pa²) weights the Lyapunov cross term so that
  V2 = ½s1² + ½e2²/w× is dimensionally consistent (the paper's unit weight is off by ~1e18 in SI).
* β̇ (eq. 32) is the exact time derivative of eq. 23, with Ṗ taken from the controller's model
  (the pressure rate it predicts for the estimated spool), not from differentiating the noisy sensor.
* ẑ is the spool observer's estimate (`SpoolObserver`, eq. 12 exact under ZOH).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from orthosim.actuator import (
    PneumaticParams,
    Thermo,
    chamber_volume_rates,
    chamber_volumes,
    flow_function,
    flow_function_partials,
    pressure_rate,
    valve_area,
    valve_area_derivative,
    valve_mass_flow,
)
from orthosim.control.desired import DesiredPressureMap
from orthosim.control.observer import SpoolObserver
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
    area_slope_floor_m2: float = 1.0e-6  # floor of ∂Av/∂z (eq. 28), m² per unit z
    mu_floor_fraction: float = 0.05  # floor of µ as a fraction of the sonic µ at the upstream pressure
    integral_limit_pa: float = 2.0e4  # |λ·∫e1| <= this (anti-windup of eq. 21), Pa
    pressure_margin_pa: float = 0.0  # keep desired pressures this far inside [Patm, Psupply], Pa
    alpha_in: float = 1.0  # controller's α for charging (paper: 1, isothermal)
    alpha_out: float = 1.0  # controller's α for discharging
    alpha_volume: float = 1.0  # controller's α for the piston's compression term

    def __post_init__(self) -> None:
        validate_options(self, nonnegative=("lambda_1_s", "eta_1_pa_s", "eta_2_m2_s",
                                            "cross_weight_m4_pa2", "pressure_margin_pa"),
                         positive=("phi_1_pa", "phi_2_m2", "area_slope_floor_m2", "mu_floor_fraction",
                                   "integral_limit_pa", "alpha_in", "alpha_out", "alpha_volume"))
        if self.mu_floor_fraction >= 1:
            raise ValueError(f"mu_floor_fraction = {self.mu_floor_fraction!r}: expected a value in (0, 1)")

    @property
    def thermo(self) -> Thermo:
        return Thermo(self.alpha_in, self.alpha_out, self.alpha_volume)


def validate_options(opts: object, nonnegative: tuple[str, ...] = (), positive: tuple[str, ...] = ()) -> None:
    """Type- and range-check float fields of a frozen options dataclass; errors name the field."""
    for name in nonnegative + positive:
        value = getattr(opts, name)
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise ValueError(f"controller option '{name}' = {value!r}: expected a number")
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"controller option '{name}' = {value!r}: expected a finite number")
        if name in positive and not value > 0:
            raise ValueError(f"controller option '{name}' = {value!r}: expected a value > 0")
        if name in nonnegative and not value >= 0:
            raise ValueError(f"controller option '{name}' = {value!r}: expected a value >= 0")
        object.__setattr__(opts, name, value)


# ----------------------------------------------------------------------------------------------------
# Equation groups (all arrays broadcast; (B, 2) in the controller)


def sat(y, phi):
    """Saturation within a boundary layer, eq. 33: y/φ inside |y| ≤ φ, sgn(y) outside."""
    return np.clip(y / phi, -1.0, 1.0)  # eq. 33


def flow_branch(params: PneumaticParams, pressure_pa, requested_rate_pa_s, mu_floor_fraction: float):
    """µ of eq. 19 and ∂µ/∂P for the branch the *requested* flow needs (supply if w ≥ 0, else exhaust).

    Returns (µ, ∂µ/∂P, floored): µ floored at `mu_floor_fraction` of the sonic µ at the upstream
    pressure (µ → 0 as P → Psupply while filling or P → Patm while exhausting); ∂µ/∂P is 0 where floored.
    """
    sup = params.supply
    fill = requested_rate_pa_s >= 0.0
    p = np.maximum(pressure_pa, 0.0)
    p_up = np.where(fill, sup.supply_pressure, np.maximum(p, sup.atm_pressure))
    p_down = np.where(fill, p, sup.atm_pressure)
    d_up, d_down = flow_function_partials(params, p_up, p_down)
    # eq. 14 is homogeneous of degree 1 in (Pu, Pd): µ = Pu·∂µ/∂Pu + Pd·∂µ/∂Pd (one evaluation, not two)
    mu = p_up * d_up + np.minimum(p_down, p_up) * d_down  # eq. 14, 19
    dmu_dp = np.where(fill, d_down, d_up)
    floor = mu_floor_fraction * _sonic_flux_per_pa(params) * p_up
    floored = mu < floor
    return np.maximum(mu, floor), np.where(floored, 0.0, dmu_dp), floored


@functools.lru_cache(maxsize=16)
def _sonic_flux_per_pa(params: PneumaticParams) -> float:
    """µ(Pu, 0)/Pu: the sonic mass flux per unit area and upstream pressure (eq. 14)."""
    return float(flow_function(params, 1.0, 0.0))


def requested_rate(pd_rate_pa_s, e1_pa, s1_pa, pressure_pa, volume_m3, volume_rate_m3_s,
                   lambda_1_s, eta_1_pa_s, phi_1_pa, alpha_volume):
    """w: the pressure rate the valve flow must produce, the bracket of eq. 23 (Pa/s)."""
    return (pd_rate_pa_s - lambda_1_s * e1_pa - eta_1_pa_s * sat(s1_pa, phi_1_pa)
            + alpha_volume * pressure_pa * volume_rate_m3_s / volume_m3)  # eq. 23


def virtual_area(requested_rate_pa_s, volume_m3, mu, rt, alpha):
    """β = V·w/(R·T·α·µ), the valve area that makes eq. 20 track Pd (eq. 23), m² (signed: + supply)."""
    return volume_m3 * requested_rate_pa_s / (rt * alpha * mu)  # eq. 23


def area_error(area_m2, beta_m2):
    """e2 = Av(ẑ) − β (eq. 25), m²."""
    return area_m2 - beta_m2  # eq. 25


def virtual_area_rate(beta_m2, requested_rate_pa_s, requested_rate_dot, volume_m3, volume_rate_m3_s,
                      mu, mu_rate, rt, alpha):
    """β̇, the exact time derivative of eq. 23 (eq. 32), m²/s:
    β̇ = (V̇·w + V·ẇ)/(R·T·α·µ) − β·µ̇/µ."""
    return ((volume_rate_m3_s * requested_rate_pa_s + volume_m3 * requested_rate_dot) / (rt * alpha * mu)
            - beta_m2 * mu_rate / mu)  # eq. 32


def valve_command(z, area_slope_m2, beta_rate_m2_s, e2_m2, s1_pa, mu, volume_m3, rt, alpha, valve_tau_s,
                  eta_2_m2_s, phi_2_m2, cross_weight_m4_pa2):
    """u = z + τv/(∂Av/∂z)·(β̇ − η2·sat(e2/φ2) − w×·s1·R·T·α·µ/V) (eq. 28); ∂Av/∂z already floored."""
    return z + valve_tau_s / area_slope_m2 * (
        beta_rate_m2_s - eta_2_m2_s * sat(e2_m2, phi_2_m2)
        - cross_weight_m4_pa2 * s1_pa * rt * alpha * mu / volume_m3)  # eq. 28


# ----------------------------------------------------------------------------------------------------
# The controller


class BacksteppingController:
    """Backstepping-SMC force/stiffness controller (implements `orthosim.control.types.Controller`).

    `params` is the plant's nominal parameter set; the controller replaces its α's by the options'.
    `diagnostics` holds the last tick's internal signals (B, 2) for traces: e1, s1, beta, e2, z_hat,
    mu_floored, beta_limited.
    """

    def __init__(self, params: PneumaticParams, dt_s: float, options: BacksteppingOptions | None = None,
                 batch_size: int = 1):
        if not dt_s > 0:
            raise ValueError(f"dt_s = {dt_s!r}: expected a control period > 0")
        self.options = opts = options or BacksteppingOptions()
        self.params = params
        self.model = params.with_values(alpha_in=opts.alpha_in, alpha_out=opts.alpha_out,
                                        alpha_volume=opts.alpha_volume)
        self.dt_s = dt_s
        self.rt = params.gas.gas_constant * params.gas.temperature
        self.tau = params.valve.valve_tau
        self.area_max = float(valve_area(params, 1.0))
        self.desired = DesiredPressureMap(params, opts.pressure_margin_pa)
        self.observer = SpoolObserver(self.tau, dt_s, batch_size)
        self.reset(batch_size)

    def reset(self, batch_size: int) -> None:
        self.batch_size = batch_size
        self.integral = np.zeros((batch_size, 2))  # ∫e1 dt per chamber (eq. 21), Pa·s
        self.observer.reset(batch_size)
        self.diagnostics: dict[str, np.ndarray] = {}

    def step(self, measurement: Measurement, reference: Reference) -> ControlOutput:
        o, m = self.options, self.model
        p = measurement.pressure_pa
        x = measurement.position_m
        xd = measurement.velocity_m_s
        xdd = measurement.acceleration_m_s2
        des = self.desired(reference.force_n, reference.force_rate_n_s, reference.force_accel_n_s2,
                           reference.stiffness_n_m, reference.stiffness_rate_n_m_s,
                           reference.stiffness_accel_n_m_s2, x, xd, xdd)
        va, vb = chamber_volumes(m, x)
        dva, dvb = chamber_volume_rates(m, x, xd)
        ddva, ddvb = chamber_volume_rates(m, x, xdd)  # V̈ = ±A·ẍ (same end-stop rule)
        vol = np.stack((va, vb), axis=-1)
        vol_d = np.stack((dva, dvb), axis=-1)
        vol_dd = np.stack((ddva, ddvb), axis=-1)

        # step 1: e1, s1 (eq. 21), requested rate and virtual area (eq. 23)
        e1 = p - des.pressure_pa  # eq. 21
        lim = o.integral_limit_pa / o.lambda_1_s if o.lambda_1_s > 0 else np.inf
        self.integral = np.clip(self.integral + e1 * self.dt_s, -lim, lim)
        s1 = e1 + o.lambda_1_s * self.integral  # eq. 21
        w = requested_rate(des.rate_pa_s, e1, s1, p, vol, vol_d, o.lambda_1_s, o.eta_1_pa_s, o.phi_1_pa,
                           o.alpha_volume)
        mu, dmu_dp, mu_floored = flow_branch(m, p, w, o.mu_floor_fraction)
        alpha = np.where(w >= 0.0, o.alpha_in, o.alpha_out)
        beta = virtual_area(w, vol, mu, self.rt, alpha)  # eq. 23
        beta_limited = np.abs(beta) > self.area_max
        beta = np.clip(beta, -self.area_max, self.area_max)

        # model pressure rate at the estimated spool (eq. 18), for ė1, µ̇ and ẇ
        z = self.observer.z
        mdot, _ = valve_mass_flow(m, p, z)  # eq. 13
        p_rate = pressure_rate(m, p, vol, vol_d, mdot)  # eq. 1 with the controller's α
        e1_rate = p_rate - des.rate_pa_s
        s1_rate = e1_rate + o.lambda_1_s * e1
        inside = np.abs(s1) < o.phi_1_pa
        w_rate = (des.accel_pa_s2 - o.lambda_1_s * e1_rate
                  - np.where(inside, o.eta_1_pa_s / o.phi_1_pa * s1_rate, 0.0)
                  + o.alpha_volume * (p_rate * vol_d + p * vol_dd - p * vol_d * vol_d / vol) / vol)
        beta_rate = virtual_area_rate(beta, w, w_rate, vol, vol_d, mu, dmu_dp * p_rate, self.rt, alpha)
        beta_rate = np.where(beta_limited, 0.0, beta_rate)  # eq. 32

        # step 2: area error (eq. 25) and valve command (eq. 28)
        e2 = area_error(valve_area(m, z), beta)  # eq. 25
        slope = np.maximum(valve_area_derivative(m, z), o.area_slope_floor_m2)
        u = valve_command(z, slope, beta_rate, e2, s1, mu, vol, self.rt, alpha, self.tau, o.eta_2_m2_s,
                          o.phi_2_m2, o.cross_weight_m4_pa2)  # eq. 28
        u = np.clip(u, -1.0, 1.0)
        self.observer.update(u)
        self.diagnostics = dict(e1=e1, s1=s1, beta=beta, e2=e2, z_hat=z, mu_floored=mu_floored,
                                beta_limited=beta_limited)
        return ControlOutput(valve_command=u, pressure_desired_pa=des.pressure_pa, clipped=des.clipped)
