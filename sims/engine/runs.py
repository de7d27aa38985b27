"""One set-up for a tremor run of B >= 1 members (a single run is B = 1): `build_run`.

`build_run(scenarios, plants)` assembles everything a run of a model with a wearer needs, member by
member, and `Run.simulate` drives it with `loop.run_tremor_loop`. `loop.simulate_wearer` (one run, one
MjData) and `batch.simulate_batch` (B members on a `mujoco.batch.Batch`) both go through it, so member i
of a batch is the single run of its scenario (tests/test_batch.py holds this to 1e-12, faults and
uncertainty included).

Per member (`MemberPlant`, from `member_plant`): the `[uncertainty]` draw compiled into its own model
(the true plant and wearer), the controller's nominal parameters, the wearer's arm as it is and the cuff
geometry the orthosis believes. Per member in the run: the seed (sensor noise, tremor), the sensors'
config scaled by the draw (`uncertainty.sensor_config`), the tremor and voluntary tables, the stiffness
profile and cancellation gains, and the `[[faults]]` (`faults.FaultSchedule`, per-simulation fault inputs
in the plugin's state, never written into the model). Shared by the members of one run (one loop): the
model layout and rate, the controller and estimator types, the nominal model, the orthosis geometry,
the delay and the sensors but for their offsets and drifts (`loop_key`); `batch.simulate_batch`
splits members that differ there into runs of their own.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import mujoco
import numpy as np

from orthosim.actuator import PneumaticParams
from orthosim.sims.engine import loop as _loop
from orthosim.sims.engine.loop import ArmGeometry, ForearmPlant, Simulation, WearerRun
from orthosim.sims.input.scenario import Scenario, ScenarioError


@dataclasses.dataclass
class MemberPlant:
    """One member's compiled plant (its `[uncertainty]` draw) and what the orthosis makes of it."""

    model: mujoco.MjModel
    params: PneumaticParams  # the true plant
    nominal: PneumaticParams  # what the controller believes
    geometry: ArmGeometry  # the wearer's arm as it is
    orthosis: ArmGeometry  # the cuff geometry the orthosis believes

    def loop_key(self) -> tuple:
        """What members need equal to share one loop: the controller's model, the orthosis's geometry."""
        g = self.orthosis
        return self.nominal, g.wrist_rad.tobytes(), g.xp_m.tobytes(), g.moment_arm_m.tobytes()


def member_plant(scenario: Scenario, model: mujoco.MjModel | None = None) -> MemberPlant:
    """The scenario's plant: `model` (default: `loop.build_model`, which compiles its draw) and the
    parameters and geometries derived from it."""
    model = model or _loop.build_model(scenario)
    params = PneumaticParams.from_model(model, 0)
    geometry = ArmGeometry.from_model(model, ForearmPlant(model))
    return MemberPlant(model, params, _loop.nominal_params(scenario, params), geometry,
                       _loop.orthosis_geometry(scenario, geometry))


def loop_key(scenario: Scenario, plant: MemberPlant) -> tuple:
    """What a member must share with the others of its run: `MemberPlant.loop_key`, the delay and the
    sensor config but for the members' own offsets and drifts."""
    from orthosim.sims.engine.batch import shared_sensor_config
    from orthosim.sims.input.uncertainty import sensor_config

    return plant.loop_key(), _loop.run_delay_ticks(scenario), shared_sensor_config(sensor_config(scenario))


