"""Desired force and stiffness (and the load's trajectory) as functions of time, with analytic derivatives.

Convention ("desired values at their means before t = 0", as in the paper's section IV-A): every run
starts at t = −settle_s with the references held at their means (force `offset_n`, stiffness
`mean_n_per_mm`, load at `position_m`) and zero derivatives; the oscillating parts start at t = 0 at
phase 0, so the values are continuous at t = 0 and the first derivatives jump (as in the paper). The
settling period lets the controller's observers and the chambers settle at the mean pressures; traces
include it (negative `time_s`), metrics ignore it and the first `metrics.transient_s` after t = 0.

Everything is vectorised over the tick times: the loop evaluates the whole run once up front and hands
the controller views of a (T, B) table, which keeps the per-tick Python overhead minimal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from orthosim.control.types import Reference
from orthosim.sims.input.scenario import ForceReference, LoadMotion, Scenario, StiffnessReference

N_PER_MM = 1000.0  # N/m per N/mm


@dataclass(frozen=True)
class SineStep:
    """One frequency of a stepped sine: it runs on [start_s, end_s); metrics use [measure_start_s, end_s)."""

    frequency_hz: float
    start_s: float
    measure_start_s: float
    end_s: float


def force_steps(force: ForceReference) -> list[SineStep]:
    """The schedule of a `steps` force reference (empty for other kinds)."""
    if force.kind != "steps":
        return []
    steps, t = [], 0.0
    for f in force.frequencies_hz:
        start = t
        measure = start + force.settle_cycles / f
        t = measure + force.cycles / f
        steps.append(SineStep(f, start, measure, t))
    return steps


def _sine(amplitude: float, phase, rate, rate_dot):
    """A·sin(φ) and its first two time derivatives given φ, φ̇ and φ̈."""
    s, c = np.sin(phase), np.cos(phase)
    return amplitude * s, amplitude * c * rate, amplitude * (c * rate_dot - s * rate * rate)


def _phase_sine(t: np.ndarray, frequency_hz: float):
    w = 2 * math.pi * frequency_hz
    return w * t, np.full_like(t, w), np.zeros_like(t)


def _phase_chirp(t: np.ndarray, f0: float, f1: float, sweep_s: float):
    """Exponential chirp from f0 to f1 over sweep_s, then f1: φ, φ̇ = 2πf(t), φ̈ = 2πḟ(t)."""
    if math.isclose(f0, f1):
        return _phase_sine(t, f0)
    k = math.log(f1 / f0) / sweep_s
    tc = np.minimum(t, sweep_s)
    f = f0 * np.exp(k * tc)
    phase = 2 * math.pi * f0 * (np.exp(k * tc) - 1) / k + 2 * math.pi * f1 * (t - tc)
    rate = 2 * math.pi * f
    rate_dot = np.where(t < sweep_s, 2 * math.pi * k * f, 0.0)
    return phase, rate, rate_dot


def _phase_steps(t: np.ndarray, steps: list[SineStep]):
    starts = np.array([s.start_s for s in steps])
    freqs = np.array([s.frequency_hz for s in steps])
    i = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(steps) - 1)
    w = 2 * math.pi * freqs[i]
    return w * (t - starts[i]), w, np.zeros_like(t)


def force_signal(force: ForceReference, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Fd, Ḟd, F̈d) in N, N/s, N/s² at times t (s)."""
    t = np.asarray(t, dtype=float)
    tp = np.maximum(t, 0.0)
    if force.amplitude_n == 0:
        return np.full_like(t, force.offset_n), np.zeros_like(t), np.zeros_like(t)
    if force.kind == "sine":
        phase = _phase_sine(tp, force.frequency_hz)
    elif force.kind == "chirp":
        phase = _phase_chirp(tp, force.start_hz, force.end_hz, force.sweep_s)
    else:
        phase = _phase_steps(tp, force_steps(force))
    value, rate, accel = _sine(force.amplitude_n, *phase)
    on = t >= 0
    return (force.offset_n + np.where(on, value, 0.0), np.where(on, rate, 0.0),
            np.where(on, accel, 0.0))


