"""The data that crosses the boundary between the closed loop (`orthosim.sims`) and the controllers.

Every array has a leading batch axis B (B = 1 for a single run), so the same controller code drives one
simulation or a `mujoco.batch.Batch` of hundreds. SI units; pressures absolute.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass
class Measurement:
    """What the controller can see at one control tick (after sensors and estimation)."""

    time_s: float
    pressure_pa: np.ndarray  # (B, 2) measured chamber pressures [a, b], absolute
    position_m: np.ndarray  # (B,) measured piston position xp (0 = mid-stroke, + = rod out)
    velocity_m_s: np.ndarray  # (B,) estimated ẋp
    acceleration_m_s2: np.ndarray  # (B,) estimated ẍp


@dataclass
class Reference:
    """Desired force and stiffness with their first two time derivatives (eq. 17 and 32 need them)."""

    force_n: np.ndarray  # (B,) Fd
    force_rate_n_s: np.ndarray  # (B,) Ḟd
    force_accel_n_s2: np.ndarray  # (B,) F̈d
    stiffness_n_m: np.ndarray  # (B,) Kd
    stiffness_rate_n_m_s: np.ndarray  # (B,) K̇d
    stiffness_accel_n_m_s2: np.ndarray  # (B,) K̈d


@dataclass
class ControlOutput:
    """One tick's valve commands and what the controller asked of the chambers."""

    valve_command: np.ndarray  # (B, 2) normalised valve commands [a, b], held until the next tick
    pressure_desired_pa: np.ndarray  # (B, 2) desired chamber pressures after projection, absolute
    clipped: np.ndarray  # (B,) bool: the (Fd, Kd) request was outside what the cylinder can reach


class Controller(Protocol):
    """A sampled-data force/stiffness controller over a batch of B cylinders."""

    def reset(self, batch_size: int) -> None:
        """Clear internal state (integrators, observers) for a new run of `batch_size` simulations."""

    def step(self, measurement: Measurement, reference: Reference) -> ControlOutput:
        """Compute the commands applied (zero-order hold) from this tick to the next."""