@dataclasses.dataclass
class Run:
    """A built run: the plant (B members), the control chain, the wearer's inputs, the initial state.
    `simulate` runs it once."""

    scenarios: list[Scenario]
    plants: list[MemberPlant]
    plant: object  # loop.ForearmPlant (B = 1) or batch.BatchForearmPlant
    nstep: int
    times: np.ndarray
    wearers: list  # per member (angle (T,), velocity (T,), torque (T, 1), frequency (T, 1), ctrl (T, 1, 3))
    wearer_ctrl: np.ndarray  # (T, B, 3) the wearer's actuator commands
    controller: object
    sensors: object
    estimator: object
    suppressor: object
    faults: object  # faults.FaultSchedule or None
    delay_ticks: int
    vent: bool

    @property
    def batch_size(self) -> int:
        return len(self.scenarios)

    def simulate(self, progress: Callable[[int, int], None] | None = None, sampler=None) -> list[Simulation]:
        """Reset and run the tremor loop; one `loop.Simulation` per member, as `loop.simulate` gives for
        its scenario alone. A member's recording, references and estimator outputs (T, 1, ...) are views
        of its column of the run's (T, B, ...) arrays (no copies: traces copy what they keep)."""
        from orthosim.control.desired import desired_pressures
        from orthosim.sims.input.reference import OnlineReferenceTable

        b, p0 = self.batch_size, self.plants[0]
        base_k = np.broadcast_to(np.asarray(self.suppressor.base_stiffness_n_m, dtype=float), (b,))
        refs = OnlineReferenceTable(self.times, b, mean_force_n=0.0, mean_stiffness_n_m=0.0)
        angle0 = np.array([w[0][0] for w in self.wearers])  # (B,) the voluntary target at the first tick
        if self.vent:
            gauge = np.zeros((b, 2))
        else:
            x0 = np.array([p.geometry.xp_from_wrist(a) for p, a in zip(self.plants, angle0)])
            # eq. 17 at the references' means (the chambers' initial pressures)
            gauge = (np.asarray(desired_pressures(p0.nominal, 0.0, base_k, x0).pressure_pa)
                     - p0.params.supply.atm_pressure)
            self.controller.reset(b)
            self.suppressor.reset(b)
        self.estimator.reset(b)
        self.plant.reset(float(self.times[0]) if len(self.times) else 0.0, gauge, angle0, self.wearer_ctrl[0],
                         p0.model.qpos0.copy())
        rec, (wrist_meas, est_x, est_f, est_a, torque_est) = _loop.run_tremor_loop(
            self.plant, self.controller, self.sensors, self.estimator, self.suppressor, refs, self.wearer_ctrl,
            p0.orthosis, self.nstep, vent=self.vent, progress=progress, sampler=sampler, faults=self.faults,
            delay_ticks=self.delay_ticks)
        unstable = np.broadcast_to(np.asarray(rec.unstable, dtype=bool), (b,))
        observers = _loop.observer_summary(self.suppressor, self.vent)
        rec_arrays, ref_arrays = ([name for name, value in vars(x).items() if isinstance(value, np.ndarray)
                                   and value.ndim >= 2] for x in (rec, refs))  # the (T, B, ...) arrays
        out = []
        for i, (s, p) in enumerate(zip(self.scenarios, self.plants)):
            sl = slice(i, i + 1)
            r = _member_view(rec, rec_arrays, sl, time_s=rec.time_s.copy(), unstable=bool(unstable[i]))
            rf = _member_view(refs, ref_arrays, sl, mean_stiffness_n_m=float(base_k[i]))
            sim = Simulation(r, rf, p.params, p.model, self.nstep, s, sampler)
            sim.wearer = WearerRun(*self.wearers[i], p.geometry, wrist_meas[:, sl], est_x[:, sl], est_f[:, sl],
                                   est_a[:, sl], torque_est[:, sl], None if observers is None else [observers[i]])
            out.append(sim)
        return out


def build_run(scenarios: Sequence[Scenario], plants: Sequence[MemberPlant], *, batched: bool = False,
              nthread: int = 0) -> Run:
    """The run of `scenarios` (member i = scenarios[i] on plants[i], `member_plant`), which must share
    one loop (`loop_key`; `batch.check_batchable`). `batched`: the members on a `batch.BatchForearmPlant`
    (a `mujoco.batch.Batch` on `nthread` threads, each member its own model if the draws differ),
    else one `loop.ForearmPlant` (B = 1 only; with the divergence guard and pose sampling)."""
    from orthosim.sims.engine.batch import BatchForearmPlant, MemberSeededSensors, check_batchable
    from orthosim.sims.input.faults import make_schedule
    from orthosim.sims.input.uncertainty import sensor_config

    scenarios, plants = list(scenarios), list(plants)
    check_batchable(scenarios)
    if len(plants) != len(scenarios):
        raise ValueError(f"build_run: {len(scenarios)} scenarios and {len(plants)} plants: expected one each")
    keys = {loop_key(s, p) for s, p in zip(scenarios, plants)}
    if len(keys) != 1:
        raise ValueError("build_run: these members cannot share a loop (their nominal models, cuff geometries, "
                         "delays or sensors differ): run them as one run each (batch.simulate_batch does)")
    s0, p0 = scenarios[0], plants[0]
    b = len(scenarios)
    nstep = _loop.steps_per_tick(p0.model, s0.control_rate_hz)
    if batched:
        plant = BatchForearmPlant(p0.model, b, nthread)
        if any(p.model is not p0.model for p in plants):
            plant.batch.set_models([p.model for p in plants])
    elif b == 1:
        plant = ForearmPlant(p0.model)
    else:
        raise ValueError(f"build_run: {b} members need batched = True (a ForearmPlant runs one)")
    times = _loop.tick_times(s0)
    wearers, ctrl = _member_wearers(scenarios, times, [p.geometry for p in plants])
    estimator, suppressor = _estimator_and_suppressor(scenarios, p0.nominal)
    try:
        from orthosim.control import make_controller
    except ImportError as exc:
        raise _loop.RunError(f"the controllers are not available ({exc})") from None
    try:
        controller = make_controller(s0.controller.type, p0.nominal, s0.control_dt_s, b,
                                     **s0.controller.make_options)
        sensors = MemberSeededSensors([sensor_config(s) for s in scenarios], s0.control_dt_s,
                                      [s.seed for s in scenarios])
    except (ValueError, TypeError) as exc:
        raise ScenarioError("controller", message=f"controller/sensors: {exc}") from None
    return Run(scenarios, plants, plant, nstep, times, wearers, ctrl, controller, sensors, estimator, suppressor,
               make_schedule(scenarios, times, plant), _loop.run_delay_ticks(s0), s0.orthosis_mode == "off")


