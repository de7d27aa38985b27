"""Parameter types of the pneumatic actuator, one dataclass per concern, SI units.

Every field name is the key of the `orthosim.pneumatic` MJCF plugin config that carries it (see
docs/pneumatic.md), so a `PneumaticParams` can be read from and written to a model's `<config>` entries.
Defaults and their sources: docs/parameters.md. Construction validates: a bad value raises `ValueError`
naming the key, the value and the allowed range, with the same rules the C plugin applies at compile.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

PLUGIN_NAME = "orthosim.pneumatic"

#: Upper end of the allowed critical pressure ratio: the flow function's regularised band starts here.
REGULARISATION_RATIO = 0.99


def _number(key: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"{PLUGIN_NAME}: config '{key}' = {value!r}: expected a number")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{PLUGIN_NAME}: config '{key}' = {value!r}: expected a finite number")
    return value


def _require(key: str, value: float, ok: bool, expected: str) -> None:
    if not ok:
        raise ValueError(f"{PLUGIN_NAME}: config '{key}' = {value!r}: expected {expected}")


def _positive(obj: object, *keys: str) -> None:
    for key in keys:
        value = _number(key, getattr(obj, key))
        object.__setattr__(obj, key, value)
        _require(key, value, value > 0, "a value > 0")


@dataclass(frozen=True)
class Gas:
    """The working gas (ideal gas, eq. 1 and 14)."""

    gas_constant: float = 287.0  # J/(kg K), air
    gamma: float = 1.4  # specific heat ratio, air
    temperature: float = 293.15  # K

    def __post_init__(self) -> None:
        _positive(self, "gas_constant", "temperature")
        gamma = _number("gamma", self.gamma)
        object.__setattr__(self, "gamma", gamma)
        _require("gamma", gamma, gamma > 1, "a value > 1")

    @property
    def c2(self) -> float:
        """Subsonic flow constant C2 = sqrt(2γ/(R(γ−1))) of eq. 14, √K·s/m."""
        return math.sqrt(2 * self.gamma / (self.gas_constant * (self.gamma - 1)))

    @property
    def c1(self) -> float:
        """Richer & Hurmuzlu's sonic constant C1 of eq. 14, √K·s/m (for reference; see `Valve`)."""
        g = self.gamma
        return math.sqrt(g / self.gas_constant * (2 / (g + 1)) ** ((g + 1) / (g - 1)))


@dataclass(frozen=True)
class Supply:
    """Pressure sources the valves connect to (absolute pressures)."""

    supply_pressure: float = 6.0e5  # Pa
    atm_pressure: float = 101325.0  # Pa

    def __post_init__(self) -> None:
        _positive(self, "atm_pressure")
        supply = _number("supply_pressure", self.supply_pressure)
        object.__setattr__(self, "supply_pressure", supply)
        _require("supply_pressure", supply, supply > self.atm_pressure,
                 f"a value > atm_pressure ({self.atm_pressure!r} Pa)")


@dataclass(frozen=True)
class Cylinder:
    """Double-acting cylinder geometry (eq. 2, 3, 5, 10)."""

    bore: float = 9.3e-3  # m, piston diameter
    rod: float = 3.0e-3  # m, rod diameter
    stroke: float = 50.8e-3  # m
    dead_volume_a: float = 0.5e-6  # m³, cap side
    dead_volume_b: float = 0.5e-6  # m³, rod side

    def __post_init__(self) -> None:
        _positive(self, "bore", "stroke", "dead_volume_a", "dead_volume_b")
        rod = _number("rod", self.rod)
        object.__setattr__(self, "rod", rod)
        _require("rod", rod, 0 <= rod < self.bore, f"a value >= 0 and < bore ({self.bore!r} m)")

    @property
    def area_a_m2(self) -> float:
        """Piston area on the cap side, Aa."""
        return math.pi * self.bore**2 / 4

    @property
    def area_rod_m2(self) -> float:
        """Rod cross-section, Ar."""
        return math.pi * self.rod**2 / 4

    @property
    def area_b_m2(self) -> float:
        """Annular piston area on the rod side, Ab = Aa − Ar."""
        return self.area_a_m2 - self.area_rod_m2

    @property
    def length_a_m(self) -> float:
        """La = V0a/Aa + L/2 (eq. 3)."""
        return self.dead_volume_a / self.area_a_m2 + self.stroke / 2

    @property
    def length_b_m(self) -> float:
        """Lb = V0b/Ab + L/2 (eq. 3)."""
        return self.dead_volume_b / self.area_b_m2 + self.stroke / 2


