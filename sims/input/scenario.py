"""Scenario files: TOML validated into typed, frozen dataclasses (through `toml_table.Table`).

A scenario says which model to run, for how long, what the cylinder should do (desired force and
stiffness), what the load does, which controller and sensors to use and which checks the run must pass.
Built-ins live in `sims/scenarios/*.toml`; `orthosim list` prints their `description`.

Every error is a `ScenarioError` (a `ValueError`, sims/input/toml_table.py) whose message names the dotted key,
what was given and what is allowed; unknown keys are rejected with the closest valid name suggested. `load_scenario` also
applies command-line overrides `key.path=value` (the value is a TOML literal; a bare word is a string).

Times in seconds, frequencies in Hz, forces in N; stiffness in the file is in N/mm (the paper's unit,
names say so) and is converted to N/m by `reference.py`. The keys are documented in README.md
("Scenario files").
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from orthosim.actuator import PLANT_KEYS
from orthosim.actuator.params import DEFAULT_LINE_DIAMETER_M
from orthosim.sims.input import thresholds
from orthosim.sims.input.thresholds import Threshold
from orthosim.sims.input.toml_table import (ScenarioError, Table, builtin_stems, convert, read_toml, require,
                                             resolve_file, show)

SCENARIO_DIR = Path(__file__).resolve().parents[1] / "scenarios"
#: Built-in models by name; a scenario's `model` may also be a path to an MJCF file.
MODEL_DIR = Path(__file__).resolve().parents[2] / "models"
BUILTIN_MODELS = {"bench": "bench.xml", "forearm_orthosis": "forearm_orthosis.xml"}
#: Models that carry the wearer (muscles and the tremor generator): they run the tremor loop.
WEARER_MODELS = ("forearm_orthosis",)
#: The scenario `orthosim run` runs when none is named: the flagship tremor scenario.
DEFAULT_SCENARIO = "tremor-severe"
#: `world`: "ideal" (the plant, valves, sensors and wearer exactly as modelled, no delay) or "realistic"
#: (per-run valve mismatch, sensor offsets and drift, wearer ±30 %, a null leak in each valve, one tick of
#: delay: docs/robustness.md).
WORLDS = ("ideal", "realistic")
DEFAULT_WORLD = "ideal"

CONTROLLER_TYPES = ("backstepping", "smc", "pi")
FORCE_KINDS = ("sine", "chirp", "steps")
LOAD_MODES = ("hold", "sine")
ORTHOSIS_MODES = ("active", "off")
STRATEGIES = ("cancel", "stiffness", "cancel+stiffness", "torque", "torque+stiffness")
ESTIMATORS = ("bandpass", "wflc", "bmflc")
INTEGRATORS = ("Euler", "RK4", "implicit", "implicitfast")
#: How the plugin integrates its act (its act_integrator config key).
ACT_INTEGRATORS = ("mujoco", "rosenbrock")


# ----------------------------------------------------------------------------------------------------
# The typed scenario


@dataclass(frozen=True)
class ForceReference:
    """Desired force Fd(t) in N: `offset_n` before t = 0, then by `kind`:

    - `sine`:  offset_n + amplitude_n·sin(2π·frequency_hz·t)
    - `chirp`: offset_n + amplitude_n·sin(φ(t)), frequency rising exponentially from `start_hz` to
      `end_hz` over `sweep_s` (default: the run's duration), then held at `end_hz`
    - `steps`: stepped sine: for each of `frequencies_hz` in turn, `settle_cycles + cycles` whole
      periods starting at phase 0 (amplitude/phase are measured on the last `cycles`); after the last
      step the last frequency continues.
    """

    kind: str = "sine"
    amplitude_n: float = 0.0
    offset_n: float = 0.0
    frequency_hz: float | None = None  # sine
    start_hz: float | None = None  # chirp
    end_hz: float | None = None  # chirp
    sweep_s: float | None = None  # chirp
    frequencies_hz: tuple[float, ...] = ()  # steps
    cycles: int = 6  # steps
    settle_cycles: int = 2  # steps

    def steps_duration_s(self) -> float:
        """Length of the whole stepped sine (0 unless kind = steps)."""
        if self.kind != "steps":
            return 0.0
        n = self.cycles + self.settle_cycles
        return sum(n / f for f in self.frequencies_hz)


@dataclass(frozen=True)
class StiffnessReference:
    """Desired stiffness Kd(t) = mean + amplitude·sin(2π·frequency_hz·t) (mean before t = 0), N/mm."""

    mean_n_per_mm: float = 1.1
    amplitude_n_per_mm: float = 0.0
    frequency_hz: float | None = None


@dataclass(frozen=True)
class LoadMotion:
    """What the load does: `hold` at `position_m`, or `sine` about it (from t = 0; held before)."""

    mode: str = "hold"
    position_m: float = 0.0
    amplitude_m: float = 0.0
    frequency_hz: float | None = None


@dataclass(frozen=True)
class Physics:
    """Overrides of the model's `<option>` and of how the plugin integrates its chambers (its
    act_integrator / act_substeps / act_tolerance keys, docs/pneumatic.md); None keeps the model's value."""

    timestep_s: float | None = None
    integrator: str | None = None
    act_integrator: str | None = None
    act_substeps: int | None = None
    act_tolerance_pa: float | None = None


