"""The batched closed loop: B simulations of one model advanced together on `mujoco.batch.Batch`.

`BatchForearmPlant` implements the four plant operations of `loop.ForearmPlant` (reset / read / apply /
advance, plus `unstable`) over a `mujoco.batch.Batch`, so `loop.run_tremor_loop` drives it unchanged:
the same sensors, estimator, suppression strategy and controller code as a single run, on arrays with
a leading batch axis B. The physics of each tick runs on the batch's threads with the GIL released.

The run itself is built by `runs.build_run`, the single run's set-up: per member the seed (sensor
noise `default_rng(seed)`, `MemberSeededSensors`; tremor `wearer.member_rng(seed, 0)`), the tremor and
voluntary tables, the stiffness profile and the cancellation gains (per-member arrays inside
`Suppressor`), the `[uncertainty]` draw (its own compiled model) and the `[[faults]]` (per-simulation
fault inputs, `set_fault_inputs`). Shared by the batch (one model layout, one rate, one controller and
estimator): see `SHARED_FIELDS`.

Exactness: `Batch.step(nstep, stage=mjSTAGE_VEL)` leaves tendon lengths and velocities at the new state,
as the single plant's `mj_step` + `mj_fwdPosition` + `mj_fwdVelocity`; the batch is bit-identical to a
loop over MjData (`mujoco.batch`), and the Python side is elementwise over B, so member i reproduces the
single run of its scenario (tests/test_batch.py holds this to 1e-12).

    sims = simulate_batch([scenario] * 16)              # list of loop.Simulation, one per member
    results = run_batch(scenarios)                      # [(Traces, metrics dict)] as `orthosim run`
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Callable, Sequence

import mujoco
import mujoco.batch
import numpy as np

from orthosim.actuator import kernels as _k
from orthosim.control.sensors import SensorConfig, SensorSuite
from orthosim.sims.engine import loop as _loop
from orthosim.sims.engine.loop import ForearmPlant, PLANT_WIDTH, PlantState, Simulation, _gather_state, _packed_views
from orthosim.sims.input.scenario import Scenario, ScenarioError
from orthosim.sims.input.uncertainty import sample

# Scenario fields that must be equal across a batch (one model, one loop); the others may differ.
SHARED_FIELDS = ("duration_s", "settle_s", "control_rate_hz", "physics", "controller", "sensors",
                 "orthosis_mode", "plant", "cuffs", "strategy", "estimator", "estimator_options", "torque")


def _make_gather(digest: str):
    @_k.jit
    def gather_batch(act, ten_length, ten_velocity, qpos, qvel, act_rows, atm_pa, tendon, range_centre_m,
                     qpos_adr, dof_adr, out):
        """`loop._gather_state` for every member: the packed PlantState rows, out (B, PLANT_WIDTH)."""
        digest  # noqa: B018  part of numba's cache key: sources of every inlined file
        for b in range(out.shape[0]):
            _gather_state(act[b], ten_length[b], ten_velocity[b], qpos[b], qvel[b], act_rows, atm_pa, tendon,
                          range_centre_m, qpos_adr, dof_adr, out[b:b + 1])

    return gather_batch


_gather_batch = _make_gather(_k.sources_digest(_loop, sys.modules[__name__]))


@_k.jit
def _write_ctrl(ctrl, chambers, valve_command, wearer, wearer_ctrl):
    """ctrl[b, chambers] = valve_command[b] and ctrl[b, wearer] = wearer_ctrl[b] for every member."""
    for b in range(ctrl.shape[0]):
        for j in range(chambers.shape[0]):
            ctrl[b, chambers[j]] = valve_command[b, j]
        for j in range(wearer.shape[0]):
            ctrl[b, wearer[j]] = wearer_ctrl[b, j]


class BatchForearmPlant:
    """`ForearmPlant`'s operations over B simulations of a `mujoco.batch.Batch` (nthread 0: all CPUs).
    `read` gathers every member's state and `apply` writes every member's controls in one compiled loop."""

    def __init__(self, model: mujoco.MjModel, batch_size: int, nthread: int = 0):
        if batch_size < 1:
            raise ValueError(f"batch_size = {batch_size}: expected >= 1")
        single = ForearmPlant(model)  # finds chambers, tendon, driven joint and wearer actuators
        for name in ("model", "chambers", "pressure_idx", "spool_idx", "mass_idx", "line_pressure_idx", "tendon",
                     "range_centre_m", "load_actuator", "joint", "qpos_adr", "dof_adr", "atm_pa", "wearer_actuators",
                     "muscle_joints", "_act_rows"):
            setattr(self, name, getattr(single, name))
        self.batch_size = batch_size
        self.data = None  # no MjData per member (pose sampling is a single-run feature)
        self.batch = b = mujoco.batch.Batch(model, batch_size, nthread, persistent=True)
        self._time, self._act, self._qpos = b.bind("time"), b.bind("act"), b.bind("qpos")
        self._qvel, self._ctrl = b.bind("qvel"), b.bind("ctrl")
        self._ten_length, self._ten_velocity = b.bind("ten_length"), b.bind("ten_velocity")
        self._plugin_state, self._fault_state = b.bind("plugin_state"), single.fault_state
        self._chambers = np.ascontiguousarray(self.chambers, dtype=np.int64)
        self._wearer = np.ascontiguousarray(self.wearer_actuators, dtype=np.int64)
        self._no_wearer = (np.zeros(0, dtype=np.int64), np.zeros((batch_size, 0)))
        self._shapes = {"valve": (batch_size, 2), "wearer": (batch_size, len(self._wearer))}

    def reset(self, time_s: float, gauge_pressure_pa: np.ndarray, joint_position: np.ndarray,
              wearer_ctrl: np.ndarray | None = None, qpos: np.ndarray | None = None) -> None:
        """As `ForearmPlant.reset` per member: gauge (B, 2), joint (B,), wearer_ctrl (B, 3), qpos (nq,)."""
        b = self.batch
        b.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)
        self._time[:] = time_s
        self._act[:, self.pressure_idx] = gauge_pressure_pa
        self._act[:, self.line_pressure_idx] = gauge_pressure_pa[:, :, None]  # lines at their chamber's
        if qpos is not None:
            self._qpos[:] = qpos
        self._qpos[:, self.qpos_adr] = joint_position
        if wearer_ctrl is not None:
            self._ctrl[:, self.wearer_actuators] = wearer_ctrl
        b.forward()

    def read(self) -> PlantState:
        """Every member's state at the batch's time (fresh arrays: views of one packed (B, PLANT_WIDTH))."""
        packed = np.empty((self.batch_size, PLANT_WIDTH))
        _gather_batch(self._act, self._ten_length, self._ten_velocity, self._qpos, self._qvel, self._act_rows,
                      self.atm_pa, self.tendon, self.range_centre_m, self.qpos_adr, self.dof_adr, packed)
        return PlantState(float(self._time[0]), *_packed_views(packed), packed)

    def apply(self, valve_command: np.ndarray, wearer_ctrl: np.ndarray | None) -> None:
        """Valve commands (B, 2) and the wearer's actuators (B, 3), held until the next call."""
        wearer, values = self._no_wearer if wearer_ctrl is None else (
            self._wearer, _k.as_batch(wearer_ctrl, self._shapes["wearer"], "wearer_ctrl"))
        _write_ctrl(self._ctrl, self._chambers, _k.as_batch(valve_command, self._shapes["valve"], "valve_command"),
                    wearer, values)

    def set_fault_inputs(self, inputs: np.ndarray) -> None:
        """`ForearmPlant.set_fault_inputs` per member: inputs (B, 2, 2) into each simulation's plugin_state."""
        self._plugin_state[:, self._fault_state] = inputs.reshape(self.batch_size, 4)

    def advance(self, nstep: int) -> None:
        """N physics steps on every member; kinematics and tendon velocities at the new state."""
        self.batch.step(nstep=nstep, stage=mujoco.mjtStage.mjSTAGE_VEL)

    def unstable(self) -> np.ndarray:
        """(B,) bool: MuJoCo flagged a bad acceleration, or the state is not finite."""
        bad = self.batch.warning[:, int(mujoco.mjtWarning.mjWARN_BADQACC), 1] > 0
        return bad | ~np.all(np.isfinite(self._act), axis=1) | ~np.all(np.isfinite(self._qpos), axis=1)


