"""Uncertainty of the plant, the valves, the sensors, the delay and the wearer: the scenario table
`[uncertainty]`, sampled once per run.

    [uncertainty]
    seed = 3               # optional: the draw's seed (default: the scenario's seed)
    alpha = 0.15           # each of alpha_in, alpha_out, alpha_volume x U(1 - a, 1 + a)
    dead_volume = 0.3      # each chamber's dead volume x U(1 - v, 1 + v)
    discharge_coeff = 0.2  # x U(1 - c, 1 + c) (kept <= 1)
    supply_pressure = 0.1  # absolute supply pressure x U(1 - s, 1 + s) (kept > atm)
    friction = 3.0         # the cylinder tendon's frictionloss and damping x logU(1/f, f)
    sensor_noise = 3.0     # pressure and position noise sigma x U(1, n)
    # the wearer (models with a wearer): each x U(1 - w, 1 + w)
    wrist_inertia = 0.3    # the wrist's joint-space inertia (the hand segment's mass and inertia rescaled)
    wrist_stiffness = 0.3  # the wrist joint's passive stiffness
    wrist_damping = 0.3    # the wrist joint's passive damping
    elbow_inertia = 0.3    # the forearm segment's mass and inertia
    elbow_stiffness = 0.3  # the elbow joint's passive stiffness
    elbow_damping = 0.3    # the elbow joint's passive damping
    muscle_gain = 0.3      # each muscle's kp and kv (wrist and elbow drawn apart)
    # what the controller does not know
    valve_tau = 0.2        # the spool time constant x U(1 - t, 1 + t)
    valve_area = 0.1       # eq. 15's open area x U(1 - a, 1 + a)
    valve_dead_zone = 0.02  # eq. 15's dead-zone edge shifted by U(-d, d) (spool units)
    moment_arm = 0.1       # the cylinder pivots' dorsal offset x U(1 - m, 1 + m) (wearer models)
    pressure_offset_pa = 500.0   # each pressure sensor's offset + U(-o, o) Pa
    pressure_drift_pa_s = 10.0   # each pressure sensor's drift + U(-r, r) Pa/s
    delay_ticks = 2        # 0 … n extra ticks between sample and valves, each equally likely
    cuff_stiffness = 0.3   # the compliant cuffs' stiffness and damping x U(1 - c, 1 + c) ([cuffs])

Every key is optional and defaults to no perturbation (0, or 1 for the two factors). The draw is made
from `numpy.random.default_rng([seed, 0x756E63])`: always one uniform number per slot of `SLOTS`, in
that order (the nine plant factors alpha_in, alpha_out, alpha_volume, dead_volume_a, dead_volume_b,
discharge_coeff, supply_pressure, friction, sensor_noise; the wearer's eight; then valve_tau, valve_area,
valve_dead_zone_shift, moment_arm, the two offsets, the two drifts, delay_ticks, cuff_stiffness). New
slots are appended, never inserted, so an existing key's value for a given seed never changes, and
turning one key on or off leaves the others' values unchanged; the draw is independent of the
sensor-noise and tremor generators (which use the scenario seed directly). `world = "realistic"` puts
`REALISTIC_RANGES` under the file's keys (`world_table`).

Only the world changes: the model is compiled with the perturbed plugin config (on top of `[plant]`),
tendon friction, pivots, cuffs and wearer (`apply_to_spec`), the sensors get the scaled noise, offsets and
drifts (`sensor_config`), the loop the delay (`delay_ticks`), while the controller, the desired pressures
and the suppression strategy keep the nominal parameters (`nominal_params`), the orthosis the nominal
cuff geometry (`loop.orthosis_geometry`), and none reads the wearer. `orthosim montecarlo` varies
`seed`. The issue's ranges are `ISSUE_RANGES` (docs/robustness.md).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

#: The ranges of the robustness issue (alpha: ±15 %, our choice; the issue names no number).
ISSUE_RANGES = {"alpha": 0.15, "dead_volume": 0.3, "discharge_coeff": 0.2, "supply_pressure": 0.1,
                "friction": 3.0, "sensor_noise": 3.0}
#: `world = "realistic"` (docs/robustness.md, "The realistic world"): these `[uncertainty]` ranges under the
#: file's own (the wearer's only with a wearer model), `REALISTIC_PLANT` under its `[plant]` and
#: `controller.delay_ticks` = 1 unless given. All
#: [est]: valve spread between units, residual offset of sensors zeroed at atmosphere, warm-up drift.
REALISTIC_RANGES = {"valve_tau": 0.2, "valve_area": 0.1, "valve_dead_zone": 0.02, "pressure_offset_pa": 500.0,
                    "pressure_drift_pa_s": 10.0}
REALISTIC_WEARER = 0.3
REALISTIC_DELAY_TICKS = 1
#: `world = "realistic"`'s plant-side `[plant]` keys (under the file's own): each valve's null leakage, 1e-8 m²
#: per port, 0.5 % of its full open area (eq. 15 at |z| = 1: 2.0e-6 m²) [est]. Not the pneumatic line, a
#: scenario option: the forearm line doubles a batch's run time (docs/robustness.md).
REALISTIC_PLANT = {"valve_leak_area": 1e-8}
#: The wearer's keys (models with a wearer only).
WEARER_KEYS = ("wrist_inertia", "wrist_stiffness", "wrist_damping", "elbow_inertia", "elbow_stiffness",
               "elbow_damping", "muscle_gain")
#: Every key but `seed`: (kind, largest value). "relative": a half-width x, the value × U(1 − x, 1 + x);
#: "factor": f ≥ 1; "absolute": a half-width d in the key's unit, the value + U(−d, d); "ticks": an integer.
_KEYS = {
    "alpha": ("relative", 0.5), "dead_volume": ("relative", 0.9), "discharge_coeff": ("relative", 0.9),
    "supply_pressure": ("relative", 0.5), "friction": ("factor", 100.0), "sensor_noise": ("factor", 100.0),
    **{k: ("relative", 0.9) for k in WEARER_KEYS},
    "valve_tau": ("relative", 0.9), "valve_area": ("relative", 0.9), "valve_dead_zone": ("absolute", 0.5),
    "moment_arm": ("relative", 0.5), "pressure_offset_pa": ("absolute", 1e5),
    "pressure_drift_pa_s": ("absolute", 1e4), "delay_ticks": ("ticks", 100), "cuff_stiffness": ("relative", 0.9),
}
_EXPECTED = {"relative": "a relative half-width in [0, {hi:g}] (the value is multiplied by U(1 - x, 1 + x))",
             "factor": "a factor in [1, {hi:g}]",
             "absolute": "a half-width in [0, {hi:g}] (the value is shifted by U(-d, d))",
             "ticks": "an integer in [0, {hi:g}] (0 … n extra control ticks, each equally likely)"}
KEYS = ("seed",) + tuple(_KEYS)
_STREAM = 0x756E63  # "unc": keeps this generator apart from the scenario seed's other uses

#: The draw: one uniform number x per slot, in this order, always all of them (append, never reorder:
#: an existing slot's value for a seed must not change). (Draw field, `[uncertainty]` key, law):
#: "sym" 1 + r·(2x − 1), "log" exp(ln f·(2x − 1)), "up" 1 + (n − 1)·x, "pm" r·(2x − 1),
#: "ticks" ⌊x·(n + 1)⌋.
SLOTS = (
    ("alpha_in", "alpha", "sym"), ("alpha_out", "alpha", "sym"), ("alpha_volume", "alpha", "sym"),
    ("dead_volume_a", "dead_volume", "sym"), ("dead_volume_b", "dead_volume", "sym"),
    ("discharge_coeff", "discharge_coeff", "sym"), ("supply_pressure", "supply_pressure", "sym"),
    ("friction", "friction", "log"), ("sensor_noise", "sensor_noise", "up"),
    ("wrist_inertia", "wrist_inertia", "sym"), ("wrist_stiffness", "wrist_stiffness", "sym"),
    ("wrist_damping", "wrist_damping", "sym"), ("elbow_inertia", "elbow_inertia", "sym"),
    ("elbow_stiffness", "elbow_stiffness", "sym"), ("elbow_damping", "elbow_damping", "sym"),
    ("wrist_muscle_gain", "muscle_gain", "sym"), ("elbow_muscle_gain", "muscle_gain", "sym"),
    ("valve_tau", "valve_tau", "sym"), ("valve_area", "valve_area", "sym"),
    ("valve_dead_zone_shift", "valve_dead_zone", "pm"), ("moment_arm", "moment_arm", "sym"),
    ("pressure_offset_a_pa", "pressure_offset_pa", "pm"), ("pressure_offset_b_pa", "pressure_offset_pa", "pm"),
    ("pressure_drift_a_pa_s", "pressure_drift_pa_s", "pm"), ("pressure_drift_b_pa_s", "pressure_drift_pa_s", "pm"),
    ("delay_ticks", "delay_ticks", "ticks"), ("cuff_stiffness", "cuff_stiffness", "sym"),
)
_MULTIPLIERS = ("sym", "log", "up")


@dataclass(frozen=True)
class Uncertainty:
    """Validated `[uncertainty]` ranges (see the module docstring)."""

    seed: int | None = None
    alpha: float = 0.0
    dead_volume: float = 0.0
    discharge_coeff: float = 0.0
    supply_pressure: float = 0.0
    wrist_inertia: float = 0.0
    wrist_stiffness: float = 0.0
    wrist_damping: float = 0.0
    elbow_inertia: float = 0.0
    elbow_stiffness: float = 0.0
    elbow_damping: float = 0.0
    muscle_gain: float = 0.0
    friction: float = 1.0
    sensor_noise: float = 1.0
    valve_tau: float = 0.0
    valve_area: float = 0.0
    valve_dead_zone: float = 0.0
    moment_arm: float = 0.0
    pressure_offset_pa: float = 0.0
    pressure_drift_pa_s: float = 0.0
    delay_ticks: int = 0
    cuff_stiffness: float = 0.0

    @property
    def active(self) -> bool:
        return any(getattr(self, k) != (1.0 if kind == "factor" else 0) for k, (kind, _) in _KEYS.items())

    @property
    def wearer(self) -> bool:
        """A wearer key is set (the model must then have a wearer)."""
        return any(getattr(self, k) != 0.0 for k in WEARER_KEYS)


@dataclass(frozen=True)
class Draw:
    """One run's sampled plant, wearer and sensors: multiplicative factors (1 = nominal) and additive
    shifts (0 = nominal: the dead-zone shift in spool units, the sensor offsets and drifts, the extra
    delay in ticks)."""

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
    wrist_inertia: float = 1.0
    wrist_stiffness: float = 1.0
    wrist_damping: float = 1.0
    elbow_inertia: float = 1.0
    elbow_stiffness: float = 1.0
    elbow_damping: float = 1.0
    wrist_muscle_gain: float = 1.0
    elbow_muscle_gain: float = 1.0
    valve_tau: float = 1.0
    valve_area: float = 1.0
    valve_dead_zone_shift: float = 0.0
    moment_arm: float = 1.0
    pressure_offset_a_pa: float = 0.0
    pressure_offset_b_pa: float = 0.0
    pressure_drift_a_pa_s: float = 0.0
    pressure_drift_b_pa_s: float = 0.0
    delay_ticks: int = 0
    cuff_stiffness: float = 1.0

    def as_dict(self) -> dict[str, float]:
        return {f"{k}_factor" if k in _FACTOR_FIELDS else k: v for k, v in dataclasses.asdict(self).items()}


#: The Draw's fields, in slot order (montecarlo's runs.csv columns: `as_dict` names).
FIELD_NAMES = tuple(name for name, _, _ in SLOTS)
_FACTOR_FIELDS = frozenset(name for name, _, law in SLOTS if law in _MULTIPLIERS)


def parse(table: Any, key: str = "uncertainty") -> Uncertainty:
    """Validate a `[uncertainty]` table; raises `ScenarioError` naming the key."""
    from orthosim.sims.input.toml_table import ScenarioError, Table

    t = Table(table, key)
    t.reject_unknown(KEYS)
    values: dict[str, Any] = {}
    if t.has("seed"):
        seed = t.get("seed", "int")
        if not 0 <= seed < 2**63:
            raise ScenarioError(t.key("seed"), seed, "an integer in [0, 2^63)")
        values["seed"] = seed
    for name, (kind, hi) in _KEYS.items():
        if t.has(name):
            v = t.get(name, "int" if kind == "ticks" else "float")
            if not (1 if kind == "factor" else 0) <= v <= hi:
                raise ScenarioError(t.key(name), v, _EXPECTED[kind].format(hi=hi))
            values[name] = v
    return Uncertainty(**values)


def world_table(table: Any, wearer: bool) -> Any:
    """The realistic world's `[uncertainty]` table: `REALISTIC_RANGES` (and the wearer's ±30 % with a
    wearer model) under the file's `table` (a dict, or None when the file has none)."""
    ranges: dict[str, Any] = dict(REALISTIC_RANGES)
    if wearer:
        ranges.update({k: REALISTIC_WEARER for k in WEARER_KEYS})
    if table is None:
        return ranges
    return {**ranges, **table} if isinstance(table, dict) else table  # a non-table is parse's error