@dataclass(frozen=True)
class ControllerSpec:
    """`type`, the options given in the file (validated through `controller_options(type)`) and
    `delay_ticks`, the control ticks between a sample and the valves getting the command computed from it
    (the loop's, not the controller's: `loop.CommandDelay`)."""

    type: str = "backstepping"
    options: tuple[tuple[str, Any], ...] = ()
    delay_ticks: int = 0
    #: `[plant]`'s pneumatic line (`line_length`, `line_diameter`, m; the plant's defaults where not given)
    line_m: tuple[float, float] = (0.0, DEFAULT_LINE_DIAMETER_M)

    @property
    def make_options(self) -> dict[str, Any]:
        """The options `make_controller` gets: the file's, with a controller's delay predictor
        (`predict_ticks`, control/predictor.py) set to `delay_ticks` and its nominal line (`line_length_m`,
        `line_diameter_m`, control/line.py) to `[plant]`'s unless the file gives them."""
        out = dict(self.options)
        options_cls = _controller_options_cls("controller.type", self.type)
        fields = () if options_cls is None else {f.name for f in dataclasses.fields(options_cls)}
        if "predict_ticks" in fields and out.get("predict_ticks") is None:
            out["predict_ticks"] = self.delay_ticks
        if "line_length_m" in fields:
            out.setdefault("line_length_m", self.line_m[0])
            out.setdefault("line_diameter_m", self.line_m[1])
        return out