@dataclass(frozen=True)
class Thermo:
    """Polytropic exponents of eq. 1: charging, discharging, compression by the piston."""

    alpha_in: float = 1.4
    alpha_out: float = 1.0
    alpha_volume: float = 1.2

    def __post_init__(self) -> None:
        _positive(self, "alpha_in", "alpha_out", "alpha_volume")

    @classmethod
    def isothermal(cls) -> "Thermo":
        """α = 1 everywhere: the paper's controller model."""
        return cls(1.0, 1.0, 1.0)


DEFAULT_VALVE_AREA = (0.0, 0.0, 5.94e-6, -4.26e-6, 3.2e-7, -40.0, 3.6)


@dataclass(frozen=True)
class Valve:
    """Proportional 3-way spool valve: spool dynamics (eq. 12), orifice flow (eq. 13–14), area (eq. 15).

    `valve_area` holds the seven coefficients (a, b, c, d, f, g, h) of eq. 15: a–f in m², g and h
    dimensionless.
    """

    valve_tau: float = 1.5e-3  # s
    discharge_coeff: float = 0.5393
    critical_ratio: float = 0.528
    valve_area: tuple[float, ...] = field(default=DEFAULT_VALVE_AREA)

    def __post_init__(self) -> None:
        _positive(self, "valve_tau")
        cf = _number("discharge_coeff", self.discharge_coeff)
        object.__setattr__(self, "discharge_coeff", cf)
        _require("discharge_coeff", cf, 0 < cf <= 1, "a value in (0, 1]")
        pcr = _number("critical_ratio", self.critical_ratio)
        object.__setattr__(self, "critical_ratio", pcr)
        _require("critical_ratio", pcr, 0 < pcr < REGULARISATION_RATIO,
                 f"a value in (0, {REGULARISATION_RATIO})")
        coeffs = self.valve_area
        if isinstance(coeffs, str) or not hasattr(coeffs, "__len__") or len(coeffs) != 7:
            raise ValueError(f"{PLUGIN_NAME}: config 'valve_area' = {coeffs!r}: "
                             "expected seven numbers a b c d f g h")
        coeffs = tuple(_number("valve_area", c) for c in coeffs)
        object.__setattr__(self, "valve_area", coeffs)
        from orthosim.actuator.model import unsigned_valve_area  # the check needs eq. 15 itself

        s = np.linspace(0.0, 1.0, VALVE_AREA_CHECK_POINTS)
        area = unsigned_valve_area(coeffs, s)
        _require("valve_area", " ".join(repr(c) for c in coeffs),
                 bool(np.all(area >= 0)) and area[-1] > 0,
                 "coefficients whose area is >= 0 for 0 <= |z| <= 1 and > 0 at |z| = 1")


#: Points on 0 ≤ |z| ≤ 1 at which the valve-area coefficients are checked (C and Python alike).
VALVE_AREA_CHECK_POINTS = 1001

_CONCERNS = {"gas": Gas, "supply": Supply, "cylinder": Cylinder, "thermo": Thermo, "valve": Valve}

#: Config keys in the order the plugin declares its attributes (that of docs/pneumatic.md).
CONFIG_KEYS = ("bore", "rod", "stroke", "dead_volume_a", "dead_volume_b", "supply_pressure",
               "atm_pressure", "temperature", "gas_constant", "gamma", "alpha_in", "alpha_out",
               "alpha_volume", "discharge_coeff", "critical_ratio", "valve_tau", "valve_area")

