"""Tremor-torque estimation and cancellation (the `torque` strategies, docs/tremor.md "Torque observer").

The orthosis senses its piston position xp (→ the wrist angle θ through the cuff geometry and the moment
arm r = ∂L/∂θ) and its chamber pressures (→ its own force F, eq. 5, and torque τo = r·F). Through a model
of the wrist's impedance Z(s) = I s² + c s + k (identified, `orthosim.control.wrist_identification`; the
model is never read from the MJCF) the torque that the orthosis did not make is

    d = Z θ − τo                                   (tremor + slow voluntary/gravity torques)

which does not depend on what the orthosis does: the estimate stays the tremor's while it is cancelled.
Per tick, over a batch of B members (one compiled kernel each half):

1. **Torque signal for the estimators** (`observe`): dQ = Q(s)·[Ẑ θ − τo], Q a 2nd-order Butterworth
   low-pass at `dob_bandwidth_hz` (Q·Ẑ is proper: the filter's own states give Q s θ and Q s² θ, so
   nothing is differentiated numerically). The tremor estimators (band-pass, WFLC, BMFLC) run on dQ and
   give the tremor frequency f̂; their `tremor` output is mapped back through Q's exact discrete response.
2. **Harmonic disturbance observer** (Kalman filter): θ and τo high-passed by the same Butterworth at
   `highpass_hz`, 2nd or 4th order (removes posture, gravity and voluntary torques below the band; the
   relation θh = (dh + τh)/Z holds for the filtered signals), state [θh, θ̇h, b, p1, q1, …, pM, qM]:

       [θh, θ̇h]⁺ = Φ [θh, θ̇h] + Γ (τh + b + Σ p_r)     (Z discretised exactly, torque held over a tick)
       b⁺ = b + w_b                                   (what is left of the slow torques; the walk ∝ the larger
                                                       of the tremor and the slow torque, up to `bias_reference_nm`)
       [p_r, q_r]⁺ = R(r ω̂ T) [p_r, q_r] + w_r         (internal model of the r-th harmonic, r = 1 … M)

   measured θh (noise σθ = the position sensor's σ / r). p_r + j q_r is the r-th harmonic's phasor of
   the high-passed tremor torque; the random walks w let amplitude and phase drift.
3. **Cancellation** (`command`): the orthosis force whose torque cancels each harmonic when it arrives,

       Fd = −g Σ_r Re{ (p_r + j q_r) / (H(ω_r) · r · C(ω_r) · α_r) },   ω_r = r ω̂ + Im(ẋ_r/x_r) − j Re(ẋ_r/x_r)

   with H the high-pass's exact discrete response (the tremor itself is not high-passed), C that of the
   command's own filters, both at the harmonic's local complex frequency ω_r (x_r = p_r + j q_r, ẋ_r its
   rate state: a phasor that grows and turns as e^{(σ + jδω)t} passes a filter G as G(r ω̂ + δω − jσ)
   does, so the filters' delay of the tremor's envelope is compensated with its phase), and α_r the rest
   of the actuator's response at r f̂ — pressure loop, valve and any delay — learnt online by normalised LMS from the measured force against the commanded phasors
   (initial 1, |α_r| kept in 0.7–1.5 and |arg α_r| ≤ 45°). Nothing is cancelled before a member's wrist
   is identified.
   Learning Â_r closes the error-driven loop: a residual at r f̂ means the force misses the command
   there, and Â_r moves until it does not (docs/tremor.md, "Why the loop is stable").

Units: SI (rad, N·m, N, s). `TorqueOptions` are the scenario's `[orthosis.torque]` keys.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from orthosim.actuator import PneumaticParams
from orthosim.actuator import kernels as _k
from orthosim.control.options import check_option_fields
from orthosim.control.suppression import CancelGains, _butterworth2
from orthosim.control.wrist_identification import IdentificationOptions, ProbeIdentifier

_MAX_HARMONICS = 3
_MAX_PHASE_RAD = math.radians(45.0)  # bound of the learnt actuator phase arg α_r
_MAX_OFFSET = 0.1  # bound of each part of the local complex frequency's offset ẋ/x, relative to r f̂
_BIAS_HOLD_S = 2.0  # decay time of the held fundamental amplitude that scales the slow torque's walk
_SLOW_HZ = 2.0  # low-pass of the slow torque the observer's high-pass lets through (its size scales b's walk)
_SLOW_WEIGHT = 3.0  # … weighed against the tremor's amplitude: a voluntary movement's keeps the full walk
_SATURATION_WINDOW_S = 0.5  # time constant of the average of the force at its bound (`saturation_stop_fraction`)
_H0 = 3  # state index of the first harmonic: [θh, θ̇h, b, x_1, y_1, …]


@dataclass(frozen=True)
class TorqueOptions:
    """`[orthosis.torque]`: the torque observer and the cancellation (module docstring)."""

    dob_bandwidth_hz: float = 30.0  # Q of the estimators' torque signal
    highpass_hz: float = 1.5  # the observer's high-pass (voluntary torques below)
    highpass_order: int = 2  # … a Butterworth biquad (2) or two in cascade (4)
    harmonics: int = 2  # harmonics of f̂ in the internal model (1 … 3)
    harmonic_noise_per_sqrt_s: float = 1.0  # random-walk intensity of each phasor, relative to its amplitude
    harmonic_rate_noise: float = 100.0  # random-walk intensity of each phasor's rate, relative, 1/s^1.5
    harmonic_noise_floor_nm: float = 0.003  # … at least this amplitude, N·m (the search while none is seen)
    bias_noise_nm: float = 0.5  # random-walk intensity of the slow torque b, N·m/√s, for tremors of …
    bias_reference_nm: float = 0.3  # … at least this amplitude; in proportion to a smaller tremor's
    velocity_noise_rad_s: float = 5.0  # model error on θ̇, rad/s/√s
    command_lowpass_hz: float = 60.0  # 2nd-order low-pass of the cancelling force (0: none)
    command_highpass_hz: float = 0.0  # 2nd-order high-pass of the cancelling force (0: none)
    learning_rate: float = 2e-3  # NLMS step of the actuator response Â_r per tick
    gain: float = 1.0  # fraction of the estimated tremor torque cancelled
    min_frequency_hz: float = 2.5  # f̂ is clipped to this band (the estimators' band, with room)
    max_frequency_hz: float = 14.0
    initial_frequency_hz: float = 6.0  # f̂ before the estimator reports one
    max_force_n: float = 25.0
    stiffness_n_per_mm: float = 0.0  # Kd (0: the softest air spring inside the pressure margin)
    pressure_margin_pa: float = 20e3  # both chambers kept this far above atmosphere and below supply
    # the softest spring's floor passes between the chambers at each force reversal, rounded over this much
    # chamber force: both chambers handover_width_n/2 above it at the reversal (0: a corner), N
    handover_width_n: float = 4.0
    # the wrist's impedance before identification: a population prior (docs/tremor.md)
    wrist_inertia_kg_m2: float = 3.0e-3
    wrist_damping_nm_s_rad: float = 0.06
    wrist_stiffness_nm_rad: float = 3.0
    # the soft interface (tissue and straps) between the piston and the bones before identification, as a
    # rotational stiffness and damping at the wrist (0: rigid cuffs; docs/tremor.md)
    interface_stiffness_nm_rad: float = 0.0
    interface_damping_nm_s_rad: float = 0.0
    interface_uncertainty: float = 0.1  # relative error of the interface's deformation model (measurement noise)
    max_interface_ratio: float = 0.1  # no cancellation where |Ẑ/K̂| at f̂ exceeds this (a softer interface)
    # a member whose cancelling force sits at max_force_n more than this fraction of the time (averaged over
    # 0.5 s: a runaway's square wave, not a sine clipped at its peaks) stops cancelling for the rest of the
    # run (0: never)
    saturation_stop_fraction: float = 0.9
    # identification of the wrist by a calibration probe (`orthosim.control.wrist_identification`)
    identify: bool = True
    identify_start_s: float = IdentificationOptions.start_s
    identify_duration_s: float = IdentificationOptions.duration_s
    identify_probe_force_n: float = IdentificationOptions.probe_force_n
    identify_probes: int = IdentificationOptions.probes
    identify_min_probe_hz: float = IdentificationOptions.min_probe_hz
    identify_attempts: int = IdentificationOptions.attempts
    identify_max_residual: float = IdentificationOptions.max_residual
    identify_prior_factor: float = IdentificationOptions.prior_factor
    identify_max_leak: float = IdentificationOptions.max_leak
    identify_settle_hz: float = IdentificationOptions.settle_hz
    identify_settle_max_s: float = IdentificationOptions.settle_max_s

    def __post_init__(self) -> None:
        check_option_fields("orthosis.torque", self,
                            positive=("dob_bandwidth_hz", "highpass_hz", "min_frequency_hz", "max_frequency_hz",
                                      "initial_frequency_hz", "max_force_n", "wrist_inertia_kg_m2", "bias_reference_nm"),
                            nonnegative=("harmonic_noise_per_sqrt_s", "harmonic_noise_floor_nm", "harmonic_rate_noise",
                                         "bias_noise_nm", "velocity_noise_rad_s", "learning_rate", "gain",
                                         "command_lowpass_hz", "command_highpass_hz", "stiffness_n_per_mm",
                                         "pressure_margin_pa", "handover_width_n", "wrist_damping_nm_s_rad",
                                         "wrist_stiffness_nm_rad",
                                         "interface_stiffness_nm_rad", "interface_damping_nm_s_rad", "interface_uncertainty",
                                         "max_interface_ratio", "saturation_stop_fraction"),
                            integers=(("harmonics", 1, _MAX_HARMONICS), ("highpass_order", 2, 4)))
        if self.highpass_order not in (2, 4):
            raise ValueError(f"orthosis.torque option 'highpass_order' = {self.highpass_order!r}: expected 2 or 4")
        if not self.saturation_stop_fraction <= 1.0:
            raise ValueError(f"orthosis.torque option 'saturation_stop_fraction' = {self.saturation_stop_fraction!r}: "
                             "expected a value in [0, 1] (0: never stop)")
        if not self.min_frequency_hz < self.max_frequency_hz:
            raise ValueError(f"orthosis.torque option 'max_frequency_hz' = {self.max_frequency_hz!r}: expected a "
                             f"value > min_frequency_hz ({self.min_frequency_hz!r})")
        if self.learning_rate >= 1.0:
            raise ValueError(f"orthosis.torque option 'learning_rate' = {self.learning_rate!r}: expected 0 … 1")
        if self.gain > 2.0:
            raise ValueError(f"orthosis.torque option 'gain' = {self.gain!r}: expected 0 … 2")
        if not isinstance(self.identify, bool):
            raise ValueError(f"orthosis.torque option 'identify' = {self.identify!r}: expected true or false")
        try:
            self.identification
        except (TypeError, ValueError) as exc:
            raise ValueError(str(exc).replace("identify option '", "option 'identify_")) from None

    @property
    def identification(self) -> IdentificationOptions:
        return IdentificationOptions(self.identify_start_s, self.identify_duration_s, self.identify_probe_force_n,
                                     self.identify_probes, self.identify_min_probe_hz, self.identify_attempts,
                                     self.identify_max_residual, self.identify_prior_factor,
                                     self.identify_max_leak, self.identify_settle_hz,
                                     self.identify_settle_max_s)

    def suppressor_gains(self) -> tuple[CancelGains, float, float]:
        """What the `Suppressor` of a torque strategy takes from these options: the force bound and the
        air-spring level (as `CancelGains`, no damping of its own), the pressure margin (Pa) and the
        hand-over width (N)."""
        return (CancelGains(damping_n_s_per_m=0.0, max_force_n=self.max_force_n,
                            stiffness_n_per_mm=self.stiffness_n_per_mm), self.pressure_margin_pa,
                self.handover_width_n)

    @property
    def wrist_prior(self) -> "WristModel":
        return WristModel(self.wrist_inertia_kg_m2, self.wrist_damping_nm_s_rad, self.wrist_stiffness_nm_rad)


@dataclass(frozen=True)
class WristModel:
    """The wrist's impedance Z(s) = I s² + c s + k about the wrist joint (SI)."""

    inertia_kg_m2: float
    damping_nm_s_rad: float
    stiffness_nm_rad: float

    def impedance(self, frequency_hz):
        s = 2j * np.pi * np.asarray(frequency_hz, dtype=float)
        return self.inertia_kg_m2 * s * s + self.damping_nm_s_rad * s + self.stiffness_nm_rad


