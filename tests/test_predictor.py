"""The backstepping controller's delay predictor (control/predictor.py): its pressure prediction against a
scipy integration of the same equations, the closed loop with a transport delay (bench and tremor), the
undelayed loop untouched, batches, and bad option values."""

from __future__ import annotations

import numpy as np
import pytest

from orthosim.actuator import PneumaticParams
from orthosim.actuator import kernels as _k
from orthosim.actuator import model
from orthosim.actuator.model import kernel_constants
from orthosim.control import make_controller
from orthosim.control.predictor import flow_slope_bound, predicted_pressure
from orthosim.sims.engine.api import run_scenario, simulation_traces
from orthosim.sims.engine.batch import simulate_batch
from orthosim.sims.engine.loop import simulate
from orthosim.sims.input.scenario import ScenarioError, load_scenario

P = PneumaticParams()
DT = 5e-4
SHORT_TREMOR = ["duration_s=2.0", "metrics.lock_on_s=0.2", "metrics.transient_s=0.5"]


HALF = P.cylinder.stroke / 2


@pytest.mark.parametrize("chamber, p0, z0, pending, x0, xd", [
    (0, 2.5e5, 0.05, [0.6, -0.2], 0.004, 0.05),      # filling then exhausting, piston moving out
    (1, 5.5e5, -0.3, [1.0, 1.0, 0.3], 0.004, -0.08),  # towards the supply, the valve fully open
    (0, 3.0e5, -0.5, [-1.0, -1.0], 0.004, 0.0),      # exhausting to atmosphere
    (0, 5.0e5, 0.8, [1.0, 1.0], -HALF, 0.0),         # stiff: the dead volume alone, filling to the supply
    (1, 1.6e5, -1.0, [-1.0], HALF, 0.0),             # stiff: the dead volume alone, exhausting
])
def test_the_predicted_pressure_is_the_models_ode_integrated_exactly(chamber, p0, z0, pending, x0, xd):
    """The RK4 prediction against scipy's Radau (rtol 1e-10) on eq. 1, 3, 12–15 from the vectorised model
    (orthosim.actuator.model), the spool on its exact eq. 12 path, the piston on a constant acceleration
    (held at the end-stop in the stiff cases, where the sub-steps must multiply for RK4 to stay stable)."""
    from scipy.integrate import solve_ivp

    tau, xdd = P.valve.valve_tau, 3.0 if abs(x0) < HALF else 0.0
    decay = np.exp(-DT / tau)
    got = predicted_pressure(_k.constants_array(kernel_constants(P)), chamber, p0, z0, np.array(pending), decay,
                             tau, DT, x0, xd, xdd, flow_slope_bound(P), 0.0)
    p, z = p0, z0
    for j, u in enumerate(pending):
        def rhs(t, y, u=u, z=z, t_j=j * DT):
            s = t - t_j
            zt = u + (z - u) * np.exp(-s / tau)  # eq. 12
            x, v = x0 + xd * t + 0.5 * xdd * t * t, xd + xdd * t
            vol = model.chamber_volumes(P, x)[chamber]
            vol_rate = model.chamber_volume_rates(P, x, v)[chamber]
            mdot = model.valve_mass_flow(P, y[0], zt)[0]
            return [float(model.pressure_rate(P, y[0], vol, vol_rate, mdot))]

        p = solve_ivp(rhs, (j * DT, (j + 1) * DT), [p], method="Radau", rtol=1e-10, atol=1e-6).y[0, -1]
        z = u + (z - u) * decay
    # RK4 at dt/2 across the spool's dead zone and port switch: a few Pa (the sensor noise σ is 300 Pa)
    assert abs(got - p) < 10.0
    assert abs(p - p0) > 3e3


def _bench(*overrides):
    return run_scenario("paper-fig4", overrides=["world=ideal", "duration_s=1.0", *overrides], rrd=False).metrics