def _value(law: str, x: float, r: float):
    if law == "sym":
        return float(1.0 + r * (2.0 * x - 1.0))
    if law == "log":
        return float(math.exp(math.log(r) * (2.0 * x - 1.0)))
    if law == "up":
        return float(1.0 + (r - 1.0) * x)
    if law == "pm":
        return float(r * (2.0 * x - 1.0))
    return min(int(x * (r + 1)), int(r))  # "ticks"


def sample(scenario) -> Draw | None:
    """The run's draw (None when the scenario has no active `[uncertainty]`)."""
    u = getattr(scenario, "uncertainty", None)
    if u is None or not u.active:
        return None
    seed = scenario.seed if u.seed is None else u.seed
    x = np.random.default_rng([seed, _STREAM]).random(len(SLOTS))
    return Draw(seed=seed, **{name: _value(law, xi, getattr(u, key)) for (name, key, law), xi in zip(SLOTS, x)})


_PLANT_FACTORS = ("alpha_in", "alpha_out", "alpha_volume", "dead_volume_a", "dead_volume_b",
                  "discharge_coeff", "supply_pressure", "valve_tau")
#: The config keys a draw perturbs (what `nominal_params` puts back).
_PLANT_KEYS = _PLANT_FACTORS + ("valve_area",)


