"""`[plant]`'s plant-side keys (line_length, line_diameter, valve_leak_area, valve_hysteresis): the compiled
model gets them exactly as an MJCF file that sets them (single runs and batches), the controller keeps the
nominal model (and takes `[plant]`'s line as its nominal line), and bad values are refused naming the key
and the range."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from orthosim.actuator import PneumaticParams
from orthosim.actuator.params import DEFAULT_LINE_SEGMENTS
from orthosim.sims.engine.api import simulation_traces
from orthosim.sims.engine.batch import simulate_batch
from orthosim.sims.engine.loop import build_model, simulate
from orthosim.sims.input.scenario import MODEL_DIR, ScenarioError, load_scenario

LINE = ["plant.line_length=0.3", "plant.line_diameter=0.004", "plant.valve_leak_area=1e-8"]
BENCH = ["duration_s=0.1", "settle_s=0.05", "metrics.transient_s=0.05"]
TREMOR = ["duration_s=0.1", "settle_s=0.05", "metrics.lock_on_s=0.05", "metrics.transient_s=0.05"]


def _mjcf_with_line(tmp_path, model: str) -> str:
    """The built-in model's file with the same keys in its MJCF config and actdim 3 + 2·24."""
    text = (MODEL_DIR / f"{model}.xml").read_text()
    config = ('<config key="line_length" value="0.3"/><config key="line_diameter" value="0.004"/>'
              '<config key="valve_leak_area" value="1e-8"/>')
    text = text.replace('<config key="act_integrator" value="rosenbrock"/>',
                        f'<config key="act_integrator" value="rosenbrock"/>{config}', 1)
    assert text.count('actdim="3"') == 2
    text = text.replace('actdim="3"', f'actdim="{3 + 2 * DEFAULT_LINE_SEGMENTS}"')
    path = tmp_path / f"{model}_line.xml"
    path.write_text(text)
    return str(path)


def test_a_line_from_the_scenario_is_the_line_of_an_mjcf_model(tmp_path):
    plain = load_scenario("paper-fig4", BENCH)
    line = load_scenario("paper-fig4", BENCH + LINE)
    # the controller's nominal line is [plant]'s; for a line in the model file it is told
    mjcf = load_scenario("paper-fig4", BENCH + [f"model={_mjcf_with_line(tmp_path, 'bench')}",
                                                "controller.line_length_m=0.3", "controller.line_diameter_m=0.004"])
    model = build_model(line)
    assert list(model.actuator_actnum[:2]) == [3 + 2 * DEFAULT_LINE_SEGMENTS] * 2
    runs = {name: simulate(s) for name, s in (("plain", plain), ("line", line), ("mjcf", mjcf))}
    force = {name: np.asarray(simulation_traces(sim)["force_n"]) for name, sim in runs.items()}
    assert np.max(np.abs(force["line"] - force["plain"])) > 0.05  # N: the line changes the response
    np.testing.assert_array_equal(force["line"], force["mjcf"])
    # the controller keeps the nominal model: the plugin's other keys are those of the plain model
    assert runs["line"].params == runs["plain"].params == PneumaticParams.from_model(build_model(plain))


def test_a_batch_carries_the_scenarios_line():
    s = load_scenario("tremor-severe", TREMOR + LINE)
    single = simulation_traces(simulate(s))
    batched, = simulate_batch([s])
    assert batched.model.actuator_actnum[batched.model.actuator_plugin == 0].tolist() == [51, 51]
    for name in ("force_n", "pressure_a_pa", "piston_position_m"):
        np.testing.assert_array_equal(np.asarray(single[name]), np.asarray(simulation_traces(batched)[name]))


def test_a_line_starts_at_rest_at_its_chambers_pressure():
    s = load_scenario("paper-fig4", BENCH + LINE)
    sim = simulate(s)
    pressure = np.asarray(simulation_traces(sim)["pressure_a_pa"])
    # the chamber starts at eq. 17's pressure with its line full: no fill from atmosphere in the first tick
    assert abs(pressure[1] - pressure[0]) < 1e3


@pytest.mark.parametrize("override, expected", [
    ("plant.line_length=-0.1", "plant.line_length: orthosim.pneumatic: config 'line_length' = -0.1: expected a "
                               "value in [0, 100]"),
    ("plant.line_diameter=0", "plant.line_diameter: orthosim.pneumatic: config 'line_diameter' = 0.0: expected a "
                              "value in (0, 0.1]"),
    ("plant.valve_leak_area=1", "'valve_leak_area' = 1.0: expected a value in [0, 1e-4]"),
    ("plant.valve_hysteresis=1.0", "'valve_hysteresis' = 1.0: expected a value in [0, 1)"),
    ("plant.line_length=true", "plant.line_length = true: expected a number"),
])
def test_bad_plant_side_values_name_the_key_and_the_range(override, expected):
    with pytest.raises(ScenarioError) as err:
        load_scenario("paper-fig4", [override])
    assert expected in str(err.value)


def test_the_cli_refuses_a_bad_line_with_exit_2_and_no_traceback(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "orthosim.sims.cli", "run", "paper-fig4", "--no-rrd",
                           "--out", str(tmp_path), "--set", "plant.line_length=200"],
                          capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 2
    assert "plant.line_length" in proc.stderr and "[0, 100]" in proc.stderr
    assert "Traceback" not in proc.stderr
