"""Test support: a small pure-Python plant for closed-loop tests of the controllers.

The plugin's equations as the Python reference implements them (`orthosim.actuator.act_dot`), integrated
with fixed-step RK4 under a zero-order hold of the valve commands, with the piston held or driven by a
prescribed sinusoid (the bench's motor is stiff enough to impose the motion). The MuJoCo loop belongs to
the loop engineer; this exists so the control package can be tested on its own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from orthosim.actuator import PneumaticParams, act_dot, force, stiffness
from orthosim.control.types import Reference


@dataclass
class PistonMotion:
    """xp(t) = offset + amplitude·sin(2π f t) (m); amplitude 0 holds the piston."""

    offset_m: float = 0.0
    amplitude_m: float = 0.0
    frequency_hz: float = 1.0

    def __call__(self, t):
        w = 2 * np.pi * self.frequency_hz
        a = self.amplitude_m
        return (self.offset_m + a * np.sin(w * t), a * w * np.cos(w * t), -a * w * w * np.sin(w * t))


class PythonPlant:
    """B cylinders (B, 2, 3 act as in the plugin) integrated by RK4 with step `dt_sim_s`."""

    def __init__(self, params: PneumaticParams, batch_size: int = 1, dt_sim_s: float = 1e-4,
                 motion: PistonMotion | None = None, initial_pressure_pa=None):
        self.params = params
        self.dt = dt_sim_s
        self.motion = motion or PistonMotion()
        self.act = np.zeros((batch_size, 2, 3))
        if initial_pressure_pa is not None:
            self.act[..., 0] = np.asarray(initial_pressure_pa) - params.supply.atm_pressure
        self.time_s = 0.0

    @property
    def pressure_pa(self):
        return self.act[..., 0] + self.params.supply.atm_pressure

    @property
    def spool(self):
        return self.act[..., 1]

    def piston(self, t=None):
        t = self.time_s if t is None else t
        b = self.act.shape[0]
        x, v, a = self.motion(t)
        return np.full(b, x), np.full(b, v), np.full(b, a)

    def advance(self, command, duration_s: float) -> None:
        """Integrate `duration_s` with the commands (B, 2) held (zero-order hold)."""
        n = max(1, int(round(duration_s / self.dt)))
        h = duration_s / n
        p, u = self.params, np.asarray(command, dtype=float)
        b = self.act.shape[0]

        def f(t, y):
            x, v, _ = self.motion(t)
            return act_dot(p, y, np.full(b, x), np.full(b, v), u)

        t, y = self.time_s, self.act
        for _ in range(n):
            k1 = f(t, y)
            k2 = f(t + h / 2, y + h / 2 * k1)
            k3 = f(t + h / 2, y + h / 2 * k2)
            k4 = f(t + h, y + h * k3)
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            t += h
        self.act, self.time_s = y, self.time_s + duration_s


def fig4_reference(t, batch_size=1, force_amp_n=8.0, force_hz=5.0, k_mean_n_m=1100.0, k_amp_n_m=150.0,
                   k_hz=1.0, t_on_s=0.0) -> Reference:
    """The paper's Fig. 4 request: Fd = A sin(2π f t), Kd = K0 + Ka sin(2π fk t), both at their means
    (0 and K0) before `t_on_s`."""
    on = t >= t_on_s
    tt = t - t_on_s
    wf, wk = 2 * np.pi * force_hz, 2 * np.pi * k_hz
    vals = np.array([
        force_amp_n * np.sin(wf * tt), force_amp_n * wf * np.cos(wf * tt),
        -force_amp_n * wf * wf * np.sin(wf * tt),
        k_amp_n_m * np.sin(wk * tt), k_amp_n_m * wk * np.cos(wk * tt), -k_amp_n_m * wk * wk * np.sin(wk * tt),
    ]) * on
    vals[3] += k_mean_n_m
    f = [np.full(batch_size, v) for v in vals]
    return Reference(*f)


@dataclass
class Run:
    time_s: np.ndarray  # (N,)
    force_n: np.ndarray  # (N, B) eq. 5 on the true pressures
    force_desired_n: np.ndarray
    stiffness_n_m: np.ndarray
    stiffness_desired_n_m: np.ndarray
    command: np.ndarray  # (N, B, 2)
    pressure_pa: np.ndarray  # (N, B, 2)
    pressure_desired_pa: np.ndarray  # (N, B, 2)
    clipped: np.ndarray  # (N, B)


def run_closed_loop(controller, params: PneumaticParams, duration_s: float, dt_ctrl_s: float = 5e-4,
                    batch_size: int = 1, sensors=None, reference=fig4_reference, motion=None,
                    dt_sim_s: float = 1e-4, initial_pressure_pa=None) -> Run:
    """Sampled-data loop: measure at t_k, command held over [t_k, t_k+1). `sensors` is a SensorSuite or
    None (ideal: true pressures, position, velocity, acceleration)."""
    from orthosim.control.types import Measurement

    plant = PythonPlant(params, batch_size, dt_sim_s, motion, initial_pressure_pa)
    controller.reset(batch_size)
    n = int(round(duration_s / dt_ctrl_s))
    out = {k: [] for k in ("t", "f", "fd", "k", "kd", "u", "p", "pd", "c")}
    for i in range(n):
        t = i * dt_ctrl_s
        x, v, a = plant.piston(t)
        ptrue = plant.pressure_pa
        if sensors is None:
            meas = Measurement(t, ptrue.copy(), x, v, a)
        else:
            meas = sensors.measure(t, ptrue, x)
        ref = reference(t, batch_size)
        co = controller.step(meas, ref)
        out["t"].append(t)
        out["f"].append(force(params, ptrue[:, 0], ptrue[:, 1]))
        out["fd"].append(ref.force_n)
        out["k"].append(stiffness(params, ptrue[:, 0], ptrue[:, 1], x))
        out["kd"].append(ref.stiffness_n_m)
        out["u"].append(co.valve_command)
        out["p"].append(ptrue)
        out["pd"].append(co.pressure_desired_pa)
        out["c"].append(co.clipped)
        plant.advance(co.valve_command, dt_ctrl_s)
    s = {k: np.array(v) for k, v in out.items()}
    return Run(s["t"], s["f"], s["fd"], s["k"], s["kd"], s["u"], s["p"], s["pd"], s["c"])


def sinusoid_fit(t, y, freq_hz):
    """Least-squares (amplitude, phase_rad, offset) of y(t) ≈ c + A sin(2π f t + φ) along axis 0."""
    w = 2 * np.pi * freq_hz
    basis = np.stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)], axis=1)
    coef, *_ = np.linalg.lstsq(basis, y.reshape(len(t), -1), rcond=None)
    amp = np.hypot(coef[0], coef[1])
    return amp, np.arctan2(coef[1], coef[0]), coef[2]


def tracking_metrics(run: Run, t_from_s: float = 0.5, force_hz: float = 5.0, force_amp_n: float = 8.0):
    """Force RMS error (% of force_amp), stiffness RMS error (N/mm), force amplitude ratio and phase lag
    (deg, positive = lagging) at force_hz, over t >= t_from_s, for batch member 0."""
    sel = run.time_s >= t_from_s
    t = run.time_s[sel]
    f, fd = run.force_n[sel, 0], run.force_desired_n[sel, 0]
    k, kd = run.stiffness_n_m[sel, 0], run.stiffness_desired_n_m[sel, 0]
    a, ph, _ = sinusoid_fit(t, f, force_hz)
    ad, phd, _ = sinusoid_fit(t, fd, force_hz)
    lag = np.degrees((phd - ph + np.pi) % (2 * np.pi) - np.pi)
    return dict(force_rms_pct=100 * np.sqrt(np.mean((f - fd) ** 2)) / force_amp_n,
                stiffness_rms_n_mm=np.sqrt(np.mean((k - kd) ** 2)) / 1000.0,
                amplitude_ratio=float(a[0] / ad[0]), phase_lag_deg=float(lag[0]))