def perturbed_area(coeffs, scale: float, shift: float) -> tuple[float, ...]:
    """Eq. 15's coefficients (a, b, c, d, f, g, h) of a valve whose open area is `scale` × the nominal one
    and whose dead zone ends `shift` (spool units) later: the polynomial a…f × scale, and
    h → h − g·shift, which moves the tanh's centre |z| = −h/g by `shift`."""
    a, b, c, d, f, g, h = coeffs
    return (a * scale, b * scale, c * scale, d * scale, f * scale, g, h - g * shift)


def perturbed_params(nominal, draw: Draw):
    """The true plant's `PneumaticParams` for a draw, from the nominal ones."""
    from orthosim.actuator.params import _KEY_CONCERN

    values = {}
    for key in _PLANT_FACTORS:
        values[key] = getattr(getattr(nominal, _KEY_CONCERN[key]), key) * getattr(draw, key)
    values["discharge_coeff"] = min(values["discharge_coeff"], 1.0)
    atm = nominal.supply.atm_pressure
    values["supply_pressure"] = max(values["supply_pressure"], 1.05 * atm)
    if draw.valve_area != 1.0 or draw.valve_dead_zone_shift != 0.0:
        values["valve_area"] = perturbed_area(nominal.valve.valve_area, draw.valve_area,
                                              draw.valve_dead_zone_shift)
    try:
        return nominal.with_values(**values)
    except ValueError as exc:
        from orthosim.sims.input.scenario import ScenarioError

        raise ScenarioError("uncertainty", message=f"uncertainty: the draw (seed {draw.seed}) gives an "
                            f"impossible plant: {exc}") from None


