"""The torque observer and canceller (`orthosim.control.torque_observer`): open loop on a synthetic 1-DOF
wrist integrated exactly (the orthosis applying an arbitrary force), the estimate's independence of that
force, option validation; and the `torque` strategy closed on the forearm model."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg
import scipy.signal as sps

from orthosim.actuator import PneumaticParams
from orthosim.control import wrist_identification
from orthosim.control.torque_observer import TorqueCanceller, TorqueOptions, WristModel
from orthosim.control.wrist_identification import (choose_probes, clear_of_tremor, fit_impedance, hann_leakage,
                                                   robust_fit)
from orthosim.sims.engine.api import run_scenario
from orthosim.sims.engine.loop import build_model
from orthosim.sims.input.scenario import load_scenario

DT = 5e-4
ARM_M = 0.03
WRIST = WristModel(2.0e-3, 0.08, 2.5)
POSITION_NOISE_M = 5e-6


@pytest.fixture(scope="module")
def params():
    return PneumaticParams.from_model(build_model(load_scenario("tremor-severe")), 0)


def _plant(interface=None):
    """(Φ, Γd, Γf, angle) of the synthetic wrist discretised exactly over a tick (zero-order hold): the bones
    I θ̈ + c θ̇ + k θ = d + τt and, with `interface` = (k_t, c_t, M), a cuff of inertia M at the piston joined
    to them by the tissue, M θ̈p = r·F − τt, τt = k_t (θp − θ) + c_t (θ̇p − θ̇) (without: τt = r·F, θp = θ).
    `angle` picks the piston's angle out of the state."""
    i, c, k = WRIST.inertia_kg_m2, WRIST.damping_nm_s_rad, WRIST.stiffness_nm_rad
    if interface is None:
        a = np.array([[0.0, 1.0], [-k / i, -c / i]])
        b = np.array([[0.0, 0.0], [1.0 / i, ARM_M / i]])
        angle = np.array([1.0, 0.0])
    else:
        kt, ct, m = interface  # state θ, θ̇, θp, θ̇p
        a = np.array([[0.0, 1.0, 0.0, 0.0], [-(k + kt) / i, -(c + ct) / i, kt / i, ct / i],
                      [0.0, 0.0, 0.0, 1.0], [kt / m, ct / m, -kt / m, -ct / m]])
        b = np.array([[0.0, 0.0], [1.0 / i, 0.0], [0.0, 0.0], [0.0, ARM_M / m]])
        angle = np.array([0.0, 0.0, 1.0, 0.0])
    n = a.shape[0]
    mat = np.zeros((n + 2, n + 2))
    mat[:n, :n], mat[:n, n:] = a, b
    e = scipy.linalg.expm(mat * DT)
    return e[:n, :n], e[:n, n], e[:n, n + 1], angle


def _wrist_run(params, can, tremor_nm, force_n=None, seed=0, actuator=lambda command: command, interface=None):
    """Simulate the synthetic wrist (`_plant`) exactly with the canceller `can` observing the piston; F is
    `force_n` (T,) (the canceller's command is then not applied) or, with None, `actuator` of the
    canceller's own command. Returns the observer's tremor estimate (T,) and the force applied (T,)."""
    phi, gam_d, gam_f, angle_of = _plant(interface)
    cyl, sup = params.cylinder, params.supply
    rng = np.random.default_rng(seed)
    x = np.zeros(len(angle_of))
    est = np.empty(len(tremor_nm))
    applied = np.empty(len(tremor_nm))
    f = 0.0
    for n, d in enumerate(tremor_nm):
        if force_n is not None:
            f = force_n[n]
        pressure = np.array([[sup.atm_pressure + 2e5 + f / cyl.area_a_m2,
                              sup.atm_pressure + 2e5 * cyl.area_a_m2 / cyl.area_b_m2]])
        angle = angle_of @ x + rng.normal() * POSITION_NOISE_M / ARM_M
        can.observe(n * DT, pressure, np.array([angle]), np.array([ARM_M]))
        command = float(can.command(np.array([7.0]))[0])
        est[n] = can.tremor_nm[0]
        if force_n is None:
            f = actuator(command)  # applied over the tick
        applied[n] = f
        x = phi @ x + gam_d * d + gam_f * f
    return est, applied