def stiffness_signal(stiffness: StiffnessReference, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Kd, K̇d, K̈d) in N/m, N/(m·s), N/(m·s²) at times t (s)."""
    t = np.asarray(t, dtype=float)
    mean = stiffness.mean_n_per_mm * N_PER_MM
    if stiffness.amplitude_n_per_mm == 0:
        return np.full_like(t, mean), np.zeros_like(t), np.zeros_like(t)
    value, rate, accel = _sine(stiffness.amplitude_n_per_mm * N_PER_MM,
                               *_phase_sine(np.maximum(t, 0.0), stiffness.frequency_hz))
    on = t >= 0
    return mean + np.where(on, value, 0.0), np.where(on, rate, 0.0), np.where(on, accel, 0.0)


def load_position(load: LoadMotion, t) -> np.ndarray:
    """The load's commanded position (m) at times t: held at `position_m` before t = 0."""
    t = np.asarray(t, dtype=float)
    if load.mode == "hold":
        return np.full_like(t, load.position_m)
    return load.position_m + np.where(
        t >= 0, load.amplitude_m * np.sin(2 * math.pi * load.frequency_hz * np.maximum(t, 0.0)), 0.0)


class ReferenceTable:
    """Fd, Kd and derivatives (and the load command) at every control tick, shape (T, B)."""

    def __init__(self, scenario: Scenario, times_s: np.ndarray, batch_size: int = 1):
        self.times_s = np.asarray(times_s, dtype=float)
        ones = np.ones((1, batch_size))

        def table(x):
            return np.ascontiguousarray(np.asarray(x)[:, None] * ones)

        f, fd, fdd = force_signal(scenario.force, self.times_s)
        k, kd, kdd = stiffness_signal(scenario.stiffness, self.times_s)
        self.force_n, self.force_rate_n_s, self.force_accel_n_s2 = table(f), table(fd), table(fdd)
        self.stiffness_n_m, self.stiffness_rate_n_m_s, self.stiffness_accel_n_m_s2 = (
            table(k), table(kd), table(kdd))
        self.load_position_m = table(load_position(scenario.load, self.times_s))
        self.mean_force_n = scenario.force.offset_n
        self.mean_stiffness_n_m = scenario.stiffness.mean_n_per_mm * N_PER_MM

    def at(self, k: int) -> Reference:
        """The Reference of tick k (views of the table: controllers must not write into them)."""
        return Reference(self.force_n[k], self.force_rate_n_s[k], self.force_accel_n_s2[k],
                         self.stiffness_n_m[k], self.stiffness_rate_n_m_s[k],
                         self.stiffness_accel_n_m_s2[k])


class OnlineReferenceTable:
    """Fd, Kd and derivatives filled tick by tick by a suppression strategy (wearer models), shape (T, B),
    with the attributes of `ReferenceTable` so that traces and metrics read both alike. Rows not yet
    filled (and every row of a run with the orthosis off) are NaN; the load command is 0 (no load)."""

    def __init__(self, times_s: np.ndarray, batch_size: int = 1, *, mean_force_n: float = 0.0,
                 mean_stiffness_n_m: float = 0.0):
        self.times_s = np.asarray(times_s, dtype=float)
        shape = (len(self.times_s), batch_size)
        (self.force_n, self.force_rate_n_s, self.force_accel_n_s2, self.stiffness_n_m,
         self.stiffness_rate_n_m_s, self.stiffness_accel_n_m_s2) = (np.full(shape, np.nan) for _ in range(6))
        self.load_position_m = np.zeros(shape)
        self.mean_force_n = mean_force_n
        self.mean_stiffness_n_m = mean_stiffness_n_m

    def store(self, k: int, ref: Reference) -> None:
        self.force_n[k] = ref.force_n
        self.force_rate_n_s[k] = ref.force_rate_n_s
        self.force_accel_n_s2[k] = ref.force_accel_n_s2
        self.stiffness_n_m[k] = ref.stiffness_n_m
        self.stiffness_rate_n_m_s[k] = ref.stiffness_rate_n_m_s
        self.stiffness_accel_n_m_s2[k] = ref.stiffness_accel_n_m_s2
