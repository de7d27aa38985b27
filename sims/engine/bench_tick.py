"""The bench closed loop compiled: `loop.run_loop`'s ticks in one numba loop around MuJoCo's C step.

`run` is `run_loop` (same arguments, the same `TickLog`, bit for bit) for the runs `unsupported`
accepts: one bench `MujocoPlant`, the backstepping controller, a `SensorSuite`, the orthosis on (faults
and recordings included). `loop.simulate` dispatches (`engine="auto"`: here when supported, else
`run_loop`; docs/running.md, "The loop"). A tick is the same sequence of the same kernels as in
`run_loop`, each stage one compiled call on arrays the objects hand out (their `kernel_arguments`):

1. read: `loop._gather_state` from MjData's arrays into the tick log's plant row, `mj_getState` for
   data.time;
2. sensors: the pressure offset and drift (`sensors.pressure_bias`), `sensors._measure_kernel` on the
   tick's row of the noise table (the run's noise drawn before the loop from the suite's own stream, as
   its `measure` calls would draw it: `SensorSuite.noise_table`);
3. faults: the plant's fault inputs on the ticks they change, the sensor faults
   (`fault_ticks.sensor_faults`);
4. controller: the backstepping tick kernel (`backstepping._STEP_KERNELS`) on the reference table's
   row k; its output lands in the tick log D = `delay_ticks` rows later (`loop.CommandDelay`'s queue:
   the rows before the first hold 0, NaN, False, as a fresh `TickLog` does);
5. faults: a stuck valve on row k's command (`fault_ticks.command_faults`);
6. apply: row k's valve commands and the load command into data.ctrl;
7. step: `MujocoPlant.advance`'s staging (mj_step2, mj_step × (N − 1), mj_step1; with RK4 mj_step × N,
   mj_fwdPosition, mj_fwdVelocity) through `mujoco_c`; the guard's fast path (`loop._guard_ok`) every
   `GUARD_INTERVAL_S` and on the last tick.

The loop stops where the guard's fast path fails and Python takes over (`Guard.check`: the same
`SimulationDiverged`, or the run goes on). It also returns to Python in chunks: at every pose frame of a
recording (`PoseSampler.maybe_record` sees MjData as in `run_loop`), at every progress report, and at
least every `CHUNK_TICKS` ticks (Ctrl-C is handled between chunks).

The tremor loop's estimator, torque canceller and strategy are further stages of the same form (a
kernel on its object's state arrays and the tick's inputs, writing into preallocated rows) between 3
and 4, with the reference table filled by the strategy's stage instead of read.
"""

from __future__ import annotations

import sys

import numpy as np

from orthosim.actuator import kernels as _k
from orthosim.actuator.kernels import copy_into, jit
from orthosim.control import backstepping as _backstepping
from orthosim.control import sensors as _sensors
from orthosim.control.backstepping import _STEP_KERNELS, BacksteppingController
from orthosim.control.sensors import SensorSuite, _measure_kernel, pressure_bias
from orthosim.sims.engine import loop as _loop
from orthosim.sims.engine import mujoco_c as _mujoco_c
from orthosim.sims.engine.loop import (_SINGLE_STAGE, MujocoPlant, TickLog, _finish, _gather_state, _guard_ok,
                                       make_guard)
from orthosim.sims.input import fault_ticks as _fault_ticks
from orthosim.sims.input.fault_ticks import command_faults, sensor_faults
from orthosim.sims.input.faults import FaultSchedule
from orthosim.sims.engine.mujoco_c import (STATE_TIME, mj_fwdPosition, mj_fwdVelocity, mj_getState, mj_step,
                                           mj_step1, mj_step2)

#: Most ticks between two returns to Python (0.5 s simulated at 2 kHz: a few ms of wall time).
CHUNK_TICKS = 1000

_STEP, _STEP_PREDICT = _STEP_KERNELS  # module globals: the compiled loop calls them by name


def unsupported(plant, controller, sensors, *, vent: bool, faults) -> str | None:
    """Why `run` cannot drive this run (None: it can, with results identical to `run_loop`)."""
    if type(plant) is not MujocoPlant:
        return "the plant is not one bench MjData (MujocoPlant)"
    if vent:
        return "the orthosis is off (no controller)"
    if type(controller) is not BacksteppingController:
        return f"the controller is {type(controller).__name__}, not the backstepping controller"
    if type(sensors) is not SensorSuite:
        return f"the sensors are {type(sensors).__name__}, not a SensorSuite"
    return None