def _observer(params, model=WRIST, options=TorqueOptions(identify=False)):
    return TorqueCanceller(options, params, DT, model, POSITION_NOISE_M, 1)


def _signals(duration_s=5.0):
    t = np.arange(int(duration_s / DT)) * DT
    tremor = 0.2 * np.sin(2 * np.pi * 7.0 * t) + 0.04 * np.sin(2 * np.pi * 14.0 * t + 0.7)
    force = 3.0 * np.sin(2 * np.pi * 2.3 * t) + 1.5 * np.sin(2 * np.pi * 17.0 * t) + 1.0
    return t, tremor, force


def _rel_error(t, est, truth):
    """RMS(est − truth)/RMS(truth) over t > 2 s, both band-passed 2–30 Hz zero-phase (the tremor band and
    its harmonics; the estimate's noise above it is what the command's 60 Hz low-pass removes)."""
    sos = sps.butter(4, (2.0, 30.0), btype="band", fs=1.0 / DT, output="sos")
    e, x = (sps.sosfiltfilt(sos, v) for v in (est - truth, truth))
    w = t > 2.0
    return math.sqrt(np.mean(e[w] ** 2) / np.mean(x[w] ** 2))


@pytest.mark.parametrize("order", [2, 4])
def test_observer_recovers_a_known_tremor_torque_under_an_arbitrary_force(params, order):
    """Either order of the observer's high-pass (its response is compensated exactly)."""
    t, tremor, force = _signals()
    options = TorqueOptions(identify=False, highpass_order=order)
    est, _ = _wrist_run(params, _observer(params, options=options), tremor, force)
    assert _rel_error(t, est, tremor) < 0.03  # measured 0.6 % (2nd order)
    # the orthosis's own force is subtracted: another force leaves the estimate the tremor's
    other, _ = _wrist_run(params, _observer(params, options=options), tremor, -2.0 * force)
    assert _rel_error(t, other, tremor) < 0.03


#: A soft interface for the synthetic wrist (k_t, c_t, M): ten times the default `[cuffs]` tissue on the
#: forearm model's 3 cm arm as a rotational stiffness and damping at the wrist, and the hand cuff's inertia
#: (docs/tremor.md, "Through soft tissue"); |Z/K| ≈ 0.4 at 7 Hz.
SOFT = (8.4, 0.071, 3.3e-5)
#: … and the default tissue itself (|Z/K| ≈ 4 at 7 Hz: softer than the wrist).
SOFTEST = (0.84, 0.0071, 3.3e-5)
SOFT_OPTIONS = dict(interface_stiffness_nm_rad=SOFT[0], interface_damping_nm_s_rad=SOFT[1], max_interface_ratio=1.0)


def test_observer_recovers_a_known_tremor_torque_through_a_soft_cuff(params):
    """The piston moves by the tissue's deformation under the orthosis's own force as well; with the
    interface in the measurement correction the estimate is the tremor's whatever the force (what is left
    is the cuff's inertia, which the correction leaves out: M ω²/|K| = 4 % at the 17 Hz force), without it
    the force's own torque is a large part of it."""
    t, tremor, force = _signals()
    options = TorqueOptions(identify=False, **SOFT_OPTIONS)
    for applied in (force, -force):
        est, _ = _wrist_run(params, _observer(params, options=options), tremor, applied, interface=SOFT)
        assert _rel_error(t, est, tremor) < 0.08  # measured 5.9 %
    rigid, _ = _wrist_run(params, _observer(params), tremor, force, interface=SOFT)
    assert _rel_error(t, rigid, tremor) > 0.4  # measured 63 %


