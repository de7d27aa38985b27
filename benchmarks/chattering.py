"""The paper's chattering claim, measured: valve-command power above 100 Hz, backstepping-SMC versus the
valve-blind SMC, at matched force-tracking error on the bench.

For the reference (default: paper-fig4, 8 N at 5 Hz, default sensor noise) the valve-blind SMC is run
over a range of switching gains η and the backstepping controller at its defaults; the SMC gain whose
force RMS error is closest to the backstepping's is the matched pair. Prints, for every run, the force
RMS error and the valve commands' power above 100 Hz (mean of both chambers, one-sided Welch PSD
integrated from 100 Hz to Nyquist, in command²), then the ratio at matched error.

    python benchmarks/chattering.py [--set KEY=VALUE ...] [--duration S]
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.signal import welch

from orthosim.sims.api import run_scenario

SMC_GAINS_PA_S = (0.5e6, 1.0e6, 1.5e6, 3.0e6, 6.0e6, 1.2e7)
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
    bs_err, bs_hf = run("backstepping", args.overrides, args.duration)
    print("| controller | gain | force RMS error (% of amplitude) | valve command power > 100 Hz |")
    print("|---|---|---:|---:|")
    print(f"| backstepping | defaults | {bs_err:.3f} | {bs_hf:.3e} |")
    smc = []
    for eta in SMC_GAINS_PA_S:
        err, hf = run("smc", args.overrides, args.duration, [f"controller.eta_pa_s={eta!r}"])
        smc.append((eta, err, hf))
        print(f"| valve-blind SMC | η = {eta:.2g} Pa/s | {err:.3f} | {hf:.3e} |")
    eta, err, hf = min(smc, key=lambda row: abs(row[1] - bs_err))
    print()
    print(f"matched error: SMC η = {eta:.2g} Pa/s at {err:.3f} % vs backstepping {bs_err:.3f} %; "
          f"power above {HF_HZ:g} Hz: SMC / backstepping = {hf / bs_hf:.2f}")
    best = min(smc, key=lambda row: row[1])
    print(f"best SMC error over the gains tried: {best[1]:.3f} % (η = {best[0]:.2g} Pa/s)")


if __name__ == "__main__":
    main()