#: Sensor options members of one batch may have their own of (an `[uncertainty]` draw's sensor errors).
MEMBER_SENSOR_FIELDS = ("pressure_offset_pa", "pressure_drift_pa_s")


def shared_sensor_config(config: SensorConfig) -> SensorConfig:
    """What members of one batch must share: the config without its `MEMBER_SENSOR_FIELDS`."""
    return dataclasses.replace(config, **{name: (0.0, 0.0) for name in MEMBER_SENSOR_FIELDS})


class MemberSeededSensors(SensorSuite):
    """`SensorSuite` whose member b draws its noise from `default_rng(seeds[b])`, exactly the stream
    a single run with that seed draws (the block of B members is assembled member by member). `config`:
    one for every member, or one per member differing only in `MEMBER_SENSOR_FIELDS` (each member's
    pressure offsets and drifts, (B, 2), added as a single run adds its (2,))."""

    def __init__(self, config: SensorConfig | Sequence[SensorConfig], dt_s: float, seeds: Sequence[int]):
        configs = [config] * len(seeds) if isinstance(config, SensorConfig) else list(config)
        if len(configs) != len(seeds) or len({shared_sensor_config(c) for c in configs}) != 1:
            raise ValueError(f"expected one sensor config per member ({len(seeds)}) differing only in "
                             f"{', '.join(MEMBER_SENSOR_FIELDS)}")
        super().__init__(configs[0], dt_s, len(seeds), seed=None)
        self._offset = np.array([c.pressure_offset_pa for c in configs])
        self._drift = np.array([c.pressure_drift_pa_s for c in configs])
        self._biased = bool(self._offset.any() or self._drift.any())
        self.seeds = [int(s) for s in seeds]
        self._rngs = [np.random.default_rng(s) for s in self.seeds]
        self._buffers = None  # (a chunk's normals (G, 3n), pressure block (n, B, 2), position block (n, B))

    def reset(self, seed=None) -> None:
        if seed is not None:
            self.seeds = [int(s) for s in np.broadcast_to(seed, (self.batch_size,))]
        self._rngs = [np.random.default_rng(s) for s in self.seeds]
        super().reset()

    def _noise(self):
        if self._i >= len(self._block_p):
            n, b, c = self.config.noise_block, self.batch_size, self.config
            # member b's block is the single run's: standard_normal((n, 2)) then standard_normal(n), i.e. 3n
            # numbers of its stream in order, drawn in one call into its row of a chunk of members; the
            # tick-major blocks are reused (a tick's noise is used within the tick)
            if self._buffers is None:
                self._buffers = np.empty((min(b, _NOISE_CHUNK), 3 * n)), np.empty((n, b, 2)), np.empty((n, b))
            normals, self._block_p, self._block_x = self._buffers
            for first in range(0, b, len(normals)):
                chunk = normals[:min(len(normals), b - first)]
                for row, rng in zip(chunk, self._rngs[first:first + len(chunk)]):
                    rng.standard_normal(out=row)
                _scatter_noise(chunk, first, c.pressure_noise_pa, c.position_noise_m, self._block_p, self._block_x)
            self._i = 0
        i = self._i
        self._i += 1
        return self._block_p[i], self._block_x[i]


