"""The closed loop: sampled-data control (zero-order hold) of a MuJoCo model with the pneumatic plugin.

One control tick (period dt = 1/control_rate_hz, default 0.5 ms):

1. read the true plant state at time t_k, all at one consistent stage (see `MujocoPlant.read`);
2. sensors → `Measurement`; the precomputed reference table → `Reference` (t_k);
3. `controller.step` → `ControlOutput`; valve commands and the load command go to `data.ctrl`;
4. the tick is recorded (state at t_k, commands applied from t_k);
5. `mj_step(nstep=N)` with N = dt / timestep physics steps; the commands are held (ZOH).

Every array has a leading batch axis B. `MujocoPlant` is the only code that touches MuJoCo per tick
(reset / read / apply / advance); a later `mujoco.batch.Batch` plant with B simulations implements the
same four methods and `run_loop` drives it unchanged.

Run timing: ticks k = 0 … n−1 at t_k = (k − n_settle)·dt, i.e. from −settle_s (rounded to whole ticks,
so that one tick falls on t = 0 exactly) to duration_s (exclusive), with the references at their means
before t = 0 (`reference.py`). The chambers start at the desired mean pressures (eq. 17 at the initial
piston position), not at atmosphere; with `orthosis.mode = "off"` they start at atmosphere and both valves
are commanded to −1 (vented) throughout, with no controller.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from orthosim.actuator import PLUGIN_NAME, PneumaticParams
from orthosim.control.types import ControlOutput, Measurement
from orthosim.sims.reference import ReferenceTable
from orthosim.sims.scenario import Scenario, ScenarioError

VENT_COMMAND = -1.0
_INTEGRATORS = {"Euler": "mjINT_EULER", "RK4": "mjINT_RK4", "implicit": "mjINT_IMPLICIT",
                "implicitfast": "mjINT_IMPLICITFAST"}


class RunError(RuntimeError):
    """The run could not be set up or carried out (model does not load, plugin missing, …)."""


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
    if scenario.physics.timestep_s is not None:
        spec.option.timestep = scenario.physics.timestep_s
    if scenario.physics.integrator is not None:
        spec.option.integrator = getattr(mujoco.mjtIntegrator, _INTEGRATORS[scenario.physics.integrator])
    if scenario.plant:
        base = PneumaticParams.from_spec(spec)
        try:
            params = base.with_values(**dict(scenario.plant))
        except ValueError as exc:
            raise ScenarioError("plant", message=f"plant: {exc}") from None
        params.write_spec(spec)
    try:
        return spec.compile()
    except ValueError as exc:
        if scenario.plant:
            raise ScenarioError("plant", message=f"plant: the model does not compile with these "
                                f"overrides: {exc}") from None
        raise RunError(f"model {path} does not compile: {exc}") from None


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
        # index arrays: fancy indexing returns fresh (B,)-shaped copies in one call each
        self._act_rows = np.stack([adr, adr + 1, adr + 2], axis=1)  # (2, 3)
        self._ten = np.array([self.tendon])
        self._qpos = np.array([self.qpos_adr])
        self._dof = np.array([self.dof_adr])

    def _driven_joint(self) -> int:
        """The load servo's joint if there is one, else the hinge/slide joint that moves the tendon most."""
        m = self.model
        if self.load_actuator is not None and m.actuator_trntype[self.load_actuator] == mujoco.mjtTrn.mjTRN_JOINT:
            return int(m.actuator_trnid[self.load_actuator, 0])
        candidates = [j for j in range(m.njnt) if m.jnt_type[j] in (mujoco.mjtJoint.mjJNT_HINGE,
                                                                    mujoco.mjtJoint.mjJNT_SLIDE)]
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
        d.qpos[self.qpos_adr] = joint_position[0]
        if self.load_actuator is not None:
            d.ctrl[self.load_actuator] = joint_position[0]
        mujoco.mj_forward(m, d)

    def read(self) -> PlantState:
        """The state at `data.time`, every field at that same instant (fresh arrays, safe to keep).

        After `mj_step`, qpos/qvel/act/time are advanced but tendon lengths and velocities still describe
        the start of the last step; `advance` therefore recomputes the position- and velocity-dependent
        quantities (mj_fwdPosition + mj_fwdVelocity) so that everything read here is at `data.time`."""
        d = self.data
        act = d.act[self._act_rows]  # (2, 3) copy: [gauge pressure, spool, air drawn] per chamber
        return PlantState(
            d.time,
            (act[:, 0] + self.atm_pa)[None, :],
            act[None, :, 1],
            act[None, :, 2],
            d.ten_length[self._ten] - self.range_centre_m,
            d.ten_velocity[self._ten],
            d.qpos[self._qpos],
            d.qvel[self._dof],
        )

    def apply(self, valve_command: np.ndarray, load_command: np.ndarray | None) -> None:
        """Valve commands (B, 2) and the load servo's target (B,), held until the next call."""
        d = self.data
        d.ctrl[self.chambers] = valve_command[0]
        if load_command is not None and self.load_actuator is not None:
            d.ctrl[self.load_actuator] = load_command[0]

    def advance(self, nstep: int) -> None:
        """N physics steps, then bring the position/velocity-dependent quantities to the new time."""
        m, d = self.model, self.data
        mujoco.mj_step(m, d, nstep)
        mujoco.mj_fwdPosition(m, d)
        mujoco.mj_fwdVelocity(m, d)

    def unstable(self) -> bool:
        """MuJoCo detected divergence (bad qacc → automatic reset) or the state is not finite."""
        d = self.data
        bad = d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0
        return bool(bad or not (np.all(np.isfinite(d.act)) and np.all(np.isfinite(d.qpos))))


