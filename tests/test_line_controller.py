"""The backstepping controller's model of the pneumatic line (control/line.py): the line's volume at its
own exponent against the plugin's lumped chain of segments, the bench's closed loop behind the forearm line
(both worlds, against the line-blind controller), the scenario's line as the controller's nominal line, the
loop without a line untouched, and bad option values."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from rigs import line_model

from orthosim import actuator as pn
from orthosim.control import make_controller
from orthosim.control.line import line_volume_per_gamma, pressure_rate
from orthosim.sims.engine.api import run_scenario, simulation_traces
from orthosim.sims.engine.loop import simulate
from orthosim.sims.input.scenario import ScenarioError, load_scenario

LINE_M = (0.3, 4e-3)  # the forearm line of docs/pneumatic.md
LINE = [f"plant.line_length={LINE_M[0]}", f"plant.line_diameter={LINE_M[1]}"]
SEGMENTS = 24


@pytest.mark.parametrize("alpha_in", [1.4, 1.0])
def test_a_filling_chamber_and_its_line_are_one_volume_at_their_own_exponents(alpha_in):
    """Valve a held open into the forearm line (the plugin's chain of 24 adiabatic segments with inertance
    and friction), piston blocked: over 20 ms after the front has arrived, the chamber's pressure rise per
    supply mass delivered is that of eq. 1 with the chamber's volume V + α_in·V_l/γ, to 1 %. With
    α_in = 1 the line's exponent γ is not the chamber's: an isothermal line (V + V_l) is 22 % off, the
    chamber alone (the line-blind model) 120 %."""
    model, data = line_model(*LINE_M, SEGMENTS, config={"act_integrator": "rosenbrock", "alpha_in": alpha_in},
                             xp_m=0.0, timestep=1e-4, integrator="implicitfast")
    params = pn.PneumaticParams.from_model(model)
    data.act[[0, *range(3, 3 + 2 * SEGMENTS, 2)]] = 1e5  # chamber a and its line at 1 bar gauge, at rest
    data.ctrl[:] = [0.25, 0.0]
    mujoco.mj_step(model, data, nstep=100)  # 10 ms: the spool has settled, the front arrived
    p0_pa, m0_kg = data.act[0] + params.supply.atm_pressure, data.act[2]
    mujoco.mj_step(model, data, nstep=200)
    rise_pa, mass_kg = data.act[0] + params.supply.atm_pressure - p0_pa, data.act[2] - m0_kg
    rt = params.gas.gas_constant * params.gas.temperature
    thermo = (params.thermo.alpha_in, params.thermo.alpha_out, params.thermo.alpha_volume)
    volume = float(pn.chamber_volumes(params, 0.0)[0])
    line_vg = line_volume_per_gamma(*LINE_M, params.gas.gamma)
    # V̇ = 0 and ṁ > 0: Ṗ is linear in ṁ, so the rise over the window is the rate at the mass delivered
    assert rise_pa == pytest.approx(pressure_rate(rt, thermo, p0_pa, volume, 0.0, mass_kg, line_vg), rel=0.01)
    blind = pressure_rate(rt, thermo, p0_pa, volume, 0.0, mass_kg, 0.0)
    assert blind > 2.0 * rise_pa
    if alpha_in == 1.0:
        isothermal = pressure_rate(rt, thermo, p0_pa, volume, 0.0, mass_kg, line_volume_per_gamma(*LINE_M, 1.0))
        assert isothermal < 0.85 * rise_pa


def _bench_error(world, *overrides):
    return run_scenario("paper-fig4", overrides=[f"world={world}", "duration_s=1.5", *LINE, *overrides],
                        rrd=False).metrics["force_rms_error_pct"]


def test_the_line_aware_controller_tracks_the_bench_behind_the_forearm_line():
    """paper-fig4 with the forearm line: at 20 Hz in the realistic world within the bench's bound (3 %)
    where the controller that does not know the line misses by ten times that; at 5 Hz in the ideal world
    (no delay) within 1 %, where a law whose inner loop kept the paper's gain rings the line's second
    acoustic mode (docs/control.md, "The pneumatic line")."""
    fast = "reference.force.frequency_hz=20"
    assert _bench_error("realistic", fast) < 3.0
    assert _bench_error("realistic", fast, "controller.line_length_m=0") > 10.0
    assert _bench_error("ideal") < 1.0


def test_the_scenarios_line_is_the_controllers_nominal_line_and_no_line_changes_nothing():
    options = load_scenario("paper-fig4", LINE).controller.make_options
    assert (options["line_length_m"], options["line_diameter_m"]) == LINE_M
    told = load_scenario("paper-fig4", LINE + ["controller.line_length_m=0"]).controller.make_options
    assert told["line_length_m"] == 0.0
    plain = load_scenario("paper-fig4").controller.make_options
    assert (plain["line_length_m"], plain["line_diameter_m"]) == (0.0, pn.params.DEFAULT_LINE_DIAMETER_M)
    assert "line_length_m" not in load_scenario("paper-fig4", LINE + ["controller.type=smc"]).controller.make_options
    # with no line the diameter is nothing to the law: the run is the default controller's, bit for bit
    short = ["duration_s=0.6"]
    base = simulation_traces(simulate(load_scenario("paper-fig4", short)))
    wide = simulation_traces(simulate(load_scenario("paper-fig4", short + ["controller.line_diameter_m=0.05"])))
    for name in base.names:
        assert np.array_equal(base[name], wide[name], equal_nan=True), name


@pytest.mark.parametrize("key, value", [("line_length_m", "-0.1"), ("line_length_m", "101"),
                                        ("line_diameter_m", "0"), ("line_diameter_m", "0.2")])
def test_a_bad_line_option_names_the_field(key, value):
    with pytest.raises(ScenarioError) as info:
        load_scenario("paper-fig4", [f"controller.{key}={value}"])
    assert f"controller.{key}" in str(info.value)
    with pytest.raises(ValueError, match=key):
        make_controller("backstepping", pn.PneumaticParams(), 5e-4, **{key: float(value)})
