"""The closed loop: sampled-data control (zero-order hold) of a MuJoCo model with the pneumatic plugin.

One control tick (period dt = 1/control_rate_hz, default 0.5 ms):

1. read the true plant state at time t_k, all at one consistent stage (see `MujocoPlant.read`);
2. sensors → `Measurement`; the precomputed reference table → `Reference` (t_k);
3. `controller.step` → `ControlOutput`; valve commands and the load command go to `data.ctrl`;
4. the tick is recorded (state at t_k, commands applied from t_k);
5. `mj_step(nstep=N)` with N = dt / timestep physics steps; the commands are held (ZOH).

Every array has a leading batch axis B. `MujocoPlant` is the only Python code that touches MuJoCo per
tick (reset / read / apply / advance); a `mujoco.batch.Batch` plant with B simulations implements the
same four methods and `run_loop` drives it unchanged. The compiled bench loop (sims/engine/bench_tick.py)
runs these same ticks, the same calls, from compiled code; `simulate`'s `engine` chooses (`ENGINES`).

Run timing: ticks k = 0 … n−1 at t_k = (k − n_settle)·dt, i.e. from −settle_s (rounded to whole ticks,
so that one tick falls on t = 0 exactly) to duration_s (exclusive), with the references at their means
before t = 0 (`reference.py`). The chambers start at the desired mean pressures (eq. 17 at the initial
piston position), not at atmosphere; with `orthosis.mode = "off"` they start at atmosphere and both valves
are commanded to −1 (vented) throughout, with no controller.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from orthosim.actuator import PLUGIN_NAME, PneumaticParams
from orthosim.actuator.params import write_plant_keys
from orthosim.actuator.kernels import jit, jit_inline
from orthosim.control.types import ControlOutput, Measurement
from orthosim.sims.input.reference import ReferenceTable
from orthosim.sims.input.scenario import Scenario, ScenarioError

VENT_COMMAND = -1.0
#: Integrators whose step is mj_step1 + mj_step2 (MuJoCo: RK4 evaluates the dynamics four times).
_SINGLE_STAGE = frozenset(int(i) for i in (mujoco.mjtIntegrator.mjINT_EULER, mujoco.mjtIntegrator.mjINT_IMPLICIT,
                                           mujoco.mjtIntegrator.mjINT_IMPLICITFAST))
_INTEGRATORS = {"Euler": "mjINT_EULER", "RK4": "mjINT_RK4", "implicit": "mjINT_IMPLICIT",
                "implicitfast": "mjINT_IMPLICITFAST"}


class RunError(RuntimeError):
    """The run could not be set up or carried out (model does not load, plugin missing, …)."""


class SimulationDiverged(RunError):
    """The simulation blew up: a non-finite or out-of-bounds state, or a MuJoCo warning (bad qpos / qvel /
    qacc / ctrl, full contact or constraint buffers). The message names the time, the quantity and its
    value; `run_scenario` writes no files then (docs/robustness.md, "Guards")."""

    def __init__(self, time_s: float, quantity: str, value, detail: str = ""):
        self.time_s, self.quantity, self.value = float(time_s), quantity, value
        shown = f"{value:.6g}" if isinstance(value, (float, int, np.floating, np.integer)) else str(value)
        super().__init__(f"simulation diverged at t = {self.time_s:.4f} s: {quantity} = {shown}"
                         + (f" ({detail})" if detail else ""))


#: Simulated time between two guard checks (whole ticks, at least one: 10 ticks at 2 kHz); a blow-up is
#: named at the first check after it.
GUARD_INTERVAL_S = 0.005
#: MuJoCo warnings that end a run (MuJoCo resets or zeroes the state for the first four).
FATAL_WARNINGS = {
    "mjWARN_BADQACC": "bad qacc: MuJoCo reset the simulation",
    "mjWARN_BADQPOS": "bad qpos: MuJoCo reset the simulation",
    "mjWARN_BADQVEL": "bad qvel: MuJoCo reset the simulation",
    "mjWARN_BADCTRL": "bad ctrl (non-finite or huge): MuJoCo zeroed data.ctrl",
    "mjWARN_CONTACTFULL": "contact buffer full",
    "mjWARN_CNSTRFULL": "constraint buffer full",
}
#: Bounds beyond which the state counts as exploding: chamber pressure (absolute) above
#: GUARD_PRESSURE_SUPPLIES × supply or below −atm; |spool| above GUARD_SPOOL; |qvel| above GUARD_QVEL.
GUARD_PRESSURE_SUPPLIES = 10.0
GUARD_SPOOL = 10.0
GUARD_QVEL = 1e4


@jit_inline
def _guard_ok(warning_number, warning_idx, seen, act, lo, hi, qpos, qvel):
    """The guard's fast path: no new fatal warning, act within [lo, hi], qpos finite, |qvel| <= GUARD_QVEL
    (NaN fails every comparison)."""
    for j in range(warning_idx.shape[0]):
        if warning_number[warning_idx[j]] > seen[j]:
            return False
    for i in range(act.shape[0]):
        if not (act[i] >= lo[i] and act[i] <= hi[i]):
            return False
    for i in range(qpos.shape[0]):
        if not np.isfinite(qpos[i]):
            return False
    for i in range(qvel.shape[0]):
        if not abs(qvel[i]) <= GUARD_QVEL:
            return False
    return True


class Guard:
    """Cheap divergence checks on a `MujocoPlant` (B = 1): `check(time_s)` raises `SimulationDiverged`."""

    def __init__(self, plant: "MujocoPlant"):
        m, d = plant.model, plant.data
        self.data = d
        params = PneumaticParams.from_model(m, 0)
        atm = params.supply.atm_pressure
        self.p_lo, self.p_hi = -2 * atm, GUARD_PRESSURE_SUPPLIES * params.supply.supply_pressure - atm
        self.p_idx, self.z_idx = plant.pressure_idx, plant.spool_idx
        self.act_names = [f"act[{i}]" for i in range(m.na)]
        for j, c in enumerate("ab"):
            for off, what in enumerate(("gauge pressure (Pa)", "spool", "supply air drawn (kg)")):
                self.act_names[int(plant.pressure_idx[j]) + off] = f"chamber {c} {what}"
        self.q_names = [f"qpos[{i}]" for i in range(m.nq)]
        self.v_names = [f"qvel[{i}]" for i in range(m.nv)]
        for j in range(m.njnt):
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint {j}"
            self.q_names[int(m.jnt_qposadr[j])] = f"qpos of joint '{name}'"
            self.v_names[int(m.jnt_dofadr[j])] = f"qvel of joint '{name}'"
        self.warnings = [(int(getattr(mujoco.mjtWarning, w)), w, text) for w, text in FATAL_WARNINGS.items()]
        self.warning_idx = np.array([i for i, _, _ in self.warnings])
        # live views of MjData's arrays, looked up once
        self._warning_number, self._act, self._qpos, self._qvel = d.warning.number, d.act, d.qpos, d.qvel
        self.seen = self._warning_number[self.warning_idx].copy()
        self.bounds_lo = np.full(m.na, -1e300)  # finite: ±inf fail the fast path too
        self.bounds_hi = np.full(m.na, 1e300)
        self.bounds_lo[plant.pressure_idx], self.bounds_hi[plant.pressure_idx] = self.p_lo, self.p_hi
        self.bounds_lo[plant.spool_idx], self.bounds_hi[plant.spool_idx] = -GUARD_SPOOL, GUARD_SPOOL
        self.actuator_names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, i) or f"actuator {i}"
                               for i in range(m.nu)]
        #: `_guard_ok`'s arguments (a compiled loop calls it with them too)
        self.fast_args = (self._warning_number, self.warning_idx, self.seen, self._act, self.bounds_lo,
                          self.bounds_hi, self._qpos, self._qvel)

    def check(self, time_s: float) -> None:
        if not _guard_ok(*self.fast_args):
            self._diagnose(time_s)

    def _diagnose(self, time_s: float) -> None:
        d = self.data
        for (i, name, text), seen in zip(self.warnings, self.seen):
            if d.warning[i].number > seen:
                info = int(d.warning[i].lastinfo)
                where = (f"actuator '{self.actuator_names[info]}'" if name == "mjWARN_BADCTRL"
                         and 0 <= info < len(self.actuator_names) else f"lastinfo {info}")
                raise SimulationDiverged(time_s, f"MuJoCo warning {name}", int(d.warning[i].number),
                                         f"{text}; {where}")
        for arr, names in ((d.act, self.act_names), (d.qpos, self.q_names), (d.qvel, self.v_names)):
            ok = np.isfinite(arr)
            if not ok.all():
                i = int(np.argmin(ok))
                raise SimulationDiverged(time_s, names[i], float(arr[i]), "not finite")
        p = d.act[self.p_idx]
        bad = (p > self.p_hi) | (p < self.p_lo)
        if bad.any():
            i = int(self.p_idx[int(np.argmax(bad))])
            raise SimulationDiverged(time_s, self.act_names[i], float(d.act[i]),
                                     f"outside [{self.p_lo:.4g}, {self.p_hi:.4g}] Pa gauge: -atm to "
                                     f"{GUARD_PRESSURE_SUPPLIES:g} x supply absolute")
        z = np.abs(d.act[self.z_idx])
        if (z > GUARD_SPOOL).any():
            i = int(self.z_idx[int(np.argmax(z))])
            raise SimulationDiverged(time_s, self.act_names[i], float(d.act[i]), f"|spool| > {GUARD_SPOOL:g}")
        v = np.abs(d.qvel)
        if v.size and v.max() > GUARD_QVEL:
            i = int(np.argmax(v))
            raise SimulationDiverged(time_s, self.v_names[i], float(d.qvel[i]), f"|qvel| > {GUARD_QVEL:g}")


def make_guard(plant, nstep: int) -> "tuple[Guard | None, int, float]":
    """(guard, every, dt_tick): the plant's `Guard`, to check every `every` ticks (and on the last) with
    the time at the end of the tick, tick length `dt_tick` s. guard is None for plants without one
    MjData (e.g. a batch plant)."""
    if not isinstance(plant, MujocoPlant):
        return None, 1, 0.0
    dt_tick = nstep * float(plant.model.opt.timestep)
    return Guard(plant), max(1, round(GUARD_INTERVAL_S / dt_tick)), dt_tick


# ----------------------------------------------------------------------------------------------------
# Model


def build_model(scenario: Scenario) -> mujoco.MjModel:
    """Compile the scenario's model with its `[physics]` and `[plant]` overrides."""
    path = scenario.model_path()
    if not path.is_file():
        raise ScenarioError("model", scenario.model, f"a built-in model or an existing MJCF file "
                            f"(no file at {path})")
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except Exception as exc:  # noqa: BLE001 - MuJoCo raises ValueError or mujoco.FatalError
        raise RunError(f"cannot load model {path}: {exc}"
                       + ("" if PLUGIN_NAME not in str(exc) else
                          f" (is the {PLUGIN_NAME} plugin installed? `pip install -e .`)")) from None
    physics = scenario.physics
    if physics.timestep_s is not None:
        spec.option.timestep = physics.timestep_s
    if physics.integrator is not None:
        spec.option.integrator = getattr(mujoco.mjtIntegrator, _INTEGRATORS[physics.integrator])
    _write_act_integration(spec, physics)
    try:
        if scenario.plant_params:
            PneumaticParams.from_spec(spec).with_values(**scenario.plant_params).write_spec(spec)
        if scenario.plant_extras:  # the plant's alone (the controller keeps the nominal model)
            write_plant_keys(spec, scenario.plant_extras)
    except ValueError as exc:
        raise ScenarioError("plant", message=f"plant: {exc}") from None
    if scenario.cuffs is not None and scenario.cuffs.compliant:  # soft tissue under the cuffs
        from orthosim.sims.input.soft_tissue import attach

        attach(spec, scenario.cuffs)
    if scenario.uncertainty is not None:  # the true plant of this run's draw (docs/robustness.md)
        from orthosim.sims.input.uncertainty import apply_to_spec

        apply_to_spec(spec, scenario)
    try:
        return spec.compile()
    except ValueError as exc:
        if scenario.plant:
            raise ScenarioError("plant", message=f"plant: the model does not compile with these "
                                f"overrides: {exc}") from None
        raise RunError(f"model {path} does not compile: {exc}") from None


