"""Faults injected mid-run: the scenario table `[[faults]]`, applied per control tick, and their metrics.

    [[faults]]
    kind = "supply_drop"   # supply_drop | sensor_dropout | sensor_stuck | valve_stuck | vented
    start_s = 4.0          # active for start_s <= t < end_s (end_s defaults to the end of the run)
    end_s = 5.0
    chamber = "both"       # "a" | "b" | "both" (default: "both" for supply_drop, else "a")
    pressure_pa = 3.0e5    # supply_drop: how far the supply pressure falls (Pa, > 0)

    kind-specific keys: supply_drop `pressure_pa`; sensor_dropout `reading` ("min": the ADC reads the
    bottom of the sensor's range, `sensors.pressure_min_pa`, as with an open sensor line pulled to 0 V
    below the 0.25 V zero; "max": full scale, a line shorted to the supply rail); sensor_stuck (holds the
    value it read on the last tick before start_s); valve_stuck `command` (the spool command the valve is
    stuck at, in [-1, 1]; default 1 = open to the supply); vented `leak_area_m2` (the opening to the
    atmosphere, m²; default 4.9e-6, a 2.5 mm bore hose off, about 2.5x the valve's full area) and
    `valve_connected` (default false: the hose is off, so the valve's flow no longer reaches the chamber,
    modelled as that valve closed (its air, blown into the room, is not counted in supply_mass_kg); true:
    a leak with the valve still connected, e.g. a cracked fitting).

What each kind touches (`FaultSchedule`): supply_drop and vented the plant, through the plugin's runtime
fault inputs (each simulation's plugin_state: per chamber the leak area and the supply change,
docs/pneumatic.md "Extras, default off"); sensor_dropout and sensor_stuck the pressure measurement the controller gets (never NaN: a real
ADC gives a number, here the clipped bottom or top of the range or the held sample); valve_stuck (and a
vented chamber's disconnected valve) the valve command written to the plant after the controller (the
controller is not told). The controller keeps
running on what it sees; the recorded `pressure_*_measured_pa` and `valve_*_command` are the faulty ones.

Metrics (`fault_metrics`, the `faults` section of metrics.json): per fault, its window, the windows
before it (up to 1 s, after the metrics transient), during it and the recovery window after it (up to
3 s); in each the force tracking error RMS (force_n − force_desired_n), the peak chamber pressures and
the fraction of ticks with a saturated valve command (|u| ≥ 0.999); for tremor runs the tremor amplitude
(3–12 Hz band of wrist angle − voluntary target, causal 4th-order Butterworth, RMS,
degrees) and its reduction against the baseline in
the same window. Time to recover: the first time after end_s from which the trailing moving RMS (0.2 s
for the force error, 0.5 s for the tremor) stays at or below 1.5x its level before the fault (plus 0.05 N
or 0.01° for a near-zero level) until the end of the recovery window, minus end_s; None (and `recovered`
false) if it does not. docs/robustness.md shows the built-in fault scenarios.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from orthosim.sims.input import fault_ticks as _ticks

FAULT_KINDS = ("supply_drop", "sensor_dropout", "sensor_stuck", "valve_stuck", "vented")
CHAMBERS = ("a", "b", "both")
DEFAULT_LEAK_AREA_M2 = 4.9e-6  # π (2.5 mm)² / 4: a 2.5 mm bore hose off the chamber port
_KIND_KEYS = {
    "supply_drop": ("pressure_pa",),
    "sensor_dropout": ("reading",),
    "sensor_stuck": (),
    "valve_stuck": ("command",),
    "vented": ("leak_area_m2", "valve_connected"),
}
_COMMON = ("kind", "start_s", "end_s", "chamber")
PRE_WINDOW_S = 1.0
RECOVERY_WINDOW_S = 3.0
FORCE_RMS_WINDOW_S = 0.2
TREMOR_RMS_WINDOW_S = 0.5
RECOVERY_FACTOR = 1.5


@dataclass(frozen=True)
class Fault:
    """One validated `[[faults]]` entry."""

    kind: str
    start_s: float
    end_s: float
    chamber: str = "a"
    pressure_pa: float = 0.0  # supply_drop
    reading: str = "min"  # sensor_dropout
    command: float = 1.0  # valve_stuck
    leak_area_m2: float = DEFAULT_LEAK_AREA_M2  # vented
    valve_connected: bool = False  # vented: false = hose off (the valve no longer reaches the chamber)

    @property
    def chambers(self) -> tuple[int, ...]:
        return (0, 1) if self.chamber == "both" else (("ab".index(self.chamber)),)


def parse_faults(data: Any, duration_s: float, key: str = "faults") -> tuple[Fault, ...]:
    """Validate the `[[faults]]` array of tables; raises `ScenarioError` naming the key."""
    from orthosim.sims.input.toml_table import ScenarioError, Table

    if not isinstance(data, list):
        raise ScenarioError(key, data, "an array of tables [[faults]]")
    out = []
    for i, item in enumerate(data):
        t = Table(item, f"{key}[{i}]")
        kind = t.choice("kind", FAULT_KINDS)
        for name in t.data:
            for other, keys in _KIND_KEYS.items():
                if other != kind and name in keys and name not in _KIND_KEYS[kind]:
                    raise ScenarioError(t.key(name), message=f"{t.key(name)} is only used with "
                                        f"{t.key('kind')} = \"{other}\" (kind is \"{kind}\")")
        t.reject_unknown(_COMMON + _KIND_KEYS[kind])
        start = t.get("start_s", "float")
        if not 0 <= start < duration_s:
            raise ScenarioError(t.key("start_s"), start, f"a time in [0, duration_s = {duration_s:g}) s")
        end = t.get("end_s", "float", duration_s)
        if not start < end <= duration_s:
            raise ScenarioError(t.key("end_s"), end, f"a time in (start_s = {start:g}, duration_s = "
                                f"{duration_s:g}] s")
        chamber = t.choice("chamber", CHAMBERS, "both" if kind == "supply_drop" else "a")
        values: dict[str, Any] = {"kind": kind, "start_s": start, "end_s": end, "chamber": chamber}
        if kind == "supply_drop":
            p = t.get("pressure_pa", "float")
            if not 0 < p <= 1e7:
                raise ScenarioError(t.key("pressure_pa"), p, "a pressure drop in (0, 1e7] Pa (the supply "
                                    "port stays at or above atmosphere)")
            values["pressure_pa"] = p
        elif kind == "sensor_dropout":
            values["reading"] = t.choice("reading", ("min", "max"), "min")
        elif kind == "valve_stuck":
            u = t.get("command", "float", 1.0)
            if not -1 <= u <= 1:
                raise ScenarioError(t.key("command"), u, "a valve command in [-1, 1]")
            values["command"] = u
        elif kind == "vented":
            a = t.get("leak_area_m2", "float", DEFAULT_LEAK_AREA_M2)
            if not 0 < a <= 1e-3:
                raise ScenarioError(t.key("leak_area_m2"), a, "an area in (0, 1e-3] m²")
            values["leak_area_m2"] = a
            values["valve_connected"] = t.get("valve_connected", "bool", False)
        out.append(Fault(**values))
    return tuple(out)


class FaultSchedule:
    """The faults of B members (one tuple of `Fault` each, a single run's being B = 1), tick by tick. The
    loop calls `measurement(k, meas)` after the sensors (sets the plant's fault inputs for tick k and
    returns what the controller sees) and `command(k, out)` after the controller (returns what the valves
    get). Both return their argument untouched when nothing is active.

    Member b's faults act on its row alone, in the order of its tuple, so each member sees exactly what
    the single run of its scenario sees. Members that share a fault (at the same position of their
    tuples) are one group, applied to all of them at once. The plant faults reach the plant through
    `plant.set_fault_inputs` (the plugin's per-simulation fault inputs), written only on the ticks where
    they change; nothing is written into the model."""

    def __init__(self, faults, times_s: np.ndarray, plant, pressure_range_pa: tuple[float, float]):
        members = [tuple(f) for f in faults]
        if len(members) != plant.batch_size:
            raise ValueError(f"expected one tuple of faults per member ({plant.batch_size}), got {len(members)}")
        groups: dict[tuple[int, Fault], list[int]] = {}
        for b, member in enumerate(members):
            for j, f in enumerate(member):
                groups.setdefault((j, f), []).append(b)
        order = sorted(groups, key=lambda key: key[0])  # each member's faults in its own order
        self.faults = tuple(f for _, f in order)
        self.members = [np.array(groups[key]) for key in order]
        t = np.asarray(times_s)
        self.active = np.array([(t >= f.start_s) & (t < f.end_s) for f in self.faults]).reshape(len(self.faults), len(t))
        self.any_active = self.active.any(axis=0)
        self.plant = plant
        self.p_min, self.p_max = pressure_range_pa
        b = plant.batch_size
        self.member_mask = np.zeros((len(self.faults), b), dtype=bool)
        self.chamber_mask = np.zeros((len(self.faults), 2), dtype=bool)
        self.sensor_kind = np.zeros(len(self.faults), dtype=np.int64)
        self.sensor_value = np.zeros(len(self.faults))
        self.command_kind = np.zeros(len(self.faults), dtype=np.int64)
        self.command_value = np.zeros(len(self.faults))
        for i, (f, rows) in enumerate(zip(self.faults, self.members)):
            self.member_mask[i, rows] = True
            self.chamber_mask[i, list(f.chambers)] = True
            if f.kind == "sensor_dropout":
                self.sensor_kind[i] = _ticks.SENSOR_VALUE
                self.sensor_value[i] = self.p_min if f.reading == "min" else self.p_max
            elif f.kind == "sensor_stuck":
                self.sensor_kind[i] = _ticks.SENSOR_HELD
            elif f.kind == "valve_stuck" or (f.kind == "vented" and not f.valve_connected):
                self.command_kind[i] = _ticks.COMMAND_VALUE
                self.command_value[i] = f.command if f.kind == "valve_stuck" else 0.0
        # a stuck sensor's hold: `fault_ticks.sensor_faults` fills it in place
        self.held = np.zeros((len(self.faults), b, 2))
        self.held_set = np.zeros(len(self.faults), dtype=bool)
        self.last_pressure = np.zeros((b, 2))
        self.has_last = np.zeros(1, dtype=bool)
        plant_faults = [i for i, f in enumerate(self.faults) if f.kind in ("supply_drop", "vented")]
        if plant_faults and not hasattr(plant, "set_fault_inputs"):
            from orthosim.sims.engine.loop import RunError

            raise RunError("supply_drop / vented faults need a plant with fault inputs (plant.set_fault_inputs)")
        self.input_at, self.input_values = self._input_changes(plant_faults, b, len(t))

    def _input_changes(self, plant_faults: list[int], batch_size: int, n_ticks: int) -> tuple[np.ndarray, np.ndarray]:
        """The plant's fault inputs on the ticks where they change (per member and chamber: leak area to the
        atmosphere (m²), supply pressure change (Pa)): input_at (T,), the row of input_values (n, B, 2, 2)
        that holds from tick k on, or −1 where nothing changes."""
        input_at, values = np.full(n_ticks, -1, dtype=np.int64), []
        if not plant_faults:
            return input_at, np.zeros((0, batch_size, 2, 2))
        act = self.active[plant_faults]
        edges = np.flatnonzero(np.any(act[:, 1:] != act[:, :-1], axis=0)) + 1
        last = np.zeros((batch_size, 2, 2))
        for k in ([0] if act.size and act[:, 0].any() else []) + edges.tolist():
            inputs = np.zeros((batch_size, 2, 2))
            for i in plant_faults:
                if not self.active[i, k]:
                    continue
                f, rows = self.faults[i], self.members[i]
                for c in f.chambers:
                    if f.kind == "vented":
                        inputs[rows, c, 0] += f.leak_area_m2
                    else:
                        inputs[rows, c, 1] -= f.pressure_pa
            if not np.array_equal(inputs, last):
                input_at[k], last = len(values), inputs
                values.append(inputs)
        return input_at, np.array(values).reshape(len(values), batch_size, 2, 2)

    def kernel_arguments(self) -> tuple:
        """The arrays of `fault_ticks.sensor_faults` and `command_faults` and the plant inputs, for a loop
        compiled around them (sims/engine/bench_tick.py): (active, members, chambers, sensor kind and value,
        held, held_set, last pressure, has_last, command kind and value, input_at, input_values)."""
        return (self.active, self.member_mask, self.chamber_mask, self.sensor_kind, self.sensor_value, self.held,
                self.held_set, self.last_pressure, self.has_last, self.command_kind, self.command_value,
                self.input_at, self.input_values)

    def measurement(self, k: int, meas):
        j = self.input_at[k]
        if j >= 0:
            self.plant.set_fault_inputs(self.input_values[j])
        if meas is None:
            return meas
        p = np.empty_like(meas.pressure_pa, dtype=float)
        if not _ticks.sensor_faults(k, self.active, self.member_mask, self.chamber_mask, self.sensor_kind,
                                    self.sensor_value, self.held, self.held_set, self.last_pressure,
                                    self.has_last, meas.pressure_pa, p):
            return meas
        return dataclasses.replace(meas, pressure_pa=p)

    def command(self, k: int, out):
        if not self.any_active[k]:
            return out
        u = np.array(out.valve_command, dtype=float, copy=True)
        if not _ticks.command_faults(k, self.active, self.member_mask, self.chamber_mask, self.command_kind,
                                     self.command_value, u):
            return out
        return dataclasses.replace(out, valve_command=u)


def make_schedule(scenarios, times_s, plant) -> FaultSchedule | None:
    """The `FaultSchedule` of a run's members (`scenarios`, one per member; None when none has faults).
    The sensor range (a dropout's reading) is the first member's: members of one run share the sensors."""
    if not any(s.faults for s in scenarios):
        return None
    from orthosim.control.sensors import SensorConfig

    try:
        cfg = SensorConfig(**dict(scenarios[0].sensors))
    except (TypeError, ValueError):
        cfg = SensorConfig()
    return FaultSchedule([s.faults for s in scenarios], times_s, plant, (cfg.pressure_min_pa, cfg.pressure_max_pa))


# ----------------------------------------------------------------------------------------------------
# Metrics


def _rms(x) -> float | None:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if len(x) else None


def _moving_rms(x: np.ndarray, n: int) -> np.ndarray:
    """Trailing moving RMS over n samples (shorter at the start)."""
    x2 = np.nan_to_num(np.asarray(x, dtype=float)) ** 2
    c = np.concatenate([[0.0], np.cumsum(x2)])
    idx = np.arange(1, len(x2) + 1)
    lo = np.maximum(idx - n, 0)
    return np.sqrt((c[idx] - c[lo]) / (idx - lo))


def _recovery_time(t, x, end_s, stop_s, level, window_s) -> float | None:
    if level is None:
        return None
    dt = float(np.median(np.diff(t)))
    mov = _moving_rms(x, max(1, round(window_s / dt)))
    w = (t >= end_s) & (t < stop_s)
    if not w.any():
        return None
    tw, ok = t[w], mov[w] <= level
    if not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    first = tw[0] if not len(bad) else tw[min(bad[-1] + 1, len(tw) - 1)]
    return float(first - end_s)


def fault_metrics(traces, scenario, baseline=None) -> list[dict[str, Any]]:
    """One entry per fault (see the module docstring); `baseline` = the orthosis-off traces, if any."""
    t = np.asarray(traces["time_s"], dtype=float)
    err = np.asarray(traces["force_n"], dtype=float) - np.asarray(traces["force_desired_n"], dtype=float)
    pa, pb = (np.asarray(traces[c], dtype=float) for c in ("pressure_a_pa", "pressure_b_pa"))
    ua, ub = (np.asarray(traces[c], dtype=float) for c in ("valve_a_command", "valve_b_command"))
    saturated = (np.abs(ua) >= 0.999) | (np.abs(ub) >= 0.999)
    tremor = base_tremor = None
    if scenario.has_wearer and "voluntary_target_rad" in traces:
        from orthosim.sims.output import tremor_metrics as tm

        import scipy.signal as sps

        # causal (not filtfilt): a window's amplitude must not see the motion that follows it
        sos = sps.butter(4, tm.BAND_HZ, btype="band", fs=1.0 / float(np.median(np.diff(t))), output="sos")
        tremor = np.degrees(sps.sosfilt(sos, tm.tremor_motion(traces)))
        if baseline is not None and len(baseline) == len(traces):
            base_tremor = np.degrees(sps.sosfilt(sos, tm.tremor_motion(baseline)))
    start_metrics = max(scenario.transient_s, getattr(scenario, "lock_on_s", 0.0) if scenario.has_wearer else 0.0)
    out = []
    for f in scenario.faults:
        pre_lo = max(start_metrics, f.start_s - PRE_WINDOW_S)
        stop = min(scenario.duration_s, f.end_s + RECOVERY_WINDOW_S)
        windows = {"before": (pre_lo, f.start_s) if pre_lo < f.start_s else None,
                   "during": (f.start_s, f.end_s), "recovery": (f.end_s, stop) if f.end_s < stop else None}
        entry: dict[str, Any] = {k: v for k, v in dataclasses.asdict(f).items()
                                 if k in _COMMON or k in _KIND_KEYS[f.kind]}
        for name, win in windows.items():
            if win is None:
                entry[name] = None
                continue
            m = (t >= win[0]) & (t < win[1])
            w: dict[str, Any] = {"start_s": win[0], "end_s": win[1],
                                 "force_rms_error_n": _rms(err[m]),
                                 "peak_pressure_a_pa": float(np.max(pa[m])), "peak_pressure_b_pa": float(np.max(pb[m])),
                                 "min_pressure_a_pa": float(np.min(pa[m])), "min_pressure_b_pa": float(np.min(pb[m])),
                                 "saturated_fraction": float(np.mean(saturated[m]))}
            if tremor is not None:
                w["tremor_amplitude_deg"] = _rms(tremor[m])
                if base_tremor is not None:
                    rb, rr = _rms(base_tremor[m]), _rms(tremor[m])
                    w["tremor_reduction_db"] = (20 * math.log10(rb / rr) if rb and rr else None)
            entry[name] = w
        before = entry["before"]
        if windows["recovery"] is not None:
            lvl = None if before is None or before["force_rms_error_n"] is None else (
                RECOVERY_FACTOR * before["force_rms_error_n"] + 0.05)
            entry["force_recovery_s"] = _recovery_time(t, err, f.end_s, stop, lvl, FORCE_RMS_WINDOW_S)
            if tremor is not None:
                lvl = None if before is None or before["tremor_amplitude_deg"] is None else (
                    RECOVERY_FACTOR * before["tremor_amplitude_deg"] + 0.01)
                entry["tremor_recovery_s"] = _recovery_time(t, tremor, f.end_s, stop, lvl, TREMOR_RMS_WINDOW_S)
            keys = ["force_recovery_s"] + (["tremor_recovery_s"] if tremor is not None else [])
            entry["recovered"] = all(entry[k] is not None for k in keys)
        else:
            entry["force_recovery_s"] = None
            entry["recovered"] = None  # the fault lasts to the end of the run
        out.append(entry)
    return out


__all__ = ["FAULT_KINDS", "Fault", "FaultSchedule", "fault_metrics", "make_schedule", "parse_faults"]