@dataclass(frozen=True)
class Scenario:
    """A validated scenario. `source` is the file it came from (relative model paths resolve there)."""

    name: str
    description: str
    duration_s: float
    model: str = "bench"
    seed: int = 0
    control_rate_hz: float = 2000.0
    settle_s: float = 0.2
    transient_s: float = 0.5
    physics: Physics = field(default_factory=Physics)
    force: ForceReference = field(default_factory=ForceReference)
    stiffness: StiffnessReference = field(default_factory=StiffnessReference)
    load: LoadMotion = field(default_factory=LoadMotion)
    controller: ControllerSpec = field(default_factory=ControllerSpec)
    sensors: tuple[tuple[str, Any], ...] = ()
    orthosis_mode: str = "active"
    plant: tuple[tuple[str, Any], ...] = ()
    checks: tuple[Threshold, ...] = ()  # in file order
    source: str | None = None
    # the wearer and the tremor suppression (models with a wearer, e.g. forearm_orthosis)
    tremor: tuple[tuple[str, Any], ...] = ()  # fields of orthosim.sims.input.wearer.TremorConfig
    voluntary: tuple[tuple[str, Any], ...] = ()  # fields of orthosim.sims.input.wearer.VoluntaryConfig
    strategy: str = "torque"
    estimator: str = "wflc"
    estimator_options: tuple[tuple[str, Any], ...] = ()  # fields of estimator_options(estimator)
    profile: Any = None  # orthosim.control.suppression.StiffnessProfile
    cancel: Any = None  # orthosim.control.suppression.CancelGains
    torque: Any = None  # orthosim.control.torque_observer.TorqueOptions
    baseline: str = "auto"  # "auto" | "none" | a run folder with traces.csv
    cuffs: Any = None  # orthosim.sims.input.soft_tissue.Cuffs (soft tissue under the cuffs), or None: rigid
    lock_on_s: float = 2.0  # tremor metrics ignore t < lock_on_s
    # robustness (docs/robustness.md): the world, plant uncertainty sampled per run, faults injected mid-run
    world: str = DEFAULT_WORLD
    uncertainty: Any = None  # orthosim.sims.input.uncertainty.Uncertainty, or None
    faults: tuple[Any, ...] = ()  # orthosim.sims.input.faults.Fault, in file order

    @property
    def has_wearer(self) -> bool:
        """The model carries the wearer (muscles, tremor): the run is a tremor-suppression run."""
        return self.model in WEARER_MODELS or bool(self.tremor) or bool(self.voluntary)

    @property
    def plant_params(self) -> dict[str, Any]:
        """`[plant]`'s actuator parameters (CONFIG_KEYS): the model's and the controller's."""
        return {k: v for k, v in self.plant if k not in PLANT_KEYS}

    @property
    def plant_extras(self) -> dict[str, Any]:
        """`[plant]`'s plant-side extras (PLANT_KEYS: lines, valve leak and hysteresis): the model's only."""
        return {k: v for k, v in self.plant if k in PLANT_KEYS}

    @property
    def control_dt_s(self) -> float:
        return 1.0 / self.control_rate_hz

    def model_path(self) -> Path:
        """The MJCF file: a built-in name, or a path (relative to the scenario file's folder)."""
        if self.model in BUILTIN_MODELS:
            return MODEL_DIR / BUILTIN_MODELS[self.model]
        path = Path(self.model).expanduser()
        if not path.is_absolute() and self.source:
            path = Path(self.source).resolve().parent / path
        return path

    def with_duration(self, duration_s: float) -> "Scenario":
        """A copy with another duration (validated like the file's `duration_s`; every fault must start
        inside it, and a fault that would outlast it ends with the run)."""
        _positive_time("duration_s", duration_s)
        duration_s = float(duration_s)
        for i, f in enumerate(self.faults):
            if not f.start_s < duration_s:
                raise ScenarioError("duration_s", duration_s, f"a duration beyond faults[{i}].start_s = "
                                    f"{f.start_s:g} s (or other faults: --set 'faults=[...]')")
        faults = tuple(dataclasses.replace(f, end_s=min(f.end_s, duration_s)) for f in self.faults)
        return dataclasses.replace(self, duration_s=duration_s, faults=faults)

    def orthosis_off(self) -> "Scenario":
        """The automatic baseline of a tremor run (`baseline = "auto"`), for `orthosim run` and the batched
        runs alike: the same scenario, seed and plant (the same `[uncertainty]` draw) with the orthosis
        worn but vented (`orthosis.mode = "off"`), without checks and without faults.

        Without faults: the baseline stands for the wearer's tremor without the orthosis's action, the
        reference of every tremor reduction (the fault windows' too, sims/input/faults.py), and every fault kind
        is a failure of that action (supply, pressure sensors, valves). In the vented run a fault would
        also act only in part: the valves held at -1 connect the chambers to the exhaust, so a supply drop
        reaches none; no controller runs, so a faulty pressure reading feeds nothing and a stuck valve's
        command is not applied; a hose off a chamber already at atmosphere barely changes its pressure.
        So one baseline serves a scenario with and without its faults (the batched runs share it:
        `batch._baseline_key`)."""
        return dataclasses.replace(self, orthosis_mode="off", baseline="none", checks=(), faults=())


def _positive_time(key: str, value: Any) -> None:
    convert(key, value, "float")
    require(key, value, 0 < value <= 3600, "a duration in (0, 3600] s")


# ----------------------------------------------------------------------------------------------------
# Validation of each section

_TOP_KEYS = ("name", "description", "model", "duration_s", "seed", "control_rate_hz", "settle_s",
             "physics", "reference", "load", "controller", "sensors", "orthosis", "plant", "metrics",
             "checks", "tremor", "voluntary", "baseline", "cuffs", "world", "uncertainty", "faults")
_BENCH_ONLY_KEYS = ("reference", "load")
_WEARER_ONLY_KEYS = ("tremor", "voluntary", "baseline", "cuffs")
_ORTHOSIS_WEARER_KEYS = ("strategy", "estimator", "profile", "cancel", "torque")
_FORCE_KEYS = {
    "common": ("kind", "amplitude_n", "offset_n"),
    "sine": ("frequency_hz",),
    "chirp": ("start_hz", "end_hz", "sweep_s"),
    "steps": ("frequencies_hz", "cycles", "settle_cycles"),
}
MAX_FORCE_N = 100.0


def _frequency(t: Table, name: str, nyquist_hz: float) -> float:
    """A required frequency, below the control Nyquist frequency."""
    f = t.get(name, "float")
    require(t.key(name), f, 0 < f < nyquist_hz,
           f"a frequency in (0, {nyquist_hz:g}) Hz (below half the control rate)")
    return f