def _write_act_integration(spec: mujoco.MjSpec, physics) -> None:
    """`physics.act_*` into the plugin instances' config, and the check that the integrator can run the
    chambers' integration (act_integrator = rosenbrock needs a single-stage integrator)."""
    given = {"act_integrator": physics.act_integrator, "act_substeps": physics.act_substeps,
             "act_tolerance": physics.act_tolerance_pa}
    for plugin in spec.plugins:
        if plugin.plugin_name != PLUGIN_NAME:
            continue
        plugin.config = {**plugin.config, **{k: str(v) for k, v in given.items() if v is not None}}
        mode = plugin.config.get("act_integrator", "").strip() or "mujoco"
        if mode == "rosenbrock" and int(spec.option.integrator) not in _SINGLE_STAGE:
            name = mujoco.mjtIntegrator(int(spec.option.integrator)).name.removeprefix("mjINT_")
            raise ScenarioError("physics.integrator", physics.integrator or name,
                                'Euler, implicit or implicitfast: the model integrates its chambers itself '
                                '(act_integrator = "rosenbrock"); or set physics.act_integrator = "mujoco" '
                                '(then a timestep of at most 1.25e-4 s: docs/pneumatic.md)')


def steps_per_tick(model: mujoco.MjModel, control_rate_hz: float) -> int:
    """N physics steps per control tick; the control period must be a whole number of timesteps."""
    dt = 1.0 / control_rate_hz
    n = round(dt / model.opt.timestep)
    if n < 1 or abs(n * model.opt.timestep - dt) > 1e-9 * dt:
        raise ScenarioError("control_rate_hz", control_rate_hz,
                            f"a rate whose period is a whole number of physics timesteps "
                            f"(timestep {model.opt.timestep:g} s; e.g. {1 / model.opt.timestep / max(n, 1):g} Hz)")
    return n


# ----------------------------------------------------------------------------------------------------
# Plant access (the only per-tick MuJoCo code)


