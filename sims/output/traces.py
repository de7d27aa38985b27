"""Per-tick traces of a run and their CSV form (`traces.csv`).

One row per control tick, SI units, pressures absolute. The first columns are the contract other tools
read (`TRACE_COLUMNS`, in that order; docs/running.md); extra columns follow (`EXTRA_COLUMNS`).

On the bench (`models/bench.xml`) the "joint the cylinder drives" is the load's slide joint: the
`joint_angle_rad` / `joint_velocity_rad_s` columns then hold its position in m and velocity in m/s (the
names are the contract's, kept for every model), and `voluntary_target_rad` and `tremor_torque_nm` are 0
(there is no arm). Before the settling period ends (negative `time_s`) the references sit at their means.
With `orthosis.mode = "off"` the desired pressures are NaN (written `nan`): there is no controller.

`force_n` and `stiffness_n_m` are eq. 5 and eq. 10 on the true chamber pressures at the tick's time;
`valve_*_command` is what was applied from this tick to the next (zero-order hold); `supply_mass_kg` is
the net air drawn from the supply by both valves since the start (t = −settle_s).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO

import numpy as np

from orthosim.actuator import force, stiffness

TRACE_COLUMNS = (
    "time_s", "joint_angle_rad", "joint_velocity_rad_s", "voluntary_target_rad", "tremor_torque_nm",
    "piston_position_m", "piston_velocity_m_s", "pressure_a_pa", "pressure_b_pa",
    "pressure_a_desired_pa", "pressure_b_desired_pa", "spool_a", "spool_b", "valve_a_command",
    "valve_b_command", "force_n", "force_desired_n", "stiffness_n_m", "stiffness_desired_n_m",
    "supply_mass_kg",
)
EXTRA_COLUMNS = (
    "clipped",  # 1 where the (Fd, Kd) request was outside what the cylinder can reach
    "pressure_a_measured_pa", "pressure_b_measured_pa", "piston_position_measured_m",  # what sensors gave
    "load_command_m",  # the load servo's target (bench)
)


class Traces:
    """Named columns of equal length (numpy arrays), in CSV order."""

    def __init__(self, columns: dict[str, np.ndarray]):
        lengths = {len(v) for v in columns.values()}
        if len(lengths) > 1:
            raise ValueError(f"trace columns differ in length: {sorted(lengths)}")
        self.columns = dict(columns)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    def __contains__(self, name: str) -> bool:
        return name in self.columns

    def __iter__(self) -> Iterator[str]:
        return iter(self.columns)

    def __len__(self) -> int:
        return len(next(iter(self.columns.values()))) if self.columns else 0

    @property
    def names(self) -> list[str]:
        return list(self.columns)

    def as_array(self) -> np.ndarray:
        """(rows, columns) float array in `names` order."""
        return np.column_stack([np.asarray(v, dtype=float) for v in self.columns.values()])

    def write_csv(self, path: str | Path) -> Path:
        """Write `traces.csv` atomically (temp name + rename): whole or not at all."""
        data = self.as_array()
        header = ",".join(self.names)

        def write(f: IO[str]) -> None:
            np.savetxt(f, data, fmt="%.10g", delimiter=",", header=header, comments="")

        return atomic_write(path, write)

    @classmethod
    def read_csv(cls, path: str | Path) -> "Traces":
        with open(path) as f:
            names = f.readline().strip().split(",")
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        return cls({n: data[:, i] for i, n in enumerate(names)})


def from_simulation(sim, index: int = 0) -> Traces:
    """Traces of simulation `index` of a batch (`loop.Simulation`), contract columns first."""
    rec, refs, params = sim.ticks, sim.refs, sim.params
    b = index
    p = rec.pressure_pa[:, b]
    xp = rec.piston_position_m[:, b]
    zeros = np.zeros(rec.n_ticks)
    cols = {
        "time_s": rec.time_s.copy(),
        "joint_angle_rad": rec.joint_position[:, b].copy(),
        "joint_velocity_rad_s": rec.joint_velocity[:, b].copy(),
        "voluntary_target_rad": zeros,
        "tremor_torque_nm": zeros.copy(),
        "piston_position_m": xp.copy(),
        "piston_velocity_m_s": rec.piston_velocity_m_s[:, b].copy(),
        "pressure_a_pa": p[:, 0].copy(),
        "pressure_b_pa": p[:, 1].copy(),
        "pressure_a_desired_pa": rec.pressure_desired_pa[:, b, 0].copy(),
        "pressure_b_desired_pa": rec.pressure_desired_pa[:, b, 1].copy(),
        "spool_a": rec.spool[:, b, 0].copy(),
        "spool_b": rec.spool[:, b, 1].copy(),
        "valve_a_command": rec.valve_command[:, b, 0].copy(),
        "valve_b_command": rec.valve_command[:, b, 1].copy(),
        "force_n": force(params, p[:, 0], p[:, 1]),
        "force_desired_n": refs.force_n[:, b].copy(),
        "stiffness_n_m": stiffness(params, p[:, 0], p[:, 1], xp),
        "stiffness_desired_n_m": refs.stiffness_n_m[:, b].copy(),
        "supply_mass_kg": rec.supply_mass_kg[:, b].sum(axis=1),
        "clipped": rec.clipped[:, b].astype(float),
        "pressure_a_measured_pa": rec.pressure_measured_pa[:, b, 0].copy(),
        "pressure_b_measured_pa": rec.pressure_measured_pa[:, b, 1].copy(),
        "piston_position_measured_m": rec.piston_position_measured_m[:, b].copy(),
        "load_command_m": refs.load_position_m[:, b].copy(),
    }
    assert tuple(cols)[: len(TRACE_COLUMNS)] == TRACE_COLUMNS
    return Traces(cols)


def atomic_write(path: str | Path, write: Callable[[IO], None], *, binary: bool = False) -> Path:
    """Create `path` whole or not at all: write a temporary file beside it, then rename over it.
    `write` gets the file, opened for text (or bytes, with `binary`).

    Any exception (including KeyboardInterrupt) removes the temporary file and leaves `path` untouched."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual permissions
        with (os.fdopen(fd, "wb") if binary else os.fdopen(fd, "w", newline="")) as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    """`atomic_write` of a whole text."""
    return atomic_write(path, lambda f: f.write(text))