def _bones_reduction_db(params, can, interface, duration_s=6.0):
    """Closed loop on the synthetic wrist behind `interface`: the reduction (dB) of the bones' motion in
    3–16 Hz after 3 s against the same run without the orthosis's force, and the fraction of ticks at the
    force bound."""
    t, tremor, _ = _signals(duration_s)
    phi, gam_d, gam_f, _ = _plant(interface)
    free = np.zeros((len(t), len(phi)))
    for n in range(1, len(t)):
        free[n] = phi @ free[n - 1] + gam_d * tremor[n - 1]
    bones = np.zeros(len(t))
    x = np.zeros(len(phi))
    _, force = _wrist_run(params, can, tremor, interface=interface,
                          actuator=lambda command: float(np.clip(command, -25.0, 25.0)))
    for n in range(len(t)):
        bones[n] = x[0]
        x = phi @ x + gam_d * tremor[n] + gam_f * force[n]
    sos = sps.butter(4, (3.0, 16.0), btype="band", fs=1.0 / DT, output="sos")
    w = t > 3.0
    left, before = (np.std(sps.sosfiltfilt(sos, v)[w]) for v in (bones, free[:, 0]))
    return 20 * math.log10(before / left), float(np.mean(np.abs(force[w]) >= 25.0))


def test_cancellation_through_a_soft_cuff_needs_the_interface_in_the_observer(params):
    """Closed on the synthetic wrist behind the soft interface: the rigid observer feeds the orthosis's
    own torque back (the piston's motion under it reads as tremor) and the force runs into its bound; with
    the interface in the measurement correction the loop cancels the tremor (measured 46 dB; a 5 % stiffer
    k̂_t: 34 dB)."""
    rigid_db, rigid_clipped = _bones_reduction_db(params, _observer(params, options=TorqueOptions(
        identify=False, saturation_stop_fraction=0.0)), SOFT)
    assert rigid_db < 0.0 and rigid_clipped > 0.5  # measured −7 dB, 99 % at the bound
    soft_db, soft_clipped = _bones_reduction_db(params, _observer(params, options=TorqueOptions(
        identify=False, **SOFT_OPTIONS)), SOFT)
    assert soft_db > 30.0 and soft_clipped == 0.0


def test_a_cancellation_that_runs_away_is_stopped(params):
    """The rigid-cuff observer behind the soft interface, as above, with the default
    `saturation_stop_fraction`: the force sits at its bound, the member stops cancelling within 2 s
    and the orthosis is passive for the rest of the run (neither suppressing nor amplifying much); a
    sine clipped at its peaks (a tremor the cylinder cannot cancel whole) is not a runaway."""
    can = _observer(params)
    db, clipped = _bones_reduction_db(params, can, SOFT)
    assert 0.0 < can.stopped_s[0] < 2.0 and not can.describe()["cancelling"]  # measured 1.3 s
    assert abs(db) < 1.0 and clipped == 0.0  # after 3 s
    t, tremor, _ = _signals(duration_s=4.0)
    big = _observer(params)
    _wrist_run(params, big, 8.0 * tremor, actuator=lambda command: float(np.clip(command, -25.0, 25.0)))
    assert np.isnan(big.stopped_s[0])


def test_probe_identifies_the_wrist_and_the_soft_interface_within_10_percent(params):
    """The calibration probe through the soft interface (6 probes, a 2.4 s window), a 7 Hz tremor on
    top: the wrist alone does not fit, the wrist behind the interface does: I, c, k, k_t, c_t within 10 %
    (measured ≤ 1.6 %). The cuff's inertia M is fitted too but only loosely (it shows above 30 Hz)."""
    _, tremor, _ = _signals(duration_s=3.0)
    i, c, k = WRIST.inertia_kg_m2, WRIST.damping_nm_s_rad, WRIST.stiffness_nm_rad
    options = TorqueOptions(identify=True, gain=0.0, identify_probes=6, identify_duration_s=2.4)
    can = _observer(params, WristModel(i * 1.5, c * 0.6, k * 0.7), options)
    _wrist_run(params, can, tremor, seed=3, interface=SOFT)
    ident = can.identifier
    assert bool(ident.accepted[0]) and ident.attempts[0] == 1 and not ident.too_soft[0]
    assert can.wrist[0] == pytest.approx([i, c, k], rel=0.10)
    assert can.interface[0] == pytest.approx(SOFT[:2], rel=0.10)
    assert 0.0 < ident.interface[0, 2] < 3 * SOFT[2]


