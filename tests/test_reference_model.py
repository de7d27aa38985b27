"""The Python reference of eq. 1–15 against independent computations: the paper's formulas written out
literally, finite differences, and closed-form limits."""

import math

import numpy as np
import pytest

from orthosim import actuator as pn
from orthosim.actuator.params import REGULARISATION_RATIO

P = pn.PneumaticParams()
PS, PATM = P.supply.supply_pressure, P.supply.atm_pressure


def literal_eq14(pu, pd, params=P):
    """Eq. 14 exactly as printed, with Richer & Hurmuzlu's C1 and C2 (no regularisation)."""
    g, cf, t = params.gas.gamma, params.valve.discharge_coeff, params.gas.temperature
    r = pd / pu
    if r <= params.valve.critical_ratio:
        return params.gas.c1 * cf * pu / math.sqrt(t)
    return params.gas.c2 * cf * pu / math.sqrt(t) * r ** (1 / g) * math.sqrt(1 - r ** ((g - 1) / g))


@pytest.mark.parametrize("ratio", [0.0, 0.1, 0.3, 0.5, 0.6, 0.8, 0.9, 0.95, 0.985])
def test_flow_function_is_eq14_outside_the_band(ratio):
    got = float(pn.flow_function(P, PS, ratio * PS))
    # The sonic branch uses C2·ψ(Pcr), which equals C1 to 1.7e-7 at Pcr = 0.528.
    assert got == pytest.approx(literal_eq14(PS, ratio * PS), rel=2e-7)


def test_sonic_constant_is_c1_at_the_isentropic_critical_ratio():
    g = P.gas.gamma
    exact = (2 / (g + 1)) ** (g / (g - 1))
    params = P.with_values(critical_ratio=exact)
    sonic = float(pn.flow_function(params, PS, 0.1 * PS))
    assert sonic == pytest.approx(P.gas.c1 * P.valve.discharge_coeff * PS / math.sqrt(P.gas.temperature),
                                  rel=1e-13)


@pytest.mark.parametrize("pcr", [0.2, 0.528, 0.7])
def test_sonic_and_subsonic_branches_meet_continuously(pcr):
    params = P.with_values(critical_ratio=pcr)
    eps = 1e-9
    below = float(pn.flow_function(params, PS, (pcr - eps) * PS))
    above = float(pn.flow_function(params, PS, (pcr + eps) * PS))
    assert above == pytest.approx(below, rel=1e-7)


def test_band_edge_is_continuous_in_value_and_slope():
    r_e = REGULARISATION_RATIO
    eps = 1e-8
    mu_in = float(pn.flow_function(P, PS, (r_e + eps) * PS))
    mu_out = float(pn.flow_function(P, PS, (r_e - eps) * PS))
    assert mu_in == pytest.approx(mu_out, rel=1e-6)
    _, d_in = pn.flow_function_partials(P, PS, (r_e + eps) * PS)
    _, d_out = pn.flow_function_partials(P, PS, (r_e - eps) * PS)
    assert float(d_in) == pytest.approx(float(d_out), rel=1e-5)


def test_flow_vanishes_at_equal_pressures_with_finite_slope():
    assert float(pn.flow_function(P, PS, PS)) == 0.0
    dmu_du, dmu_dd = pn.flow_function_partials(P, PS, PS)
    assert np.isfinite(dmu_du) and np.isfinite(dmu_dd) and float(dmu_dd) < 0 < float(dmu_du)
    # Inside the band the flow follows the pressure drop smoothly (no square-root cusp).
    ratios = np.linspace(REGULARISATION_RATIO, 1.0, 200)
    mu = pn.flow_function(P, PS, ratios * PS)
    assert np.all(np.diff(mu) < 0)


def test_flow_is_monotone_in_downstream_pressure():
    pd = np.linspace(0.0, PS, 5001)
    mu = pn.flow_function(P, PS, pd)
    # flat (sonic) then decreasing; between the paper's Pcr = 0.528 and the isentropic 0.52828 the
    # subsonic branch still rises, by 1.7e-7 relative
    assert np.all(np.diff(mu) <= 2e-7 * mu[0])


