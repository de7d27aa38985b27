"""paper-fig4 on the pure-Python plant (tests/python_plant.py): tracking figures of docs/control.md §Measured
and the high-frequency command power of backstepping vs the valve-blind SMC at matched tracking error.

    PYTHONPATH=<orthosim namespace>:tests python benchmarks/python_plant_fig4.py [duration_s]

Default sensor noise on (SensorConfig(), seed 11), plant α_in = 1.4, α_out = 1, α_volume = 1.2, piston
held mid-stroke, RK4 1e-4 s under ZOH at 2 kHz; metrics over t >= 0.5 s.
"""

import sys
from multiprocessing import Pool

import numpy as np

from orthosim.actuator import PneumaticParams
from orthosim.control import SensorConfig, SensorSuite, desired_pressures, make_controller
from python_plant import fig4_reference, run_closed_loop, tracking_metrics

P = PneumaticParams()
DT = 5e-4
DURATION = float(sys.argv[1]) if len(sys.argv) > 1 else 1.5


def hf_power(u, fmin=100.0):
    """Mean-square of the command above fmin (both chambers averaged) and its fraction of the total."""
    u = u - u.mean(axis=0)
    spec = np.abs(np.fft.rfft(u, axis=0)) ** 2
    freq = np.fft.rfftfreq(len(u), DT)
    hf = spec[freq > fmin].sum(axis=0)
    return float(np.mean(2 * hf / len(u) ** 2)), float(np.mean(hf / spec.sum(axis=0)))


def case(args):
    label, kind, force_hz, opts = args
    p0 = desired_pressures(P, 0.0, 1100.0, 0.0).pressure_pa
    ctrl = make_controller(kind, P, DT, **opts)
    sensors = SensorSuite(SensorConfig(), DT, 1, seed=11)
    ref = lambda t, b: fig4_reference(t, b, force_hz=force_hz)
    run = run_closed_loop(ctrl, P, DURATION, DT, sensors=sensors, reference=ref, initial_pressure_pa=p0)
    m = tracking_metrics(run, t_from_s=0.5, force_hz=force_hz)
    sel = run.time_s >= 0.5
    ms, frac = hf_power(run.command[sel, 0, :])
    return label, kind, force_hz, m, ms, frac, bool(np.isfinite(run.command).all())


CASES = [
    ("backstepping 5 Hz", "backstepping", 5.0, {}),
    ("backstepping 20 Hz", "backstepping", 20.0, {}),
    ("backstepping 20 Hz, α matched", "backstepping", 20.0,
     dict(alpha_in=1.4, alpha_out=1.0, alpha_volume=1.2)),
    ("smc 20 Hz", "smc", 20.0, {}),
    ("pi 5 Hz", "pi", 5.0, {}),
] + [(f"smc 5 Hz eta={e:.1e}", "smc", 5.0, dict(eta_pa_s=e)) for e in (1.0e6, 1.5e6, 2.0e6, 3.0e6, 4.0e6)] \
  + [(f"backstepping 5 Hz eta1={e:.1e}", "backstepping", 5.0, dict(eta_1_pa_s=e)) for e in (0.75e6, 3.0e6)]

if __name__ == "__main__":
    with Pool(2) as pool:
        results = pool.map(case, CASES)
    print(f"{'case':36s} {'F rms %':>8s} {'K rms N/mm':>10s} {'amp':>6s} {'lag °':>6s} "
          f"{'HF ms':>9s} {'HF frac':>7s}")
    for label, kind, fhz, m, ms, frac, ok in results:
        print(f"{label:36s} {m['force_rms_pct']:8.3f} {m['stiffness_rms_n_mm']:10.5f} "
              f"{m['amplitude_ratio']:6.3f} {m['phase_lag_deg']:6.2f} {ms:9.2e} {frac:7.3f}"
              + ("" if ok else "  NaN!"))
    bs = next(r for r in results if r[0] == "backstepping 5 Hz")
    smcs = [r for r in results if r[0].startswith("smc 5 Hz")]
    near = min(smcs, key=lambda r: abs(r[3]["force_rms_pct"] - bs[3]["force_rms_pct"]))
    print(f"\nmatched error: backstepping {bs[3]['force_rms_pct']:.3f} % vs {near[0]} "
          f"{near[3]['force_rms_pct']:.3f} %: HF (>100 Hz) command power ratio backstepping/smc = "
          f"{bs[4] / near[4]:.2f}")