def test_no_cancellation_through_an_interface_softer_than_the_wrist(params):
    """Behind the default tissue the piston's impedance is the cuff's, not the wrist's (the probe fits an
    inertia far below any wrist's): the member does not cancel, and the loop stays quiet where the
    rigid observer's cancellation on the prior drives the force to its bound."""
    old_db, old_clipped = _bones_reduction_db(params, _observer(params, options=TorqueOptions(
        identify=False, saturation_stop_fraction=0.0)), SOFTEST)
    assert old_db < 0.0 and old_clipped > 0.5  # measured −8.6 dB, 99 % at the bound
    can = _observer(params, options=TorqueOptions(identify=True))
    db, clipped = _bones_reduction_db(params, can, SOFTEST)
    assert bool(can.identifier.too_soft[0]) and not can.identifier.accepted[0]
    assert clipped == 0.0 and abs(db) < 1.0  # the probe only: the tremor is neither reduced nor amplified


def test_a_wrong_wrist_model_scales_each_tone_by_the_impedance_ratio(params):
    """Open loop, d̂ = Ẑθ − τo with θ = (d + τo)/Z: each tremor tone comes out times Ẑ(f)/Z(f) (±30 % on
    the impedance turns the 7 Hz tone by ≈ 32°: why the loop needs the wearer's impedance identified)."""
    t, tremor, force = _signals()
    wrong = WristModel(WRIST.inertia_kg_m2 * 1.3, WRIST.damping_nm_s_rad * 0.7, WRIST.stiffness_nm_rad * 0.7)
    est, _ = _wrist_run(params, _observer(params, wrong), tremor, np.zeros_like(force))
    expected = np.zeros_like(t)
    for amp, f, phase in ((0.2, 7.0, 0.0), (0.04, 14.0, 0.7)):
        ratio = wrong.impedance(f) / WRIST.impedance(f)
        expected += amp * np.abs(ratio) * np.sin(2 * np.pi * f * t + phase + np.angle(ratio))
    assert _rel_error(t, est, expected) < 0.03  # measured 0.75 %
    assert _rel_error(t, est, tremor) > 0.3


def test_signal_response_is_the_low_pass(params):
    can = TorqueCanceller(TorqueOptions(dob_bandwidth_hz=30.0), params, DT, WRIST, POSITION_NOISE_M)
    f = np.array([1.0, 6.0, 30.0])
    h = can.signal_response(f)
    b, a = sps.butter(2, 2 * np.pi * 30.0, analog=True)
    _, hc = sps.freqs(b, a, worN=2 * np.pi * f)
    assert np.allclose(np.abs(h), np.abs(hc), rtol=0.02)
    assert abs(h[0]) == pytest.approx(1.0, abs=1e-3)


@pytest.mark.parametrize("field, value", [("harmonics", 0), ("harmonics", 4), ("dob_bandwidth_hz", 0.0),
                                          ("learning_rate", 1.5), ("gain", 3.0), ("max_frequency_hz", 2.0),
                                          ("wrist_inertia_kg_m2", -1.0), ("bias_reference_nm", 0.0),
                                          ("saturation_stop_fraction", 1.5), ("saturation_stop_fraction", -0.1),
                                          ("highpass_order", 3), ("highpass_order", 6),
                                          ("handover_width_n", -1.0)])
def test_bad_options_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        TorqueOptions(**{field: value})