def test_flow_partials_match_finite_differences():
    rng = np.random.default_rng(0)
    pu = rng.uniform(1.2e5, 7e5, 300)
    r = rng.uniform(0.0, 1.0, 300)
    r = r[np.abs(r - P.valve.critical_ratio) > 1e-3]
    r = r[np.abs(r - REGULARISATION_RATIO) > 1e-3]
    pu = pu[: r.size]
    pd = r * pu
    h = 1e-3  # Pa
    dmu_du, dmu_dd = pn.flow_function_partials(P, pu, pd)
    fd_u = (pn.flow_function(P, pu + h, pd) - pn.flow_function(P, pu - h, pd)) / (2 * h)
    fd_d = (pn.flow_function(P, pu, pd + h) - pn.flow_function(P, pu, pd - h)) / (2 * h)
    np.testing.assert_allclose(dmu_du, fd_u, rtol=1e-5, atol=1e-12)
    np.testing.assert_allclose(dmu_dd, fd_d, rtol=1e-5, atol=1e-12)


def test_valve_area_shape():
    z = np.linspace(-1.5, 1.5, 3001)
    av = pn.valve_area(P, z)
    np.testing.assert_allclose(av, -av[::-1], atol=0)  # odd
    assert float(pn.valve_area(P, 1.0)) == pytest.approx(2.0e-6, rel=1e-3)
    assert float(pn.valve_area(P, 0.0)) == 0.0
    # dead-zone edge: the tanh gate is half open at |z| = −h/g = 0.09
    a, b, c, d, f, g, h = P.valve.valve_area
    s = -h / g
    assert float(pn.valve_area(P, s)) == pytest.approx(0.5 * (c * s**2 + d * s**3 + f * s**4), rel=1e-12)
    assert float(pn.valve_area(P, 0.03)) < 0.01 * float(pn.valve_area(P, 0.25))
    np.testing.assert_array_equal(pn.valve_area(P, 1.3), pn.valve_area(P, 1.0))  # saturates


def test_valve_area_derivative_matches_finite_differences():
    z = np.concatenate([np.linspace(-0.99, -0.01, 97), np.linspace(0.01, 0.99, 97)])
    h = 1e-7
    fd = (pn.valve_area(P, z + h) - pn.valve_area(P, z - h)) / (2 * h)
    np.testing.assert_allclose(pn.valve_area_derivative(P, z), fd, rtol=1e-6, atol=1e-13)
    assert float(pn.valve_area_derivative(P, 1.2)) == 0.0


def test_volumes_and_stiffness_by_hand():
    cyl = P.cylinder
    va, vb = pn.chamber_volumes(P, 0.01)
    assert float(va) == pytest.approx(cyl.dead_volume_a + cyl.area_a_m2 * (cyl.stroke / 2 + 0.01))
    assert float(vb) == pytest.approx(cyl.dead_volume_b + cyl.area_b_m2 * (cyl.stroke / 2 - 0.01))
    # past the end-stop the volume stays at its end value and does not change further outward
    assert float(pn.chamber_volumes(P, 0.04)[1]) == pytest.approx(cyl.dead_volume_b)
    assert pn.chamber_volume_rates(P, 0.04, 0.1)[0] == 0.0
    assert float(pn.chamber_volume_rates(P, 0.04, -0.1)[0]) == pytest.approx(-0.1 * cyl.area_a_m2)
    # eq. 10 is −∂F/∂xp at fixed air mass for an isothermal gas: P·V = const per chamber
    pa, pb, x, h = 3.1e5, 2.2e5, 0.005, 1e-7

    def f_at(dx):
        va1, vb1 = pn.chamber_volumes(P, x + dx)
        return pn.force(P, pa * va / va1, pb * vb / vb1)

    va, vb = pn.chamber_volumes(P, x)
    k_fd = -(f_at(h) - f_at(-h)) / (2 * h)
    assert float(pn.stiffness(P, pa, pb, x)) == pytest.approx(float(k_fd), rel=1e-7)


