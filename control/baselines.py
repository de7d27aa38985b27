"""Baseline controllers on the same plant and loop as the backstepping controller, for comparison.

* `ValveBlindSMC` — a sliding-mode pressure controller in the style of Shen & Goldfarb (2007): the valve
  is taken as static (z = u, no spool lag). The required valve area comes from the pressure ODE (eq. 20)
  with a switching term in a boundary layer, exactly the virtual area β of eq. 23, and is mapped to a
  command through the inverse of the static area curve Av(z) (eq. 15). It is what the paper's step 1
  would be without step 2.
* `PIPressureController` — a PI loop on each chamber's pressure with conditional-integration anti-windup.

Both use the same desired pressures (eq. 17 with force-priority projection) and the same model as the
backstepping controller (the Python reference with the controller's α, default isothermal).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from orthosim.actuator import PneumaticParams, chamber_volume_rates, chamber_volumes, unsigned_valve_area
from orthosim.control.backstepping import flow_branch, requested_rate, validate_options, virtual_area
from orthosim.control.desired import DesiredPressureMap
from orthosim.control.types import ControlOutput, Measurement, Reference

# ----------------------------------------------------------------------------------------------------
# Valve-blind sliding mode


@dataclass(frozen=True)
class SMCOptions:
    """Gains of the valve-blind SMC (SI)."""

    lambda_1_s: float = 60.0  # λ: s = e + λ∫e, 1/s
    eta_pa_s: float = 1.5e6  # switching gain, Pa/s
    phi_pa: float = 5.0e3  # boundary layer of s, Pa
    mu_floor_fraction: float = 0.05  # floor of µ (fraction of the sonic µ at the upstream pressure)
    integral_limit_pa: float = 2.0e4  # |λ·∫e| <= this, Pa
    pressure_margin_pa: float = 0.0
    alpha_in: float = 1.0
    alpha_out: float = 1.0
    alpha_volume: float = 1.0

    def __post_init__(self) -> None:
        validate_options(self, nonnegative=("lambda_1_s", "eta_pa_s", "pressure_margin_pa"),
                         positive=("phi_pa", "mu_floor_fraction", "integral_limit_pa", "alpha_in",
                                   "alpha_out", "alpha_volume"))
        if self.mu_floor_fraction >= 1:
            raise ValueError(f"mu_floor_fraction = {self.mu_floor_fraction!r}: expected a value in (0, 1)")


def inverse_area_table(params: PneumaticParams, points: int = 2001):
    """(area_m2, s) tables of the unsigned eq. 15 curve on 0 ≤ s ≤ 1, made strictly increasing (a ramp
    of 1e-9 of the largest area per unit s is added, so the dead zone maps to a steep but single-valued
    branch), for `np.interp(|A|, area, s)`."""
    s = np.linspace(0.0, 1.0, points)
    area = np.maximum.accumulate(unsigned_valve_area(params.valve.valve_area, s))
    area = area + 1e-9 * area[-1] * s
    return area, s


class ValveBlindSMC:
    """Shen & Goldfarb-style SMC: β of eq. 23 through the inverse static area curve, u = Av⁻¹(β)."""

    def __init__(self, params: PneumaticParams, dt_s: float, options: SMCOptions | None = None,
                 batch_size: int = 1):
        if not dt_s > 0:
            raise ValueError(f"dt_s = {dt_s!r}: expected a control period > 0")
        self.options = opts = options or SMCOptions()
        self.params = params
        self.model = params.with_values(alpha_in=opts.alpha_in, alpha_out=opts.alpha_out,
                                        alpha_volume=opts.alpha_volume)
        self.dt_s = dt_s
        self.rt = params.gas.gas_constant * params.gas.temperature
        self.area_table, self.s_table = inverse_area_table(params)
        self.desired = DesiredPressureMap(params, opts.pressure_margin_pa)
        self.reset(batch_size)

    def reset(self, batch_size: int) -> None:
        self.integral = np.zeros((batch_size, 2))

    def step(self, measurement: Measurement, reference: Reference) -> ControlOutput:
        o, m = self.options, self.model
        p, x, xd = measurement.pressure_pa, measurement.position_m, measurement.velocity_m_s
        des = self.desired(reference.force_n, reference.force_rate_n_s, reference.force_accel_n_s2,
                           reference.stiffness_n_m, reference.stiffness_rate_n_m_s,
                           reference.stiffness_accel_n_m_s2, x, xd, measurement.acceleration_m_s2)
        va, vb = chamber_volumes(m, x)
        dva, dvb = chamber_volume_rates(m, x, xd)
        vol = np.stack((va, vb), axis=-1)
        vol_d = np.stack((dva, dvb), axis=-1)
        e = p - des.pressure_pa
        lim = o.integral_limit_pa / o.lambda_1_s if o.lambda_1_s > 0 else np.inf
        self.integral = np.clip(self.integral + e * self.dt_s, -lim, lim)
        s = e + o.lambda_1_s * self.integral
        w = requested_rate(des.rate_pa_s, e, s, p, vol, vol_d, o.lambda_1_s, o.eta_pa_s, o.phi_pa,
                           o.alpha_volume)
        mu, _, _ = flow_branch(m, p, w, o.mu_floor_fraction)
        alpha = np.where(w >= 0.0, o.alpha_in, o.alpha_out)
        area = virtual_area(w, vol, mu, self.rt, alpha)  # required area, eq. 23
        u = np.sign(area) * np.interp(np.abs(area), self.area_table, self.s_table)  # z = Av⁻¹(A), u = z
        return ControlOutput(valve_command=u, pressure_desired_pa=des.pressure_pa, clipped=des.clipped)


# ----------------------------------------------------------------------------------------------------
# PI on pressure


@dataclass(frozen=True)
class PIOptions:
    """Gains of the per-chamber PI pressure loop: u = kp·(Pd − P) + ki·∫(Pd − P)dt, clipped to ±1."""

    kp_per_pa: float = 6.0e-6  # 1/Pa
    ki_per_pa_s: float = 3.0e-4  # 1/(Pa·s)
    pressure_margin_pa: float = 0.0

    def __post_init__(self) -> None:
        validate_options(self, nonnegative=("kp_per_pa", "ki_per_pa_s", "pressure_margin_pa"))


class PIPressureController:
    """PI per chamber with conditional-integration anti-windup (the integrator holds while the command
    is saturated and the error would drive it further into saturation)."""

    def __init__(self, params: PneumaticParams, dt_s: float, options: PIOptions | None = None,
                 batch_size: int = 1):
        if not dt_s > 0:
            raise ValueError(f"dt_s = {dt_s!r}: expected a control period > 0")
        self.options = options or PIOptions()
        self.params = params
        self.dt_s = dt_s
        self.desired = DesiredPressureMap(params, self.options.pressure_margin_pa)
        self.reset(batch_size)

    def reset(self, batch_size: int) -> None:
        self.integral = np.zeros((batch_size, 2))  # ∫(Pd − P)dt, Pa·s

    def step(self, measurement: Measurement, reference: Reference) -> ControlOutput:
        o = self.options
        des = self.desired(reference.force_n, reference.force_rate_n_s, reference.force_accel_n_s2,
                           reference.stiffness_n_m, reference.stiffness_rate_n_m_s,
                           reference.stiffness_accel_n_m_s2, measurement.position_m,
                           measurement.velocity_m_s, measurement.acceleration_m_s2)
        e = des.pressure_pa - measurement.pressure_pa
        trial = self.integral + e * self.dt_s
        raw = o.kp_per_pa * e + o.ki_per_pa_s * trial
        windup = (np.abs(raw) > 1.0) & (np.sign(raw) == np.sign(e))
        self.integral = np.where(windup, self.integral, trial)
        u = np.clip(o.kp_per_pa * e + o.ki_per_pa_s * self.integral, -1.0, 1.0)
        return ControlOutput(valve_command=u, pressure_desired_pa=des.pressure_pa, clipped=des.clipped)