def test_the_hand_over_between_the_chambers_makes_the_force_track_its_demand():
    """tremor-severe (realistic world), 3 s: with the softest spring's floor passing from one chamber to the
    other at a corner, the valves cannot stop one chamber and start the other at each force reversal and
    the force misses its demand there; the hand-over (the default width) rounds the corner."""
    error = {}
    for width in (0.0, TorqueOptions.handover_width_n):
        overrides = ["duration_s=3.0", f"orthosis.torque.handover_width_n={width}"]
        error[width] = run_scenario("tremor-severe", overrides=overrides, rrd=False,
                                    baseline="none").metrics["force_tracking_error_pct"]
    assert error[TorqueOptions.handover_width_n] < 3.0  # measured 2.76 %
    assert error[TorqueOptions.handover_width_n] < 0.8 * error[0.0]  # measured 3.94 %


def test_torque_strategy_suppresses_tremor_on_the_forearm():
    s = load_scenario("tremor-severe", ['orthosis.strategy="torque"'])
    s = dataclasses.replace(s, duration_s=4.0, lock_on_s=2.0, checks=())
    r = run_scenario(s)
    m = r.metrics
    assert m["tremor_reduction_fundamental_db"] > 12.0  # measured 15.5 dB on the 8 s run
    assert m["resistance_n_rms"] < 0.2
    assert m["observer_error_pct"] is not None and m["observer_error_pct"] < 60.0
    assert np.all(np.isfinite(r.traces["tremor_torque_estimate_nm"][r.traces["time_s"] >= 0]))


def test_probe_identification_recovers_a_synthetic_wrist_within_10_percent(params):
    """The calibration probe on the synthetic wrist with a 7 Hz tremor on top: (I, c, k) within 10 %."""
    _, tremor, _ = _signals(duration_s=2.5)
    i, c, k = WRIST.inertia_kg_m2, WRIST.damping_nm_s_rad, WRIST.stiffness_nm_rad
    can = _observer(params, WristModel(i * 1.5, c * 0.6, k * 0.7), TorqueOptions(identify=True, gain=0.0))
    _wrist_run(params, can, tremor, seed=3)  # the probe alone is applied (gain 0)
    ident = can.identifier
    assert bool(ident.accepted[0]) and ident.attempts[0] == 1
    # the gap middles of the 7 Hz tremor's harmonics (f̂ = 7 Hz is what `_wrist_run` reports)
    assert ident.frequency_hz[0] == pytest.approx([3.5, 10.5, 17.5, 24.5])
    assert can.wrist[0] == pytest.approx([i, c, k], rel=0.10)


def test_probes_sit_between_the_harmonics_above_the_floor():
    probes = choose_probes(np.array([6.0, 3.0, np.nan]), 3, 2.0)
    assert probes[0] == pytest.approx([3.0, 9.0, 15.0])
    assert probes[1] == pytest.approx([4.5, 7.5, 10.5])  # ½ f̂ = 1.5 Hz is below the 2 Hz floor: skipped
    assert probes[2] == pytest.approx([3.0, 9.0, 15.0])  # no estimate yet: the 6 Hz default


def test_the_fit_leaves_out_a_probe_the_tremor_fell_on():
    f = np.array([[3.0, 9.0, 15.0, 21.0]])
    z = WRIST.impedance(f)
    z_bad = z.copy()
    z_bad[0, 1] *= 1.6 * np.exp(0.5j)  # a tremor harmonic drifted onto the 9 Hz probe
    full = fit_impedance(f, z_bad)
    robust = robust_fit(f, z_bad)
    assert full[3][0] > 0.1  # the misfit shows …
    assert robust[3][0] < 1e-9  # … and the other three fit exactly
    assert [v[0] for v in robust[:3]] == pytest.approx(
        [WRIST.inertia_kg_m2, WRIST.damping_nm_s_rad, WRIST.stiffness_nm_rad], rel=1e-9)


