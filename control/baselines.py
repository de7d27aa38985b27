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

import sys
from dataclasses import dataclass

import numpy as np

from orthosim.actuator import PneumaticParams, unsigned_valve_area
from orthosim.actuator import kernels as _k
from orthosim.control import backstepping as _backstepping
from orthosim.control import desired as _desired
from orthosim.control.backstepping import (SlidingPressureController, _sonic_flux_per_pa, flow_branch_one,
                                           requested_rate, step_inputs, virtual_area)
from orthosim.control.desired import DesiredPressureMap, desired_one
from orthosim.control.options import check_option_fields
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
        check_option_fields("controller", self,
                            nonnegative=("lambda_1_s", "eta_pa_s", "pressure_margin_pa"),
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


def _make_smc_kernel(digest: str):
    @_k.jit
    def smc_step(mc, dc, g, area_table, s_table, p, x, xd, xdd, f, fr, fa, k, kr, ka, integral, u, pd,
                 clipped):
        """One tick of the valve-blind SMC for B cylinders × 2 chambers; `integral` updated in place."""
        digest  # noqa: B018  part of numba's cache key: sources of every inlined file
        cyl, coeffs, flow, supply, rt, thermo = _k.unpack_constants(mc)
        lam, eta, phi, mu_frac, lim, dt, sonic = g[0], g[1], g[2], g[3], g[4], g[5], g[6]
        alpha_in, alpha_out, alpha_volume = g[7], g[8], g[9]
        for b in range(p.shape[0]):
            pad, pbd, rad, rbd, _, _, cl, _ = desired_one(dc, f[b], fr[b], fa[b], k[b], kr[b], ka[b],
                                                          x[b], xd[b], xdd[b])
            clipped[b] = cl
            va, vb = _k.chamber_volumes(cyl, x[b])
            dva, dvb = _k.chamber_volume_rates(cyl, x[b], xd[b])
            for c in range(2):
                if c == 0:
                    vol, vol_d, p_des, p_des_rate = va, dva, pad, rad
                else:
                    vol, vol_d, p_des, p_des_rate = vb, dvb, pbd, rbd
                pc = p[b, c]
                pd[b, c] = p_des
                e = pc - p_des
                integ = np.minimum(np.maximum(integral[b, c] + e * dt, -lim), lim)
                integral[b, c] = integ
                s = e + lam * integ
                w = requested_rate(p_des_rate, e, s, pc, vol, vol_d, lam, eta, phi, alpha_volume)
                mu, _, _ = flow_branch_one(supply, flow, sonic, pc, w, mu_frac)
                alpha = alpha_in if w >= 0.0 else alpha_out
                area = virtual_area(w, vol, mu, rt, alpha)  # required area, eq. 23
                u[b, c] = np.sign(area) * np.interp(np.abs(area), area_table, s_table)  # z = Av⁻¹(A), u = z

    return smc_step


class ValveBlindSMC(SlidingPressureController):
    """Shen & Goldfarb-style SMC: β of eq. 23 through the inverse static area curve, u = Av⁻¹(β).
    A tick is one compiled kernel (`smc_step`) over batch × chamber."""

    def __init__(self, params: PneumaticParams, dt_s: float, options: SMCOptions | None = None,
                 batch_size: int = 1):
        super().__init__(params, dt_s, options or SMCOptions())
        o = self.options
        self.area_table, self.s_table = inverse_area_table(params)
        self._gains = np.array([o.lambda_1_s, o.eta_pa_s, o.phi_pa, o.mu_floor_fraction, self._integral_limit,
                                dt_s, _sonic_flux_per_pa(self.model), o.alpha_in, o.alpha_out, o.alpha_volume])
        self.reset(batch_size)

    def step(self, measurement: Measurement, reference: Reference) -> ControlOutput:
        b = self.batch_size
        u, pd = np.empty((b, 2)), np.empty((b, 2))
        clipped = np.empty(b, dtype=bool)
        _smc_kernel(self._model_constants, self.desired.constants, self._gains, self.area_table,
                    self.s_table, *step_inputs(b, measurement, reference), self.integral, u, pd, clipped)
        return ControlOutput(valve_command=u, pressure_desired_pa=pd, clipped=clipped)


# ----------------------------------------------------------------------------------------------------
# PI on pressure


@dataclass(frozen=True)
class PIOptions:
    """Gains of the per-chamber PI pressure loop: u = kp·(Pd − P) + ki·∫(Pd − P)dt, clipped to ±1."""

    kp_per_pa: float = 6.0e-6  # 1/Pa
    ki_per_pa_s: float = 3.0e-4  # 1/(Pa·s)
    pressure_margin_pa: float = 0.0

    def __post_init__(self) -> None:
        check_option_fields("controller", self,
                            nonnegative=("kp_per_pa", "ki_per_pa_s", "pressure_margin_pa"))


def _make_pi_kernel(digest: str):
    @_k.jit
    def pi_step(dc, g, p, x, xd, xdd, f, fr, fa, k, kr, ka, integral, u, pd, clipped):
        """One tick of the PI loops for B cylinders × 2 chambers; `integral` updated in place."""
        digest  # noqa: B018  part of numba's cache key: sources of every inlined file
        kp, ki, dt = g[0], g[1], g[2]
        for b in range(p.shape[0]):
            pad, pbd, _, _, _, _, cl, _ = desired_one(dc, f[b], fr[b], fa[b], k[b], kr[b], ka[b],
                                                      x[b], xd[b], xdd[b])
            clipped[b] = cl
            for c in range(2):
                p_des = pad if c == 0 else pbd
                pd[b, c] = p_des
                e = p_des - p[b, c]
                trial = integral[b, c] + e * dt
                raw = kp * e + ki * trial
                windup = np.abs(raw) > 1.0 and np.sign(raw) == np.sign(e)  # conditional integration
                if not windup:
                    integral[b, c] = trial
                u[b, c] = np.minimum(np.maximum(kp * e + ki * integral[b, c], -1.0), 1.0)

    return pi_step


class PIPressureController:
    """PI per chamber with conditional-integration anti-windup (the integrator holds while the command
    is saturated and the error would drive it further into saturation). A tick is one compiled kernel
    (`pi_step`) over batch × chamber."""

    def __init__(self, params: PneumaticParams, dt_s: float, options: PIOptions | None = None,
                 batch_size: int = 1):
        if not dt_s > 0:
            raise ValueError(f"dt_s = {dt_s!r}: expected a control period > 0")
        self.options = options or PIOptions()
        self.params = params
        self.dt_s = dt_s
        self.desired = DesiredPressureMap(params, self.options.pressure_margin_pa)
        self._gains = np.array([self.options.kp_per_pa, self.options.ki_per_pa_s, dt_s])
        self.reset(batch_size)

    def reset(self, batch_size: int) -> None:
        self.batch_size = batch_size
        self.integral = np.zeros((batch_size, 2))  # ∫(Pd − P)dt, Pa·s

    def step(self, measurement: Measurement, reference: Reference) -> ControlOutput:
        b = self.batch_size
        u, pd = np.empty((b, 2)), np.empty((b, 2))
        clipped = np.empty(b, dtype=bool)
        _pi_kernel(self.desired.constants, self._gains, *step_inputs(b, measurement, reference),
                   self.integral, u, pd, clipped)
        return ControlOutput(valve_command=u, pressure_desired_pa=pd, clipped=clipped)


_DIGEST = _k.sources_digest(_k, _desired, _backstepping, sys.modules[__name__])
_smc_kernel = _make_smc_kernel(_DIGEST)
_pi_kernel = _make_pi_kernel(_DIGEST)
