"""Tremor estimators on synthetic wrist motion, open loop: lock-on time, accuracy, lag and cost.

    python benchmarks/tremor_estimators.py [--duration 12] [--batch 8]

Signal (what the loop feeds the estimators): wrist angle = voluntary sine 0.5 Hz ±20° + tremor angle +
sensor-like noise. The tremor angle is the docs/parameters.md tremor torque (`orthosim.sims.input.wearer`, 0.1 N·m,
2nd harmonic 20 %) through the forearm model's linear wrist, I·θ̈ + c·θ̇ + k·θ = τ (I = 2.999e-3 kg m²,
c = 0.06 N·m·s/rad, k = 3 N·m/rad; zero-order-hold discretisation at 2 kHz). Cases: f0 = 4, 6, 9 Hz with
no drift and no modulation, and f0 = 6 Hz with the default drift (σ 0.5 Hz, 2 s, ±1.5 Hz) and
modulation (σ 0.25, 1 s). Noise: the piston position sensor (σ 5 µm, 3.1 µm steps) over the 3 cm moment
arm: σ 1.67e-4 rad, steps 1.03e-4 rad. Each case runs `--batch` members (independent tremor and noise
streams) through one batched estimator.

Truth: frequency f(t) from the generator; amplitude A(t)·|H(f(t))| (H the wrist's torque→angle response,
quasi-static); tremor component = the tremor angle (fundamental + harmonic).
Lock-on time: the first time after which |f̂ − f| < 0.3 Hz and |â/a − 1| < 20 % hold for 1 s without
interruption (median and worst over the batch; "—" if never). After lock: frequency RMS error,
mean |amplitude error|, lag of `tremor` behind the true tremor at the fundamental (phase of the
cross-spectrum at f0, fixed cases; cross-correlation peak, drifting case), and the residual
RMS(tremor − true)/RMS(true) (what a perfect canceller driven by the estimate would leave), and the
fraction of the time after 2 s during which the lock condition holds (the drifting case's amplitude and
frequency move faster than the 1-s criterion allows, so its lock-on time is often "—").
Cost: µs per `update` call, averaged over whole decimation cycles, at B = 1 and B = 256.
"""

from __future__ import annotations

import argparse
import timeit

import numpy as np
import scipy.signal

from orthosim.control.tremor_estimation import KINDS, make_estimator
from orthosim.sims.input.wearer import TremorConfig, VoluntaryConfig, member_rng, tremor_torque, voluntary_trajectory

DT = 5e-4
I, C, K = 2.999e-3, 0.06, 3.0
NOISE_RAD, QUANTUM_RAD = 5e-6 / 0.03, 3.1e-6 / 0.03


def wrist_response(f_hz):
    w = 2 * np.pi * np.asarray(f_hz)
    return 1.0 / (K - I * w * w + 1j * C * w)


def make_case(f0, drifting, duration_s, batch, seed=7):
    t = np.arange(int(round(duration_s / DT))) * DT
    cfg = TremorConfig(frequency_hz=f0, amplitude_nm=0.1, harmonic_ratio=0.2,
                       **({} if drifting else dict(drift_sigma_hz=0.0, modulation_sigma=0.0)))
    sig = tremor_torque(cfg, t, batch, seed)
    b, a = scipy.signal.cont2discrete(([1.0], [I, C, K]), DT, method="zoh")[:2]
    true = scipy.signal.lfilter(b.ravel(), a, sig.torque_nm, axis=0)
    vol, _ = voluntary_trajectory(VoluntaryConfig(kind="sine", amplitude_rad=np.radians(20), frequency_hz=0.5), t)
    noise = np.stack([member_rng(seed + 1000, m).standard_normal(t.size) for m in range(batch)], axis=1)
    x = vol[:, None] + true + NOISE_RAD * noise
    x = np.round(x / QUANTUM_RAD) * QUANTUM_RAD
    amp = sig.amplitude_nm * np.abs(wrist_response(sig.frequency_hz))
    return t, x, true, sig.frequency_hz, amp


def lock_time(ok, t):
    n1 = int(round(1.0 / DT))
    run = np.convolve(ok.astype(int), np.ones(n1, int), "valid")
    idx = np.flatnonzero(run == n1)
    return t[idx[0]] if idx.size else np.nan