def apply_to_spec(spec, scenario) -> Draw | None:
    """Perturb a model spec in place (after `[plant]`): plugin config, the cylinder tendon's friction and
    the wearer."""
    from orthosim.actuator import PneumaticParams

    draw = sample(scenario)
    if draw is None:
        return None
    perturbed_params(PneumaticParams.from_spec(spec), draw).write_spec(spec)
    if draw.friction != 1.0:
        for tendon in cylinder_tendons(spec):
            tendon.frictionloss = tendon.frictionloss * draw.friction
            tendon.damping = [d * draw.friction for d in tendon.damping]
    if scenario.uncertainty.wearer:
        apply_wearer(spec, draw)
    if scenario.uncertainty.moment_arm:
        if not scenario.has_wearer:
            from orthosim.sims.input.scenario import ScenarioError

            raise ScenarioError("uncertainty.moment_arm", message="uncertainty.moment_arm needs a model with a "
                                "wearer (the cylinder's pivots on the cuffs), e.g. model = \"forearm_orthosis\"")
        scale_moment_arm(spec, draw.moment_arm)
    if scenario.uncertainty.cuff_stiffness:
        scale_cuffs(spec, scenario, draw.cuff_stiffness)
    return draw


def scale_cuffs(spec, scenario, factor: float) -> None:
    """Every compliant cuff coupling's stiffness and damping × factor (the same tissue, firmer or softer;
    its damping keeps its loss factor)."""
    from orthosim.sims.input.scenario import ScenarioError
    from orthosim.sims.input.soft_tissue import COUPLINGS, CUFFS, joint_name

    if scenario.cuffs is None or not scenario.cuffs.compliant:
        raise ScenarioError("uncertainty.cuff_stiffness", message="uncertainty.cuff_stiffness needs compliant "
                            "cuffs (cuffs.compliant = true)")
    for cuff in CUFFS:
        for coupling, _, _ in COUPLINGS:
            joint = spec.joint(joint_name(cuff, coupling))
            joint.stiffness = joint.stiffness * factor
            joint.damping = joint.damping * factor