def _estimator_and_suppressor(scenarios: list[Scenario], params: PneumaticParams):
    """The tremor estimator and the suppression strategy (with its torque canceller for the `torque`
    strategies: `suppressor.canceller`, else None), on the controller's nominal `params`; each member's
    stiffness profile and cancellation gains."""
    from orthosim.control.suppression import CancelGains, StiffnessProfile, Suppressor

    _, estimation = _loop._wearer_modules()
    s0, b = scenarios[0], len(scenarios)
    dt = s0.control_dt_s
    canceller = _loop.make_canceller(s0, params, b) if "torque" in s0.strategy else None
    try:
        estimator = estimation.make_estimator(
            s0.estimator, dt, b, **dict(s0.estimator_options),
            input_response=None if canceller is None else canceller.signal_response)
    except (TypeError, ValueError) as exc:
        raise ScenarioError("orthosis.estimator", message=f"orthosis.estimator: {exc}") from None
    cancel, margin, handover = (([s.cancel or CancelGains() for s in scenarios], 0.0, 0.0) if canceller is None
                                else canceller.options.suppressor_gains())
    try:
        suppressor = Suppressor(s0.strategy, params, dt, b, profile=[s.profile or StiffnessProfile() for s in scenarios],
                                cancel=cancel, margin_pa=margin, handover_n=handover)
    except (TypeError, ValueError) as exc:
        raise ScenarioError("orthosis", message=f"orthosis: {exc}") from None
    suppressor.canceller = canceller
    return estimator, suppressor


def _member_wearers(scenarios: Sequence[Scenario], times: np.ndarray, geometries: Sequence[ArmGeometry]):
    """(members, ctrl (T, B, 3)): member i's `make_wearer(scenarios[i], times, geometries[i], 1)` (angle (T,),
    velocity (T,), torque (T, 1), frequency (T, 1), ctrl (T, 1, 3)) as views, and the run's wearer
    commands. One `make_wearer` call per group of members that share what the wearer depends on besides the
    seed (tremor and voluntary configs, the scenario file whose folder resolves replay paths, the arm)."""
    groups: dict[tuple, list[int]] = {}
    for i, s in enumerate(scenarios):
        groups.setdefault((s.tremor, s.voluntary, s.source, id(geometries[i])), []).append(i)
    members = [None] * len(scenarios)
    for idx in groups.values():
        angle, velocity, torque, freq, ctrl = _loop.make_wearer(scenarios[idx[0]], times, geometries[idx[0]],
                                                                len(idx), seeds=[scenarios[i].seed for i in idx])
        for j, i in enumerate(idx):
            members[i] = (angle, velocity, torque[:, j:j + 1], freq[:, j:j + 1], ctrl[:, j:j + 1])
    # one group (the usual run): its commands are the run's; else the members' in order
    return members, ctrl if len(groups) == 1 else np.concatenate([m[4] for m in members], axis=1)


def _member_view(run_obj, arrays: Sequence[str], sl: slice, **fields):
    """A shallow copy of `run_obj` whose `arrays` (T, B, ...) are the member's (T, 1, ...) views `sl`,
    with `fields` set."""
    member = object.__new__(type(run_obj))
    vars(member).update(vars(run_obj), **{name: getattr(run_obj, name)[:, sl] for name in arrays}, **fields)
    return member


__all__ = ["MemberPlant", "Run", "build_run", "loop_key", "member_plant"]
