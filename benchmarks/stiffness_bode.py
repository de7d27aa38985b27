"""The stiffness the cylinder has: dynamic stiffness −ΔF/Δx on the bench while the controller holds
(Fd, Kd) constant, 0.5–100 Hz, against Kd (eq. 10, isothermal) and the polytropic air spring.

The load servo (models/bench.xml) imposes a small sinusoidal piston motion (`load.mode = "sine"`) on
paper-fig4 in the ideal world (the bench plant as built) with both references held at their means (Fd = 0 N,
Kd = 1.10 N/mm by default). From the
fundamentals of the true force (`force_n`, eq. 5 on the true pressures) and the true piston position over
whole periods after the transient, K(f) = −F̂/X̂ (`sims.output.metrics.dynamic_stiffness`). Compared with

* Kd, the requested stiffness: eq. 10, the isothermal spring of the desired pressures (what
  `stiffness_n_m` in traces.csv evaluates on the true pressures);
* the polytropic air spring of the same (mean, true) pressures, α_v·(Aa·Pa/la + Ab·Pb/lb) with the
  plant's compression exponent α_v (`alpha_volume`): what closed chambers would show.

A second sweep with the valves shut (the `pi` controller with zero gains commands z = 0, inside the dead
zone, so both chambers are closed) is the check of the measurement: there K(f) is the polytropic spring at
every frequency (with the default integration its phase is −360°·f·h, h the physics timestep: the
plugin's chamber integration sees the volume change one step late). Prints a markdown table and the
frequency above which |K| stays within 10 % of Kd over the 0.5–100 Hz sweep; rows above 100 Hz show
where the held cylinder goes beyond it.

    python benchmarks/stiffness_bode.py [--amplitude-mm A] [--set KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import cmath
import math
import sys
import time

import numpy as np

from orthosim.actuator import PneumaticParams, stiffness
from orthosim.sims.engine.api import run_scenario
from orthosim.sims.engine.loop import build_model
from orthosim.sims.output.metrics import dynamic_stiffness, whole_periods
from orthosim.sims.input.reference import N_PER_MM
from orthosim.sims.input.scenario import ScenarioError

FREQUENCIES_HZ = (0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 30.0, 50.0, 70.0, 100.0)
#: Beyond the 0.5–100 Hz sweep: where the held cylinder turns into the closed-chamber spring.
BEYOND_HZ = (150.0, 200.0, 300.0, 500.0)
TRANSIENT_S = 0.5
VALVES_SHUT = ("controller.type=pi", "controller.kp_per_pa=0", "controller.ki_per_pa_s=0")


def measure(frequency_hz: float, amplitude_m: float, overrides=(), periods: int = 3, min_window_s: float = 1.0):
    """(K complex N/m, Kd N/m, polytropic spring N/m, isothermal eq. 10 on the true pressures N/m) at one
    frequency: one bench run with the load servo moving the piston ±amplitude_m."""
    window_s = max(periods / frequency_hz, min_window_s)
    result = run_scenario(
        "paper-fig4", rrd=False, duration_s=TRANSIENT_S + window_s,
        overrides=["world=ideal", "reference.force.amplitude_n=0", "reference.stiffness.amplitude_n_per_mm=0",
                   "load.mode=sine", f"load.amplitude_m={amplitude_m!r}", f"load.frequency_hz={frequency_hz!r}",
                   f"metrics.transient_s={TRANSIENT_S!r}", *overrides])
    tr = result.traces
    keep = whole_periods(tr["time_s"], TRANSIENT_S, TRANSIENT_S + window_s, frequency_hz)
    t = tr["time_s"][keep]
    k = dynamic_stiffness(t, tr["force_n"][keep], tr["piston_position_m"][keep], frequency_hz)
    params = PneumaticParams.from_model(build_model(result.scenario), 0)
    pa, pb = tr["pressure_a_pa"][keep].mean(), tr["pressure_b_pa"][keep].mean()
    k_iso = float(stiffness(params, pa, pb, tr["piston_position_m"][keep].mean()))  # eq. 10
    k_poly = params.thermo.alpha_volume * k_iso
    kd = result.scenario.stiffness.mean_n_per_mm * N_PER_MM
    return k, kd, k_poly, k_iso


def within_above(freqs, ratios, tolerance: float = 0.1):
    """The lowest swept frequency from which every |K|/Kd stays within ±tolerance, or None."""
    ok = [abs(r - 1) <= tolerance for r in ratios]
    for i in range(len(freqs)):
        if all(ok[i:]):
            return freqs[i]
    return None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--amplitude-mm", type=float, default=0.5, help="piston motion amplitude (default 0.5 mm)")
    ap.add_argument("--set", dest="overrides", action="extend", nargs="+", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    start = time.perf_counter()
    amp_m = args.amplitude_mm * 1e-3
    print(f"Dynamic stiffness −ΔF/Δx on the bench, piston ±{args.amplitude_mm:g} mm, (Fd, Kd) held "
          f"(`python benchmarks/stiffness_bode.py{' --set ' + ' '.join(args.overrides) if args.overrides else ''}`):\n")
    print("| f (Hz) | \\|K\\| held (N/mm) | phase (°) | \\|K\\|/Kd | \\|K\\|/K_poly | \\|K\\| valves shut (N/mm) "
          "| phase (°) | /K_poly | Kd (N/mm) | K_poly (N/mm) |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    ratios = []
    try:
        for f in FREQUENCIES_HZ + BEYOND_HZ:
            k, kd, k_poly, _ = measure(f, amp_m, args.overrides)
            k_shut, _, k_poly_shut, _ = measure(f, amp_m, [*args.overrides, *VALVES_SHUT])
            if f in FREQUENCIES_HZ:
                ratios.append(abs(k) / kd)
            print(f"| {f:g} | {abs(k) / N_PER_MM:.3f} | {math.degrees(cmath.phase(k)):.1f} | {abs(k) / kd:.3f} | "
                  f"{abs(k) / k_poly:.3f} | {abs(k_shut) / N_PER_MM:.3f} | {math.degrees(cmath.phase(k_shut)):.1f} | "
                  f"{abs(k_shut) / k_poly_shut:.3f} | {kd / N_PER_MM:.3f} | {k_poly / N_PER_MM:.3f} |", flush=True)
    except ScenarioError as exc:
        print(f"stiffness_bode: error: {exc}", file=sys.stderr)
        return 2
    above = within_above(FREQUENCIES_HZ, ratios)
    print()
    print(f"|K| within 10 % of Kd: " + (f"from {above:g} Hz up to {FREQUENCIES_HZ[-1]:g} Hz" if above is not None
                                        else f"at no frequency from which it stays so up to {FREQUENCIES_HZ[-1]:g} Hz")
          + f" (|K|/Kd = {', '.join(f'{r:.2f}' for r in ratios)})")
    print(f"runtime {time.perf_counter() - start:.0f} s (shared machine)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
