"""What suppression is possible through soft cuffs when only the piston is sensed (docs/robustness.md,
"Soft tissue under the cuffs").

    python benchmarks/soft_interface_bound.py                      # default [cuffs], 5× and 10× the tissue
    python benchmarks/soft_interface_bound.py --set cuffs.along_n_per_mm=4.4

On tremor-severe's wearer (sensor noise off, no tremor) the calibration probe plays 1.5 N sinusoids at
3–13.5 Hz for 2.4 s with the orthosis not cancelling; lock-in of the true cylinder torque τo = r·F, of
the piston's angle θp and of the bones' wrist angle θb gives, at each probe, the impedance at the piston
Zp = τo/θp and at the bones Zb = τo/θb, and the interface K = τo/(θp − θb) (its deformation under the
orthosis's torque, the cuffs' inertia included). A second run (orthosis off, a steady 6 Hz tremor with a
20 % 2nd harmonic) gives the wrist's response to the tremor torque d, Zd = d/θb. At the tremor's
fundamental and 2nd harmonic (6 and 12 Hz):

* |Zb/K|: how much softer the interface is than the wrist;
* holding the piston still (θp = 0): the bones then move by d/(Zd + K·Zd/Zb…) — to first order
  |Zb/(Zb + K)| of their free motion, `hold dB`;
* a perfect cancellation of the measured torque (τo = −d): what is left is the cuffs' inertia, θb =
  d (1/Zd − 1/Zb), `cancel dB`;
* an observer that reads θb = θp − τo/K̂ (docs/tremor.md, "Through soft tissue") leaves θb ≈ Zb·(1/K −
  1/K̂)·τo: with K̂ off by 1 % or 10 % at the tremor's frequency, `1 % dB`, `10 % dB`.

The probe frequencies are set here directly (`choose_probes` replaced for these runs), not from f̂.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

import orthosim.control.wrist_identification as wi
from orthosim.sims.engine.api import run_scenario
from orthosim.sims.input.scenario import load_scenario

PROBES_HZ = np.arange(3.0, 14.0, 1.5)
TREMOR_HZ = (6.0, 12.0)
QUIET = ["world=ideal", "sensors.position_noise_m=0", "sensors.position_quantum_m=0", "sensors.pressure_noise_pa=0",
         "sensors.pressure_quantum_pa=0", "tremor.drift_sigma_hz=0", "tremor.modulation_sigma=0"]
PROBE = ["tremor.amplitude_nm=1e-6", "orthosis.torque.gain=0.0", f"orthosis.torque.identify_probes={len(PROBES_HZ)}",
         "orthosis.torque.identify_duration_s=2.4", "orthosis.torque.identify_settle_max_s=0.0",
         "orthosis.torque.identify_attempts=1", "duration_s=2.8", "baseline=\"none\""]
FREE = ["orthosis.mode=\"off\"", "tremor.frequency_hz=6.0", "tremor.harmonic_ratio=0.2", "baseline=\"none\""]
#: the tissue scaled: default, five and ten times stiffer and more damped (the rotation's cap is 2 N·m/°)
SCALES = {"default": [], "5×": ["cuffs.along_n_per_mm=11", "cuffs.across_n_per_mm=17.5", "cuffs.rotation_n_m_per_deg=1.0",
                                 "cuffs.along_damping_n_s_per_m=60", "cuffs.across_damping_n_s_per_m=95",
                                 "cuffs.rotation_damping_n_m_s_per_rad=0.3"],
          "10×": ["cuffs.along_n_per_mm=22", "cuffs.across_n_per_mm=35", "cuffs.rotation_n_m_per_deg=2.0",
                  "cuffs.along_damping_n_s_per_m=120", "cuffs.across_damping_n_s_per_m=190",
                  "cuffs.rotation_damping_n_m_s_per_rad=0.6"]}


def _lock_in(traces, columns, frequencies_hz, t0_s, t1_s):
    """{column: (F,) complex} Hann-windowed single-bin DFTs over [t0_s, t1_s)."""
    t = traces["time_s"]
    w = (t >= t0_s) & (t < t1_s)
    hann = np.hanning(w.sum())
    rot = np.exp(-2j * np.pi * np.asarray(frequencies_hz)[:, None] * t[w][None, :]) * hann
    return {c: rot @ (traces[c][w] - traces[c][w].mean()) for c in columns}


def measure(overrides):
    """(Zp, Zb, K) at TREMOR_HZ (interpolated from the probes, complex) and Zd at TREMOR_HZ."""
    choose = wi.choose_probes
    wi.choose_probes = lambda f, count, low, default_hz=6.0: np.repeat(PROBES_HZ[None], np.size(f), axis=0)
    try:
        r = run_scenario(load_scenario("tremor-severe", ["cuffs.compliant=true"] + QUIET + PROBE + overrides))
    finally:
        wi.choose_probes = choose
    tr = r.traces
    # the moment arm r = dxp/dθ of the piston-to-wrist map the orthosis uses, from the measured pair
    arm = np.polyfit(tr["wrist_angle_measured_rad"], tr["piston_position_measured_m"], 1)[0]
    x = _lock_in(tr, ("force_n", "wrist_angle_measured_rad", "joint_angle_rad"), PROBES_HZ, 0.3, 2.5)
    tau = x["force_n"] * arm
    zp, zb = tau / x["wrist_angle_measured_rad"], tau / x["joint_angle_rad"]
    k = tau / (x["wrist_angle_measured_rad"] - x["joint_angle_rad"])
    interp = lambda v: np.interp(TREMOR_HZ, PROBES_HZ, v.real) + 1j * np.interp(TREMOR_HZ, PROBES_HZ, v.imag)
    f = run_scenario(load_scenario("tremor-severe", ["cuffs.compliant=true"] + QUIET + FREE + overrides))
    y = _lock_in(f.traces, ("tremor_torque_nm", "joint_angle_rad"), TREMOR_HZ, 1.0, 8.0)
    return interp(zp), interp(zb), interp(k), y["tremor_torque_nm"] / y["joint_angle_rad"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--set", nargs="*", default=None, metavar="OVERRIDES", help="one tissue instead of the three")
    args = ap.parse_args()
    cases = {"--set": args.set} if args.set is not None else SCALES
    db = lambda ratio: -20 * math.log10(abs(ratio))
    print("| tissue | f Hz | \\|Zb/K\\| | hold dB | cancel dB | 1 % dB | 10 % dB |")
    print("|---|---|---|---|---|---|---|")
    for name, overrides in cases.items():
        zp, zb, k, zd = measure(list(overrides))
        for i, f in enumerate(TREMOR_HZ):
            ratio = zb[i] / k[i]
            hold = zb[i] / (zb[i] + k[i])
            cancel = zd[i] * (1 / zd[i] - 1 / zb[i])
            print(f"| {name} | {f:g} | {abs(ratio):.2f} | {db(hold):.1f} | {db(cancel):.1f} | "
                  f"{db(abs(ratio) * 0.01):.1f} | {db(abs(ratio) * 0.1):.1f} |", flush=True)


if __name__ == "__main__":
    main()