def _force(t: Table, nyquist_hz: float) -> ForceReference:
    kind = t.choice("kind", FORCE_KINDS, "sine")
    valid = _FORCE_KEYS["common"] + _FORCE_KEYS[kind]
    for name in t.data:
        for other, keys in _FORCE_KEYS.items():
            if other not in ("common", kind) and name in keys:
                raise ScenarioError(t.key(name), message=f"{t.key(name)} is only used with "
                                    f"{t.key('kind')} = \"{other}\" (kind is \"{kind}\")")
    t.reject_unknown(valid)
    amplitude = t.get("amplitude_n", "float", 0.0)
    require(t.key("amplitude_n"), amplitude, 0 <= amplitude <= MAX_FORCE_N, f"a value in [0, {MAX_FORCE_N:g}] N")
    offset = t.get("offset_n", "float", 0.0)
    require(t.key("offset_n"), offset, abs(offset) <= MAX_FORCE_N, f"a value in [-{MAX_FORCE_N:g}, {MAX_FORCE_N:g}] N")
    values: dict[str, Any] = {"kind": kind, "amplitude_n": amplitude, "offset_n": offset}
    if kind == "sine":
        if amplitude > 0 or t.has("frequency_hz"):  # a constant force needs no frequency
            values["frequency_hz"] = _frequency(t, "frequency_hz", nyquist_hz)
    elif kind == "chirp":
        values["start_hz"] = _frequency(t, "start_hz", nyquist_hz)
        values["end_hz"] = _frequency(t, "end_hz", nyquist_hz)
        if t.has("sweep_s"):
            sweep = t.get("sweep_s", "float")
            require(t.key("sweep_s"), sweep, 0 < sweep <= 3600, "a duration in (0, 3600] s")
            values["sweep_s"] = sweep
    else:
        freqs = t.get("frequencies_hz", "floats")
        require(t.key("frequencies_hz"), list(freqs), len(freqs) > 0, "a non-empty list of frequencies")
        for i, f in enumerate(freqs):
            require(f"{t.key('frequencies_hz')}[{i}]", f, 0 < f < nyquist_hz,
                   f"a frequency in (0, {nyquist_hz:g}) Hz (below half the control rate)")
        cycles = t.get("cycles", "int", 6)
        require(t.key("cycles"), cycles, 1 <= cycles <= 1000, "an integer in [1, 1000]")
        settle = t.get("settle_cycles", "int", 2)
        require(t.key("settle_cycles"), settle, 0 <= settle <= 1000, "an integer in [0, 1000]")
        values.update(frequencies_hz=freqs, cycles=cycles, settle_cycles=settle)
    return ForceReference(**values)


def _stiffness(t: Table, nyquist_hz: float) -> StiffnessReference:
    t.reject_unknown(("mean_n_per_mm", "amplitude_n_per_mm", "frequency_hz"))
    mean = t.get("mean_n_per_mm", "float", 1.1)
    require(t.key("mean_n_per_mm"), mean, 0 < mean <= 100, "a value in (0, 100] N/mm")
    amplitude = t.get("amplitude_n_per_mm", "float", 0.0)
    require(t.key("amplitude_n_per_mm"), amplitude, 0 <= amplitude < mean,
           f"a value >= 0 and below mean_n_per_mm ({mean:g} N/mm)")
    freq = None
    if amplitude > 0 or t.has("frequency_hz"):
        freq = _frequency(t, "frequency_hz", nyquist_hz)
    return StiffnessReference(mean, amplitude, freq)


def _load(t: Table, nyquist_hz: float) -> LoadMotion:
    mode = t.choice("mode", LOAD_MODES, "hold")
    valid = ("mode", "position_m") + (("amplitude_m", "frequency_hz") if mode == "sine" else ())
    for name in ("amplitude_m", "frequency_hz"):
        if name in t.data and mode != "sine":
            raise ScenarioError(t.key(name), message=f"{t.key(name)} is only used with "
                                f"{t.key('mode')} = \"sine\" (mode is \"{mode}\")")
    t.reject_unknown(valid)
    position = t.get("position_m", "float", 0.0)
    require(t.key("position_m"), position, abs(position) <= 1.0, "a position in [-1, 1] m")
    if mode == "hold":
        return LoadMotion("hold", position)
    amplitude = t.get("amplitude_m", "float")
    require(t.key("amplitude_m"), amplitude, 0 <= amplitude <= 1.0, "a value in [0, 1] m")
    return LoadMotion("sine", position, amplitude, _frequency(t, "frequency_hz", nyquist_hz))