def scale_moment_arm(spec, factor: float) -> None:
    """The cylinder's pivots mounted `factor` × as far dorsally: each site on the cylinder tendon's path
    (and a body of the same parent at the site, the barrel or the rod) at `factor` × its z offset from its
    body's axis. With both pivots 3 cm dorsal of the bones' axes (models/README.md), the moment arm about the
    wrist at neutral is × factor."""
    for tendon in cylinder_tendons(spec):
        for wrap in tendon.path:
            if wrap.type != mujoco.mjtWrap.mjWRAP_SITE:
                continue
            site = wrap.target
            for body in site.parent.bodies:
                if np.array_equal(body.pos, site.pos):
                    body.pos = [body.pos[0], body.pos[1], body.pos[2] * factor]
            site.pos = [site.pos[0], site.pos[1], site.pos[2] * factor]


#: The wearer's two joints, by the muscle that drives each (loop.WEARER_ACTUATORS).
WEARER_JOINTS = (("wrist", "wrist_muscle"), ("elbow", "elbow_muscle"))


def _wearer_joints(spec) -> dict[str, tuple]:
    """{"wrist" | "elbow": (muscle actuator, joint, segment body)} of a spec; `ScenarioError` naming the
    first wearer key when the model has no wearer."""
    from orthosim.sims.input.scenario import ScenarioError

    out = {}
    for side, muscle in WEARER_JOINTS:
        act = spec.actuator(muscle)
        joint = None if act is None else spec.joint(act.target)
        if joint is None or act.biastype != mujoco.mjtBias.mjBIAS_AFFINE:
            raise ScenarioError(f"uncertainty.{side}_inertia", message=f"uncertainty: the wearer keys "
                                f"({', '.join(WEARER_KEYS)}) need a model with a wearer whose '{muscle}' is a "
                                f"position actuator on a joint (e.g. model = \"forearm_orthosis\")")
        if not joint.parent.explicitinertial:
            raise ScenarioError(f"uncertainty.{side}_inertia", message=f"uncertainty.{side}_inertia: body "
                                f"'{joint.parent.name}' needs an explicit <inertial> to be rescaled")
        out[side] = (act, joint, joint.parent)
    return out