@_k.jit_inline
def _sense(sense, k, t, first, packed, p_true, x_true, p, x, v, acc):
    """Stage 2: the tick's measurement from the true plant row `packed` (B, PLANT_WIDTH) into p, x, v, acc."""
    adc, a, gain, offset, drift, biased, t0, noise_p, noise_x, state = sense
    for b in range(packed.shape[0]):
        for c in range(2):
            p_true[b, c] = packed[b, c] + pressure_bias(offset[c], drift[c], t, t0) if biased else packed[b, c]
        x_true[b] = packed[b, 6]
    _measure_kernel(adc, a, gain, p_true, x_true, noise_p[k], noise_x[k], first, state, p, x, v, acc)


@_k.jit_inline
def _advance(model, data, nstep, single_stage):
    """Stage 7: `MujocoPlant.advance` (the same C calls in the same order)."""
    if single_stage:
        mj_step2(model, data)
        for _ in range(nstep - 1):
            mj_step(model, data)
        mj_step1(model, data)
    else:
        for _ in range(nstep):
            mj_step(model, data)
        mj_fwdPosition(model, data)
        mj_fwdVelocity(model, data)


def _make_ticks(digest: str, predict: bool):
    """The loop over ticks; `predict` (a constant of the compiled code, as in `_make_step_kernel`) picks the
    controller kernel with or without the delay predictor."""

    @jit
    def bench_ticks(k0, k1, first, mj, gather, sense, refs, control, faults, guard, rec, scratch):
        """Ticks k0 … k1 − 1 (see the module docstring). Returns (k, failed): k = k1, or the tick after
        which the guard's fast path failed (failed = True)."""
        digest  # noqa: B018  part of numba's cache key: sources of every inlined file
        model, data, nstep, single_stage, ctrl, chambers, load_actuator, time_buf, delay, guard_every = mj
        times, fd, fr, fa, kd, kr, ka, load = refs
        (mc, dc, gains, pm), (integral, z_hat, pending, z_now) = control  # unpacked: numba inlines no *args
        g_act, g_len, g_vel, g_qpos, g_qvel, g_rows, g_atm, g_tendon, g_centre, g_qadr, g_dadr = gather
        w_number, w_idx, w_seen, w_act, w_lo, w_hi, w_qpos, w_qvel = guard
        active, members, chambers_f, s_kind, s_value, held, held_set, last_p, has_last, c_kind, c_value, \
            input_at, input_values, fault_inputs = faults
        rec_time, rec_plant, rec_u, rec_pd, rec_clipped, rec_p, rec_x = rec
        p_true, x_true, p_raw, p, x, v, acc, u, pd, clipped, diag = scratch
        n = rec_time.shape[0]
        for k in range(k0, k1):
            packed = rec_plant[k]
            _gather_state(g_act, g_len, g_vel, g_qpos, g_qvel, g_rows, g_atm, g_tendon, g_centre, g_qadr, g_dadr,
                          packed)  # 1. read
            mj_getState(model, data, time_buf.ctypes.data, STATE_TIME)
            rec_time[k] = time_buf[0]
            _sense(sense, k, times[k], first and k == k0, packed, p_true, x_true, p_raw, x, v, acc)  # 2.
            j = input_at[k]  # 3. faults: the plant's inputs where they change, the sensors
            if j >= 0:
                for c in range(2):
                    fault_inputs[2 * c] = input_values[j, 0, c, 0]
                    fault_inputs[2 * c + 1] = input_values[j, 0, c, 1]
            sensor_faults(k, active, members, chambers_f, s_kind, s_value, held, held_set, last_p, has_last, p_raw, p)
            copy_into(rec_p[k], p)
            copy_into(rec_x[k], x)
            if predict:  # 4. controller
                _STEP_PREDICT(mc, dc, gains, pm, p, x, v, acc, fd[k], fr[k], fa[k], kd[k], kr[k], ka[k], integral,
                              z_hat, pending, z_now, u, pd, clipped, diag)
            else:
                _STEP(mc, dc, gains, pm, p, x, v, acc, fd[k], fr[k], fa[k], kd[k], kr[k], ka[k], integral, z_hat,
                      pending, z_now, u, pd, clipped, diag)
            if k + delay < n:  # the transport delay (`CommandDelay`)
                copy_into(rec_u[k + delay], u)
                copy_into(rec_pd[k + delay], pd)
                copy_into(rec_clipped[k + delay], clipped)
            command_faults(k, active, members, chambers_f, c_kind, c_value, rec_u[k])  # 5. a stuck valve
            for c in range(2):  # 6. apply
                ctrl[chambers[c]] = rec_u[k, 0, c]
            if load_actuator >= 0:
                ctrl[load_actuator] = load[k, 0]
            _advance(model, data, nstep, single_stage)  # 7. step
            if (k % guard_every == guard_every - 1 or k == n - 1) and not _guard_ok(
                    w_number, w_idx, w_seen, w_act, w_lo, w_hi, w_qpos, w_qvel):
                return k, True
        return k1, False

    return bench_ticks


