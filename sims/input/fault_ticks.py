"""The per-tick kernels of `faults.FaultSchedule`: the sensor faults on a measured pressure and the valve
faults on a command, over the schedule's arrays (F faults, B members, T ticks). `FaultSchedule` calls them
from Python each tick; the compiled bench loop (sims/engine/bench_tick.py) calls them in its ticks.

    active (F, T) bool       the fault is on at tick k (start_s <= t_k < end_s)
    members (F, B) bool      the members it acts on;  chambers (F, 2) bool  the chambers
    sensor_kind (F,)         SENSOR_NONE, SENSOR_VALUE (dropout: reads sensor_value), SENSOR_HELD (stuck)
    command_kind (F,)        COMMAND_NONE, COMMAND_VALUE (the valve gets command_value)
    held (F, B, 2), held_set (F,), last_p (B, 2), has_last (1,): what a stuck sensor holds (the raw sample
    of the tick before the fault first acts, or of that tick if it is the first), updated in place
"""

from __future__ import annotations

from orthosim.actuator.kernels import copy_into, jit, jit_inline

SENSOR_NONE, SENSOR_VALUE, SENSOR_HELD = 0, 1, 2
COMMAND_NONE, COMMAND_VALUE = 0, 1


@jit_inline
def sensor_faults(k, active, members, chambers, sensor_kind, sensor_value, held, held_set, last_p, has_last,
                  p_raw, p):
    """What the controller sees at tick k: p (B, 2) = the raw measured pressures p_raw with each active
    sensor fault applied in the schedule's order. Returns whether one applied."""
    copy_into(p, p_raw)
    changed = False
    for i in range(active.shape[0]):
        kind = sensor_kind[i]
        if not active[i, k] or kind == SENSOR_NONE:
            continue
        if kind == SENSOR_HELD and not held_set[i]:
            copy_into(held[i], last_p if has_last[0] else p_raw)
            held_set[i] = True
        for b in range(p.shape[0]):
            if members[i, b]:
                for c in range(2):
                    if chambers[i, c]:
                        p[b, c] = sensor_value[i] if kind == SENSOR_VALUE else held[i, b, c]
                        changed = True
    copy_into(last_p, p_raw)
    has_last[0] = True
    return changed


@jit_inline
def command_faults(k, active, members, chambers, command_kind, command_value, u):
    """The valve commands u (B, 2) at tick k with each active valve fault applied, in place. Returns whether
    one applied."""
    changed = False
    for i in range(active.shape[0]):
        if not active[i, k] or command_kind[i] == COMMAND_NONE:
            continue
        for b in range(u.shape[0]):
            if members[i, b]:
                for c in range(2):
                    if chambers[i, c]:
                        u[b, c] = command_value[i]
                        changed = True
    return changed