#: Config keys after CONFIG_KEYS that choose how the plugin integrates act (docs/pneumatic.md,
#: "Integrator and timestep"): not parameters of the physics, so not part of PneumaticParams.
INTEGRATION_KEYS = ("act_integrator", "act_substeps", "act_tolerance")

#: Config keys after INTEGRATION_KEYS that make the plant differ from the controller's model: the
#: pneumatic line between each valve and its chamber and the valve's imperfections (docs/pneumatic.md,
#: "Plant-side extras"). The C plugin alone implements them, so they are not part of PneumaticParams.
PLANT_KEYS = ("line_length", "line_diameter", "valve_leak_area", "valve_hysteresis")

#: PLANT_KEYS' allowed values, the checks the C plugin makes at compile: (test, expected).
_PLANT_RANGES = {
    "line_length": (lambda v: 0 <= v <= 100, "a value in [0, 100] (m; 0 = no line)"),
    "line_diameter": (lambda v: 0 < v <= 0.1, "a value in (0, 0.1] (m, inner)"),
    "valve_leak_area": (lambda v: 0 <= v <= 1e-4, "a value in [0, 1e-4] (m^2 per port; 0 = none)"),
    "valve_hysteresis": (lambda v: 0 <= v < 1, "a value in [0, 1) (spool backlash width, units of z; 0 = none)"),
}
assert set(_PLANT_RANGES) == set(PLANT_KEYS)

#: The plugin's `line_diameter` where a config leaves it out (m, inner: the 4 mm bore of docs/pneumatic.md).
DEFAULT_LINE_DIAMETER_M = 4e-3

#: Segments of a line a spec gets when `write_plant_keys` gives it one (docs/pneumatic.md, "Pneumatic
#: lines": 24 keep the lumped chain's delay within 5 % of L/c).
DEFAULT_LINE_SEGMENTS = 24

_KEY_CONCERN = {f.name: name for name, cls in _CONCERNS.items() for f in dataclasses.fields(cls)}
assert set(_KEY_CONCERN) == set(CONFIG_KEYS)


@dataclass(frozen=True)
class PneumaticParams:
    """Everything one `orthosim.pneumatic` instance is configured with."""

    gas: Gas = field(default_factory=Gas)
    supply: Supply = field(default_factory=Supply)
    cylinder: Cylinder = field(default_factory=Cylinder)
    thermo: Thermo = field(default_factory=Thermo)
    valve: Valve = field(default_factory=Valve)

    def with_values(self, **values: object) -> "PneumaticParams":
        """A copy with the given config keys replaced (validated)."""
        unknown = sorted(set(values) - set(CONFIG_KEYS))
        if unknown:
            raise ValueError(f"{PLUGIN_NAME}: unknown config key '{unknown[0]}'; "
                             f"expected one of {', '.join(CONFIG_KEYS)}")
        groups: dict[str, dict[str, object]] = {}
        for key, value in values.items():
            groups.setdefault(_KEY_CONCERN[key], {})[key] = value
        return dataclasses.replace(
            self, **{name: dataclasses.replace(getattr(self, name), **kv) for name, kv in groups.items()})

    def to_config(self) -> dict[str, str]:
        """The MJCF `<config key= value=>` pairs, every key, values round-tripping exactly."""
        out = {}
        for key in CONFIG_KEYS:
            value = getattr(getattr(self, _KEY_CONCERN[key]), key)
            out[key] = " ".join(repr(v) for v in value) if key == "valve_area" else repr(value)
        return out

    @classmethod
    def from_config(cls, config: Mapping[str, str]) -> "PneumaticParams":
        """Parse MJCF config strings; missing or empty keys take their defaults."""
        values: dict[str, object] = {}
        for key, text in config.items():
            if key in INTEGRATION_KEYS or key in PLANT_KEYS:
                continue
            if key not in _KEY_CONCERN:
                values[key] = text  # reported by with_values
                continue
            if text is None or str(text).strip() == "":
                continue  # empty → default
            parts = str(text).split()
            try:
                numbers = [float(p) for p in parts]
            except ValueError:
                raise ValueError(f"{PLUGIN_NAME}: config '{key}' = '{text}': expected "
                                 + ("seven numbers a b c d f g h" if key == "valve_area"
                                    else "a number")) from None
            if key == "valve_area":
                values[key] = tuple(numbers)
            elif len(numbers) != 1:
                raise ValueError(f"{PLUGIN_NAME}: config '{key}' = '{text}': expected a number")
            else:
                values[key] = numbers[0]
        return cls().with_values(**values)

    @classmethod
    def from_model(cls, model, instance: int = 0) -> "PneumaticParams":
        """Read the config of plugin instance `instance` of a compiled `mujoco.MjModel`."""
        return cls.from_config(model_config(model, instance))

    @classmethod
    def from_spec(cls, spec, instance: str | None = None) -> "PneumaticParams":
        """Read the config of an `orthosim.pneumatic` instance of a `mujoco.MjSpec`."""
        return cls.from_config(_spec_plugin(spec, instance).config)

    def write_spec(self, spec, instance: str | None = None) -> None:
        """Write every key of this parameter set into an instance's config in a `mujoco.MjSpec`."""
        plugin = _spec_plugin(spec, instance)
        plugin.config = {**plugin.config, **self.to_config()}