_NOISE_CHUNK = 16  # members drawn per chunk (their normals stay in cache until scattered)


@_k.jit
def _scatter_noise(normals, first, pressure_sigma, position_sigma, block_p, block_x):
    """Members first … first + G − 1: their normals (G, 3n) (2n pressure, then n position) scaled to σ,
    into their columns of the tick-major blocks (n, B, 2) and (n, B)."""
    n = block_x.shape[0]
    for t in range(n):
        for g in range(normals.shape[0]):
            block_p[t, first + g, 0] = normals[g, 2 * t] * pressure_sigma
            block_p[t, first + g, 1] = normals[g, 2 * t + 1] * pressure_sigma
            block_x[t, first + g] = normals[g, 2 * n + t] * position_sigma


def check_batchable(scenarios: Sequence[Scenario]) -> None:
    """Raise `ScenarioError` naming the first field that differs where a batch needs one value."""
    if not scenarios:
        raise ValueError("an empty batch: expected at least one scenario")
    s0 = scenarios[0]
    if not s0.has_wearer:
        raise ScenarioError("model", s0.model, "a model with a wearer (forearm_orthosis) for a batched run")
    for s in scenarios[1:]:
        if s.model_path() != s0.model_path():
            raise ScenarioError("model", s.model, f"the same model in every member of a batch ({s0.model})")
        for name in SHARED_FIELDS:
            if getattr(s, name) != getattr(s0, name):
                raise ScenarioError(name, getattr(s, name), f"the same value in every member of a batch "
                                    f"({getattr(s0, name)!r} in {s0.name})")



def draws_share_a_loop(uncertainty) -> bool:
    """Whether members that differ only in their draw of these `[uncertainty]` ranges run as one batch
    (`simulate_batch`): not with a drawn sensor noise (the piston-rate estimator's gain follows it) or
    delay, which split a batch into one per value."""
    return uncertainty is None or (uncertainty.sensor_noise == 1.0 and uncertainty.delay_ticks == 0)