def _zoh(a: np.ndarray, b: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation (Φ, Γ) of ẋ = A x + B u."""
    n = a.shape[0]
    m = np.zeros((n + 1, n + 1))
    m[:n, :n], m[:n, n] = a, b
    e = scipy.linalg.expm(m * dt_s)
    return e[:n, :n].copy(), e[:n, n].copy()


@_k.jit
def _biquad_response(cf, w_dt):
    """H(e^{jωT}) of a biquad (b0, b1, b2, a1, a2); ω may be complex (ωT = w_dt): the response to a locally
    exponential phasor, s = jω."""
    z1 = cmath.exp(-1j * w_dt)
    z2 = z1 * z1
    return (cf[0] + cf[1] * z1 + cf[2] * z2) / (1.0 + cf[3] * z1 + cf[4] * z2)


@_k.jit
def _biquad(cf, z, x):
    """One sample through the biquad cf (b0, b1, b2, a1, a2) with state z (2,) (DF-II transposed). The state
    is passed as a row, not as (array, index): a constant index would be a literal type, and numba
    compiles a function once per literal."""
    y = cf[0] * x + z[0]
    z[0] = cf[1] * x - cf[3] * y + z[1]
    z[1] = cf[2] * x - cf[4] * y
    return y


@_k.jit
def _high_pass(cf, z, x, first):
    """`_biquad`; with `first`, a high-pass's state is primed at rest on x first (a constant input gives 0)."""
    if first:
        z[0] = (cf[1] + cf[2]) * x
        z[1] = cf[2] * x
    return _biquad(cf, z, x)


#: Indices of the constants array of the kernels (`TorqueCanceller._consts`).
_CONSTANTS = ("area_a_m2", "area_b_m2", "atm_pa", "position_var_m2", "dt_s", "gain", "learning_rate",
              "min_w", "max_w", "initial_w", "max_force_n", "bias_var", "harmonic_var", "velocity_var", "harmonic_floor",
              "rate_var", "bias_reference_nm2", "bias_hold_decay", "highpass_stages")


@_k.jit
def _observe(c, phi_q, gam_q, out_q, hpc, first, pressure, theta, arm, soft, soft_z, qz, hpz, s, p, row0, tau,
             tau_h, theta_h, probe_h, signal, slow_cf, slow):
    """First half of a tick for B members (module docstring, 1 and the measurement update of 2).
    phi_q (2, 2), gam_q (2,): Q discretised; out_q (B, 3): dQ's θ path output C·x + D·θ as (C0, C1, D);
    soft (B, 4): the soft interface's deformation filter (a, b0, b1) and its error's variance per m² of
    moment arm, soft_z (B, 2) the filter's state (δ, previous τo). Writes tau (B,) the measured orthosis torque, tau_h (B,) and theta_h (B,) it and the bones'
    angle θ = θp − δ high-passed, probe_h (B, 2) the piston's angle and the orthosis's torque high-passed
    (what the identification sees), slow (B,) dQ high-passed and low-passed by slow_cf (the slow torque
    the high-pass lets through)."""
    aa, ab, patm, position_var = c[0], c[1], c[2], c[3]
    n = s.shape[1]
    for b in range(theta.shape[0]):
        tq = arm[b] * ((pressure[b, 0] - patm) * aa - (pressure[b, 1] - patm) * ab)  # r·F, eq. 5
        probe_h[b, 0] = _high_pass(hpc, hpz[b, 2], theta[b], first)
        probe_h[b, 1] = _high_pass(hpc, hpz[b, 3], tq, first)
        tau[b] = tq
        # through a soft interface (docs/tremor.md) the bones are at θ = θp − δ, δ = τo/(k_t + c_t s) the
        # tissue's deformation (exact for τo linear over the tick; 0 with rigid cuffs)
        if first:
            soft_z[b, 0] = (soft[b, 1] + soft[b, 2]) * tq / (1.0 - soft[b, 0])  # at rest
            soft_z[b, 1] = tq
        soft_z[b, 0] = soft[b, 0] * soft_z[b, 0] + soft[b, 1] * tq + soft[b, 2] * soft_z[b, 1]
        soft_z[b, 1] = tq
        th = theta[b] - soft_z[b, 0]
        if first:
            qz[b, 0], qz[b, 1], qz[b, 2], qz[b, 3] = th, 0.0, tq, 0.0
        # dQ = Q·(Ẑθ − τo): the θ path's output, minus the τ path's low-passed state
        signal[b] = out_q[b, 0] * qz[b, 0] + out_q[b, 1] * qz[b, 1] + out_q[b, 2] * th - qz[b, 2]
        # the slow torque the observer's high-pass lets through: dQ high-passed, then low-passed
        slow[b] = _high_pass(slow_cf, hpz[b, 5], _high_pass(hpc, hpz[b, 4], signal[b], first), first)
        for k, u in ((0, th), (2, tq)):
            x0, x1 = qz[b, k], qz[b, k + 1]
            qz[b, k] = phi_q[0, 0] * x0 + phi_q[0, 1] * x1 + gam_q[0] * u
            qz[b, k + 1] = phi_q[1, 0] * x0 + phi_q[1, 1] * x1 + gam_q[1] * u
        # the observer's high-passed inputs, and the Kalman measurement update with θh
        yh = _high_pass(hpc, hpz[b, 0], th, first)
        th_tq = _high_pass(hpc, hpz[b, 1], tq, first)
        if c[18] > 1.0:  # the 4th order: the biquad twice
            yh = _high_pass(hpc, hpz[b, 6], yh, first)
            th_tq = _high_pass(hpc, hpz[b, 7], th_tq, first)
        theta_h[b] = yh
        tau_h[b] = th_tq
        # σθ = σx / r, and through a soft interface the deformation model's error (soft[b, 3]·r², rad²)
        sden = p[b, 0, 0] + position_var / np.maximum(arm[b] * arm[b], 1e-8) + soft[b, 3] * arm[b] * arm[b]
        innov = yh - s[b, 0]
        for j in range(n):
            row0[j] = p[b, 0, j]
        for i in range(n):
            ki = p[b, i, 0] / sden
            s[b, i] += ki * innov
            for j in range(n):
                p[b, i, j] -= ki * row0[j]


@_k.jit
def _command(c, phi_m, gam_m, hpc, cmd_sos, cmd_z, frequency_hz, arm, tau_h, probe, cancel, s, p, a_hat, f_mat,
             scratch, force, tremor, amplitude, slow, hold):
    """Second half of a tick for B members (module docstring, 3 and the time update of 2): the
    cancelling force (for the members where `cancel` (B,)) plus the identification `probe` (B,), the
    tremor-torque estimate (B,) and its fundamental's amplitude (B,). phi_m (B, 2, 2), gam_m (B, 2): each
    member's Ẑ discretised; slow (B,) from `_observe`; hold (B,) the held amplitude² that scales b's walk."""
    dt, mu = c[4], c[6]
    n = s.shape[1]
    m = (n - _H0) // 4
    for b in range(arm.shape[0]):
        gain = c[5] if cancel[b] else 0.0
        fb = frequency_hz[b]
        w = c[9] if not (fb > 0.0) else np.minimum(np.maximum(2.0 * np.pi * fb, c[7]), c[8])
        # cancellation: each harmonic's phasor, un-high-passed, through the command's filters (known
        # exactly) and the learnt rest of the actuator's response
        cmd = 0.0
        d_total = 0.0
        zx = np.zeros(_MAX_HARMONICS)
        zy = np.zeros(_MAX_HARMONICS)
        for r in range(m):
            i = _H0 + 4 * r
            x = complex(s[b, i], s[b, i + 1])
            # the harmonic's local complex frequency: r·ω̂ plus the phasor's own rate in its frame,
            # ẋ/x = σ + jδω (growth and rotation), as s = jΩ: Ω = r·ω̂ + δω − jσ
            ax = x.real * x.real + x.imag * x.imag
            rate = 0j
            if ax > 0.0:
                rate = complex(s[b, i + 2], s[b, i + 3]) * x.conjugate() / ax
                lim = _MAX_OFFSET * (r + 1) * w
                rate = complex(np.minimum(np.maximum(rate.real, -lim), lim), np.minimum(np.maximum(rate.imag, -lim), lim))
            wr = ((r + 1) * w + rate.imag - 1j * rate.real) * dt
            h = _biquad_response(hpc, wr)
            if c[18] > 1.0:
                h = h * h
            d = x / h
            d_total += d.real
            if r == 0:
                amplitude[b] = abs(d)
            filt = complex(1.0, 0.0)
            for q in range(cmd_sos.shape[0]):
                filt *= _biquad_response(cmd_sos[q], wr)
            u = -gain * d / (arm[b] * filt * complex(a_hat[b, r, 0], a_hat[b, r, 1]))
            cmd += u.real
            z = h * filt * u  # the commanded phasor as the high-passed measured force sees it, less Â_r
            zx[r], zy[r] = z.real, z.imag
        tremor[b] = d_total
        # NLMS on the measured high-passed force: F ≈ Σ Re{Â_r z_r}
        f_meas = tau_h[b] / arm[b]
        pred = 0.0
        for r in range(m):
            pred += a_hat[b, r, 0] * zx[r] - a_hat[b, r, 1] * zy[r]
        err = f_meas - pred
        for r in range(m):
            norm_r = zx[r] * zx[r] + zy[r] * zy[r] + 0.25  # each harmonic at its own rate (floor 0.5 N): the
            a_re = a_hat[b, r, 0] + mu * err * zx[r] / norm_r  # regressors are at different frequencies,
            a_im = a_hat[b, r, 1] - mu * err * zy[r] / norm_r  # orthogonal over a period
            # |α| kept in 0.7 … 1.5 and |arg α| within _MAX_PHASE_RAD
            mag = math.sqrt(a_re * a_re + a_im * a_im)
            lim = np.minimum(np.maximum(mag, 0.7), 1.5)
            ph = np.minimum(np.maximum(math.atan2(a_im, a_re), -_MAX_PHASE_RAD), _MAX_PHASE_RAD)
            a_hat[b, r, 0], a_hat[b, r, 1] = lim * math.cos(ph), lim * math.sin(ph)
        for q in range(cmd_sos.shape[0]):  # the command's filters
            cmd = _biquad(cmd_sos[q], cmd_z[b, q], cmd)
        force[b] = np.minimum(np.maximum(cmd + probe[b], -c[10]), c[10])
        # time update: x⁺ = F x + G τh, P⁺ = F P Fᵀ + Q
        for i in range(n):
            for j in range(n):
                f_mat[i, j] = 0.0
        f_mat[0, 0], f_mat[0, 1] = phi_m[b, 0, 0], phi_m[b, 0, 1]
        f_mat[1, 0], f_mat[1, 1] = phi_m[b, 1, 0], phi_m[b, 1, 1]
        f_mat[0, 2], f_mat[1, 2], f_mat[2, 2] = gam_m[b, 0], gam_m[b, 1], 1.0
        for r in range(m):  # phasor x and its rate y, both rotating: x⁺ = R(x + T y), y⁺ = R y
            i = _H0 + 4 * r
            f_mat[0, i], f_mat[1, i] = gam_m[b, 0], gam_m[b, 1]
            cr, sr = math.cos((r + 1) * w * dt), math.sin((r + 1) * w * dt)
            for o in (0, 2):
                f_mat[i + o, i + o], f_mat[i + o, i + o + 1] = cr, -sr
                f_mat[i + o + 1, i + o], f_mat[i + o + 1, i + o + 1] = sr, cr
            f_mat[i, i + 2], f_mat[i, i + 3] = cr * dt, -sr * dt
            f_mat[i + 1, i + 2], f_mat[i + 1, i + 3] = sr * dt, cr * dt
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += f_mat[i, j] * s[b, j]
            scratch[i, 0] = acc
        scratch[0, 0] += gam_m[b, 0] * tau_h[b]
        scratch[1, 0] += gam_m[b, 1] * tau_h[b]
        for i in range(n):
            s[b, i] = scratch[i, 0]
        for i in range(n):  # scratch = F·P
            for j in range(n):
                acc = 0.0
                for k in range(n):
                    acc += f_mat[i, k] * p[b, k, j]
                scratch[i, j] = acc
        for i in range(n):  # P = (F·P)·Fᵀ + Q, symmetrised
            for j in range(i + 1):
                acc = 0.0
                for k in range(n):
                    acc += scratch[i, k] * f_mat[j, k]
                p[b, i, j] = acc
                p[b, j, i] = acc
        p[b, 1, 1] += c[13] * dt
        # the slow torque's walk ∝ the larger of the fundamental's amplitude and (weighed) the slow torque's
        # own, held over their dips, up to bias_reference_nm: the filter's split between b and the phasors
        # does not depend on the tremor's size, and a movement's slow torque keeps the walk it needs
        a1 = np.maximum(s[b, _H0] * s[b, _H0] + s[b, _H0 + 1] * s[b, _H0 + 1], c[14] * c[14])
        hold[b] = np.maximum(np.maximum(a1, _SLOW_WEIGHT * _SLOW_WEIGHT * slow[b] * slow[b]), hold[b] * c[17])
        p[b, 2, 2] += c[11] * np.minimum(hold[b] / c[16], 1.0) * dt
        for r in range(m):  # each phasor's and rate's random walk ∝ its amplitude (AM and FM are relative)
            i = _H0 + 4 * r
            a2 = np.maximum(s[b, i] * s[b, i] + s[b, i + 1] * s[b, i + 1], c[14] * c[14]) * dt
            p[b, i, i] += c[12] * a2
            p[b, i + 1, i + 1] += c[12] * a2
            p[b, i + 2, i + 2] += c[15] * a2
            p[b, i + 3, i + 3] += c[15] * a2


class TorqueCanceller:
    """The torque observer and the cancellation for B members (module docstring).

    Per tick the loop calls `observe(time_s, pressure_pa (B, 2), wrist_rad (B,), arm_m (B,))`, which
    returns the estimators' torque signal dQ (B,) (N·m), then `command(frequency_hz (B,))` with the
    estimator's f̂, which returns the cancelling force (B,) (N), the identification probe included while it
    plays. `tremor_nm` and `amplitude_nm` are then the observer's tremor-torque estimate and its
    fundamental's amplitude; `actuator_response` (B, M) complex the learnt Â_r; `wrist` (B, 3) the
    wrist model in use per member (I, c, k), the prior until the identification (`identifier`, None when
    `identify` is off) replaces it.
    """

    def __init__(self, options: TorqueOptions, params: PneumaticParams, dt_s: float, wrist: WristModel,
                 position_noise_m: float, batch_size: int = 1):
        self.options = o = options
        self.dt_s = float(dt_s)
        self.prior = wrist
        self.prior_interface = (o.interface_stiffness_nm_rad, o.interface_damping_nm_s_rad)
        cyl, sup = params.cylinder, params.supply
        consts = {"area_a_m2": cyl.area_a_m2, "area_b_m2": cyl.area_b_m2, "atm_pa": sup.atm_pressure,
                  "position_var_m2": max(position_noise_m, 1e-8) ** 2, "dt_s": self.dt_s, "gain": o.gain,
                  "learning_rate": o.learning_rate, "min_w": 2 * math.pi * o.min_frequency_hz,
                  "max_w": 2 * math.pi * o.max_frequency_hz, "initial_w": 2 * math.pi * o.initial_frequency_hz,
                  "max_force_n": o.max_force_n, "bias_var": o.bias_noise_nm ** 2,
                  "harmonic_var": o.harmonic_noise_per_sqrt_s ** 2, "harmonic_floor": o.harmonic_noise_floor_nm,
                  "rate_var": o.harmonic_rate_noise ** 2, "velocity_var": o.velocity_noise_rad_s ** 2,
                  "bias_reference_nm2": o.bias_reference_nm ** 2,
                  "bias_hold_decay": math.exp(-2.0 * self.dt_s / _BIAS_HOLD_S),
                  "highpass_stages": o.highpass_order // 2}
        self._consts = np.array([consts[k] for k in _CONSTANTS])
        self._saturation_keep = math.exp(-self.dt_s / _SATURATION_WINDOW_S)  # per tick, `_stop_runaways`
        self._hp = np.array(_butterworth2(o.highpass_hz, self.dt_s, True))
        self._slow_cf = np.array(_butterworth2(_SLOW_HZ, self.dt_s, False))
        # the command's 2nd-order low-pass and high-pass, each where its corner is set
        self._cmd_sos = np.array([_butterworth2(f, self.dt_s, hp) for f, hp in
                                  ((o.command_lowpass_hz, False), (o.command_highpass_hz, True)) if f]).reshape(-1, 5)
        wq = 2 * math.pi * o.dob_bandwidth_hz
        self._q_a = np.array([[0.0, 1.0], [-wq * wq, -math.sqrt(2) * wq]])
        self._q_b = np.array([0.0, wq * wq])
        self._phi_q, self._gam_q = _zoh(self._q_a, self._q_b, self.dt_s)
        self.n_states = _H0 + 4 * o.harmonics
        prior = (wrist.inertia_kg_m2, wrist.damping_nm_s_rad, wrist.stiffness_nm_rad)
        self.identifier = ProbeIdentifier(o.identification, self.dt_s, prior, batch_size) if o.identify else None
        self.reset(batch_size)

    def set_wrist(self, inertia_kg_m2, damping_nm_s_rad, stiffness_nm_rad) -> None:
        """Use this wrist model (each a float or (B,)) from the next tick on; the observer's states are kept."""
        b = self.batch_size
        self.wrist = np.stack([np.broadcast_to(np.asarray(v, dtype=float), (b,))
                               for v in (inertia_kg_m2, damping_nm_s_rad, stiffness_nm_rad)], axis=1)
        self._out_q = np.empty((b, 3))
        self._phi_m = np.empty((b, 2, 2))
        self._gam_m = np.empty((b, 2))
        for m, (i, c, k) in enumerate(self.wrist):
            # Ẑ·Qθ from Q's states x = (Qθ, Q sθ): I·Q s²θ + c·Q sθ + k·Qθ with Q s²θ = Aq[1]·x + Bq[1]·θ
            self._out_q[m] = (k + i * self._q_a[1, 0], c + i * self._q_a[1, 1], i * self._q_b[1])
            self._phi_m[m], self._gam_m[m] = _zoh(np.array([[0.0, 1.0], [-k / i, -c / i]]),
                                                  np.array([0.0, 1.0 / i]), self.dt_s)

    def set_interface(self, stiffness_nm_rad, damping_nm_s_rad) -> None:
        """Use this soft interface (each a float or (B,); stiffness 0: rigid cuffs) from the next tick on:
        the bones' angle θ = θp − τo/(k_t + c_t s); the deformation's state is kept."""
        b = self.batch_size
        k, c = (np.broadcast_to(np.asarray(v, dtype=float), (b,)) for v in (stiffness_nm_rad, damping_nm_s_rad))
        self.interface = np.stack([k, c], axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            compliance = np.where(k > 0, 1.0 / k, 0.0)
            ratio = np.where(k > 0, c / k, 0.0) / self.dt_s  # the time constant c_t/k_t in ticks
            a = np.exp(-1.0 / ratio)  # (0 without damping)
            b0 = np.where(ratio > 0, 1.0 - ratio * (1.0 - a), 1.0)  # first-order hold on τo
        self._soft[:, 0], self._soft[:, 1], self._soft[:, 2] = a, compliance * b0, compliance * (1.0 - a - b0)
        # the measurement's noise grows by the deformation model's error, `interface_uncertainty` of the
        # deformation under the largest force: (u·r·F_max/k_t)²
        self._soft[:, 3] = (self.options.interface_uncertainty * self.options.max_force_n * compliance) ** 2

    def reset(self, batch_size: int) -> None:
        b, n = batch_size, self.n_states
        self.batch_size = b
        w = self.prior
        self.set_wrist(w.inertia_kg_m2, w.damping_nm_s_rad, w.stiffness_nm_rad)
        self._soft = np.zeros((b, 4))
        self._soft_z = np.zeros((b, 2))
        self.set_interface(*self.prior_interface)
        if self.identifier is not None:
            self.identifier.reset(b)
        self._qz = np.zeros((b, 4))
        self._cmd_z = np.zeros((b, len(self._cmd_sos), 2))
        self._hpz = np.zeros((b, 8, 2))
        self._slow = np.zeros(b)
        self._s = np.zeros((b, n))
        p0 = np.zeros((n, n))
        p0[0, 0], p0[1, 1], p0[2, 2] = 1e-6, 1e-2, 0.1
        p0[_H0:, _H0:] = np.eye(n - _H0) * 0.1
        self._p0 = p0
        self._p = np.repeat(p0[None], b, axis=0)
        self._a_hat = np.zeros((b, self.options.harmonics, 2))
        self._a_hat[:, :, 0] = 1.0
        self._f_mat = np.zeros((n, n))
        self._scratch = np.zeros((n, n))
        self._row0 = np.zeros(n)
        self._tau = np.zeros(b)
        self._tau_h = np.zeros(b)
        self._theta_h = np.zeros(b)
        self._probe_h = np.zeros((b, 2))
        self._hold = np.zeros(b)
        self._saturated = np.zeros(b)  # average of the cancelling force at its bound
        self.stopped_s = np.full(b, np.nan)  # when a member's cancellation ran away and was stopped
        self._first = True
        self._shapes = ((b, 2), (b,), (b,))
        self._arm = np.ones(b)
        self._time_s = 0.0
        self._zero = np.zeros(b)
        self._cancel_always = np.ones(b, dtype=np.bool_)  # without identification
        self.tremor_nm = np.zeros(b)
        self.amplitude_nm = np.zeros(b)
        self._frequency_hz = np.zeros(b)

    def observe(self, time_s: float, pressure_pa, wrist_rad, arm_m) -> np.ndarray:
        pressure, theta, arm = _k.as_batches((pressure_pa, wrist_rad, arm_m), self._shapes,
                                             ("pressure_pa", "wrist_rad", "arm_m"))
        signal = np.empty(self.batch_size)
        _observe(self._consts, self._phi_q, self._gam_q, self._out_q, self._hp, self._first, pressure, theta, arm,
                 self._soft, self._soft_z, self._qz, self._hpz, self._s, self._p, self._row0,
                 self._tau, self._tau_h, self._theta_h, self._probe_h, signal, self._slow_cf, self._slow)
        self._first = False
        self._arm, self._time_s = arm, time_s
        ident = self.identifier
        if ident is not None:
            # high-passed: less of a voluntary movement
            new = ident.observe(time_s, self._probe_h[:, 0], self._probe_h[:, 1], self._harmonic_motion_rad)
            if new is not None and new.any():  # the members whose fit was accepted now
                w = np.where(new[:, None], ident.result, self.wrist)
                self.set_wrist(w[:, 0], w[:, 1], w[:, 2])
                t = np.where(new[:, None], ident.interface[:, :2], self.interface)
                # the harmonic states estimated through another interface model are not the tremor's:
                # they restart on the new one
                restart = np.any(t != self.interface, axis=1)
                self._s[restart] = 0.0
                self.set_interface(t[:, 0], t[:, 1])
        return signal

    def _harmonic_motion_rad(self) -> np.ndarray:
        """(B, M) the high-passed wrist motion's amplitude at each harmonic the observer models, |x_r|/|Ẑ(r f̂)|
        with the f̂ of the last command and each member's Ẑ (the Kalman filter follows the measured
        motion, so this holds whatever Ẑ's error)."""
        f = np.where(self._frequency_hz > 0, self._frequency_hz, self.options.initial_frequency_hz)
        z = WristModel(self.wrist[:, 0], self.wrist[:, 1], self.wrist[:, 2])
        i = _H0 + 4 * np.arange(self.options.harmonics)
        x = np.abs(self._s[:, i] + 1j * self._s[:, i + 1])
        return x / np.abs(np.stack([z.impedance(f * (r + 1)) for r in range(self.options.harmonics)], axis=1))

    def command(self, frequency_hz) -> np.ndarray:
        f = _k.as_batch(frequency_hz, (self.batch_size,), "frequency_hz")
        self._frequency_hz = f
        ident = self.identifier
        probe = self._zero if ident is None else ident.probe_force(self._time_s, f)
        probe = _k.as_batch(probe, (self.batch_size,), "probe")
        # cancellation on an identified wrist only (a member whose probe saw a cuff on soft tissue is never
        # accepted): a loop closed on the prior, which can be far from the wearer, can run away and spoils
        # the next probe window
        cancel = self._cancel_always if ident is None else ident.accepted
        if self.interface[:, 0].any():  # not through an interface too soft to cancel through (docs/tremor.md)
            cancel = cancel & (self.interface_ratio(f) <= self.options.max_interface_ratio)
        cancel = cancel & np.isnan(self.stopped_s)
        force = np.empty(self.batch_size)
        tremor = np.empty(self.batch_size)
        amplitude = np.empty(self.batch_size)
        _command(self._consts, self._phi_m, self._gam_m, self._hp, self._cmd_sos, self._cmd_z, f, self._arm,
                 self._tau_h, probe, cancel, self._s, self._p, self._a_hat, self._f_mat, self._scratch, force, tremor,
                 amplitude, self._slow, self._hold)
        self.tremor_nm, self.amplitude_nm = tremor, amplitude
        self._stop_runaways(force, cancel)
        return force

    def _stop_runaways(self, force: np.ndarray, cancel: np.ndarray) -> None:
        """The members whose cancelling force has sat at its bound more than `saturation_stop_fraction` of
        the last ≈ 0.5 s stop cancelling: a loop that runs away (a wrist model far off, soft cuffs the probe
        did not catch) leaves the orthosis passive instead of shaking the wrist at the force's bound."""
        fraction = self.options.saturation_stop_fraction
        if not fraction:
            return
        at_bound = cancel & (np.abs(force) >= self.options.max_force_n)
        keep = self._saturation_keep
        self._saturated = keep * self._saturated + (1.0 - keep) * at_bound
        self.stopped_s = np.where(np.isnan(self.stopped_s) & (self._saturated > fraction), self._time_s,
                                  self.stopped_s)

    def interface_ratio(self, frequency_hz) -> np.ndarray:
        """(B,) |Ẑ/K̂| at `frequency_hz` (f̂ where it is > 0, else the initial frequency): how much the
        cancellation's residual exceeds the interface model's relative error (0 with rigid cuffs)."""
        f = np.where(np.asarray(frequency_hz) > 0, frequency_hz, self.options.initial_frequency_hz)
        z = WristModel(self.wrist[:, 0], self.wrist[:, 1], self.wrist[:, 2]).impedance(f)
        k = self.interface[:, 0] + 2j * np.pi * f * self.interface[:, 1]
        return np.where(self.interface[:, 0] > 0, np.abs(z) / np.where(self.interface[:, 0] > 0, np.abs(k), 1.0), 0.0)

    def motion_amplitude_rad(self, frequency_hz, amplitude_nm):
        """The wrist tremor amplitude (rad) that a torque amplitude would cause without the orthosis,
        |d|/|Ẑ(f)| with each member's Ẑ (for a stiffness profile scheduled on the tremor amplitude)."""
        f = np.where(np.asarray(frequency_hz) > 0, frequency_hz, self.options.initial_frequency_hz)
        z = WristModel(self.wrist[:, 0], self.wrist[:, 1], self.wrist[:, 2]).impedance(f)
        return np.asarray(amplitude_nm) / np.abs(z)

    def describe(self, member: int = 0) -> dict:
        """metrics.json's `torque_observer` of one member: the wrist model in use (identified or the
        prior), the probe frequencies and impedances measured, and the learnt actuator response."""
        ident = self.identifier
        out = {"wrist_inertia_kg_m2": float(self.wrist[member, 0]),
               "wrist_damping_nm_s_rad": float(self.wrist[member, 1]),
               "wrist_stiffness_nm_rad": float(self.wrist[member, 2]),
               "identified": bool(ident is not None and ident.accepted[member])}
        if self.interface[member, 0] > 0:  # a soft interface (identified or the prior)
            out["interface_stiffness_nm_rad"] = float(self.interface[member, 0])
            out["interface_damping_nm_s_rad"] = float(self.interface[member, 1])
            ratio = float(self.interface_ratio(self._frequency_hz)[member])
            out["interface_ratio"] = ratio  # |Ẑ/K̂| at the last f̂
            out["cancelling"] = ratio <= self.options.max_interface_ratio
        if ident is not None and ident.attempts[member]:
            out["identification_attempts"] = int(ident.attempts[member])
            out["identification_residual"] = float(ident.residual[member])
            out["probe_frequencies_hz"] = [float(f) for f in ident.frequency_hz[member]]
            out["probe_impedance_nm_rad"] = [[float(z.real), float(z.imag)] for z in ident.impedance[member]]
            out["probe_used"] = [bool(u) for u in ident.used[member]]
            if ident.too_soft[member]:
                out["cancelling"] = False  # the probe saw a cuff on soft tissue, not the wrist
        if not np.isnan(self.stopped_s[member]):  # ran away: stopped (`saturation_stop_fraction`)
            out["stopped_s"] = float(self.stopped_s[member])
            out["cancelling"] = False
        a = self.actuator_response[member]
        out["actuator_gain"] = [float(abs(v)) for v in a]
        out["actuator_phase_deg"] = [float(np.degrees(np.angle(v))) for v in a]
        return out

    @property
    def actuator_response(self) -> np.ndarray:
        """Â_r (B, M) complex: the learnt response from commanded to measured force at r·f̂."""
        return self._a_hat[:, :, 0] + 1j * self._a_hat[:, :, 1]

    def signal_response(self, frequency_hz):
        """dQ's response to the torque d at `frequency_hz` (exact, discrete; complex): the estimators
        divide their modelled sinusoids by it so that their `tremor` is the tremor torque itself."""
        z = np.exp(1j * 2 * np.pi * np.asarray(frequency_hz, dtype=float) * self.dt_s)
        zi = z[..., None, None] * np.eye(2) - self._phi_q
        x = np.linalg.solve(zi, np.broadcast_to(self._gam_q, zi.shape[:-1])[..., None])[..., 0]
        return x[..., 0]


__all__ = ["TorqueCanceller", "TorqueOptions", "WristModel"]
