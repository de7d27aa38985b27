"""Suppression strategies (control/suppression.py): what each asks of the cylinder, clipping to what the
chambers can reach, scheduling, and option validation. Pure numpy, no simulation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from orthosim.actuator import PneumaticParams, force, stiffness
from orthosim.control.desired import desired_pressures
from orthosim.control.suppression import CancelGains, StiffnessProfile, Suppressor, reachable_stiffness
from orthosim.control.types import Measurement

DT = 5e-4
PARAMS = PneumaticParams()


def meas(x, v=0.0):
    x = np.atleast_1d(np.asarray(x, dtype=float))
    return Measurement(0.0, np.full((len(x), 2), 2e5), x, np.broadcast_to(np.asarray(v, float), x.shape).copy(),
                       np.zeros_like(x))


def drive(sup, xs, vs=None, tremor=None, arm=0.03):
    out = []
    for k, x in enumerate(xs):
        v = 0.0 if vs is None else vs[k]
        tr = 0.0 if tremor is None else tremor[k]
        out.append(sup.step(meas(x, v), np.array([tr]), np.array([abs(tr)]), np.array([arm])))
    return out


def test_reachable_stiffness_matches_the_pressure_box():
    for f in (-15.0, 0.0, 12.0):
        for x in (-0.015, 0.0, 0.01):
            k_lo, k_hi = reachable_stiffness(PARAMS, f, x)
            assert 0 < k_lo < k_hi
            for k in (k_lo * (1 + 1e-9), k_hi * (1 - 1e-9), 0.5 * (k_lo + k_hi)):  # inside, off rounding
                d = desired_pressures(PARAMS, f, float(k), x)
                p = np.asarray(d.pressure_pa)
                assert not bool(np.asarray(d.clipped))  # reachable: eq. 17 needs no projection
                assert force(PARAMS, p[0], p[1]) == pytest.approx(f, abs=1e-6)
                assert stiffness(PARAMS, p[0], p[1], x) == pytest.approx(k, rel=1e-6)
            below = desired_pressures(PARAMS, f, 0.9 * float(k_lo), x)
            assert bool(np.asarray(below.clipped))


def test_the_softest_spring_hands_the_floor_over_between_the_chambers_smoothly():
    """The softest spring at each force, through eq. 17: without a hand-over width the lower chamber sits
    on its floor and the floor changes chamber at the force reversal (a corner); with width w both
    chambers stay above their floors with (Aa·ΔPa)(Ab·ΔPb) = w²/4, the hyperbola, and the pressures' slope
    in the force is continuous."""
    margin, width, x = 20e3, 4.0, 0.003
    p_min = PARAMS.supply.atm_pressure + margin
    aa, ab = PARAMS.cylinder.area_a_m2, PARAMS.cylinder.area_b_m2
    f = np.linspace(-8.0, 8.0, 3201)
    slopes = {}
    for w in (0.0, width):
        k_lo, k_hi = reachable_stiffness(PARAMS, f, x, margin, w)
        assert np.all(k_lo < k_hi)
        d = desired_pressures(PARAMS, f, k_lo * (1 + 1e-9), x)
        p = np.asarray(d.pressure_pa)
        assert not np.any(d.clipped)
        assert force(PARAMS, p[:, 0], p[:, 1]) == pytest.approx(f, abs=1e-6)
        over_a, over_b = aa * (p[:, 0] - p_min), ab * (p[:, 1] - p_min)  # chamber force above the floor, N
        assert np.all(over_a > -1e-6) and np.all(over_b > -1e-6)
        if w == 0.0:
            assert np.max(np.minimum(over_a, over_b)) < 1e-6  # one chamber on its floor throughout
        else:
            assert over_a * over_b == pytest.approx(w * w / 4, rel=1e-5)
            assert np.min(np.maximum(over_a, over_b)) == pytest.approx(w / 2, rel=1e-3)  # at the reversal
        slopes[w] = np.diff(p[:, 0]) / np.diff(f)
    # the corner: chamber a's slope jumps from 0 to 1/Aa within one force step; the hyperbola turns over ≈ w
    def turn(slope):
        return np.max(np.abs(slope[2:] - slope[:-2]))  # across the step on each side

    assert turn(slopes[0.0]) == pytest.approx(1 / aa, rel=1e-6)
    assert turn(slopes[width]) < 0.01 / aa


def test_cancel_is_a_damper_on_the_estimated_tremor():
    c = 400.0
    sup = Suppressor("cancel", PARAMS, DT, cancel=CancelGains(damping_n_s_per_m=c, max_force_n=50.0))
    t = np.arange(0, 0.5, DT)
    w = 2 * math.pi * 6
    tremor = 1e-3 * np.sin(w * t)  # 1 mm at the piston
    refs = drive(sup, np.zeros_like(t), tremor=tremor)
    fd = np.array([r.force_n[0] for r in refs])
    expected = -c * 1e-3 * w * np.cos(w * (t - 2 * DT))  # 4-tick difference: centred 2 ticks back
    assert np.max(np.abs(fd[10:] - expected[10:])) < 0.01 * c * 1e-3 * w
    kd = np.array([r.stiffness_n_m[0] for r in refs])
    lo, hi = reachable_stiffness(PARAMS, fd, 0.0)
    assert np.all((kd >= lo) & (kd <= hi))
    # clipped to max_force_n
    sup = Suppressor("cancel", PARAMS, DT, cancel=CancelGains(damping_n_s_per_m=1e4, max_force_n=5.0))
    fd = np.array([r.force_n[0] for r in drive(sup, np.zeros_like(t), tremor=tremor)])
    assert np.max(np.abs(fd)) == pytest.approx(5.0) and sup.clipped[0]


def test_stiffness_resists_tremor_band_motion_not_slow_voluntary_motion():
    """Same 10 mm amplitude: at 0.3 Hz (voluntary) the spring-damper asks far less than at 6 Hz."""
    prof = StiffnessProfile(stiffness_n_per_mm=0.5, damping_n_s_per_m=300.0, max_force_n=100.0)
    t = np.arange(0, 4, DT)
    peaks = {}
    for f in (0.3, 6.0):
        sup = Suppressor("stiffness", PARAMS, DT, profile=prof)
        w = 2 * math.pi * f
        refs = drive(sup, 0.01 * np.sin(w * t), 0.01 * w * np.cos(w * t))
        fd = np.array([r.force_n[0] for r in refs])
        peaks[f] = np.max(np.abs(fd[t > 2]))
        kd = np.array([r.stiffness_n_m[0] for r in refs])
        assert np.all(kd > 0)
    assert peaks[6.0] > 10 * peaks[0.3]
    # spring sign: displaced up (flexion, xp > 0) at tremor frequencies → pushed back (negative force)
    sup = Suppressor("stiffness", PARAMS, DT, profile=StiffnessProfile(stiffness_n_per_mm=1.0,
                                                                        damping_n_s_per_m=0.0))
    x = np.where(np.arange(400) > 200, 1e-3, 0.0)
    fd = np.array([r.force_n[0] for r in drive(sup, x)])
    assert fd[205] < -0.5


def test_schedule_turns_the_damper_down_with_voluntary_speed():
    prof = StiffnessProfile(kind="scheduled", damping_n_s_per_m=500.0, voluntary_speed_deg_s=20.0)
    t = np.arange(0, 3, DT)
    tremor_v = 0.005 * np.cos(2 * math.pi * 6 * t)
    out = {}
    for speed_deg_s in (0.0, 100.0):
        v = math.radians(speed_deg_s) * 0.03  # at the piston, 3 cm moment arm
        sup = Suppressor("stiffness", PARAMS, DT, profile=prof)
        x = v * t + 0.005 / (2 * math.pi * 6) * np.sin(2 * math.pi * 6 * t)
        refs = drive(sup, x, v + tremor_v)
        out[speed_deg_s] = np.std([r.force_n[0] for r in refs][4000:])
    assert out[100.0] < 0.1 * out[0.0]


def test_stiffness_request_is_clipped_to_what_the_chambers_reach():
    prof = StiffnessProfile(stiffness_n_per_mm=50.0, damping_n_s_per_m=0.0, max_force_n=100.0)
    sup = Suppressor("stiffness", PARAMS, DT, profile=prof)
    x = 0.002 * np.sin(2 * math.pi * 6 * np.arange(0, 0.5, DT))
    refs = drive(sup, x)
    for r, xi in zip(refs, x):
        lo, hi = reachable_stiffness(PARAMS, r.force_n, xi)
        assert lo[0] <= r.stiffness_n_m[0] <= hi[0]
    assert max(r.stiffness_n_m[0] for r in refs) < 50e3  # 50 N/mm is beyond any reachable stiffness
    assert sup.clipped[0]


@pytest.mark.parametrize("strategy", ["cancel", "stiffness", "cancel+stiffness"])
def test_per_member_gains_give_each_member_its_single_run(strategy):
    """A batch with one profile and one set of gains per member (constant and scheduled, with and without
    the speed schedule, different cutoffs) computes, member by member, the bits of single runs."""
    profiles = [StiffnessProfile(),
                StiffnessProfile(kind="scheduled", stiffness_n_per_mm=0.5, per_tremor_deg_n_per_mm=0.4,
                                 voluntary_speed_deg_s=30.0),
                StiffnessProfile(kind="scheduled", min_stiffness_n_per_mm=0.2, max_stiffness_n_per_mm=0.6,
                                 per_tremor_deg_n_per_mm=2.0, lowpass_hz=2.2, velocity_lowpass_hz=30.0),
                StiffnessProfile(stiffness_n_per_mm=5.0, damping_n_s_per_m=100.0, max_force_n=40.0)]
    cancels = [CancelGains(), CancelGains(stiffness_gain_n_per_mm=2.0, damping_n_s_per_m=900.0, max_force_n=10.0),
               CancelGains(stiffness_n_per_mm=3.0), CancelGains(max_force_n=2.0)]
    n, b = 600, len(profiles)
    t = np.arange(n) * DT
    rng = np.random.default_rng(1)
    x = 0.01 * np.sin(2 * math.pi * 0.4 * t)[:, None] * np.arange(1, b + 1) / b \
        + 0.002 * np.sin(2 * math.pi * 6 * t)[:, None] + 1e-5 * rng.standard_normal((n, b))
    v = np.gradient(x, DT, axis=0)
    tremor = 0.002 * np.sin(2 * math.pi * 6 * t - 0.3)[:, None] * np.ones(b)
    arm = 0.03 + 0.001 * np.arange(b)

    def run(sup, cols):
        rows = []
        for k in range(n):
            m = Measurement(0.0, np.full((len(cols), 2), 2e5), x[k, cols], v[k, cols], np.zeros(len(cols)))
            r = sup.step(m, tremor[k, cols], np.abs(tremor[k, cols]) + 1e-3, arm[cols])
            rows.append([r.force_n, r.force_rate_n_s, r.stiffness_n_m, r.stiffness_rate_n_m_s, sup.clipped])
        return np.array(rows, dtype=float)

    batch = run(Suppressor(strategy, PARAMS, DT, b, profile=profiles, cancel=cancels), np.arange(b))
    for i in range(b):
        single = run(Suppressor(strategy, PARAMS, DT, profile=profiles[i], cancel=cancels[i]), np.array([i]))
        np.testing.assert_array_equal(batch[:, :, i], single[:, :, 0])
    assert np.ptp(batch[:, 0], axis=0).min() > 0  # every member asked for a force


@pytest.mark.parametrize("kwargs, named", [
    ({"kind": "ramp"}, "kind"),
    ({"damping_n_s_per_m": -1.0}, "damping_n_s_per_m"),
    ({"min_stiffness_n_per_mm": 3.0, "max_stiffness_n_per_mm": 1.0}, "min_stiffness_n_per_mm"),
    ({"voluntary_speed_deg_s": 10.0}, "voluntary_speed_deg_s"),  # only with kind = scheduled
    ({"lowpass_hz": 0.0}, "lowpass_hz"),
])
def test_profile_validation_names_the_field(kwargs, named):
    with pytest.raises(ValueError, match=named):
        StiffnessProfile(**kwargs)


def test_unknown_strategy_is_rejected():
    with pytest.raises(ValueError, match="strategy"):
        Suppressor("brace", PARAMS, DT)


@pytest.mark.parametrize("width", [-1.0, math.inf, math.nan])
def test_a_bad_hand_over_width_is_rejected(width):
    with pytest.raises(ValueError, match="handover_n"):
        Suppressor("torque", PARAMS, DT, handover_n=width)
