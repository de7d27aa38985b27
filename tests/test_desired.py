"""Desired pressures (eq. 17): they reproduce Fd and Kd through eq. 5 and 10; derivatives; projection."""

import numpy as np
import pytest

from orthosim.actuator import PneumaticParams, force, stiffness
from orthosim.control.desired import desired_pressures, force_stiffness

P = PneumaticParams()
PATM, PS = P.supply.atm_pressure, P.supply.supply_pressure


def test_reproduces_force_and_stiffness_through_eq5_and_eq10():
    rng = np.random.default_rng(3)
    fd = rng.uniform(-10, 15, 200)
    kd = rng.uniform(800, 1700, 200)
    xp = rng.uniform(-0.02, 0.02, 200)
    d = desired_pressures(P, fd, kd, xp)
    ok = ~d.clipped
    assert ok.mean() > 0.8  # most of this range is reachable
    f, k = force_stiffness(P, d.pressure_pa, xp)
    np.testing.assert_allclose(f[ok], fd[ok], rtol=0, atol=1e-9)
    np.testing.assert_allclose(k[ok], kd[ok], rtol=1e-12)
    # the rest: inside the box, force kept (force priority), pressures not all within it unclipped
    assert (d.pressure_pa >= PATM * (1 - 1e-12)).all() and (d.pressure_pa <= PS * (1 + 1e-12)).all()
    np.testing.assert_allclose(f[~d.force_clipped], fd[~d.force_clipped], rtol=0, atol=1e-9)


def test_paper_fig4_mean_point_by_hand():
    # Fd = 0, Kd = 1.1 N/mm at mid-stroke: qa = qb + Patm·Ar and qa/La + qb/Lb = Kd
    cyl = P.cylinder
    la, lb, s = cyl.length_a_m, cyl.length_b_m, cyl.length_a_m + cyl.length_b_m
    g = PATM * cyl.area_rod_m2
    qb = (la * lb * 1100.0 - lb * g) / s
    d = desired_pressures(P, 0.0, 1100.0, 0.0)
    np.testing.assert_allclose(d.pressure_pa, [(qb + g) / cyl.area_a_m2, qb / cyl.area_b_m2], rtol=1e-12)


def test_derivatives_match_finite_differences():
    t = np.linspace(0.0, 0.2, 2001)
    h = t[1] - t[0]
    w, wk, wx = 2 * np.pi * 5, 2 * np.pi * 1, 2 * np.pi * 3
    args = dict(
        force_n=8 * np.sin(w * t), force_rate_n_s=8 * w * np.cos(w * t),
        force_accel_n_s2=-8 * w * w * np.sin(w * t),
        stiffness_n_m=1100 + 150 * np.sin(wk * t), stiffness_rate_n_m_s=150 * wk * np.cos(wk * t),
        stiffness_accel_n_m_s2=-150 * wk * wk * np.sin(wk * t),
        xp_m=0.01 * np.sin(wx * t), xp_dot_m_s=0.01 * wx * np.cos(wx * t),
        xp_ddot_m_s2=-0.01 * wx * wx * np.sin(wx * t))
    d = desired_pressures(P, args.pop("force_n"), args.pop("stiffness_n_m"), args.pop("xp_m"), **args)
    fd_rate = np.gradient(d.pressure_pa, h, axis=0)
    fd_accel = np.gradient(d.rate_pa_s, h, axis=0)
    sl = slice(5, -5)
    np.testing.assert_allclose(d.rate_pa_s[sl], fd_rate[sl], rtol=0, atol=1e-4 * np.abs(d.rate_pa_s).max())
    np.testing.assert_allclose(d.accel_pa_s2[sl], fd_accel[sl], rtol=0,
                               atol=1e-4 * np.abs(d.accel_pa_s2).max())


def test_projection_keeps_force_and_nearest_stiffness():
    # 20 N with 0.7 N/mm needs Pb < Patm (docs/parameters.md): keep 20 N, Pb = Patm, stiffness as close as possible
    d = desired_pressures(P, 20.0, 700.0, 0.0, force_rate_n_s=5.0, stiffness_rate_n_m_s=3.0)
    assert d.clipped.all() and not d.force_clipped.any()
    pa, pb = d.pressure_pa
    assert pb == pytest.approx(PATM, rel=1e-12)
    cyl = P.cylinder
    assert pa == pytest.approx((20.0 + PATM * cyl.area_rod_m2 + PATM * cyl.area_b_m2) / cyl.area_a_m2, rel=1e-12)
    assert float(force(P, pa, pb)) == pytest.approx(20.0, abs=1e-9)
    assert float(stiffness(P, pa, pb, 0.0)) > 700.0  # the lowest reachable stiffness at 20 N
    # the tracked trajectory: Pb at its bound has zero rate; Pa carries the whole force change
    assert d.rate_pa_s[1] == 0.0 and d.accel_pa_s2[1] == 0.0
    assert d.rate_pa_s[0] == pytest.approx(5.0 / cyl.area_a_m2, rel=1e-12)


def test_projection_on_upper_bound_of_a():
    # large force and large stiffness: Pa would exceed supply → Pa = Ps, Pb from the force
    d = desired_pressures(P, 25.0, 3000.0, 0.0, force_rate_n_s=2.0)
    assert d.clipped.all() and not d.force_clipped.any()
    assert d.pressure_pa[0] == pytest.approx(PS, rel=1e-12)
    assert float(force(P, *d.pressure_pa)) == pytest.approx(25.0, abs=1e-9)
    assert d.rate_pa_s[0] == 0.0
    assert d.rate_pa_s[1] == pytest.approx(-2.0 / P.cylinder.area_b_m2, rel=1e-12)


def test_unreachable_force_goes_to_the_corner():
    d = desired_pressures(P, 60.0, 1100.0, 0.0, force_rate_n_s=1.0)
    assert d.force_clipped.all() and d.clipped.all()
    np.testing.assert_allclose(d.pressure_pa, [PS, PATM], rtol=1e-12)
    assert not d.rate_pa_s.any() and not d.accel_pa_s2.any()
    d = desired_pressures(P, -60.0, 1100.0, 0.0)
    np.testing.assert_allclose(d.pressure_pa, [PATM, PS], rtol=1e-12)


def test_margin_shrinks_the_box():
    d = desired_pressures(P, 20.0, 700.0, 0.0, margin_pa=5e3)
    assert d.pressure_pa[1] == pytest.approx(PATM + 5e3, rel=1e-12)
    with pytest.raises(ValueError, match="margin"):
        desired_pressures(P, 0.0, 1100.0, 0.0, margin_pa=-1.0)