@dataclass
class PlantState:
    """True state at one instant, batch-leading, SI, pressures absolute."""

    time_s: float
    pressure_pa: np.ndarray  # (B, 2)
    spool: np.ndarray  # (B, 2)
    supply_mass_kg: np.ndarray  # (B, 2) air drawn through each valve
    piston_position_m: np.ndarray  # (B,)  xp = tendon length − range centre
    piston_velocity_m_s: np.ndarray  # (B,)
    joint_position: np.ndarray  # (B,)  the joint the cylinder drives (m or rad)
    joint_velocity: np.ndarray  # (B,)
    #: (B, PLANT_WIDTH): the array the fields above are views of, in PLANT_COLUMNS order (one copy records it)
    packed: np.ndarray


#: The packed plant state's columns: (PlantState field, first column, width).
PLANT_COLUMNS = (("pressure_pa", 0, 2), ("spool", 2, 2), ("supply_mass_kg", 4, 2), ("piston_position_m", 6, 1),
                 ("piston_velocity_m_s", 7, 1), ("joint_position", 8, 1), ("joint_velocity", 9, 1))
PLANT_WIDTH = sum(width for _, _, width in PLANT_COLUMNS)


#: Index tuples of the PlantState fields in a packed array, by its number of dimensions.
_VIEW_KEYS = {ndim: tuple((slice(None),) * (ndim - 1) + (slice(c, c + w) if w > 1 else c,)
                          for _, c, w in PLANT_COLUMNS) for ndim in (2, 3)}


def _packed_views(packed: np.ndarray) -> list[np.ndarray]:
    """The PlantState fields as views of a (B, PLANT_WIDTH) or (T, B, PLANT_WIDTH) array, in PLANT_COLUMNS
    order (precomputed index tuples: this runs every tick)."""
    return [packed[key] for key in _VIEW_KEYS[packed.ndim]]


@jit_inline
def _gather_state(act, ten_length, ten_velocity, qpos, qvel, act_rows, atm_pa, tendon, range_centre_m,
                  qpos_adr, dof_adr, out):
    """One MjData's PlantState into out (1, PLANT_WIDTH): absolute pressures, spools, air drawn (act rows
    [p, z, m] per chamber), xp, ẋp, the driven joint's qpos and qvel."""
    for c in range(2):
        out[0, c] = act[act_rows[c, 0]] + atm_pa
        out[0, 2 + c] = act[act_rows[c, 1]]
        out[0, 4 + c] = act[act_rows[c, 2]]
    out[0, 6] = ten_length[tendon] - range_centre_m
    out[0, 7] = ten_velocity[tendon]
    out[0, 8] = qpos[qpos_adr]
    out[0, 9] = qvel[dof_adr]


def fault_state_slice(model: mujoco.MjModel) -> slice:
    """Plugin instance 0's `plugin_state` slots: its runtime fault inputs [leak area a, supply change a,
    leak area b, supply change b] (docs/pneumatic.md, "Extras, default off")."""
    adr, n = int(model.plugin_stateadr[0]), int(model.plugin_statenum[0])
    if n != 4:
        raise RunError(f"{PLUGIN_NAME} instance 0 has {n} plugin_state slots: expected 4 fault inputs "
                       f"(rebuild the plugin: `pip install -e .`)")
    return slice(adr, adr + n)


class MujocoPlant:
    """One `MjData` (B = 1) seen through the four operations the loop needs."""

    batch_size = 1

    def __init__(self, model: mujoco.MjModel):
        self.model = model
        self.data = mujoco.MjData(model)
        plugin_acts = [i for i in range(model.nu) if model.actuator_plugin[i] == 0]
        if len(plugin_acts) != 2:
            raise RunError(f"expected two actuators of {PLUGIN_NAME} instance 0, found {len(plugin_acts)}")
        self.chambers = np.array(plugin_acts)
        adr = model.actuator_actadr[self.chambers]
        self.pressure_idx, self.spool_idx, self.mass_idx = adr, adr + 1, adr + 2
        # with a pneumatic line of N segments (actdim 3 + 2N), each segment's gauge pressure: (2, N)
        segments = (int(model.actuator_actnum[self.chambers[0]]) - 3) // 2
        self.line_pressure_idx = adr[:, None] + 3 + 2 * np.arange(segments)
        if model.actuator_trntype[plugin_acts[0]] != mujoco.mjtTrn.mjTRN_TENDON:
            raise RunError("the chamber actuators must act on a tendon")
        self.tendon = int(model.actuator_trnid[plugin_acts[0], 0])
        lo, hi = model.tendon_range[self.tendon]
        self.range_centre_m = 0.5 * (lo + hi)
        self.load_actuator = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, "load_servo")
        self.load_actuator = None if self.load_actuator < 0 else self.load_actuator
        self.joint = self._driven_joint()
        self.qpos_adr = int(model.jnt_qposadr[self.joint])
        self.dof_adr = int(model.jnt_dofadr[self.joint])
        self.atm_pa = PneumaticParams.from_model(model, 0).supply.atm_pressure
        self._act_rows = np.stack([adr, adr + 1, adr + 2], axis=1)  # (2, 3): [p, z, m] per chamber
        # MjData's arrays, looked up once (each attribute access builds a new numpy view)
        d = self.data
        self._act, self._ten_length, self._ten_velocity = d.act, d.ten_length, d.ten_velocity
        self._qpos_v, self._qvel_v, self._ctrl = d.qpos, d.qvel, d.ctrl
        self.fault_state = fault_state_slice(model)
        self._fault_inputs = d.plugin_state[self.fault_state]
        self._gather_args = (self._act, self._ten_length, self._ten_velocity, self._qpos_v, self._qvel_v,
                             self._act_rows, self.atm_pa, self.tendon, self.range_centre_m, self.qpos_adr,
                             self.dof_adr)

    def kernel_arguments(self) -> tuple[tuple, np.ndarray, np.ndarray]:
        """(gather, ctrl, fault inputs) for a loop compiled around this plant (sims/engine/bench_tick.py):
        `_gather_state(*gather, out)` is `read`'s state, and live views of data.ctrl and of the plugin's
        fault inputs (`set_fault_inputs`' four slots)."""
        return self._gather_args, self._ctrl, self._fault_inputs

    def _driven_joint(self) -> int:
        """The load servo's joint if there is one, else the hinge/slide joint that moves the tendon most."""
        m = self.model
        if self.load_actuator is not None and m.actuator_trntype[self.load_actuator] == mujoco.mjtTrn.mjTRN_JOINT:
            return int(m.actuator_trnid[self.load_actuator, 0])
        kinds = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
        candidates = [j for j in range(m.njnt) if int(m.jnt_type[j]) in kinds]
        if not candidates:
            raise RunError("the model has no hinge or slide joint for the cylinder to drive")
        d = mujoco.MjData(m)
        mujoco.mj_fwdPosition(m, d)
        length0 = d.ten_length[self.tendon]
        moment = {}
        for j in candidates:
            d.qpos[:] = m.qpos0
            d.qpos[m.jnt_qposadr[j]] += 1e-6
            mujoco.mj_fwdPosition(m, d)
            moment[j] = abs(d.ten_length[self.tendon] - length0)
        return max(candidates, key=moment.__getitem__)

    def reset(self, time_s: float, gauge_pressure_pa: np.ndarray, joint_position: np.ndarray) -> None:
        """mj_resetData, then chamber gauge pressures (B, 2), the driven joint's position (B,), time."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.time = time_s
        d.act[self.pressure_idx] = gauge_pressure_pa[0]
        d.act[self.line_pressure_idx] = gauge_pressure_pa[0][:, None]  # lines at rest, at their chamber's
        d.qpos[self.qpos_adr] = joint_position[0]
        if self.load_actuator is not None:
            d.ctrl[self.load_actuator] = joint_position[0]
        mujoco.mj_forward(m, d)

    def read(self) -> PlantState:
        """The state at `data.time`, every field at that same instant (fresh arrays, safe to keep).

        After `mj_step`, qpos/qvel/act/time are advanced but tendon lengths and velocities still describe
        the start of the last step; `advance` therefore ends with the position and velocity stages at the
        new state (mj_step1, or mj_fwdPosition + mj_fwdVelocity) so that everything read here is at
        `data.time`."""
        packed = np.empty((1, PLANT_WIDTH))
        _gather_state(*self._gather_args, packed)
        return PlantState(self.data.time, *_packed_views(packed), packed)

    def apply(self, valve_command: np.ndarray, load_command: np.ndarray | None) -> None:
        """Valve commands (B, 2) and the load servo's target (B,), held until the next call."""
        ctrl = self._ctrl
        ctrl[self.chambers] = valve_command[0]
        if load_command is not None and self.load_actuator is not None:
            ctrl[self.load_actuator] = load_command[0]

    def set_fault_inputs(self, inputs: np.ndarray) -> None:
        """The plugin's runtime fault inputs (B, 2, 2): per chamber a, b its leak area to the atmosphere
        (m²) and its supply pressure change (Pa), held until the next call (a reset clears them)."""
        self._fault_inputs[:] = inputs[0].ravel()

    def advance(self, nstep: int) -> None:
        """N physics steps, leaving the position/velocity-dependent quantities at the new time.

        With a single-stage integrator (Euler, implicit, implicitfast) this is MuJoCo's mj_step1/mj_step2
        split: the read's position and velocity stages are the first half of the next step, so the tick
        costs N steps (bit-identical to mj_step). With RK4: mj_step, then mj_fwdPosition + mj_fwdVelocity."""
        m, d = self.model, self.data
        if m.opt.integrator in _SINGLE_STAGE:
            mujoco.mj_step2(m, d)
            if nstep > 1:
                mujoco.mj_step(m, d, nstep - 1)
            mujoco.mj_step1(m, d)
        else:
            mujoco.mj_step(m, d, nstep)
            mujoco.mj_fwdPosition(m, d)
            mujoco.mj_fwdVelocity(m, d)

    def unstable(self) -> bool:
        """MuJoCo detected divergence (bad qacc → automatic reset) or the state is not finite."""
        d = self.data
        bad = d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0
        return bool(bad or not (np.all(np.isfinite(d.act)) and np.all(np.isfinite(d.qpos))))