_DIGEST = _backstepping._DIGEST + _k.sources_digest(_sensors, _loop, _mujoco_c, _fault_ticks, sys.modules[__name__])
_TICKS = (_make_ticks(_DIGEST, False), _make_ticks(_DIGEST, True))


def run(plant: MujocoPlant, controller: BacksteppingController, sensors: SensorSuite, refs, nstep: int, *,
        load_commands: np.ndarray | None = None, progress=None, sampler=None, faults=None,
        delay_ticks: int = 0) -> TickLog:
    """`loop.run_loop` compiled, for what `unsupported` accepts (the plant reset, the controller too)."""
    m, d = plant.model, plant.data
    n = len(refs.times_s)
    rec = TickLog(n, 1)
    guard, guard_every, dt_tick = make_guard(plant, nstep)
    times = refs.times_s
    constants, state, diag = controller.kernel_arguments()
    sense, first = sensors.kernel_arguments(float(times[0]), n) if n else ((), False)
    load_actuator = -1 if load_commands is None or plant.load_actuator is None else int(plant.load_actuator)
    load = np.zeros((n, 1)) if load_actuator < 0 else np.ascontiguousarray(load_commands, dtype=float)
    gather, ctrl, fault_inputs = plant.kernel_arguments()
    mj = (m._address, d._address, nstep, int(m.opt.integrator) in _SINGLE_STAGE, ctrl,
          plant.chambers.astype(np.int64), load_actuator, np.zeros(1), int(delay_ticks), guard_every)
    table = (times, refs.force_n, refs.force_rate_n_s, refs.force_accel_n_s2, refs.stiffness_n_m,
             refs.stiffness_rate_n_m_s, refs.stiffness_accel_n_m_s2, load)
    rows = (rec.time_s, rec.plant, rec.valve_command, rec.pressure_desired_pa, rec.clipped,
            rec.pressure_measured_pa, rec.piston_position_measured_m)
    # without faults: an empty schedule's arrays (no fault ever active), of the same types
    fault_args = (FaultSchedule([()], times, plant, (0.0, 0.0)) if faults is None else faults).kernel_arguments()
    scratch = (np.empty((1, 2)), np.empty(1), np.empty((1, 2)), np.empty((1, 2)), np.empty(1), np.empty(1), np.empty(1),
               np.empty((1, 2)), np.empty((1, 2)), np.empty(1, dtype=bool), diag)
    ticks = _TICKS[controller.predict_ticks > 0]
    every = max(1, n // 200)  # progress as `run_loop` reports it
    k = 0
    while k < n:
        stop = min(n, k + (CHUNK_TICKS if progress is None else every))
        if sampler is not None:  # the frame of tick k, then the ticks without one
            sampler.maybe_record(float(times[k]), d)
            stop = k + 1 + sampler.skip(stop - k - 1)
        start = k
        while start < stop:
            done, failed = ticks(start, stop, first, mj, gather, sense, table, (constants, state),
                                 (*fault_args, fault_inputs), guard.fast_args, rows, scratch)
            first = False
            if failed:  # the Python loop's diagnosis (raises SimulationDiverged), or the run goes on
                guard.check(float(times[done]) + dt_tick)
                done += 1
            start = done
        k = stop
        if progress is not None:
            progress(k, n)
    _finish(rec, refs, plant, progress)
    return rec