def test_a_rejected_fit_probes_again_and_cancellation_waits_for_the_identification(params):
    """A member whose first window does not fit (its impedance corrupted by hand) probes again in the next
    window and is accepted there; nothing is cancelled before (the probe alone is applied in both
    windows), then the cancellation starts on the identified wrist."""
    o = TorqueOptions(identify=True, identify_start_s=0.1, identify_duration_s=1.0)
    can = TorqueCanceller(o, params, DT, WRIST, POSITION_NOISE_M, 1)
    ident = can.identifier
    t, tremor, _ = _signals(duration_s=2.3)
    observe = ident.observe
    corrupt = {"done": False}

    def first_window_corrupted(t_s, theta, tau, tremor_rad):
        if ident.attempts[0] == 1 and ident._k[0] == ident.n - 1 and not corrupt["done"]:  # the last tick
            corrupt["done"] = True
            ident._theta[:, 1:3] *= 3.0  # two probes: more than leaving one out can mend
        return observe(t_s, theta, tau, tremor_rad)

    ident.observe = first_window_corrupted
    _, applied = _wrist_run(params, can, tremor)
    windows = (t >= 0.1) & (t < 2.1)
    probe_only = np.array([ident.options.probe_force_n * 4])
    assert np.all(np.abs(applied[windows]) <= probe_only + 1e-9)  # both windows: the probe, no cancellation
    assert np.max(np.abs(applied[t >= 2.1])) > probe_only  # then the cancellation
    assert ident.attempts[0] == 2 and bool(ident.accepted[0])
    assert can.wrist[0] == pytest.approx([WRIST.inertia_kg_m2, WRIST.damping_nm_s_rad, WRIST.stiffness_nm_rad],
                                         rel=0.10)


def test_above_the_resonance_the_fit_takes_k_from_the_prior(params, monkeypatch):
    """With only probes above the wrist's resonance usable (the lowest, at 3.5 Hz, marked spoiled), k is
    the prior's (there it is the small difference of I ω² and Re Z) and I and c are fitted: within 10 %
    with a prior k 30 % off."""
    real = wrist_identification.clear_of_tremor

    def lowest_spoiled(*args):
        use = real(*args)
        use[:, 0] = False
        return use

    monkeypatch.setattr(wrist_identification, "clear_of_tremor", lowest_spoiled)
    _, tremor, _ = _signals(duration_s=2.5)
    i, c, k = WRIST.inertia_kg_m2, WRIST.damping_nm_s_rad, WRIST.stiffness_nm_rad
    can = _observer(params, WristModel(i * 1.5, c * 0.6, k * 1.3), TorqueOptions(identify=True, gain=0.0))
    _wrist_run(params, can, tremor, seed=3)
    ident = can.identifier
    assert bool(ident.accepted[0]) and ident.frequency_hz[0, 1] > 1.5 * math.sqrt(k / i) / (2 * math.pi)
    assert can.wrist[0, 2] == k * 1.3
    assert can.wrist[0, :2] == pytest.approx([i, c], rel=0.10)


def _band_amplitude(t, x, f_hz):
    """Amplitude of x's component at f_hz over t > 2 s (a Hann-windowed single-bin DFT of x less its mean)."""
    w = t > 2.0
    hann = np.hanning(w.sum())
    y = (x[w] - np.mean(x[w])) * hann
    return 2 * abs(np.sum(y * np.exp(-2j * np.pi * f_hz * t[w]))) / np.sum(hann)


def _left_db(params, tremor, options):
    """Closed on the synthetic wrist: 20·log10 of the tremor torque left (tremor + orthosis torque) over
    the tremor, both band-passed 3–12 Hz, over t > 2 s."""
    can = _observer(params, options=options)
    _, force = _wrist_run(params, can, tremor)
    sos = sps.butter(4, (3.0, 12.0), btype="band", fs=1.0 / DT, output="sos")
    w = np.arange(len(tremor)) * DT > 2.0
    left, before = (sps.sosfiltfilt(sos, x)[w] for x in (tremor + ARM_M * force, tremor))
    return 20 * math.log10(np.std(left) / np.std(before))