def plant_range_error(key: str, value: float) -> str | None:
    """The allowed range of PLANT_KEYS `key` (e.g. "a value in [0, 100] (m; 0 = no line)") if `value` is
    outside it, else None: for options that mirror a plant key (the controller's nominal line)."""
    ok, expected = _PLANT_RANGES[key]
    return None if ok(value) else expected


def plant_value(key: str, value: object) -> float:
    """A PLANT_KEYS value, validated as the C plugin does at compile (`ValueError` naming the key, the
    value and the allowed range)."""
    if key not in _PLANT_RANGES:
        raise ValueError(f"{PLUGIN_NAME}: unknown plant-side key '{key}'; expected one of {', '.join(PLANT_KEYS)}")
    number = _number(key, value)
    ok, expected = _PLANT_RANGES[key]
    _require(key, number, ok(number), expected)
    return number


def write_plant_keys(spec, values: Mapping[str, object], instance: str | None = None) -> None:
    """Write PLANT_KEYS values (validated) into an instance's config in a `mujoco.MjSpec`. A line needs
    its segments in the chambers' actdim (3 + 2N): a spec without one gets `DEFAULT_LINE_SEGMENTS`, one
    with a line keeps its N, and `line_length` = 0 sets actdim back to 3."""
    checked = {key: plant_value(key, value) for key, value in values.items()}
    plugin = _spec_plugin(spec, instance)
    plugin.config = {**plugin.config, **{key: repr(value) for key, value in checked.items()}}
    if "line_length" not in checked:
        return
    for act in spec.actuators:
        if act.plugin.active and act.plugin.name == plugin.name:
            if checked["line_length"] == 0:
                act.actdim = 3
            elif act.actdim == 3:
                act.actdim = 3 + 2 * DEFAULT_LINE_SEGMENTS


def model_config(model, instance: int = 0) -> dict[str, str]:
    """Every config key (CONFIG_KEYS, INTEGRATION_KEYS, then PLANT_KEYS) of plugin instance `instance` of
    a compiled `mujoco.MjModel` as its text ('' where the model left it to the default)."""
    if not 0 <= instance < model.nplugin:
        raise ValueError(f"plugin instance {instance} out of range [0, {model.nplugin})")
    raw = bytes(model.plugin_attr[model.plugin_attradr[instance]:]).split(b"\0")
    return {k: v.decode() for k, v in zip(CONFIG_KEYS + INTEGRATION_KEYS + PLANT_KEYS, raw)}


def _spec_plugin(spec, instance: str | None):
    found = [p for p in spec.plugins if p.plugin_name == PLUGIN_NAME
             and (instance is None or p.name == instance)]
    if len(found) != 1:
        what = f"named '{instance}'" if instance else "(give its name: there are several)"
        raise ValueError(f"expected one {PLUGIN_NAME} instance {what} in the spec, found {len(found)}")
    return found[0]
