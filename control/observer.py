"""Spool observer: there is no spool sensor, so z comes from the eq. 12 model driven by the command.

Under a zero-order hold the command u is constant over a control period dt, and eq. 12
(τv·ż + z = u) has the exact discrete solution

    z⁺ = u + (z − u)·exp(−dt/τv)                                                              # eq. 12

The command is clipped to [−1, 1] first, exactly as the plugin does, so that the observer integrates
what the valve receives. The estimate equals the plant's spool whenever the observer's τv equals the
plant's and both start centred; model error (a different real τv, Coulomb friction, which the paper
neglects) stays in the estimate as an uncertainty, as in the paper.
"""

from __future__ import annotations

import math

import numpy as np

from orthosim.actuator.kernels import jitable


@jitable
def spool_update(z, command, decay):
    """z⁺ = u + (z − u)·exp(−dt/τv) with u = clip(command, −1, 1) (eq. 12 exact under ZOH; `decay` is
    exp(−dt/τv)). Arrays or floats (also called inside the compiled controller kernels)."""
    u = np.minimum(np.maximum(command, -1.0), 1.0)
    return u + (z - u) * decay  # eq. 12, exact under ZOH


class SpoolObserver:
    """Open-loop eq. 12 observer for a (B, 2) batch of spools [a, b]."""

    def __init__(self, valve_tau_s: float, dt_s: float, batch_size: int = 1):
        if not valve_tau_s > 0 or not dt_s > 0:
            raise ValueError(f"valve_tau_s = {valve_tau_s!r}, dt_s = {dt_s!r}: expected both > 0")
        self.decay = math.exp(-dt_s / valve_tau_s)
        self.valve_tau_s = valve_tau_s
        self.dt_s = dt_s
        self.reset(batch_size)

    def reset(self, batch_size: int) -> None:
        self.z = np.zeros((batch_size, 2))

    def update(self, command) -> np.ndarray:
        """Advance one control period with the held command (B, 2); returns the new estimate."""
        self.z = spool_update(self.z, np.asarray(command, dtype=float), self.decay)
        return self.z