# ----------------------------------------------------------------------------------------------------
# Recording


class Recording:
    """Preallocated per-tick arrays, batch-leading after the tick axis: (T, B) or (T, B, 2)."""

    def __init__(self, n_ticks: int, batch_size: int):
        t, b = n_ticks, batch_size
        self.time_s = np.zeros(t)
        self.pressure_pa = np.zeros((t, b, 2))
        self.spool = np.zeros((t, b, 2))
        self.supply_mass_kg = np.zeros((t, b, 2))
        self.piston_position_m = np.zeros((t, b))
        self.piston_velocity_m_s = np.zeros((t, b))
        self.joint_position = np.zeros((t, b))
        self.joint_velocity = np.zeros((t, b))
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
        self.pressure_pa[k] = s.pressure_pa
        self.spool[k] = s.spool
        self.supply_mass_kg[k] = s.supply_mass_kg
        self.piston_position_m[k] = s.piston_position_m
        self.piston_velocity_m_s[k] = s.piston_velocity_m_s
        self.joint_position[k] = s.joint_position
        self.joint_velocity[k] = s.joint_velocity
        self.valve_command[k] = out.valve_command
        self.pressure_desired_pa[k] = out.pressure_desired_pa
        self.clipped[k] = out.clipped
        if meas is not None:
            self.pressure_measured_pa[k] = meas.pressure_pa
            self.piston_position_measured_m[k] = meas.position_m


# ----------------------------------------------------------------------------------------------------
# The loop


