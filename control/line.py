"""The backstepping controller's model of the pneumatic line between each valve and its chamber
(docs/control.md, "The pneumatic line"; the plant's line: docs/pneumatic.md, "Pneumatic lines").

The plant's line is a lumped chain of adiabatic segments (compliance At·L/(γ·R·T)) with inertance and
friction. Driven by the valve's flow and ending in the chamber, it transmits the flow to the chamber
without a low-frequency delay: from the valve's mass flow to the chamber's pressure it is, to second
order in frequency, the integrator of the total compliance (chamber and line), with its first acoustic
resonance far above the pressure loop's bandwidth. So the controller models it as what it is below that
resonance, a volume at the line's own exponent γ added to the chamber's: with the chamber's exponent α
(α_in filling, α_out exhausting), eq. 1 on chamber and line together is

    Ṗ = (R·T·α·ṁ − α_v·P·V̇)/(V + α·V_l/γ),    V_l = π·D²/4·L                      # eq. 1 with the line

(the line's volume is constant, so V̇ and V̈ are the chamber's). With no line (V_l = 0) this is eq. 1
exactly, bit for bit. The derivation, and what the controller does with it (the inner loop's gain, eq. 17
unchanged): docs/control.md.
"""

from __future__ import annotations

import math

from orthosim.actuator import kernels as _k


def line_volume_per_gamma(length_m: float, diameter_m: float, gamma: float) -> float:
    """V_l/γ of a line of inner diameter `diameter_m` and length `length_m`, m³ (0 without a line)."""
    return math.pi * diameter_m * diameter_m / 4.0 * length_m / gamma


@_k.jitable
def effective_volume(volume_m3, alpha, line_volume_per_gamma_m3):
    """The volume eq. 1 divides by for a chamber behind the line: V + α·V_l/γ, m³."""
    return volume_m3 + alpha * line_volume_per_gamma_m3


@_k.jit
def pressure_rate(rt, thermo, p_chamber, volume_m3, volume_rate_m3_s, mdot, line_volume_per_gamma_m3):
    """Ṗ of a chamber and its line (eq. 1 with the line, module docstring), Pa/s: α by the flow's sign."""
    alpha = thermo[0] if mdot >= 0.0 else thermo[1]
    return _k.pressure_rate(rt, thermo, p_chamber, effective_volume(volume_m3, alpha, line_volume_per_gamma_m3),
                            volume_rate_m3_s, mdot)  # eq. 1


__all__ = ["effective_volume", "line_volume_per_gamma", "pressure_rate"]