def test_the_predictor_restores_the_bench_tracking_with_a_delay():
    """paper-fig4 at 20 Hz: two ticks of delay wreck the uncompensated loop; with the predictor the force
    error is back near the undelayed loop's."""
    ideal = _bench("reference.force.frequency_hz=20")["force_rms_error_pct"]
    off = _bench("reference.force.frequency_hz=20", "controller.delay_ticks=2",
                 "controller.predict_ticks=0")["force_rms_error_pct"]
    on = _bench("reference.force.frequency_hz=20", "controller.delay_ticks=2")["force_rms_error_pct"]
    assert off > 10.0 * ideal
    assert on < 1.3 * ideal


def test_the_predictor_restores_the_tremor_loops_force_tracking_with_a_delay():
    delayed = ["controller.delay_ticks=1", *SHORT_TREMOR]
    off = run_scenario("tremor-voluntary", overrides=delayed + ["controller.predict_ticks=0"], rrd=False,
                       baseline="none").metrics["force_tracking_error_pct"]
    on = run_scenario("tremor-voluntary", overrides=delayed, rrd=False,
                      baseline="none").metrics["force_tracking_error_pct"]
    assert on < 0.35 * off


def test_a_reachable_request_is_not_flagged_clipped_with_the_predictor():
    """The tremor-band damper asks for the softest spring its force allows; with a tick of delay the
    predictor extrapolates that request a tick ahead, a hair outside the reachable box, and tracks the
    projection. `clipped` reports the request itself: none, as without the delay."""
    damper = ["world=ideal", "orthosis.strategy=stiffness", *SHORT_TREMOR]
    for delay in (0, 1):
        m = run_scenario("tremor-severe", overrides=damper + [f"controller.delay_ticks={delay}"], rrd=False,
                         baseline="none").metrics
        assert m["clipped_fraction"] == 0.0, delay


def test_the_predictor_follows_the_delay_and_does_nothing_without_one():
    """`predict_ticks` defaults to `controller.delay_ticks`; with no delay the run is the one with the
    predictor off (and that path is the golden sequences' of tests/test_fast_path.py)."""
    assert load_scenario("paper-fig4").controller.make_options["predict_ticks"] == 1  # the realistic world's tick
    assert load_scenario("paper-fig4", ["world=ideal"]).controller.make_options["predict_ticks"] == 0
    assert load_scenario("paper-fig4", ["controller.delay_ticks=3"]).controller.make_options["predict_ticks"] == 3
    assert load_scenario("paper-fig4", ["controller.delay_ticks=3", "controller.predict_ticks=1"]
                         ).controller.make_options["predict_ticks"] == 1
    assert "predict_ticks" not in load_scenario("paper-fig4", ["controller.type=smc"]).controller.make_options
    plain = simulation_traces(simulate(load_scenario("paper-fig4", ["world=ideal", "duration_s=0.6"])))
    off = simulation_traces(simulate(load_scenario("paper-fig4", ["world=ideal", "duration_s=0.6",
                                                                  "controller.predict_ticks=0"])))
    for name in plain.names:
        assert np.array_equal(plain[name], off[name], equal_nan=True), name


def test_batch_members_with_the_predictor_equal_their_single_runs():
    short = ['world="realistic"', *SHORT_TREMOR[1:], "duration_s=0.8"]
    members = [load_scenario("tremor-severe", short), load_scenario("tremor-severe", short + ["seed=5"])]
    assert members[0].controller.make_options["predict_ticks"] == 1
    singles = []
    for m, sim in zip(members, simulate_batch(members)):
        single, batched = simulation_traces(simulate(m)), simulation_traces(sim)
        singles.append(single)
        for name in single.names:
            assert np.array_equal(single[name], batched[name], equal_nan=True), name
    off = simulation_traces(simulate(load_scenario("tremor-severe", short + ["controller.predict_ticks=0"])))
    assert not np.array_equal(off["valve_a_command"], singles[0]["valve_a_command"])  # the predictor acted


@pytest.mark.parametrize("value", ["-1", "101", "1.5", "true"])
def test_a_bad_predict_ticks_names_the_field(value):
    with pytest.raises(ScenarioError) as info:
        load_scenario("paper-fig4", [f"controller.predict_ticks={value}"])
    assert "controller.predict_ticks" in str(info.value)
    with pytest.raises(ValueError, match="predict_ticks"):
        make_controller("backstepping", P, DT, predict_ticks=-1)