def test_cancellation_closed_on_the_synthetic_wrist_and_the_command_high_pass(params):
    """Closed on the synthetic wrist (the canceller's force applied), the tremor's 7 Hz component of the
    force cancels the tremor torque; a slow 0.5 Hz torque (a voluntary movement's) leaks into the command,
    and `command_highpass_hz` keeps it out while the cancellation at 7 Hz stays."""
    t, tremor, _ = _signals(duration_s=10.0)
    slow = 0.3 * np.sin(2 * np.pi * 0.5 * t)
    out = {}
    for corner in (0.0, 2.0):
        can = _observer(params, options=TorqueOptions(identify=False, command_highpass_hz=corner))
        _, force = _wrist_run(params, can, tremor + slow)
        out[corner] = (_band_amplitude(t, ARM_M * force, 7.0), _band_amplitude(t, force, 0.5))
    for corner, (torque_7hz, _) in out.items():
        assert torque_7hz == pytest.approx(0.2, rel=0.05), corner  # the orthosis's torque at 7 Hz ≈ the tremor's
    assert out[2.0][1] < 0.3 * out[0.0][1]  # the slow component of the command, with and without the high-pass


def test_the_cancellation_is_compensated_at_the_tremors_instantaneous_frequency(params):
    """f̂ held at 7 Hz while the tremor's frequency sweeps ±0.6 Hz around it (0.25 Hz): the command's
    filters are compensated at each phasor's own rotation, so the filters' phase slope (here with a 2 Hz
    command high-pass, ≈ 4°/Hz) leaves no residual of the offset (measured −37 / −36 dB; at r f̂
    instead: −31 / −27 dB)."""
    t = np.arange(int(6.0 / DT)) * DT
    phase = 2 * np.pi * (7.0 * t - 0.6 / (2 * np.pi * 0.25) * np.cos(2 * np.pi * 0.25 * t))
    tremor = 0.2 * np.sin(phase)
    for corner in (0.0, 2.0):
        assert _left_db(params, tremor, TorqueOptions(identify=False, command_highpass_hz=corner)) < -33.0, corner


def test_the_cancellation_is_compensated_for_the_tremors_growth(params):
    """f̂ held at 7 Hz while the tremor's amplitude swings ±50 % at 0.5 Hz: the command's filters are
    evaluated at each phasor's local complex frequency, so their delay of the envelope is compensated as
    well as their phase (measured −41.2 dB without and −37.6 dB with a 2 Hz command high-pass; with the
    phasor's rotation alone: −36.9 / −32.6 dB)."""
    t = np.arange(int(6.0 / DT)) * DT
    tremor = 0.2 * (1 + 0.5 * np.sin(2 * np.pi * 0.5 * t)) * np.sin(2 * np.pi * 7.0 * t)
    for corner in (0.0, 2.0):
        assert _left_db(params, tremor, TorqueOptions(identify=False, command_highpass_hz=corner)) < -35.0, corner


def test_the_slow_torques_walk_follows_the_tremors_size(params):
    """A tremor ten times smaller (0.02 N·m, amplitude-modulated as above): with the slow torque's walk
    in proportion to the tremor's amplitude the cancellation leaves less than with the walk of a severe
    tremor (`bias_reference_nm` tiny: the fixed 0.5 N·m/√s), which at 7 Hz is comparable to the tremor
    and takes part of it from the phasors (measured −16.1 against −13.8 dB; the sensor's noise sets the
    rest); at 0.2 N·m the two differ by less than 1 dB (−42.0 / −41.6 dB)."""
    t = np.arange(int(6.0 / DT)) * DT
    left_db = {}
    for amplitude_nm in (0.2, 0.02):
        tremor = amplitude_nm * (1 + 0.5 * np.sin(2 * np.pi * 0.5 * t)) * np.sin(2 * np.pi * 7.0 * t)
        for reference_nm in (0.3, 1e-3):
            left_db[amplitude_nm, reference_nm] = _left_db(
                params, tremor, TorqueOptions(identify=False, bias_reference_nm=reference_nm))
    assert left_db[0.02, 0.3] < left_db[0.02, 1e-3] - 1.5
    assert abs(left_db[0.2, 0.3] - left_db[0.2, 1e-3]) < 1.0 and left_db[0.2, 0.3] < -38.0