def evaluate(kind, t, x, true, f_true, a_true, f0, drifting):
    n, batch = x.shape
    est = make_estimator(kind, DT, batch)
    tr, fe, ae = np.empty((n, batch)), np.empty((n, batch)), np.empty((n, batch))
    for k in range(n):
        e = est.update(x[k])
        tr[k], fe[k], ae[k] = e.tremor, e.frequency_hz, e.amplitude
    rows = []
    for m in range(batch):
        ok = (np.abs(fe[:, m] - f_true[:, m]) < 0.3) & (np.abs(ae[:, m] / a_true[:, m] - 1) < 0.2)
        lk = lock_time(ok, t)
        start = lk if np.isfinite(lk) else t[-1] / 2
        s = t >= start
        ferr = np.sqrt(np.mean((fe[s, m] - f_true[s, m]) ** 2))
        aerr = np.mean(np.abs(ae[s, m] / a_true[s, m] - 1))
        resid = np.sqrt(np.mean((tr[s, m] - true[s, m]) ** 2) / np.mean(true[s, m] ** 2))
        if not drifting:
            basis = np.exp(-2j * np.pi * f0 * t[s])
            lag_deg = np.degrees(np.angle(np.sum(true[s, m] * basis) / np.sum(tr[s, m] * basis)))
            lag_ms = lag_deg / 360 / f0 * 1e3
        else:
            lags = np.arange(-100, 101)  # ±50 ms in ticks
            a, b = tr[s, m], true[s, m]
            xc = [np.dot(a[max(0, L):len(a) + min(0, L)], b[max(0, -L):len(b) - max(0, L)]) for L in lags]
            lag_ms = lags[int(np.argmax(xc))] * DT * 1e3
            lag_deg = lag_ms * 1e-3 * 360 * np.mean(f_true[s, m])
        in_lock = np.mean(ok[t >= 2.0])
        rows.append((lk, ferr, aerr, lag_deg, lag_ms, resid, in_lock))
    return np.array(rows)


def cost(kind, batch, cycles=2000):
    est = make_estimator(kind, DT, batch)
    rng = np.random.default_rng(0)
    xs = [rng.standard_normal(batch) * 0.01 for _ in range(est.dec)]
    for _ in range(200):
        for v in xs:
            est.update(v)

    def run():
        for v in xs:
            est.update(v)
    n = cycles if batch == 1 else max(cycles // 20, 20)
    return min(timeit.repeat(run, number=n, repeat=5)) / n / est.dec * 1e6


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=12.0)
    ap.add_argument("--batch", type=int, default=8)
    args = ap.parse_args()
    cases = [(4.0, False), (6.0, False), (9.0, False), (6.0, True)]
    print(f"open loop, {args.duration:g} s per case, batch {args.batch}; 0.1 N·m tremor, 20 % harmonic, "
          "voluntary 0.5 Hz ±20°, position-sensor noise")
    print("| estimator | case | lock-on median / worst (s) | f RMS err after lock (Hz) | |amp err| (%) "
          "| lag (deg / ms) | residual (%) | in lock after 2 s (%) |")
    print("|---|---|---|---|---|---|---|---|")
    for f0, drifting in cases:
        t, x, true, f_true, a_true = make_case(f0, drifting, args.duration, args.batch)
        for kind in KINDS:
            r = evaluate(kind, t, x, true, f_true, a_true, f0, drifting)
            lk = r[:, 0]
            med = f"{np.nanmedian(lk):.2f}" if np.isfinite(lk).any() else "—"
            worst = "—" if np.isnan(lk).any() else f"{np.max(lk):.2f}"
            name = f"{f0:g} Hz drifting" if drifting else f"{f0:g} Hz"
            print(f"| {kind} | {name} | {med} / {worst} | {np.mean(r[:, 1]):.3f} | {100 * np.mean(r[:, 2]):.1f} "
                  f"| {np.mean(r[:, 3]):+.1f} / {np.mean(r[:, 4]):+.2f} | {100 * np.mean(r[:, 5]):.0f} | {100 * np.mean(r[:, 6]):.0f} |")
    print()
    print("| estimator | µs/update B=1 | µs/update B=256 |")
    print("|---|---|---|")
    for kind in KINDS:
        print(f"| {kind} | {cost(kind, 1):.1f} | {cost(kind, 256):.1f} |")


if __name__ == "__main__":
    main()