def test_force_is_eq5_and_the_sum_of_the_actuator_forces():
    pa, pb = 4.4e5, 1.6e5
    fa, fb = pn.actuator_forces(P, pa - PATM, pb - PATM)
    cyl = P.cylinder
    expected = pa * cyl.area_a_m2 - pb * cyl.area_b_m2 - PATM * cyl.area_rod_m2
    assert float(fa + fb) == pytest.approx(expected, rel=1e-13)
    assert float(pn.force(P, pa, pb)) == pytest.approx(expected, rel=1e-13)


def test_mass_flow_directions():
    z = np.array([0.5, 0.5, -0.5, -0.5, 0.0])
    p = np.array([3e5, 6.5e5, 3e5, 0.5e5, 3e5])
    mdot, supply = pn.valve_mass_flow(P, p, z)
    assert mdot[0] > 0 and supply[0] == mdot[0]  # filling from supply
    assert mdot[1] < 0 and supply[1] == mdot[1]  # above supply: back into the supply
    assert mdot[2] < 0 and supply[2] == 0  # venting to atmosphere
    assert mdot[3] > 0 and supply[3] == 0  # below atmosphere: drawn in from the exhaust
    assert mdot[4] == 0 and supply[4] == 0
    # magnitudes are Av·µ of eq. 13
    assert mdot[0] == pytest.approx(float(pn.valve_area(P, 0.5) * pn.flow_function(P, PS, 3e5)))


def test_pressure_rate_by_hand():
    th = pn.Thermo(1.4, 1.0, 1.2)
    rt = P.gas.gas_constant * P.gas.temperature
    v, vdot, p = 2e-6, 1e-6, 3e5
    assert float(pn.pressure_rate(P, p, v, vdot, 1e-4, th)) == pytest.approx(
        rt / v * 1.4 * 1e-4 - 1.2 * p / v * vdot)
    assert float(pn.pressure_rate(P, p, v, vdot, -1e-4, th)) == pytest.approx(
        -rt / v * 1.0 * 1e-4 - 1.2 * p / v * vdot)


def test_act_dot_layout():
    act = np.array([[2e5, 0.3, 0.0], [1e5, -0.4, 0.0]])
    out = pn.act_dot(P, act, 0.002, 0.05, np.array([2.0, -0.1]))
    assert out.shape == (2, 3)
    assert out[0, 1] == pytest.approx((1.0 - 0.3) / P.valve.valve_tau)  # ctrl clipped to 1
    assert out[1, 1] == pytest.approx((-0.1 + 0.4) / P.valve.valve_tau)
    assert out[1, 2] == 0.0 and out[0, 2] > 0
    batch = pn.act_dot(P, np.stack([act] * 4), np.full(4, 0.002), np.full(4, 0.05),
                       np.tile([2.0, -0.1], (4, 1)))
    np.testing.assert_array_equal(batch, np.stack([out] * 4))


def test_params_round_trip_and_validation():
    q = P.with_values(bore=0.012, valve_area=(0, 0, 6e-6, -4e-6, 3e-7, -40, 3.6))
    assert pn.PneumaticParams.from_config(q.to_config()) == q
    with pytest.raises(ValueError, match="'rod'"):
        P.with_values(rod=0.0093)
    with pytest.raises(ValueError, match="'valve_area'"):
        pn.PneumaticParams.from_config({"valve_area": "1 2 3"})
    with pytest.raises(ValueError, match="'supply_pressure'"):
        P.with_values(supply_pressure=9e4)
    with pytest.raises(ValueError, match="'critical_ratio'"):
        P.with_values(critical_ratio=1.0)
    with pytest.raises(ValueError, match="unknown config key 'boer'"):
        pn.PneumaticParams.from_config({"boer": "0.01"})