def simulate_batch(scenarios: Sequence[Scenario], *, nthread: int = 0,
                   progress: Callable[[int, int], None] | None = None,
                   model: mujoco.MjModel | None = None) -> list[Simulation]:
    """Run the tremor closed loop for every scenario at once (member i = scenarios[i]); return one
    `loop.Simulation` per member, as `loop.simulate` would for that scenario alone (`runs.build_run`
    sets up both). Members whose `[uncertainty]` draws differ each get their own compiled model (their
    plant and wearer; `Batch.set_models`) in one batch, as long as they share the controller's nominal
    model, the orthosis's cuff geometry, the delay and the sensors but for their offsets and drifts
    (`runs.loop_key`); members that do not run as one batch per such group, in turn. Each member keeps
    its own `[[faults]]`. `model`, if given, is that of the members' single draw."""
    from orthosim.sims.engine.runs import build_run, loop_key, member_plant

    scenarios = list(scenarios)
    check_batchable(scenarios)
    draws: dict = {}
    for i, s in enumerate(scenarios):
        draws.setdefault(sample(s), []).append(i)
    if model is not None and len(draws) > 1:
        raise ValueError("simulate_batch: a given model serves one [uncertainty] draw; these members draw "
                         f"{len(draws)}")
    plants = [None] * len(scenarios)
    for members in draws.values():
        plant = member_plant(scenarios[members[0]], model)
        for i in members:
            plants[i] = plant
    groups: dict[tuple, list[int]] = {}
    for i, s in enumerate(scenarios):
        groups.setdefault(loop_key(s, plants[i]), []).append(i)
    out: list[Simulation] = [None] * len(scenarios)  # type: ignore[list-item]
    for members in groups.values():
        run = build_run([scenarios[i] for i in members], [plants[i] for i in members], batched=True,
                        nthread=nthread)
        for i, sim in zip(members, run.simulate(progress)):
            out[i] = sim
    return out


def _baseline_key(s: Scenario):
    """What the off run depends on (not the profile or the gains: the strategy does not run)."""
    return (str(s.model_path()), s.seed, s.tremor, s.voluntary, s.duration_s, s.settle_s, s.control_rate_hz,
            s.physics, s.sensors, s.plant, s.cuffs, s.estimator, s.estimator_options, str(s.source), sample(s))


def _simulate_grouped(scenarios: Sequence[Scenario], nthread: int, progress=None) -> list:
    """`simulate_batch` once per group of scenarios with equal `SHARED_FIELDS`; the simulations in the
    order of `scenarios` (`progress` only when they form one group)."""
    groups: dict[str, list[int]] = {}
    for i, s in enumerate(scenarios):
        groups.setdefault(repr(tuple(getattr(s, name) for name in SHARED_FIELDS)), []).append(i)
    sims = [None] * len(scenarios)
    for group in groups.values():
        for i, sim in zip(group, simulate_batch([scenarios[i] for i in group], nthread=nthread,
                                                progress=progress if len(groups) == 1 else None)):
            sims[i] = sim
    return sims


def run_batch(scenarios: Sequence[Scenario], *, nthread: int = 0, baselines: dict | None = None,
              progress: Callable[[int, int], None] | None = None):
    """Traces and metrics of every scenario, as `run_scenario` computes them (`api.run_metrics`),
    with the automatic orthosis-off baselines run as one batch of their own (each distinct seed and
    wearer once). `baselines` is a cache {key: Traces} kept between calls (e.g. by `orthosim tune`).
    Members that differ in a `SHARED_FIELDS` value (e.g. `orthosim tune` searching `[orthosis.torque]`
    keys) run as one batch per group of equal values. Returns [(Traces, metrics)] in the order of
    `scenarios`."""
    from orthosim.sims.engine.api import run_metrics, sim_observer, simulation_traces

    scenarios = list(scenarios)
    baselines = {} if baselines is None else baselines
    need = {}
    for s in scenarios:
        if s.orthosis_mode != "off" and str(s.baseline) == "auto":
            key = _baseline_key(s)
            if key not in baselines:
                need.setdefault(key, s.orthosis_off())
    if need:
        sims = _simulate_grouped(list(need.values()), nthread)
        for key, sim in zip(need, sims):
            baselines[key] = simulation_traces(sim)
    sims = _simulate_grouped(scenarios, nthread, progress)
    results = []
    for s, sim in zip(scenarios, sims):
        traces = simulation_traces(sim)
        if s.orthosis_mode == "off":
            base, source = None, "self"
        elif str(s.baseline) == "auto":
            base, source = baselines[_baseline_key(s)], "auto (same scenario and seed, orthosis.mode = off)"
        elif str(s.baseline) == "none":
            base, source = None, None
        else:
            from orthosim.sims.output.traces import Traces

            base, source = Traces.read_csv(f"{s.baseline}/traces.csv"), str(s.baseline)
        metrics = run_metrics(traces, s, stable=not sim.ticks.unstable, baseline_traces=base,
                              baseline_source=source, observer=sim_observer(sim))
        results.append((traces, metrics))
    return results


__all__ = ["BatchForearmPlant", "MemberSeededSensors", "SHARED_FIELDS", "check_batchable",
           "draws_share_a_loop",
           "run_batch", "simulate_batch"]