def run_loop(plant, controller, sensors, refs: ReferenceTable, nstep: int, *, vent: bool = False,
             load_commands: np.ndarray | None = None,
             progress: Callable[[int, int], None] | None = None, sampler=None) -> Recording:
    """Drive `plant` for len(refs.times_s) control ticks of `nstep` physics steps each.

    `controller.step(Measurement, Reference) -> ControlOutput` and `sensors.measure(time_s, pressure
    (B, 2), position (B,)) -> Measurement` are called once per tick. With `vent`, neither is used: both
    valves get −1. `load_commands` (T, B) is written to the load servo each tick. `progress(k, n)` is
    called every ~0.5 % of the run. `sampler.maybe_record(time_s, data)` (a `recording.PoseSampler`)
    sees the plant's MjData each tick right after `read`, when kinematics describe the tick's time.
    The plant must be reset already."""
    n = len(refs.times_s)
    b = plant.batch_size
    rec = Recording(n, b)
    every = max(1, n // 200)
    vent_out = ControlOutput(np.full((b, 2), VENT_COMMAND), np.full((b, 2), np.nan), np.zeros(b, bool))
    read, apply, advance, record = plant.read, plant.apply, plant.advance, rec.record
    at = refs.at
    measure = None if vent else sensors.measure
    step = None if vent else controller.step
    times = refs.times_s.tolist()
    sample = None if sampler is None else sampler.maybe_record
    for k in range(n):
        s = read()
        if sample is not None:
            sample(times[k], plant.data)
        if vent:
            meas, out = None, vent_out
        else:
            meas = measure(times[k], s.pressure_pa, s.piston_position_m)
            out = step(meas, at(k))
        apply(out.valve_command, None if load_commands is None else load_commands[k])
        record(k, s, out, meas)
        advance(nstep)
        if progress is not None and k % every == 0:
            progress(k, n)
    if progress is not None:
        progress(n, n)
    rec.plant_time_error_s = float(np.max(np.abs(rec.time_s - refs.times_s))) if n else 0.0
    rec.time_s[:] = refs.times_s  # the exact tick times (data.time accumulates rounding, ~1e-13 s)
    rec.unstable = plant.unstable()
    return rec


def desired_mean_pressures(params: PneumaticParams, force_n: float, stiffness_n_m: float,
                           xp_m: float) -> np.ndarray:
    """Eq. 17 (with the controller's projection onto reachable pressures) at the references' means:
    the chambers' initial absolute pressures, shape (2,)."""
    from orthosim.control.desired import desired_pressures

    return np.asarray(desired_pressures(params, force_n, stiffness_n_m, xp_m).pressure_pa, dtype=float)


@dataclass
class Simulation:
    """What `simulate` produced: the recording plus what is needed to derive traces from it."""

    recording: Recording
    refs: ReferenceTable
    params: PneumaticParams
    model: mujoco.MjModel
    nstep: int
    scenario: Scenario
    poses: object | None = None  # recording.PoseSampler with the 3D frames, when asked for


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
                                     **scenario.controller.options_dict)
        sensors = SensorSuite(SensorConfig(**dict(scenario.sensors)), dt, batch_size, scenario.seed)
    except (ValueError, TypeError) as exc:
        raise ScenarioError("controller", message=f"controller/sensors: {exc}") from None
    return controller, sensors


def simulate(scenario: Scenario, *, controller=None, sensors=None,
             progress: Callable[[int, int], None] | None = None, poses: bool = False) -> Simulation:
    """Compile the scenario's model and run the closed loop (B = 1).

    `controller` / `sensors` default to the scenario's (from `orthosim.control`); tests and benchmarks may
    pass stand-ins with the same methods. With `poses`, body poses are sampled at the recording's
    display rate for a Rerun recording."""
    model = build_model(scenario)
    nstep = steps_per_tick(model, scenario.control_rate_hz)
    plant = MujocoPlant(model)
    params = PneumaticParams.from_model(model, 0)
    times = tick_times(scenario)
    refs = ReferenceTable(scenario, times, plant.batch_size)
    _check_load_range(scenario, params)
    vent = scenario.orthosis_mode == "off"
    if not vent and (controller is None or sensors is None):
        made_controller, made_sensors = make_controller_and_sensors(scenario, params, plant.batch_size)
        controller = controller or made_controller
        sensors = sensors or made_sensors
    x0 = refs.load_position_m[0]
    if vent:
        gauge = np.zeros((1, 2))
    else:
        gauge = (desired_mean_pressures(params, refs.mean_force_n, refs.mean_stiffness_n_m, x0[0])
                 - params.supply.atm_pressure)[None, :]
        controller.reset(plant.batch_size)
    plant.reset(float(times[0]) if len(times) else 0.0, gauge, x0)
    loads = refs.load_position_m if plant.load_actuator is not None else None
    sampler = None
    if poses:
        from orthosim.sims.recording import PoseSampler

        sampler = PoseSampler(model, control_rate_hz=scenario.control_rate_hz, n_ticks=len(times))
    rec = run_loop(plant, controller, sensors, refs, nstep, vent=vent, load_commands=loads,
                   progress=progress, sampler=sampler)
    return Simulation(rec, refs, params, model, nstep, scenario, sampler)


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


__all__ = ["MujocoPlant", "PlantState", "Recording", "RunError", "Simulation", "build_model",
           "desired_mean_pressures", "run_loop", "simulate", "steps_per_tick", "tick_times"]