# ----------------------------------------------------------------------------------------------------
# The tick log


class TickLog:
    """Preallocated per-tick arrays, batch-leading after the tick axis: (T, B) or (T, B, 2). The plant's
    fields are views of one packed (T, B, PLANT_WIDTH) array, so a PlantState records in one copy."""

    def __init__(self, n_ticks: int, batch_size: int):
        t, b = n_ticks, batch_size
        self.time_s = np.zeros(t)
        self.plant = np.zeros((t, b, PLANT_WIDTH))
        for (name, _, _), view in zip(PLANT_COLUMNS, _packed_views(self.plant)):
            setattr(self, name, view)
        self.valve_command = np.zeros((t, b, 2))
        self.pressure_desired_pa = np.full((t, b, 2), np.nan)
        self.clipped = np.zeros((t, b), dtype=bool)
        self.pressure_measured_pa = np.full((t, b, 2), np.nan)
        self.piston_position_measured_m = np.full((t, b), np.nan)
        self.n_ticks = n_ticks
        self.unstable = False
        self.plant_time_error_s = 0.0  # max |data.time − t_k| seen (a staging self-check)

    def record(self, k: int, s: PlantState, out: ControlOutput, meas: Measurement | None) -> None:
        self.time_s[k] = s.time_s
        self.plant[k] = s.packed
        self.valve_command[k] = out.valve_command
        self.pressure_desired_pa[k] = out.pressure_desired_pa
        self.clipped[k] = out.clipped
        if meas is not None:
            self.pressure_measured_pa[k] = meas.pressure_pa
            self.piston_position_measured_m[k] = meas.position_m


# ----------------------------------------------------------------------------------------------------
# The loop


def _finish(rec: TickLog, refs: ReferenceTable, plant, progress) -> None:
    """After a loop: the last progress call, tick times made exact (data.time accumulates rounding,
    ~1e-13 s; the largest drift is kept in `plant_time_error_s`) and the plant's instability flag."""
    n = len(refs.times_s)
    if progress is not None:
        progress(n, n)
    rec.plant_time_error_s = float(np.max(np.abs(rec.time_s - refs.times_s))) if n else 0.0
    rec.time_s[:] = refs.times_s
    rec.unstable = plant.unstable()


class CommandDelay:
    """The controller's step with a transport delay: the output computed from the sample at tick k is
    returned (and so recorded and applied) at tick k + `ticks`; before the first one arrives the valves
    are held centred (command 0: closed in the dead zone). Wraps `controller.step` (same signature)."""

    def __init__(self, step: Callable, ticks: int, batch_size: int):
        from collections import deque

        self._step = step
        b = batch_size
        self._queue = deque(ControlOutput(np.zeros((b, 2)), np.full((b, 2), np.nan), np.zeros(b, bool))
                            for _ in range(ticks))

    def __call__(self, meas: Measurement, ref) -> ControlOutput:
        out = self._step(meas, ref)
        self._queue.append(ControlOutput(out.valve_command.copy(), out.pressure_desired_pa.copy(),
                                         out.clipped.copy()))
        return self._queue.popleft()


