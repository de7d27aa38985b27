"""The backstepping controller's delay predictor (control/predictor.py) with and without: docs/control.md,
"Delay compensation", and docs/robustness.md, "The realistic world".

    python benchmarks/delay_predictor.py            # the bench table and the tremor-severe spectra
    python benchmarks/delay_predictor.py --bench    # the bench table only

Bench: paper-fig4's force RMS error (% of 8 N) at 5 and 20 Hz with `controller.delay_ticks` = 1, 2, 4, 10,
each with the predictor (`controller.predict_ticks` = the delay, the default) and without (0). Tremor:
tremor-severe without delay, with one tick without the predictor and with it; the in-loop force error
(`force_n` − `force_desired_n`) after 3 s split by frequency (one FFT over the window: RMS in 0–20 Hz,
20–200 Hz and 55–90 Hz, the band the delayed loop rings in) and the fraction of ticks with a saturated
valve command (|u| ≥ 0.999).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

DELAYS = (1, 2, 4, 10)
BANDS_HZ = ((0.0, 20.0), (20.0, 200.0), (55.0, 90.0))
IDEAL = ["world=ideal"]  # the delay alone, on the ideal world (the built-ins are realistic)
TREMOR_CASES = (("no delay", IDEAL),
                ("1 tick, no predictor", IDEAL + ["controller.delay_ticks=1", "controller.predict_ticks=0"]),
                ("1 tick, predictor", IDEAL + ["controller.delay_ticks=1"]))


def _error_pct(overrides):
    from orthosim.sims.engine.api import run_scenario

    return run_scenario("paper-fig4", overrides=IDEAL + list(overrides), rrd=False).metrics["force_rms_error_pct"]


def bench_table() -> str:
    lines = ["| delay | 5 Hz, no predictor | 5 Hz, predictor | 20 Hz, no predictor | 20 Hz, predictor |",
             "|---|---:|---:|---:|---:|"]
    for d in DELAYS:
        cells = [_error_pct([f"controller.delay_ticks={d}", f"reference.force.frequency_hz={f}", *p])
                 for f in (5, 20) for p in (["controller.predict_ticks=0"], [])]
        lines.append(f"| {d} tick{'s' if d > 1 else ''} | " + " | ".join(f"{c:.3g}" for c in cells) + " |")
    return "\n".join(lines)


def band_rms(signal: np.ndarray, dt_s: float, lo_hz: float, hi_hz: float) -> float:
    """RMS of the part of `signal` (mean removed) between lo_hz and hi_hz, from one FFT (Parseval)."""
    spectrum = np.fft.rfft(signal - signal.mean())
    f = np.fft.rfftfreq(signal.size, dt_s)
    inside = (f >= lo_hz) & (f < hi_hz)
    return float(np.sqrt(2.0 * np.sum(np.abs(spectrum[inside]) ** 2)) / signal.size)


def tremor_table() -> str:
    from orthosim.sims.engine.api import run_scenario

    head = " | ".join(f"error {lo:.0f}–{hi:.0f} Hz N" for lo, hi in BANDS_HZ)
    lines = [f"| tremor-severe | error RMS N | {head} | valve saturated | force tracking % |",
             "|---" * (4 + len(BANDS_HZ)) + "|"]
    for label, overrides in TREMOR_CASES:
        run = run_scenario("tremor-severe", overrides=overrides, rrd=False, baseline="none")
        t = run.traces
        window = np.asarray(t["time_s"]) >= 3.0
        err = (np.asarray(t["force_n"]) - np.asarray(t["force_desired_n"]))[window]
        u = np.abs(np.stack([np.asarray(t[f"valve_{c}_command"])[window] for c in "ab"]))
        bands = " | ".join(f"{band_rms(err, run.scenario.control_dt_s, lo, hi):.2f}" for lo, hi in BANDS_HZ)
        lines.append(f"| {label} | {np.sqrt(np.mean(err ** 2)):.2f} | {bands} | {100 * np.mean(u >= 0.999):.0f} % | "
                     f"{run.metrics['force_tracking_error_pct']:.1f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bench", action="store_true", help="the bench table only")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    print(bench_table())
    if not args.bench:
        print()
        print(tremor_table())
    print(f"\n{time.perf_counter() - t0:.0f} s wall (`python benchmarks/delay_predictor.py`)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