def segment_axis_inertia(model, body: int, joint: int) -> float:
    """A body's own inertia about a hinge joint of it, kg·m² (its term in the joint-space inertia):
    a·I·a + m·(|r|² − (a·r)²), in the body frame, with r from the joint to the body's COM."""
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, model.body_iquat[body])
    rot = rot.reshape(3, 3)
    inertia = rot @ np.diag(model.body_inertia[body]) @ rot.T
    a = model.jnt_axis[joint] / np.linalg.norm(model.jnt_axis[joint])
    r = model.body_ipos[body] - model.jnt_pos[joint]
    return float(a @ inertia @ a + model.body_mass[body] * (r @ r - (a @ r) ** 2))


def joint_space_inertia(model, joint: int, qpos=None) -> float:
    """M[d, d] of a joint's dof at `qpos` (default qpos0), kg·m²."""
    data = mujoco.MjData(model)
    data.qpos[:] = model.qpos0 if qpos is None else qpos
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    dof = int(model.jnt_dofadr[joint])
    return float(full[dof, dof])


def _scale_segment(body, scale: float) -> None:
    body.mass = body.mass * scale
    if np.isnan(body.fullinertia[0]):
        body.inertia = body.inertia * scale
    else:
        body.fullinertia = body.fullinertia * scale


def apply_wearer(spec, draw: Draw) -> None:
    """The wearer's factors on a spec (docs/robustness.md, "Wearer"): the wrist's joint-space inertia
    (the hand segment's mass and inertia × s, s = 1 + (f − 1)·M_ww/M_hand, so M_ww × f exactly: the cuff
    and the rod keep theirs), the forearm segment's mass and inertia, each joint's passive stiffness
    and damping, each muscle's kp and kv."""
    from orthosim.sims.input.scenario import ScenarioError

    joints = _wearer_joints(spec)
    if draw.wrist_inertia != 1.0:
        _, joint, body = joints["wrist"]
        model = spec.compile()
        j = int(model.joint(joint.name).id)
        whole = joint_space_inertia(model, j)
        own = segment_axis_inertia(model, int(model.jnt_bodyid[j]), j)
        scale = 1.0 + (draw.wrist_inertia - 1.0) * whole / own
        if not scale > 0:
            raise ScenarioError("uncertainty.wrist_inertia", message=f"uncertainty.wrist_inertia: a factor "
                                f"{draw.wrist_inertia:.4g} needs the hand segment below zero mass "
                                f"(it carries {own / whole:.1%} of the wrist's inertia)")
        _scale_segment(body, scale)
    if draw.elbow_inertia != 1.0:
        _scale_segment(joints["elbow"][2], draw.elbow_inertia)
    for side in ("wrist", "elbow"):
        act, joint, _ = joints[side]
        joint.stiffness = joint.stiffness * getattr(draw, f"{side}_stiffness")
        joint.damping = joint.damping * getattr(draw, f"{side}_damping")
        gain = getattr(draw, f"{side}_muscle_gain")
        act.gainprm = [g * gain if i == 0 else g for i, g in enumerate(act.gainprm)]
        act.biasprm = [b * gain if i in (1, 2) else b for i, b in enumerate(act.biasprm)]