class _Ticks:
    """What both loops share around their control law: the tick log, the tick times, the vent output,
    `read(k)` (the plant's state at tick k, shown to the pose sampler), `end(k)` (N physics steps, the
    guard, progress) and `delayed(step)` (the controller's step behind `delay_ticks` of transport delay)."""

    def __init__(self, plant, refs: ReferenceTable, nstep: int, progress, sampler, delay_ticks: int = 0):
        self.n = n = len(refs.times_s)
        b = plant.batch_size
        self.delay_ticks = delay_ticks
        self.rec = TickLog(n, b)
        self.vent_out = ControlOutput(np.full((b, 2), VENT_COMMAND), np.full((b, 2), np.nan), np.zeros(b, bool))
        self.times = refs.times_s.tolist()
        self._plant, self._read, self._advance, self._nstep = plant, plant.read, plant.advance, nstep
        guard, self._guard_every, self._dt_tick = make_guard(plant, nstep)
        self._guard = None if guard is None else guard.check
        self._sample = None if sampler is None else sampler.maybe_record
        self._progress, self._every = progress, max(1, n // 200)

    def delayed(self, step: Callable) -> Callable:
        """`step` itself without delay, else a `CommandDelay` around it."""
        if not self.delay_ticks:
            return step
        return CommandDelay(step, self.delay_ticks, self._plant.batch_size)

    def read(self, k: int) -> PlantState:
        s = self._read()
        if self._sample is not None:
            self._sample(self.times[k], self._plant.data)
        return s

    def end(self, k: int) -> None:
        self._advance(self._nstep)
        if self._guard is not None and (k % self._guard_every == self._guard_every - 1 or k == self.n - 1):
            self._guard(self.times[k] + self._dt_tick)
        if self._progress is not None and k % self._every == 0:
            self._progress(k, self.n)


def run_loop(plant, controller, sensors, refs: ReferenceTable, nstep: int, *, vent: bool = False,
             load_commands: np.ndarray | None = None,
             progress: Callable[[int, int], None] | None = None, sampler=None, faults=None,
             delay_ticks: int = 0) -> TickLog:
    """Drive `plant` for len(refs.times_s) control ticks of `nstep` physics steps each.

    `controller.step(Measurement, Reference) -> ControlOutput` and `sensors.measure(time_s, pressure
    (B, 2), position (B,)) -> Measurement` are called once per tick. With `vent`, neither is used: both
    valves get −1. `load_commands` (T, B) is written to the load servo each tick. `progress(k, n)` is
    called every ~0.5 % of the run. `sampler.maybe_record(time_s, data)` (a `recording.PoseSampler`)
    sees the plant's MjData each tick right after `read`, when kinematics describe the tick's time.
    `delay_ticks`: the controller's output reaches the valves that many ticks after its sample
    (`CommandDelay`). The plant must be reset already."""
    ticks = _Ticks(plant, refs, nstep, progress, sampler, delay_ticks)
    rec, times, vent_out = ticks.rec, ticks.times, ticks.vent_out
    read, end, apply, record = ticks.read, ticks.end, plant.apply, rec.record
    at = refs.at
    measure = None if vent else sensors.measure
    step = None if vent else ticks.delayed(controller.step)
    for k in range(ticks.n):
        s = read(k)
        if vent:
            meas, out = None, vent_out
        else:
            meas = measure(times[k], s.pressure_pa, s.piston_position_m)
            if faults is not None:  # `faults.FaultSchedule`: sensor faults, plant fault inputs
                meas = faults.measurement(k, meas)
            out = step(meas, at(k))
            if faults is not None:  # a stuck valve
                out = faults.command(k, out)
        apply(out.valve_command, None if load_commands is None else load_commands[k])
        record(k, s, out, meas)
        end(k)
    _finish(rec, refs, plant, progress)
    return rec


def nominal_params(scenario: Scenario, params: PneumaticParams) -> PneumaticParams:
    """The parameters the controller and the strategy use: the model's, or with `[uncertainty]` the
    nominal ones (the model then carries the run's perturbed plant; sims/input/uncertainty.py)."""
    if scenario.uncertainty is None:
        return params
    from orthosim.sims.input.uncertainty import nominal_params as nominal

    return nominal(scenario, params)


def run_delay_ticks(scenario: Scenario) -> int:
    """Ticks between a sample and the valves: `controller.delay_ticks`, plus `[uncertainty]`'s draw."""
    if scenario.uncertainty is None:
        return scenario.controller.delay_ticks
    from orthosim.sims.input.uncertainty import delay_ticks

    return delay_ticks(scenario)


def orthosis_geometry(scenario: Scenario, geometry: "ArmGeometry") -> "ArmGeometry":
    """The cuff geometry the orthosis believes (piston position ↔ wrist angle, moment arm): the model's,
    or with a drawn `uncertainty.moment_arm` or wearer the nominal model's (the true pivots differ; a
    drawn wearer's masses move the centres of mass MuJoCo's tendon Jacobian is computed about, which
    changes the moment arm in its last bits: every draw's orthosis then believes the same tables)."""
    u = scenario.uncertainty
    if u is None or not (u.moment_arm or u.wearer):
        return geometry
    import dataclasses

    nominal = build_model(dataclasses.replace(scenario, uncertainty=None))
    return ArmGeometry.from_model(nominal, ForearmPlant(nominal), geometry.elbow_rad)


def _fault_schedule(scenario: Scenario, times: np.ndarray, plant):
    """The scenario's `[[faults]]` as a per-tick `faults.FaultSchedule` (None without faults)."""
    if not scenario.faults:
        return None
    from orthosim.sims.input.faults import make_schedule

    return make_schedule([scenario], times, plant)


def desired_mean_pressures(params: PneumaticParams, force_n: float, stiffness_n_m: float,
                           xp_m: float) -> np.ndarray:
    """Eq. 17 (with the controller's projection onto reachable pressures) at the references' means:
    the chambers' initial absolute pressures, shape (2,)."""
    from orthosim.control.desired import desired_pressures

    return np.asarray(desired_pressures(params, force_n, stiffness_n_m, xp_m).pressure_pa, dtype=float)


@dataclass
class Simulation:
    """What `simulate` produced: the tick log plus what is needed to derive traces from it."""

    ticks: TickLog
    refs: ReferenceTable
    params: PneumaticParams
    model: mujoco.MjModel
    nstep: int
    scenario: Scenario
    poses: object | None = None  # recording.PoseSampler with the 3D frames, when asked for
    wearer: "WearerRun | None" = None  # wearer models: voluntary/tremor inputs and estimator outputs


def tick_times(scenario: Scenario) -> np.ndarray:
    """t_k = (k − n_settle)·dt for k = 0 … n−1, from −settle_s to duration_s (exclusive)."""
    dt = scenario.control_dt_s
    n_settle = round(scenario.settle_s / dt)
    n_run = round(scenario.duration_s / dt)
    return (np.arange(n_settle + n_run) - n_settle) * dt


def make_controller_and_sensors(scenario: Scenario, params: PneumaticParams, batch_size: int = 1):
    """The scenario's controller and sensor suite from `orthosim.control`."""
    try:
        from orthosim.control import make_controller
        from orthosim.control.sensors import SensorConfig, SensorSuite
    except ImportError as exc:
        raise RunError(f"the controllers are not available ({exc})") from None
    dt = scenario.control_dt_s
    try:
        controller = make_controller(scenario.controller.type, params, dt, batch_size,
                                     **scenario.controller.make_options)
        config = SensorConfig(**dict(scenario.sensors))
        if scenario.uncertainty is not None:
            from orthosim.sims.input.uncertainty import sensor_config

            config = sensor_config(scenario)
        sensors = SensorSuite(config, dt, batch_size, scenario.seed)
    except (ValueError, TypeError) as exc:
        raise ScenarioError("controller", message=f"controller/sensors: {exc}") from None
    return controller, sensors


def simulate(scenario: Scenario, *, controller=None, sensors=None,
             progress: Callable[[int, int], None] | None = None, poses: bool = False,
             engine: str = "auto") -> Simulation:
    """Compile the scenario's model and run the closed loop (B = 1).

    `controller` / `sensors` default to the scenario's (from `orthosim.control`); tests and benchmarks may
    pass stand-ins with the same methods. With `poses`, body poses are sampled at the recording's
    display rate for a Rerun recording. `engine` (`ENGINES`) picks the bench's loop; a model with a
    wearer always runs `run_tremor_loop`."""
    model = build_model(scenario)
    if scenario.has_wearer:
        return simulate_wearer(scenario, model, controller=controller, sensors=sensors,
                               progress=progress, poses=poses)
    nstep = steps_per_tick(model, scenario.control_rate_hz)
    plant = MujocoPlant(model)
    params = PneumaticParams.from_model(model, 0)
    nominal = nominal_params(scenario, params)  # what the controller believes
    times = tick_times(scenario)
    refs = ReferenceTable(scenario, times, plant.batch_size)
    _check_load_range(scenario, params)
    vent = scenario.orthosis_mode == "off"
    if not vent and (controller is None or sensors is None):
        made_controller, made_sensors = make_controller_and_sensors(scenario, nominal, plant.batch_size)
        controller = controller or made_controller
        sensors = sensors or made_sensors
    x0 = refs.load_position_m[0]
    if vent:
        gauge = np.zeros((1, 2))
    else:
        gauge = (desired_mean_pressures(nominal, refs.mean_force_n, refs.mean_stiffness_n_m, x0[0])
                 - params.supply.atm_pressure)[None, :]
        controller.reset(plant.batch_size)
    plant.reset(float(times[0]) if len(times) else 0.0, gauge, x0)
    loads = refs.load_position_m if plant.load_actuator is not None else None
    sampler = None
    if poses:
        from orthosim.sims.output.recording import PoseSampler

        sampler = PoseSampler(model, control_rate_hz=scenario.control_rate_hz, n_ticks=len(times))
    faults = _fault_schedule(scenario, times, plant)
    delay = run_delay_ticks(scenario)
    if _compiled_bench(engine, plant, controller, sensors, vent, faults):
        from orthosim.sims.engine import bench_tick

        rec = bench_tick.run(plant, controller, sensors, refs, nstep, load_commands=loads, progress=progress,
                             sampler=sampler, faults=faults, delay_ticks=delay)
    else:
        rec = run_loop(plant, controller, sensors, refs, nstep, vent=vent, load_commands=loads,
                       progress=progress, sampler=sampler, faults=faults, delay_ticks=delay)
    return Simulation(rec, refs, params, model, nstep, scenario, sampler)


#: `simulate`'s choice of loop for a bench model: "auto" (the compiled bench loop where it supports the run,
#: else `run_loop`), "python" (`run_loop`), "compiled" (the compiled loop, or RunError naming why not).
ENGINES = ("auto", "python", "compiled")


def _compiled_bench(engine: str, plant, controller, sensors, vent: bool, faults) -> bool:
    """Whether `simulate` runs the bench through `bench_tick.run` (the dispatch of `ENGINES`)."""
    if engine not in ENGINES:
        raise ValueError(f"engine = {engine!r}: expected one of {ENGINES}")
    if engine == "python":
        return False
    try:
        from orthosim.sims.engine import bench_tick
    except ImportError as exc:  # no MuJoCo shared library to call (the loops give the same results)
        reason = f"it is not available ({exc})"
    else:
        reason = bench_tick.unsupported(plant, controller, sensors, vent=vent, faults=faults)
    if reason is not None and engine == "compiled":
        raise RunError(f"the compiled bench loop cannot run this: {reason} (engine \"auto\" or \"python\")")
    return reason is None


# ----------------------------------------------------------------------------------------------------
# The wearer's arm (models with muscles and a tremor generator: forearm_orthosis)

WEARER_ACTUATORS = ("elbow_muscle", "wrist_muscle", "tremor")


class ForearmPlant(MujocoPlant):
    """`MujocoPlant` for a model that carries the wearer: besides the valves, `apply` writes the wearer's
    actuators each tick — elbow and wrist muscle targets (rad) and the tremor torque (N·m) — as one (B, 3)
    array in `WEARER_ACTUATORS` order. The driven joint is the wrist, the wrist muscle's joint (with
    compliant cuffs a cuff's own joints move the tendon more)."""

    def _driven_joint(self) -> int:
        wrist = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_ACTUATOR, WEARER_ACTUATORS[1])
        if wrist >= 0 and self.model.actuator_trntype[wrist] == mujoco.mjtTrn.mjTRN_JOINT:
            return int(self.model.actuator_trnid[wrist, 0])
        return super()._driven_joint()

    def __init__(self, model: mujoco.MjModel):
        super().__init__(model)
        ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in WEARER_ACTUATORS]
        missing = [n for n, i in zip(WEARER_ACTUATORS, ids) if i < 0]
        if missing:
            raise RunError(f"the model has no wearer actuator(s) {', '.join(missing)} "
                           f"(expected {', '.join(WEARER_ACTUATORS)}; see models/README.md)")
        self.wearer_actuators = np.array(ids)
        self.muscle_joints = np.array([int(model.actuator_trnid[i, 0]) for i in ids[:2]])

    def reset(self, time_s: float, gauge_pressure_pa: np.ndarray, joint_position: np.ndarray,
              wearer_ctrl: np.ndarray | None = None, qpos: np.ndarray | None = None) -> None:
        """As `MujocoPlant.reset`; `qpos` (nq,) sets the whole posture, `wearer_ctrl` (B, 3) the muscles."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.time = time_s
        d.act[self.pressure_idx] = gauge_pressure_pa[0]
        d.act[self.line_pressure_idx] = gauge_pressure_pa[0][:, None]  # lines at rest, at their chamber's
        if qpos is not None:
            d.qpos[:] = qpos
        d.qpos[self.qpos_adr] = joint_position[0]
        if wearer_ctrl is not None:
            d.ctrl[self.wearer_actuators] = wearer_ctrl[0]
        mujoco.mj_forward(m, d)

    def apply(self, valve_command: np.ndarray, wearer_ctrl: np.ndarray | None) -> None:
        ctrl = self._ctrl
        ctrl[self.chambers] = valve_command[0]
        if wearer_ctrl is not None:
            ctrl[self.wearer_actuators] = wearer_ctrl[0]


@dataclass
class ArmGeometry:
    """Lookup tables from the model (elbow at its posture): wrist angle ↔ piston position xp, the
    cylinder's moment arm, and the muscle targets that hold a wrist angle against gravity and the
    passive joint springs. Grids are monotone in the wrist angle (models/README.md)."""

    wrist_rad: np.ndarray  # (G,)
    xp_m: np.ndarray  # (G,) piston position at each wrist angle
    moment_arm_m: np.ndarray  # (G,) ∂L/∂q
    wrist_target_rad: np.ndarray  # (G,) wrist muscle target that makes the angle a static equilibrium
    elbow_target_rad: np.ndarray  # (G,) elbow muscle target that holds the elbow at `elbow_rad`
    elbow_rad: float = 0.0

    @classmethod
    def from_model(cls, model: mujoco.MjModel, plant: ForearmPlant, elbow_rad: float = 0.0,
                   points: int = 361) -> "ArmGeometry":
        m = model
        d = mujoco.MjData(m)
        wrist_j = plant.joint
        elbow_j = next(int(j) for j in plant.muscle_joints if j != wrist_j)
        lo, hi = m.jnt_range[wrist_j]
        q = np.linspace(lo, hi, points)
        xp, arm, tw, te = (np.zeros(points) for _ in range(4))
        kp = {}
        for a, j in zip(plant.wearer_actuators[:2], plant.muscle_joints):
            kp[int(j)] = float(m.actuator_gainprm[a, 0])
        wq, eq = int(m.jnt_qposadr[wrist_j]), int(m.jnt_qposadr[elbow_j])
        wd, ed = int(m.jnt_dofadr[wrist_j]), int(m.jnt_dofadr[elbow_j])
        for i, qi in enumerate(q):
            d.qpos[:] = m.qpos0
            d.qpos[eq], d.qpos[wq] = elbow_rad, qi
            d.qvel[:] = 0
            mujoco.mj_forward(m, d)
            xp[i] = d.ten_length[plant.tendon] - plant.range_centre_m
            arm[i] = d.ten_J.reshape(m.ntendon, m.nv)[plant.tendon, wd]
            # equilibrium: kp·(u − q) + spring(q) − bias(q) = 0 → u = q + (bias − spring)/kp
            spring_w = -m.jnt_stiffness[wrist_j] * (qi - m.qpos_spring[wq])
            spring_e = -m.jnt_stiffness[elbow_j] * (elbow_rad - m.qpos_spring[eq])
            tw[i] = qi + (d.qfrc_bias[wd] - spring_w) / kp[wrist_j]
            te[i] = elbow_rad + (d.qfrc_bias[ed] - spring_e) / kp[elbow_j]
        if not np.all(np.diff(xp) > 0):
            raise RunError("the cylinder's length is not monotonic in the wrist angle over its range")
        return cls(q, xp, arm, tw, te, elbow_rad)

    def wrist_from_xp(self, xp_m):
        return np.interp(xp_m, self.xp_m, self.wrist_rad)

    def xp_from_wrist(self, wrist_rad):
        return np.interp(wrist_rad, self.wrist_rad, self.xp_m)

    def arm_at(self, wrist_rad):
        return np.interp(wrist_rad, self.wrist_rad, self.moment_arm_m)


@dataclass
class WearerRun:
    """The wearer's inputs for the whole run and the estimator's outputs, (T,) or (T, B)."""

    voluntary_target_rad: np.ndarray  # (T,)
    voluntary_velocity_rad_s: np.ndarray  # (T,)
    tremor_torque_nm: np.ndarray  # (T, B)
    tremor_frequency_hz: np.ndarray  # (T, B) the generator's instantaneous frequency
    wearer_ctrl: np.ndarray  # (T, B, 3) elbow target, wrist target, tremor torque
    geometry: ArmGeometry
    wrist_measured_rad: np.ndarray  # (T, B) wrist angle reconstructed from the position sensor
    estimate_rad: np.ndarray  # (T, B) the estimator's tremor signal
    estimate_frequency_hz: np.ndarray  # (T, B)
    estimate_amplitude_rad: np.ndarray  # (T, B)
    tremor_torque_estimate_nm: np.ndarray  # (T, B) the torque observer's estimate (NaN without one)
    observer: list | None = None  # per member, `TorqueCanceller.describe` (torque strategies)


def _wearer_modules():
    try:
        from orthosim.sims.input import wearer
    except ImportError as exc:
        raise RunError(f"the wearer signals are not available (orthosim.sims.input.wearer: {exc})") from None
    try:
        from orthosim.control import tremor_estimation
    except ImportError as exc:
        raise RunError(f"the tremor estimators are not available "
                       f"(orthosim.control.tremor_estimation: {exc})") from None
    return wearer, tremor_estimation


def make_wearer(scenario: Scenario, times: np.ndarray, geometry: ArmGeometry, batch_size: int = 1, *,
                seeds: list[int] | None = None):
    """Voluntary trajectory and tremor torque for every tick, and the wearer's actuator commands.

    The muscles track the voluntary target plus the offset that holds it against gravity and the passive
    springs (`ArmGeometry`); they know nothing of the tremor. The tremor torque is zero before t = 0.
    Member b's tremor draws from `member_rng(scenario.seed, b)`; with `seeds` (batch_size of them) member b
    is instead the single run of `scenario` with seed seeds[b] (stream `member_rng(seeds[b], 0)`), so batch
    members that differ only in their seed share one call. Returns (angle (T,), velocity (T,), torque (T, B),
    frequency (T, B), ctrl (T, B, 3))."""
    wearer, _ = _wearer_modules()
    try:
        tremor_cfg = wearer.TremorConfig(**dict(scenario.tremor))
        voluntary_cfg = wearer.VoluntaryConfig(**dict(scenario.voluntary))
    except (TypeError, ValueError) as exc:
        raise ScenarioError("tremor", message=f"tremor/voluntary: {exc}") from None
    base_dir = None if scenario.source is None else str(Path(scenario.source).resolve().parent)
    # both signals start at t = 0 (replayed files too): evaluated on t >= 0, the voluntary target is held
    # at its t = 0 value and the tremor is zero during the settling period
    on = times >= 0
    n_pre = int(np.count_nonzero(~on))
    t_on = times[on]
    try:
        angle_on, velocity_on = wearer.voluntary_trajectory(voluntary_cfg, t_on, base_dir=base_dir)
        rng = {"seed": scenario.seed} if seeds is None else {"streams": [wearer.member_rng(s, 0) for s in seeds]}
        signal = wearer.tremor_torque(tremor_cfg, t_on, batch_size, base_dir=base_dir, **rng)
    except (OSError, ValueError) as exc:
        raise ScenarioError("tremor", message=f"tremor/voluntary: {exc}") from None
    angle_on = np.asarray(angle_on, dtype=float).reshape(len(t_on))
    angle = np.concatenate([np.full(n_pre, angle_on[0]), angle_on])
    velocity = np.concatenate([np.zeros(n_pre), np.asarray(velocity_on, dtype=float).reshape(len(t_on))])
    torque = np.zeros((len(times), batch_size))
    torque[on] = np.asarray(signal.torque_nm, dtype=float).reshape(len(t_on), batch_size)
    freq = np.full((len(times), batch_size), np.nan)
    freq[on] = np.broadcast_to(np.asarray(signal.frequency_hz, dtype=float).reshape(len(t_on), -1),
                               (len(t_on), batch_size))
    g = geometry
    ctrl = np.empty((len(times), batch_size, 3))
    ctrl[:, :, 0] = np.interp(angle, g.wrist_rad, g.elbow_target_rad)[:, None]
    ctrl[:, :, 1] = np.interp(angle, g.wrist_rad, g.wrist_target_rad)[:, None]
    ctrl[:, :, 2] = torque
    return angle, velocity, torque, freq, ctrl


def make_canceller(scenario: Scenario, params: PneumaticParams, batch_size: int = 1):
    """The torque observer and canceller of a `torque` strategy, with the wrist model it starts from
    (`TorqueOptions`' prior until identified) and the position sensor's noise (σ and quantisation)."""
    from orthosim.control.sensors import SensorConfig
    from orthosim.control.torque_observer import TorqueCanceller, TorqueOptions

    options = scenario.torque or TorqueOptions()
    sensor = SensorConfig(**dict(scenario.sensors))
    noise_m = math.hypot(sensor.position_noise_m, sensor.position_quantum_m / math.sqrt(12))
    return TorqueCanceller(options, params, scenario.control_dt_s, options.wrist_prior, noise_m, batch_size)


def run_tremor_loop(plant: ForearmPlant, controller, sensors, estimator, suppressor, refs,
                    wearer_ctrl: np.ndarray, geometry: ArmGeometry, nstep: int, *, vent: bool = False,
                    progress: Callable[[int, int], None] | None = None, sampler=None, faults=None,
                    delay_ticks: int = 0):
    """The tremor closed loop: per tick, read the plant; sensors; the wrist angle reconstructed from the
    measured piston position (the orthosis cannot see the joint) goes to the tremor estimator; the
    suppression strategy turns estimate and sensors into (Fd, Kd), stored in `refs`
    (`OnlineReferenceTable`); the controller makes the valve commands; the wearer's muscle targets and
    tremor torque (`wearer_ctrl` (T, B, 3)) are applied with them (ZOH); N physics steps.

    With `vent` the valves get −1 and no controller or strategy runs, but sensors and estimator still do
    (the estimator's open-loop behaviour is then in the recording). `delay_ticks` as in `run_loop`.
    Returns (TickLog, estimate arrays (T, B) ×4: measured wrist angle, tremor, frequency, amplitude)."""
    ticks = _Ticks(plant, refs, nstep, progress, sampler, delay_ticks)
    rec, times, vent_out = ticks.rec, ticks.times, ticks.vent_out
    est_x, est_f, est_a, wrist_meas = (np.full((ticks.n, plant.batch_size), np.nan) for _ in range(4))
    read, end, apply, record = ticks.read, ticks.end, plant.apply, rec.record
    measure, update = sensors.measure, estimator.update
    step = None if vent else ticks.delayed(controller.step)
    suppress = None if vent else suppressor.step
    canceller = None if vent else suppressor.canceller
    spring = suppressor.use_spring
    torque_est = np.full((ticks.n, plant.batch_size), np.nan)
    store = refs.store
    g_xp, g_q, g_arm = geometry.xp_m, geometry.wrist_rad, geometry.moment_arm_m
    interp = np.interp
    for k in range(ticks.n):
        s = read(k)
        meas = measure(times[k], s.pressure_pa, s.piston_position_m)
        if faults is not None:  # `faults.FaultSchedule`: sensor faults, plant fault inputs
            meas = faults.measurement(k, meas)
        wrist = interp(meas.position_m, g_xp, g_q)
        arm = interp(wrist, g_q, g_arm)
        if canceller is None:
            est = update(wrist)
        else:  # the estimator runs on the observer's torque signal; the canceller on its frequency
            est = update(canceller.observe(times[k], meas.pressure_pa, wrist, arm))
            feed = canceller.command(est.frequency_hz)
            torque_est[k] = canceller.tremor_nm
        if vent:
            out = vent_out
        else:
            if canceller is None:
                ref = suppress(meas, est.tremor * arm, est.amplitude * arm, arm)
            else:
                # the tremor amplitude only a stiffness profile uses (`torque+stiffness`, scheduled)
                amp = canceller.motion_amplitude_rad(est.frequency_hz, est.amplitude) * arm if spring else 0.0
                ref = suppress(meas, 0.0, amp, arm, feed)
            store(k, ref)
            out = step(meas, ref)
            out.clipped = out.clipped | suppressor.clipped
            if faults is not None:  # a stuck valve
                out = faults.command(k, out)
        apply(out.valve_command, wearer_ctrl[k])
        record(k, s, out, meas)
        wrist_meas[k] = wrist
        est_f[k], est_a[k] = est.frequency_hz, est.amplitude
        if canceller is None:  # (with a canceller the estimate is a torque: `torque_est` holds it)
            est_x[k] = est.tremor
        end(k)
    _finish(rec, refs, plant, progress)
    return rec, (wrist_meas, est_x, est_f, est_a, torque_est)


def simulate_wearer(scenario: Scenario, model: mujoco.MjModel, *, controller=None, sensors=None,
                    progress: Callable[[int, int], None] | None = None,
                    poses: bool = False) -> Simulation:
    """`simulate` for a model with a wearer (forearm_orthosis): the run of one member built by
    `runs.build_run` (B = 1, one MjData), driven by the tremor loop. `controller` / `sensors` replace the
    scenario's (stand-ins with the same methods)."""
    from orthosim.sims.engine.runs import build_run, member_plant

    run = build_run([scenario], [member_plant(scenario, model)])
    run.controller = controller or run.controller
    run.sensors = sensors or run.sensors
    sampler = None
    if poses:
        from orthosim.sims.output.recording import PoseSampler

        sampler = PoseSampler(model, control_rate_hz=scenario.control_rate_hz, n_ticks=len(run.times))
    (sim,) = run.simulate(progress, sampler)
    return sim


def observer_summary(suppressor, vent: bool) -> list | None:
    """Each member's `TorqueCanceller.describe` after an active run with one, else None."""
    c = suppressor.canceller
    return None if c is None or vent else [c.describe(b) for b in range(c.batch_size)]


def wearer_columns(sim: "Simulation", index: int = 0) -> dict[str, np.ndarray]:
    """traces.csv columns of a wearer run: the contract's `voluntary_target_rad`, `tremor_torque_nm`
    and the extras (measured wrist angle, estimator outputs, the generator's frequency, muscle targets;
    with a torque observer its estimate)."""
    w = sim.wearer
    b = index
    observer = {} if w.observer is None else {"tremor_torque_estimate_nm": w.tremor_torque_estimate_nm[:, b].copy()}
    return {
        "voluntary_target_rad": w.voluntary_target_rad.copy(),
        "tremor_torque_nm": w.tremor_torque_nm[:, b].copy(),
        "wrist_angle_measured_rad": w.wrist_measured_rad[:, b].copy(),
        "tremor_estimate_rad": w.estimate_rad[:, b].copy(),
        "tremor_frequency_estimate_hz": w.estimate_frequency_hz[:, b].copy(),
        "tremor_amplitude_estimate_rad": w.estimate_amplitude_rad[:, b].copy(),
        "tremor_frequency_hz": w.tremor_frequency_hz[:, b].copy(),
        "voluntary_velocity_rad_s": w.voluntary_velocity_rad_s.copy(),
        "wrist_muscle_target_rad": w.wearer_ctrl[:, b, 1].copy(),
    } | observer


def _check_load_range(scenario: Scenario, params: PneumaticParams) -> None:
    """On the bench the load position is the piston position: keep the motion inside the stroke."""
    half = params.cylinder.stroke / 2
    load = scenario.load
    reach = abs(load.position_m) + load.amplitude_m
    if reach >= half:
        key = "load.amplitude_m" if load.mode == "sine" and load.amplitude_m > 0 else "load.position_m"
        given = load.amplitude_m if key == "load.amplitude_m" else load.position_m
        raise ScenarioError(key, given, f"|position_m| + amplitude_m below half the stroke "
                            f"({half * 1e3:g} mm)")


__all__ = ["CommandDelay", "Guard", "SimulationDiverged", "make_guard", "ArmGeometry", "ForearmPlant", "WearerRun", "make_wearer", "run_tremor_loop", "simulate_wearer",
           "wearer_columns", "MujocoPlant", "PlantState", "TickLog", "RunError", "Simulation", "build_model",
           "desired_mean_pressures", "orthosis_geometry", "run_delay_ticks", "run_loop", "simulate", "steps_per_tick", "tick_times"]