def _physics(t: Table) -> Physics:
    t.reject_unknown(("timestep_s", "integrator", "act_integrator", "act_substeps", "act_tolerance_pa"))
    timestep = t.get("timestep_s", "float", None)
    if timestep is not None:
        require(t.key("timestep_s"), timestep, 1e-7 <= timestep <= 1e-2, "a value in [1e-7, 1e-2] s")
    integrator = t.get("integrator", "str", None)
    if integrator is not None:
        require(t.key("integrator"), integrator, integrator in INTEGRATORS,
               "one of " + ", ".join(f'"{i}"' for i in INTEGRATORS))
    act_integrator = t.get("act_integrator", "str", None)
    if act_integrator is not None:
        require(t.key("act_integrator"), act_integrator, act_integrator in ACT_INTEGRATORS,
               "one of " + ", ".join(f'"{i}"' for i in ACT_INTEGRATORS))
    substeps = t.get("act_substeps", "int", None)
    if substeps is not None:
        require(t.key("act_substeps"), substeps, 1 <= substeps <= 1000, "an integer in [1, 1000]")
    tolerance = t.get("act_tolerance_pa", "float", None)
    if tolerance is not None:
        require(t.key("act_tolerance_pa"), tolerance, tolerance > 0 and math.isfinite(tolerance), "a value > 0 Pa")
    if integrator == "RK4" and act_integrator == "rosenbrock":
        raise ScenarioError(t.key("act_integrator"), act_integrator,
                            '"mujoco" with physics.integrator = "RK4" (RK4 integrates the plugin\'s rates)')
    return Physics(timestep, integrator, act_integrator, substeps, tolerance)


def _dataclass_table(t: Table, cls: type, skip: Sequence[str] = ()) -> tuple[tuple[str, Any], ...]:
    """Validate a table against a dataclass's fields: names, types, and the dataclass's own checks."""
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init and f.name not in skip}
    t.reject_unknown(tuple(fields) + tuple(skip))
    hints = typing.get_type_hints(cls)
    given: dict[str, Any] = {}
    for name, value in t.data.items():
        if name in skip:
            continue
        given[name] = _coerce_to_hint(t.key(name), value, hints.get(name, Any))
    try:
        cls(**given)
    except (ValueError, TypeError) as exc:
        text = str(exc)
        quoted = [n for n in given if f"'{n}'" in text]
        named = quoted or sorted((n for n in given if n in text), key=text.index)
        key = t.key(named[0]) if named else t.path
        raise ScenarioError(key, message=f"{key}: {text}") from None
    return tuple(given.items())


def _coerce_to_hint(key: str, value: Any, hint: Any) -> Any:
    """Check a TOML value against a type annotation (float, int, bool, str, tuples, Optional)."""
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if hint is Any:
        return value
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce_to_hint(key, value, arg)
            except ScenarioError as exc:
                errors.append(exc.expected)
        raise ScenarioError(key, value, " or ".join(errors))
    if origin is typing.Literal:
        if value not in args:
            raise ScenarioError(key, value, "one of " + ", ".join(show(a) for a in args))
        return value
    if hint is float:
        return convert(key, value, "float")
    if hint is bool:
        return convert(key, value, "bool")
    if hint is int:
        return convert(key, value, "int")
    if hint is str:
        return convert(key, value, "str")
    if origin in (tuple, list, Sequence):
        if not isinstance(value, list):
            raise ScenarioError(key, value, "a list")
        inner = args[0] if args else Any
        items = [_coerce_to_hint(f"{key}[{i}]", v, inner) for i, v in enumerate(value)]
        if origin is tuple and args and args[-1] is not Ellipsis and len(args) != len(items):
            raise ScenarioError(key, value, f"a list of {len(args)} items")
        return tuple(items)
    return value


MAX_DELAY_TICKS = 100


def _controller(t: Table, default_delay: int = 0) -> ControllerSpec:
    kind = t.choice("type", CONTROLLER_TYPES, "backstepping")
    delay = t.get("delay_ticks", "int", default_delay)
    require(t.key("delay_ticks"), delay, 0 <= delay <= MAX_DELAY_TICKS,
           f"an integer in [0, {MAX_DELAY_TICKS}] (control ticks between a sample and the valves)")
    options_cls = _controller_options_cls(t.key("type"), kind)
    if options_cls is None:  # no controllers installed yet: keep the options unvalidated
        return ControllerSpec(kind, tuple((k, v) for k, v in t.data.items() if k not in ("type", "delay_ticks")),
                              delay)
    return ControllerSpec(kind, _dataclass_table(t, options_cls, skip=("type", "delay_ticks")), delay)


