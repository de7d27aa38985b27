"""Plant parameter uncertainty: the scenario table `[uncertainty]`, sampled once per run.

    [uncertainty]
    seed = 3               # optional: the draw's seed (default: the scenario's seed)
    alpha = 0.15           # each of alpha_in, alpha_out, alpha_volume x U(1 - a, 1 + a)
    dead_volume = 0.3      # each chamber's dead volume x U(1 - v, 1 + v)
    discharge_coeff = 0.2  # x U(1 - c, 1 + c) (kept <= 1)
    supply_pressure = 0.1  # absolute supply pressure x U(1 - s, 1 + s) (kept > atm)
    friction = 3.0         # the cylinder tendon's frictionloss and damping x logU(1/f, f)
    sensor_noise = 3.0     # pressure and position noise sigma x U(1, n)

Every key is optional and defaults to no perturbation (0, or 1 for the two factors). The draw is made
from `numpy.random.default_rng([seed, 0x756E63])`, always nine numbers in the order above (alpha_in,
alpha_out, alpha_volume, dead_volume_a, dead_volume_b, discharge_coeff, supply_pressure, friction,
sensor_noise), so turning one key on or off leaves the others' values unchanged, and the draw is
independent of the sensor-noise and tremor generators (which use the scenario seed directly).

Only the plant changes: the model is compiled with the perturbed plugin config (on top of `[plant]`) and
tendon friction, the sensors get the scaled noise, while the controller, the desired pressures and the
suppression strategy keep the nominal parameters (`nominal_params`). `orthosim montecarlo` varies `seed`.
The issue's ranges are `ISSUE_RANGES` (docs/robustness.md).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

#: The ranges of the robustness issue (alpha: ±15 %, our choice; the issue names no number).
ISSUE_RANGES = {"alpha": 0.15, "dead_volume": 0.3, "discharge_coeff": 0.2, "supply_pressure": 0.1,
                "friction": 3.0, "sensor_noise": 3.0}
_RELATIVE = ("alpha", "dead_volume", "discharge_coeff", "supply_pressure")
_FACTORS = ("friction", "sensor_noise")
KEYS = ("seed",) + _RELATIVE + _FACTORS
_STREAM = 0x756E63  # "unc": keeps this generator apart from the scenario seed's other uses


@dataclass(frozen=True)
class Uncertainty:
    """Validated `[uncertainty]` ranges (see the module docstring)."""

    seed: int | None = None
    alpha: float = 0.0
    dead_volume: float = 0.0
    discharge_coeff: float = 0.0
    supply_pressure: float = 0.0
    friction: float = 1.0
    sensor_noise: float = 1.0

    @property
    def active(self) -> bool:
        return any(getattr(self, k) != 0.0 for k in _RELATIVE) or any(getattr(self, k) != 1.0 for k in _FACTORS)


@dataclass(frozen=True)
class Draw:
    """One run's sampled plant: multiplicative factors (1 = nominal) per perturbed quantity."""

    seed: int
    alpha_in: float = 1.0
    alpha_out: float = 1.0
    alpha_volume: float = 1.0
    dead_volume_a: float = 1.0
    dead_volume_b: float = 1.0
    discharge_coeff: float = 1.0
    supply_pressure: float = 1.0
    friction: float = 1.0
    sensor_noise: float = 1.0

    def as_dict(self) -> dict[str, float]:
        return {f"{k}_factor" if k != "seed" else k: v for k, v in dataclasses.asdict(self).items()}


def parse(table: Any, key: str = "uncertainty") -> Uncertainty:
    """Validate a `[uncertainty]` table; raises `ScenarioError` naming the key."""
    from orthosim.sims.scenario import ScenarioError, _Table

    t = _Table(table, key)
    t.reject_unknown(KEYS)
    values: dict[str, Any] = {}
    if t.has("seed"):
        seed = t.get("seed", "int")
        if not 0 <= seed < 2**63:
            raise ScenarioError(t.key("seed"), seed, "an integer in [0, 2^63)")
        values["seed"] = seed
    limits = {"alpha": 0.5, "dead_volume": 0.9, "discharge_coeff": 0.9, "supply_pressure": 0.5}
    for name in _RELATIVE:
        if t.has(name):
            v = t.get(name, "float")
            if not 0 <= v <= limits[name]:
                raise ScenarioError(t.key(name), v, f"a relative half-width in [0, {limits[name]:g}] "
                                    f"(the value is multiplied by U(1 - x, 1 + x))")
            values[name] = v
    for name in _FACTORS:
        if t.has(name):
            v = t.get(name, "float")
            if not 1 <= v <= 100:
                raise ScenarioError(t.key(name), v, "a factor in [1, 100]")
            values[name] = v
    return Uncertainty(**values)