def wearer_values(model) -> dict[str, float]:
    """The wearer a compiled model carries (metrics.json `uncertainty.wearer`): per joint its joint-space
    inertia at qpos0 (kg·m²), passive stiffness (N·m/rad) and damping (N·m·s/rad), its muscle's kp and kv."""
    out = {}
    for side, muscle in WEARER_JOINTS:
        a = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, muscle)
        if a < 0:
            return {}
        j = int(model.actuator_trnid[a, 0])
        out[f"{side}_inertia_kg_m2"] = joint_space_inertia(model, j)
        out[f"{side}_stiffness_n_m_per_rad"] = float(model.jnt_stiffness[j])
        out[f"{side}_damping_n_m_s_per_rad"] = float(model.dof_damping[int(model.jnt_dofadr[j])])
        out[f"{side}_muscle_kp_n_m_per_rad"] = float(model.actuator_gainprm[a, 0])
        out[f"{side}_muscle_kv_n_m_s_per_rad"] = float(-model.actuator_biasprm[a, 2])
    return out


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

    spec = mujoco.MjSpec.from_file(str(scenario.model_path()))
    nominal = PneumaticParams.from_spec(spec)
    if scenario.plant_params:
        nominal = nominal.with_values(**scenario.plant_params)
    from orthosim.actuator.params import _KEY_CONCERN

    return true_params.with_values(**{k: getattr(getattr(nominal, _KEY_CONCERN[k]), k) for k in _PLANT_KEYS})


def sensor_config(scenario):
    """The scenario's `SensorConfig` with the draw's sensor-noise factor, and its pressure offsets and
    drifts added to the configured ones."""
    from orthosim.control.sensors import SensorConfig

    config = SensorConfig(**dict(scenario.sensors))
    draw = sample(scenario)
    if draw is None:
        return config
    changes: dict[str, Any] = {}
    if draw.sensor_noise != 1.0:
        changes.update(pressure_noise_pa=config.pressure_noise_pa * draw.sensor_noise,
                       position_noise_m=config.position_noise_m * draw.sensor_noise)
    offset, drift = (draw.pressure_offset_a_pa, draw.pressure_offset_b_pa), (draw.pressure_drift_a_pa_s,
                                                                             draw.pressure_drift_b_pa_s)
    if any(offset):
        changes["pressure_offset_pa"] = tuple(c + o for c, o in zip(config.pressure_offset_pa, offset))
    if any(drift):
        changes["pressure_drift_pa_s"] = tuple(c + o for c, o in zip(config.pressure_drift_pa_s, drift))
    return dataclasses.replace(config, **changes) if changes else config


def delay_ticks(scenario) -> int:
    """The run's delay between a sample and the valves: `controller.delay_ticks` plus the draw's."""
    draw = sample(scenario)
    return scenario.controller.delay_ticks + (0 if draw is None else draw.delay_ticks)


def describe(scenario, true_params=None, model=None) -> dict[str, Any] | None:
    """metrics.json's `uncertainty` section: the ranges, the draw's factors, the true plant values and,
    with `model` and wearer keys, the true wearer (`wearer_values`)."""
    draw = sample(scenario)
    if draw is None:
        return None
    out: dict[str, Any] = {"ranges": dataclasses.asdict(scenario.uncertainty), **draw.as_dict()}
    if true_params is not None:
        from orthosim.actuator.params import _KEY_CONCERN

        out["plant"] = {k: getattr(getattr(true_params, _KEY_CONCERN[k]), k) for k in _PLANT_KEYS}
    if model is not None and scenario.uncertainty.wearer:
        out["wearer"] = wearer_values(model)
    return out


__all__ = ["Draw", "FIELD_NAMES", "ISSUE_RANGES", "REALISTIC_DELAY_TICKS", "REALISTIC_PLANT", "REALISTIC_RANGES", "SLOTS", "Uncertainty", "WEARER_KEYS", "apply_to_spec",
           "apply_wearer", "describe", "joint_space_inertia", "nominal_params", "parse", "perturbed_params",
           "sample", "segment_axis_inertia", "sensor_config", "wearer_values", "world_table"]