def _controller_options_cls(key: str, kind: str):
    try:
        from orthosim.control import controller_options
    except ImportError:
        return None
    try:
        return controller_options(kind)
    except (ValueError, KeyError) as exc:
        raise ScenarioError(key, kind, f"a controller type the control package knows ({exc})") from None


def _sensor_config_cls():
    try:
        from orthosim.control.sensors import SensorConfig
    except ImportError:
        return None
    return SensorConfig


def _sensors(t: Table) -> tuple[tuple[str, Any], ...]:
    cls = _sensor_config_cls()
    if cls is None:
        return tuple(t.data.items())
    return _dataclass_table(t, cls)


def _plant(t: Table, world: str) -> tuple[tuple[str, Any], ...]:
    """`[plant]`, with the realistic world's plant-side keys under the file's (`uncertainty.REALISTIC_PLANT`)."""
    from orthosim.actuator import CONFIG_KEYS, PneumaticParams
    from orthosim.actuator.params import plant_value

    t.reject_unknown(CONFIG_KEYS + PLANT_KEYS)
    values = {name: t.get(name, "floats" if name == "valve_area" else "float") for name in t.data}
    for name, value in values.items():
        try:
            if name in PLANT_KEYS:
                plant_value(name, value)
            else:
                PneumaticParams().with_values(**{name: value})
        except ValueError as exc:
            raise ScenarioError(t.key(name), message=f"{t.key(name)}: {exc}") from None
    if world == "realistic":
        from orthosim.sims.input.uncertainty import REALISTIC_PLANT

        values = {**REALISTIC_PLANT, **values}
    return tuple(values.items())


def _line(plant: tuple[tuple[str, Any], ...]) -> tuple[float, float]:
    """`[plant]`'s pneumatic line (length, inner diameter), m, each the plant's default where not given."""
    values = dict(plant)
    return float(values.get("line_length", 0.0)), float(values.get("line_diameter", DEFAULT_LINE_DIAMETER_M))


def _checks(t: Table) -> tuple[Threshold, ...]:
    """`[checks]`: `metric = "OP NUMBER"` or a list of them (sims/input/thresholds.py), metrics of CHECKABLE_METRICS."""
    from orthosim.sims.output.metrics import CHECKABLE_METRICS

    for name, raw in t.data.items():
        thresholds.refuse_bound_in_key(t.key(name), raw, CHECKABLE_METRICS)
    t.reject_unknown(CHECKABLE_METRICS)
    return tuple(th for name, raw in t.data.items() for th in thresholds.parse(t.key(name), name, raw, "scenario"))


def validate(data: Mapping[str, Any], *, default_name: str = "scenario", source: str | None = None) -> Scenario:
    """Turn a parsed TOML document into a `Scenario`; raises `ScenarioError` naming the key."""
    try:
        return _validate(data, default_name, source)
    except ScenarioError as exc:
        raise (exc.sourced(source) if source else exc) from None