def sample(scenario) -> Draw | None:
    """The run's draw (None when the scenario has no active `[uncertainty]`)."""
    u = getattr(scenario, "uncertainty", None)
    if u is None or not u.active:
        return None
    seed = scenario.seed if u.seed is None else u.seed
    x = np.random.default_rng([seed, _STREAM]).random(9)

    def sym(v, a):
        return float(1.0 + a * (2.0 * v - 1.0))

    f = u.friction
    return Draw(
        seed=seed,
        alpha_in=sym(x[0], u.alpha), alpha_out=sym(x[1], u.alpha), alpha_volume=sym(x[2], u.alpha),
        dead_volume_a=sym(x[3], u.dead_volume), dead_volume_b=sym(x[4], u.dead_volume),
        discharge_coeff=sym(x[5], u.discharge_coeff), supply_pressure=sym(x[6], u.supply_pressure),
        friction=float(math.exp(math.log(f) * (2.0 * x[7] - 1.0))),
        sensor_noise=float(1.0 + (u.sensor_noise - 1.0) * x[8]),
    )


_PLANT_FACTORS = ("alpha_in", "alpha_out", "alpha_volume", "dead_volume_a", "dead_volume_b",
                  "discharge_coeff", "supply_pressure")


def perturbed_params(nominal, draw: Draw):
    """The true plant's `PneumaticParams` for a draw, from the nominal ones."""
    from orthosim.actuator.params import _KEY_CONCERN

    values = {}
    for key in _PLANT_FACTORS:
        values[key] = getattr(getattr(nominal, _KEY_CONCERN[key]), key) * getattr(draw, key)
    values["discharge_coeff"] = min(values["discharge_coeff"], 1.0)
    atm = nominal.supply.atm_pressure
    values["supply_pressure"] = max(values["supply_pressure"], 1.05 * atm)
    return nominal.with_values(**values)


def apply_to_spec(spec, scenario) -> Draw | None:
    """Perturb a model spec in place (after `[plant]`): plugin config and the cylinder tendon's friction."""
    from orthosim.actuator import PneumaticParams

    draw = sample(scenario)
    if draw is None:
        return None
    perturbed_params(PneumaticParams.from_spec(spec), draw).write_spec(spec)
    if draw.friction != 1.0:
        for tendon in cylinder_tendons(spec):
            tendon.frictionloss = tendon.frictionloss * draw.friction
            tendon.damping = [d * draw.friction for d in tendon.damping]
    return draw


def cylinder_tendons(spec) -> list:
    """The tendons the plugin actuators act on."""
    names = {a.target for a in spec.actuators if a.plugin.active and str(a.trntype).endswith("TENDON")}
    return [t for t in spec.tendons if t.name in names]


def nominal_params(scenario, true_params):
    """What the controller believes: `true_params` with the perturbed keys back at their nominal values."""
    draw = sample(scenario)
    if draw is None:
        return true_params
    from orthosim.actuator import PneumaticParams
    import mujoco

    spec = mujoco.MjSpec.from_file(str(scenario.model_path()))
    nominal = PneumaticParams.from_spec(spec)
    if scenario.plant:
        nominal = nominal.with_values(**dict(scenario.plant))
    from orthosim.actuator.params import _KEY_CONCERN

    return true_params.with_values(**{k: getattr(getattr(nominal, _KEY_CONCERN[k]), k) for k in _PLANT_FACTORS})


def sensor_config(scenario):
    """The scenario's `SensorConfig`, with the noise scaled by the draw's sensor-noise factor."""
    from orthosim.control.sensors import SensorConfig

    config = SensorConfig(**dict(scenario.sensors))
    draw = sample(scenario)
    if draw is None or draw.sensor_noise == 1.0:
        return config
    return dataclasses.replace(config, pressure_noise_pa=config.pressure_noise_pa * draw.sensor_noise,
                               position_noise_m=config.position_noise_m * draw.sensor_noise)


def describe(scenario, true_params=None) -> dict[str, Any] | None:
    """metrics.json's `uncertainty` section: the ranges, the draw's factors and the true plant values."""
    draw = sample(scenario)
    if draw is None:
        return None
    out: dict[str, Any] = {"ranges": dataclasses.asdict(scenario.uncertainty), **draw.as_dict()}
    if true_params is not None:
        from orthosim.actuator.params import _KEY_CONCERN

        out["plant"] = {k: getattr(getattr(true_params, _KEY_CONCERN[k]), k) for k in _PLANT_FACTORS}
    return out


__all__ = ["Draw", "ISSUE_RANGES", "Uncertainty", "apply_to_spec", "describe", "nominal_params", "parse",
           "perturbed_params", "sample", "sensor_config"]
