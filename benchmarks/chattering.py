"""The paper's chattering claim, measured: valve-command power above 100 Hz, backstepping-SMC versus the
valve-blind SMC, at matched force-tracking error on the bench.

For the reference (default: paper-fig4, 8 N at 5 Hz, default sensor noise) both controllers run over a
grid of their first-step switching gain η and boundary layer φ (the valve-blind SMC's `eta_pa_s` /
`phi_pa`, the backstepping's `eta_1_pa_s` / `phi_1_pa`; the backstepping's other gains at their
defaults). Prints, for every run, the force RMS error and the valve commands' power above 100 Hz (mean of
both chambers, one-sided Welch PSD integrated from 100 Hz to Nyquist, in command²), then two matched-error
comparisons: (1) the SMC run whose error is closest to the default backstepping's; (2) at the SMC's best
error, the quietest backstepping run that is at least as accurate. Ratios are SMC / backstepping.

    python benchmarks/chattering.py [--set KEY=VALUE ...] [--duration S]
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.signal import welch

from orthosim.sims.api import run_scenario

SMC_GAINS_PA_S = (0.5e6, 1.0e6, 1.5e6, 3.0e6, 6.0e6, 1.2e7)
BACKSTEPPING_GAINS_PA_S = (0.375e6, 0.75e6, 1.5e6, 3.0e6)
BOUNDARY_LAYERS_PA = (5.0e3, 2.0e3, 1.0e3)
HF_HZ = 100.0


def hf_power(traces, rate_hz: float, t0_s: float) -> float:
    """Mean over both chambers of the valve command's power above HF_HZ after t0_s (command²)."""
    keep = traces["time_s"] >= t0_s
    out = []
    for col in ("valve_a_command", "valve_b_command"):
        f, pxx = welch(traces[col][keep], fs=rate_hz, nperseg=1024)
        band = f >= HF_HZ
        out.append(np.trapezoid(pxx[band], f[band]))
    return float(np.mean(out))


def run(kind: str, overrides: list[str], duration_s: float, extra: list[str] = ()):
    result = run_scenario("paper-fig4", duration_s=duration_s, rrd=False,
                          overrides=[*overrides, f"controller.type={kind}", *extra])
    m = result.metrics
    return m["force_rms_error_pct"], hf_power(result.traces, m["run"]["control_rate_hz"], m["transient_s"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", dest="overrides", action="extend", nargs="+", default=[])
    ap.add_argument("--duration", type=float, default=3.0)
    args = ap.parse_args()
    print("| controller | η (Pa/s) | φ (Pa) | force RMS error (% of amplitude) | valve command power > 100 Hz |")
    print("|---|---:|---:|---:|---:|")
    rows = {"backstepping": [], "smc": []}
    grids = {"backstepping": (BACKSTEPPING_GAINS_PA_S, "eta_1_pa_s", "phi_1_pa"),
             "smc": (SMC_GAINS_PA_S, "eta_pa_s", "phi_pa")}
    default = run("backstepping", args.overrides, args.duration)
    print(f"| backstepping | defaults | defaults | {default[0]:.3f} | {default[1]:.3e} |")
    for kind, (gains, eta_key, phi_key) in grids.items():
        label = "backstepping" if kind == "backstepping" else "valve-blind SMC"
        for phi in BOUNDARY_LAYERS_PA:
            for eta in gains:
                err, hf = run(kind, args.overrides, args.duration,
                              [f"controller.{eta_key}={eta!r}", f"controller.{phi_key}={phi!r}"])
                rows[kind].append((eta, phi, err, hf))
                print(f"| {label} | {eta:.3g} | {phi:.3g} | {err:.3f} | {hf:.3e} |")
    print()
    eta, phi, err, hf = min(rows["smc"], key=lambda r: abs(r[2] - default[0]))
    print(f"(1) matched to the default backstepping ({default[0]:.3f} %): SMC η = {eta:.3g} Pa/s, φ = {phi:.3g} Pa "
          f"at {err:.3f} %; power above {HF_HZ:g} Hz SMC / backstepping = {hf / default[1]:.2f}")
    best = min(rows["smc"], key=lambda r: r[2])
    candidates = [r for r in rows["backstepping"] + [(None, None, *default)] if r[2] <= best[2]]
    quiet = min(candidates, key=lambda r: r[3])
    gains = "defaults" if quiet[0] is None else f"η1 = {quiet[0]:.3g} Pa/s, φ1 = {quiet[1]:.3g} Pa"
    print(f"(2) at the SMC's best error {best[2]:.3f} % (η = {best[0]:.3g} Pa/s, φ = {best[1]:.3g} Pa): the quietest "
          f"backstepping at least as accurate ({gains}, {quiet[2]:.3f} %); SMC / backstepping = {best[3] / quiet[3]:.2f}")
    thin = [r for r in rows["smc"] if r[1] == min(BOUNDARY_LAYERS_PA)]
    print(f"SMC at the thinnest layer (φ = {min(BOUNDARY_LAYERS_PA):.3g} Pa): errors "
          f"{min(r[2] for r in thin):.3f}–{max(r[2] for r in thin):.3f} %, power "
          f"{min(r[3] for r in thin) / default[1]:.1f}–{max(r[3] for r in thin) / default[1]:.1f}x the default backstepping's")


if __name__ == "__main__":
    main()