def _validate(data: Mapping[str, Any], default_name: str, source: str | None) -> Scenario:
    top = Table(dict(data), "")
    top.reject_unknown(_TOP_KEYS)
    name = top.get("name", "str", default_name)
    description = top.get("description", "str", "")
    model = top.get("model", "str", "bench")
    if not model.strip():
        raise ScenarioError("model", model, "a built-in model name (" + ", ".join(BUILTIN_MODELS)
                            + ") or a path to an MJCF file")
    duration = top.get("duration_s", "float")
    _positive_time("duration_s", duration)
    seed = top.get("seed", "int", 0)
    require("seed", seed, 0 <= seed < 2**63, "an integer in [0, 2^63)")
    rate = top.get("control_rate_hz", "float", 2000.0)
    require("control_rate_hz", rate, 10 <= rate <= 1e6, "a rate in [10, 1e6] Hz")
    settle = top.get("settle_s", "float", 0.2)
    require("settle_s", settle, 0 <= settle <= 60, "a duration in [0, 60] s")
    nyquist = rate / 2

    wearer = model in WEARER_MODELS
    world = top.choice("world", WORLDS, DEFAULT_WORLD)
    for other in (_BENCH_ONLY_KEYS if wearer else _WEARER_ONLY_KEYS):
        if top.has(other):
            raise ScenarioError(other, message=f"{other} is not used with model = \"{model}\" ("
                                + ("the suppression strategy sets the force and stiffness; the wearer "
                                   "moves the arm" if wearer else
                                   "it needs a model with a wearer, e.g. \"forearm_orthosis\"") + ")")

    metrics = top.sub("metrics")
    metrics.reject_unknown(("transient_s", "lock_on_s") if wearer else ("transient_s",))
    lock_on = metrics.get("lock_on_s", "float", 2.0)
    if wearer:
        require("metrics.lock_on_s", lock_on, 0 <= lock_on < duration,
               f"a time in [0, duration_s = {duration:g}) s")
    # wearer runs: air, peak force and clipping use the lock-on window too unless told otherwise
    transient = metrics.get("transient_s", "float", lock_on if wearer else 0.5)
    require("metrics.transient_s", transient, 0 <= transient < duration,
           f"a time in [0, duration_s = {duration:g}) s")

    reference = top.sub("reference")
    reference.reject_unknown(("force", "stiffness"))
    force = _force(reference.sub("force"), nyquist)
    if force.kind == "chirp" and force.sweep_s is None:
        force = dataclasses.replace(force, sweep_s=duration)
    stiffness = _stiffness(reference.sub("stiffness"), nyquist)

    orthosis = top.sub("orthosis")
    if not wearer:
        for other in _ORTHOSIS_WEARER_KEYS:
            if orthosis.has(other):
                raise ScenarioError(orthosis.key(other), message=f"{orthosis.key(other)} is only used "
                                    f"with a model that has a wearer, e.g. model = \"forearm_orthosis\"")
    orthosis.reject_unknown(("mode",) + (_ORTHOSIS_WEARER_KEYS if wearer else ()))
    mode = orthosis.choice("mode", ORTHOSIS_MODES, "active")
    extra: dict[str, Any] = {}
    if wearer:
        extra = _wearer(top, orthosis)
        extra["lock_on_s"] = lock_on

    plant = _plant(top.sub("plant"), world)
    controller = _controller(top.sub("controller"), _world_delay(world))
    return Scenario(
        name=name, description=description, duration_s=duration, model=model, seed=seed,
        control_rate_hz=rate, settle_s=settle, transient_s=transient,
        physics=_physics(top.sub("physics")), force=force, stiffness=stiffness,
        load=_load(top.sub("load"), nyquist), controller=dataclasses.replace(controller, line_m=_line(plant)),
        sensors=_sensors(top.sub("sensors")), orthosis_mode=mode, plant=plant,
        checks=_checks(top.sub("checks")), source=source, world=world, **extra,
        **_robustness(top, duration, world, wearer),
    )


def _world_delay(world: str) -> int:
    """`controller.delay_ticks` unless the file gives it: 0, or the realistic world's tick."""
    if world == "ideal":
        return 0
    from orthosim.sims.input.uncertainty import REALISTIC_DELAY_TICKS

    return REALISTIC_DELAY_TICKS


def _robustness(top: Table, duration_s: float, world: str, wearer: bool) -> dict[str, Any]:
    """`[uncertainty]` (with the realistic world's ranges under it) and `[[faults]]` (sims/input/uncertainty.py,
    sims/input/faults.py), only when given."""
    out: dict[str, Any] = {}
    if top.has("uncertainty") or world == "realistic":
        from orthosim.sims.input.uncertainty import parse, world_table

        table = top.data.get("uncertainty")
        out["uncertainty"] = parse(table if world == "ideal" else world_table(table, wearer))
    if top.has("faults"):
        from orthosim.sims.input.faults import parse_faults

        out["faults"] = parse_faults(top.data["faults"], duration_s)
    return out


def _wearer_classes():
    try:
        from orthosim.sims.input import wearer
    except ImportError:
        return None, None
    return wearer.TremorConfig, wearer.VoluntaryConfig


def _estimator_options_cls(key: str, kind: str):
    try:
        from orthosim.control.tremor_estimation import estimator_options
    except ImportError:
        return None
    try:
        return estimator_options(kind)
    except (ValueError, KeyError) as exc:
        raise ScenarioError(key, kind, f"an estimator the estimation package knows ({exc})") from None


def _typed_table(t: Table, cls) -> tuple[tuple[str, Any], ...]:
    """Validate against `cls` (a dataclass) if it is available, else keep the table as given."""
    return tuple(t.data.items()) if cls is None else _dataclass_table(t, cls)


def _made(t: Table, cls):
    """An instance of a suppression options dataclass from a validated table."""
    return cls(**dict(_dataclass_table(t, cls)))