def test_a_slow_torque_keeps_the_slow_walk_without_a_tremor(params):
    """No tremor, a movement's slow torque (0.3 N·m at 0.5 Hz): its size, not the absent tremor's, sets
    the slow torque's walk, so it stays out of the phasors and the command (0.5 Hz component measured
    0.021 N, 0.007 N with the fixed walk; scaled by the tremor alone: 0.34 N)."""
    t = np.arange(int(10.0 / DT)) * DT
    slow = {}
    for reference_nm in (0.3, 1e-3):
        can = _observer(params, options=TorqueOptions(identify=False, bias_reference_nm=reference_nm))
        _, force = _wrist_run(params, can, 0.3 * np.sin(2 * np.pi * 0.5 * t))
        slow[reference_nm] = _band_amplitude(t, force, 0.5)
    assert slow[0.3] < 0.05 and slow[1e-3] < 0.05


def test_hann_leakage_bounds_the_windowed_dft_of_an_offset_tone():
    """The sidelobe envelope is an upper bound of a Hann-windowed single-bin DFT's response to a tone
    Δ bins away (1.5 … 8 bins) and meets it at the sidelobe peaks (within 10 %)."""
    n = 2400
    k = np.arange(n)
    w = 0.5 - 0.5 * np.cos(2 * np.pi * (k + 0.5) / n)
    offsets = np.linspace(1.5, 8.0, 131)
    measured = np.array([abs(np.sum(w * np.cos(2 * np.pi * (10 + d) * k / n) * np.exp(-2j * np.pi * 10 * k / n)))
                         for d in offsets]) / (n / 4)
    bound = hann_leakage(offsets)
    assert np.all(measured <= bound * 1.02)
    peaks = np.isin(np.round(offsets, 2), [2.5, 3.5, 4.5, 5.5])
    assert np.all(measured[peaks] >= 0.9 * bound[peaks])


def test_a_probe_is_clear_of_the_tremor_by_the_leakage_of_its_harmonics():
    """6 Hz tremor, 1.2 s window (0.83 Hz bins): a probe 2.1 bins from a fundamental 3× its motion is not
    clear, one 3.6 bins away is; a weak 2nd harmonic 1.6 bins from a probe leaves it clear."""
    f = np.array([[7.75, 9.0, 10.7]])
    probe = np.array([[0.01, 0.01, 0.01]])
    clear = clear_of_tremor(f, probe, np.array([6.0]), np.array([[0.03, 0.0005]]), 1.2, 0.1)
    assert clear.tolist() == [[False, True, True]]
    clear = clear_of_tremor(f, probe, np.array([6.0]), np.array([[0.03, 0.01]]), 1.2, 0.1)
    assert clear.tolist() == [[False, True, False]]  # a strong 2nd harmonic 1.6 bins from 10.7 Hz


def test_the_learnt_actuator_response_stays_within_its_bounds(params):
    """An actuator that delivers the command inverted (180° at every frequency, as a saturating or failed
    one may look): the learnt α_r stays within |α| 0.7 … 1.5 and |arg α| ≤ 45°, so the cancellation never
    learns to push with the tremor."""
    t, tremor, _ = _signals(duration_s=3.0)
    can = _observer(params, options=TorqueOptions(identify=False, learning_rate=2e-2))
    _wrist_run(params, can, tremor, actuator=lambda command: -command)
    alpha = can.actuator_response[0]
    assert np.all((np.abs(alpha) >= 0.7 - 1e-9) & (np.abs(alpha) <= 1.5 + 1e-9))
    assert np.all(np.abs(np.degrees(np.angle(alpha))) <= 45.0 + 1e-6)
    assert np.any(np.abs(np.degrees(np.angle(alpha))) > 40.0)  # it was pushed to the bound