def _wearer(top: Table, orthosis: Table) -> dict[str, Any]:
    """[tremor], [voluntary], [orthosis] strategy/estimator/profile/cancel and baseline."""
    from orthosim.control.suppression import CancelGains, StiffnessProfile
    from orthosim.control.torque_observer import TorqueOptions

    tremor_cls, voluntary_cls = _wearer_classes()
    strategy = orthosis.choice("strategy", STRATEGIES, "torque")
    # orthosis.estimator = "wflc" (shorthand) or a table [orthosis.estimator] with kind and options
    raw = orthosis.data.get("estimator", {})
    if isinstance(raw, str):
        raw = {"kind": raw}
    est = Table(raw, orthosis.key("estimator"))
    kind = est.choice("kind", ESTIMATORS, "wflc")
    est_opts = Table({k: v for k, v in est.data.items() if k != "kind"}, est.path)
    options_cls = _estimator_options_cls(est.key("kind"), kind)
    baseline = top.get("baseline", "str", "auto")
    if not baseline.strip():
        raise ScenarioError("baseline", baseline, '"auto", "none" or the folder of an orthosis-off run')
    cuffs = None
    if top.has("cuffs"):
        from orthosim.sims.input.soft_tissue import parse as parse_cuffs

        cuffs = parse_cuffs(top.data["cuffs"])
    return dict(cuffs=cuffs,
        tremor=_typed_table(top.sub("tremor"), tremor_cls),
        voluntary=_typed_table(top.sub("voluntary"), voluntary_cls),
        strategy=strategy, estimator=kind, estimator_options=_typed_table(est_opts, options_cls),
        profile=_made(orthosis.sub("profile"), StiffnessProfile),
        cancel=_made(orthosis.sub("cancel"), CancelGains),
        torque=_made(orthosis.sub("torque"), TorqueOptions),
        baseline=baseline,
    )


# ----------------------------------------------------------------------------------------------------
# Loading files, built-ins and overrides


def builtin_names() -> list[str]:
    """Names of the built-in scenarios (files in sims/scenarios/)."""
    return builtin_stems(SCENARIO_DIR)


def resolve(name_or_path: str | Path) -> Path:
    """The TOML file of a built-in name or a path."""
    return resolve_file(str(name_or_path), SCENARIO_DIR, "scenario")


def parse_override(text: str) -> tuple[list[str], Any]:
    """`key.path=value` → (["key", "path"], value). The value is a TOML literal (`10`, `"smc"`,
    `[1, 2]`, `true`); anything that is not valid TOML is taken as a string, so that a shell-stripped
    `controller.type=smc` works."""
    if "=" not in text:
        raise ScenarioError("--set", text, "KEY=VALUE with a dotted KEY, e.g. reference.force.amplitude_n=10")
    key, raw = text.split("=", 1)
    key = key.strip()
    parts = key.split(".")
    if not key or any(not p.strip() or not all(c.isalnum() or c in "_-" for c in p) for p in parts):
        raise ScenarioError("--set", text, "KEY=VALUE with a dotted KEY of the scenario file, "
                            "e.g. reference.force.amplitude_n=10")
    raw = raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return parts, value


def apply_overrides(data: dict[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """A copy of a parsed TOML document with `key.path=value` overrides applied."""
    import copy

    data = copy.deepcopy(data)
    for text in overrides:
        parts, value = parse_override(text)
        node = data
        for i, part in enumerate(parts[:-1]):
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                raise ScenarioError(".".join(parts[: i + 1]), child,
                                    f"a table to set '{'.'.join(parts)}' in")
            node = child
        node[parts[-1]] = value
    return data


def load_scenario(name_or_path: str | Path | None = None, overrides: Sequence[str] = ()) -> Scenario:
    """Load a built-in scenario by name (None: the default one) or a TOML file, apply `--set`
    overrides (`key.path=value`), validate. Raises `ScenarioError` naming the key."""
    path = resolve(DEFAULT_SCENARIO if name_or_path is None else name_or_path)
    data = apply_overrides(read_toml(path), overrides)
    try:
        return _validate(data, path.stem, str(path))
    except ScenarioError as exc:
        given = {".".join(parse_override(o)[0]): o for o in overrides}
        hit = [o for k, o in given.items() if exc.key == k or exc.key.startswith(k + "[")
               or exc.key.startswith(k + ".")]
        source = f"--set {hit[0]}" if hit else str(path)
        raise ScenarioError(exc.key, exc.given, exc.expected, source=source, message=str(exc)) from None


def describe(name: str) -> str:
    """The one-line description of a built-in scenario, without validating the rest."""
    try:
        data = read_toml(resolve(name))
    except ScenarioError as exc:
        return f"(unreadable: {exc})"
    return str(data.get("description", "")).strip().splitlines()[0] if data.get("description") else ""
