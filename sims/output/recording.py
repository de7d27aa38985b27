"""Rerun recordings of runs (`DIR/recording.rrd`), written columnar and atomically.

A recording holds, on one timeline `time` (a duration, integer nanoseconds, = the traces' `time_s`):

- ``world/...`` the 3D scene, built from the MjModel itself (`log_model_geometry`): every geom, static,
  under its body (``world/<body>/<geom>``), positioned by geom_pos/geom_quat relative to the body; each
  body entity ``world/<body>`` gets a Transform3D column (its xpos/xquat) at the display rate; the
  cylinder's line of action ``world/tendons/<tendon>`` (a line strip through the tendon's path points)
  coloured and sized by the cylinder force.
- ``signals/<panel>`` one Scalars column per panel at the full control rate, one instance per series
  (the panel's traces columns present in the run, in `PANELS` order), with a static SeriesLines naming
  and colouring each series; traces columns no panel knows go to ``signals/other/<column>``.
- a default blueprint (`default_blueprint`): the 3D view beside a grid of the signal panels.

The loop gives (a) the traces table (one row per control tick), (b) body poses sampled at the display
rate by a `PoseSampler`, (c) the MjModel; `write_recording` writes the file from them after the run.
`orthosim run` calls it in a writer process started with the run (`sims/output/recording_writer.py`), so that
importing rerun and writing overlap the simulation; tests and batches call it in-process. The file is
written to ``<name>.partial`` beside the target and renamed only after the footer is on disk, so a
crashed or interrupted run never leaves a file with the final name (see `write_recording`).

Batched runs: one recording per run (`batch_recording_path`), each with its own recording id
(`recording_id(scenario, seed, index)`); the entity layout is the same in every file, so the default
blueprint fits each, and several files open side by side with ``rerun a.rrd b.rrd``.
"""

from __future__ import annotations

import contextlib
import os
import time
import uuid
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

APPLICATION_ID = "orthosim"
RECORDING_FILENAME = "recording.rrd"
PARTIAL_SUFFIX = ".partial"
TIMELINE = "time"
WORLD = "world"
SIGNALS = "signals"
DEFAULT_DISPLAY_RATE_HZ = 100.0
_NAMESPACE = uuid.uuid5(uuid.NAMESPACE_URL, "https://github.com/orthosim/orthosim/recording")


# ----------------------------------------------------------------------------------------------------
# Identity and file names


def recording_id(scenario_name: str, seed: int, index: int | None = None) -> str:
    """Deterministic recording id: uuid5 of (scenario name, seed[, batch index]).

    The same scenario and seed always give the same id, so two recordings of one run (e.g. re-runs)
    are recognised by the viewer as the same recording; a batch index keeps batched runs apart."""
    key = f"{scenario_name}|seed={int(seed)}" + ("" if index is None else f"|index={int(index)}")
    return str(uuid.uuid5(_NAMESPACE, key))


def partial_path(path: str | Path) -> Path:
    """The temporary name a recording is written under: ``recording.rrd`` → ``recording.rrd.partial``."""
    path = Path(path)
    return path.with_name(path.name + PARTIAL_SUFFIX)


def batch_recording_path(out_dir: str | Path, index: int, seed: int) -> Path:
    """File of run `index` of a batch: ``OUT/recording-<index:04d>-seed<seed>.rrd`` (one per run)."""
    return Path(out_dir) / f"recording-{int(index):04d}-seed{int(seed)}.rrd"


def _ns(times_s: np.ndarray) -> np.ndarray:
    """Seconds → integer nanoseconds (int64), rounded to the nearest ns."""
    return np.rint(np.asarray(times_s, dtype=np.float64) * 1e9).astype(np.int64)


def time_column(times_s: np.ndarray):
    """The `time` index column for `send_columns`: integer nanoseconds, rounded from seconds.

    Passed as numpy timedelta64[ns]: rerun-sdk 0.41's TimeColumn treats a plain numeric array (int or
    float) as *seconds* and converts it with ``(x * 1e9).astype("timedelta64[ns]")``, which truncates
    (0.0005 s·k can land 1 ns early) and would multiply integer nanoseconds by 1e9 again."""
    import rerun as rr

    return rr.TimeColumn(TIMELINE, duration=_ns(times_s).astype("timedelta64[ns]"))


def _part(name: str | None, fallback: str) -> str:
    import rerun as rr

    return rr.escape_entity_path_part(name) if name else fallback


def body_entity(model: mujoco.MjModel, body_id: int, root: str = WORLD) -> str:
    """Entity path of a body: ``world/<body name or body_<id>>`` (body 0 is ``world/world``)."""
    return f"{root}/{_part(model.body(body_id).name, f'body_{body_id}')}"


def geom_entity(model: mujoco.MjModel, geom_id: int, root: str = WORLD) -> str:
    """Entity path of a geom: ``world/<body>/<geom name or geom_<id>>``."""
    body = body_entity(model, int(model.geom_bodyid[geom_id]), root)
    return f"{body}/{_part(model.geom(geom_id).name, f'geom_{geom_id}')}"


def tendon_entity(name: str, root: str = WORLD) -> str:
    return f"{root}/tendons/{_part(name, 'tendon')}"


def wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    """MuJoCo quaternions (w, x, y, z) → Rerun (x, y, z, w), along the last axis."""
    q = np.asarray(q)
    return q[..., [1, 2, 3, 0]]


# ----------------------------------------------------------------------------------------------------
# Pose sampling during the run


@dataclass
class Poses:
    """Body poses and the tendon path at the display rate (F frames).

    times_s (F,) s; xpos (F, nbody, 3) m, world frame; xquat (F, nbody, 4) MuJoCo order (w, x, y, z);
    tendon_points (F, P, 3) m, the tendon path points (rows past `tendon_npoints[f]` repeat the last
    point); tendon_npoints (F,) int; tendon_obj (F, P) int, MuJoCo's wrap_obj per point (−2 = pulley,
    which splits the path into branches); tendon_force_n (F,) N, or None to take the force from the
    traces' `force_n` at the same times."""

    times_s: np.ndarray
    xpos: np.ndarray
    xquat: np.ndarray
    tendon_points: np.ndarray | None = None
    tendon_npoints: np.ndarray | None = None
    tendon_obj: np.ndarray | None = None
    tendon_force_n: np.ndarray | None = None
    tendon: str | None = None

    def __len__(self) -> int:
        return len(self.times_s)


class PoseSampler:
    """Copies body poses and the tendon path into preallocated arrays at the display rate.

    The loop calls ``sampler.maybe_record(time_s, data)`` once per control tick. A frame is taken on
    tick 0 and then every ``every = max(1, round(control_rate_hz / display_rate_hz))`` ticks, decided by
    an integer countdown (no float comparison); the effective display rate is ``control_rate_hz /
    every`` (`display_rate_hz` attribute). Skipped ticks cost one attribute decrement (~0.1 µs); a
    sampled tick copies xpos, xquat and the tendon's wrap points (~3 µs for the bench).

    Stage: call it where the loop reads the tick's state, i.e. when `data.xpos`, `data.xquat` and
    `data.wrap_xpos` describe `data.time` — after `mj_forward`, or after `mj_step` followed by
    `mj_fwdPosition` (what `MujocoPlant.advance` does). After a bare `mj_step` the kinematics still
    describe the start of the last physics step (one timestep behind `data.time`). The sampler stores
    the `time_s` it is given, so pass the tick's time (the traces' `time_s` of that row). The cylinder
    force is not sampled: `write_recording` takes it from the traces' `force_n` at the frame times
    (computed from the chamber pressures at the tick time, unlike `actuator_force`, which after
    `mj_step` describes the start of the last step).

    `n_ticks` (the run's number of control ticks), if known, preallocates exactly; otherwise the arrays
    grow by doubling. `tendon` names the spatial tendon drawn as the line of action (None: no tendon).
    """

    def __init__(self, model: mujoco.MjModel, display_rate_hz: float = DEFAULT_DISPLAY_RATE_HZ,
                 control_rate_hz: float = 2000.0, *, n_ticks: int | None = None,
                 tendon: str | None = "cylinder"):
        if not (display_rate_hz > 0 and control_rate_hz > 0):
            raise ValueError(f"display_rate_hz and control_rate_hz must be > 0 "
                             f"(got {display_rate_hz!r}, {control_rate_hz!r})")
        self.model = model
        self.every = max(1, int(round(control_rate_hz / display_rate_hz)))
        self.display_rate_hz = control_rate_hz / self.every
        self.nbody = model.nbody
        self.tendon_name = None
        self.tendon_id = -1
        if tendon is not None:
            tid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, tendon)
            if tid >= 0:
                self.tendon_id, self.tendon_name = tid, tendon
        self.max_points = (max(2, min(2 * int(model.tendon_num[self.tendon_id]), 2 * model.nwrap))
                           if self.tendon_id >= 0 else 0)
        cap = 64 if n_ticks is None else max(1, -(-int(n_ticks) // self.every))
        self._alloc(cap)
        self.n = 0
        self._countdown = 0

    def _alloc(self, cap: int) -> None:
        old = getattr(self, "_times", None)
        n = getattr(self, "n", 0)
        times = np.zeros(cap)
        xpos = np.zeros((cap, self.nbody, 3))
        xquat = np.zeros((cap, self.nbody, 4))
        pts = np.zeros((cap, self.max_points, 3))
        npts = np.zeros(cap, dtype=np.int32)
        obj = np.zeros((cap, self.max_points), dtype=np.int32)
        if old is not None:
            times[:n], xpos[:n], xquat[:n] = self._times[:n], self._xpos[:n], self._xquat[:n]
            pts[:n], npts[:n], obj[:n] = self._pts[:n], self._npts[:n], self._obj[:n]
        self._times, self._xpos, self._xquat = times, xpos, xquat
        self._pts, self._npts, self._obj = pts, npts, obj
        self._cap = cap

    def maybe_record(self, time_s: float, data: mujoco.MjData) -> None:
        """Once per control tick; copies a frame on tick 0 and every `every` ticks after it."""
        c = self._countdown
        if c:
            self._countdown = c - 1
            return
        self._countdown = self.every - 1
        self.record(time_s, data)

    def skip(self, max_ticks: int) -> int:
        """After `maybe_record` of a tick: count down the following ticks that take no frame, at most
        `max_ticks`, as that many `maybe_record` calls would; returns how many (a compiled loop runs them
        without calling back)."""
        n = min(self._countdown, max_ticks)
        self._countdown -= n
        return n

    def record(self, time_s: float, data: mujoco.MjData) -> None:
        """Copy one frame now (unconditionally)."""
        i = self.n
        if i == self._cap:
            self._alloc(2 * self._cap)
        self._times[i] = time_s
        self._xpos[i] = data.xpos
        self._xquat[i] = data.xquat
        t = self.tendon_id
        if t >= 0:
            adr = int(data.ten_wrapadr[t])
            num = min(int(data.ten_wrapnum[t]), self.max_points)
            if num:
                pts = data.wrap_xpos.reshape(-1, 3)
                row = self._pts[i]
                row[:num] = pts[adr:adr + num]
                row[num:] = pts[adr + num - 1]
                self._obj[i, :num] = data.wrap_obj.reshape(-1)[adr:adr + num]
                self._obj[i, num:] = -1
            self._npts[i] = num
        self.n = i + 1

    def poses(self) -> Poses:
        """The frames recorded so far (copies trimmed to length)."""
        n = self.n
        has_tendon = self.tendon_id >= 0
        return Poses(self._times[:n].copy(), self._xpos[:n].copy(), self._xquat[:n].copy(),
                     self._pts[:n].copy() if has_tendon else None,
                     self._npts[:n].copy() if has_tendon else None,
                     self._obj[:n].copy() if has_tendon else None, None, self.tendon_name)


def static_poses(model: mujoco.MjModel, data: mujoco.MjData | None = None, time_s: float = 0.0,
                 tendon: str | None = "cylinder") -> Poses:
    """One frame of poses from `data` (or from the model's qpos0 after mj_forward)."""
    if data is None:
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
    sampler = PoseSampler(model, 1.0, 1.0, n_ticks=1, tendon=tendon)
    sampler.record(time_s, data)
    return sampler.poses()


# ----------------------------------------------------------------------------------------------------
# Geometry


_DEFAULT_RGBA = np.array([0.5, 0.5, 0.5, 1.0], dtype=np.float32)


def geom_rgba(model: mujoco.MjModel, geom_id: int) -> np.ndarray:
    """The colour MuJoCo renders a geom with, as uint8 RGBA.

    As in MuJoCo's visualiser: the material's rgba if the geom has a material, overridden by the geom's
    own rgba when that differs from the default (0.5, 0.5, 0.5, 1)."""
    rgba = np.asarray(model.geom_rgba[geom_id], dtype=np.float32)
    mat = int(model.geom_matid[geom_id])
    if mat >= 0 and np.array_equal(rgba, _DEFAULT_RGBA):
        rgba = np.asarray(model.mat_rgba[mat], dtype=np.float32)
    return np.clip(np.rint(rgba * 255), 0, 255).astype(np.uint8)


def _vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (unit length; zero-area leftovers get +z)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    n = np.zeros_like(v)
    if len(f):
        fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        for k in range(3):
            np.add.at(n, f[:, k], fn)
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    out = np.where(norm > 0, n / np.where(norm > 0, norm, 1), [0.0, 0.0, 1.0])
    return out.astype(np.float32)


def _grid_mesh(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and triangles of a height grid z[row (y), col (x)]."""
    nr, nc = z.shape
    xx, yy = np.meshgrid(x, y)
    verts = np.column_stack([xx.ravel(), yy.ravel(), z.ravel()])
    r, c = np.meshgrid(np.arange(nr - 1), np.arange(nc - 1), indexing="ij")
    i0 = (r * nc + c).ravel()
    tri = np.concatenate([np.column_stack([i0, i0 + 1, i0 + nc + 1]),
                          np.column_stack([i0, i0 + nc + 1, i0 + nc])])
    return verts, tri.astype(np.uint32)


def geom_archetype(model: mujoco.MjModel, geom_id: int):
    """The Rerun archetype drawing geom `geom_id` in its own frame, or None for types not drawn.

    Handles plane (a quad of the plane's half-sizes; an infinite plane, size 0, is drawn 4 model extents
    wide), hfield (a triangle grid from hfield_data), sphere, capsule (Rerun's starts at its origin:
    shifted by −half-length), ellipsoid, cylinder, box and mesh (mesh_vert/mesh_face of the geom's mesh,
    with vertex normals). SDF geoms (plugin-defined shapes) are not drawn."""
    import rerun as rr

    g = mujoco.mjtGeom
    gtype = int(model.geom_type[geom_id])
    size = np.asarray(model.geom_size[geom_id], dtype=np.float64)
    color = geom_rgba(model, geom_id)
    if gtype == g.mjGEOM_PLANE:
        half = max(float(model.stat.extent), 1e-3) * 2.0
        hx = size[0] if size[0] > 0 else half
        hy = size[1] if size[1] > 0 else half
        verts = np.array([[-hx, -hy, 0], [hx, -hy, 0], [hx, hy, 0], [-hx, hy, 0]], dtype=np.float32)
        return rr.Mesh3D(vertex_positions=verts, triangle_indices=[[0, 1, 2], [0, 2, 3]],
                         vertex_normals=np.tile([0.0, 0.0, 1.0], (4, 1)), albedo_factor=color,
                         face_rendering="DoubleSided")
    if gtype == g.mjGEOM_HFIELD:
        h = int(model.geom_dataid[geom_id])
        nr, nc = int(model.hfield_nrow[h]), int(model.hfield_ncol[h])
        rx, ry, top, _bottom = (float(v) for v in model.hfield_size[h])
        adr = int(model.hfield_adr[h])
        z = np.asarray(model.hfield_data[adr:adr + nr * nc], dtype=np.float64).reshape(nr, nc) * top
        verts, tri = _grid_mesh(np.linspace(-rx, rx, nc), np.linspace(-ry, ry, nr), z)
        return rr.Mesh3D(vertex_positions=verts.astype(np.float32), triangle_indices=tri,
                         vertex_normals=_vertex_normals(verts, tri), albedo_factor=color,
                         face_rendering="DoubleSided")
    if gtype == g.mjGEOM_SPHERE:
        return rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=[color], fill_mode="Solid")
    if gtype == g.mjGEOM_CAPSULE:
        return rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], translations=[[0, 0, -size[1]]],
                             colors=[color], fill_mode="Solid")
    if gtype == g.mjGEOM_ELLIPSOID:
        return rr.Ellipsoids3D(half_sizes=[size], colors=[color], fill_mode="Solid")
    if gtype == g.mjGEOM_CYLINDER:
        return rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], centers=[[0, 0, 0]],
                              colors=[color], fill_mode="Solid")
    if gtype == g.mjGEOM_BOX:
        return rr.Boxes3D(half_sizes=[size], colors=[color], fill_mode="Solid")
    if gtype == g.mjGEOM_MESH:
        mesh = int(model.geom_dataid[geom_id])
        va, vn = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
        fa, fn = int(model.mesh_faceadr[mesh]), int(model.mesh_facenum[mesh])
        verts = np.asarray(model.mesh_vert[va:va + vn], dtype=np.float32)
        faces = np.asarray(model.mesh_face[fa:fa + fn], dtype=np.uint32)  # indices relative to va
        return rr.Mesh3D(vertex_positions=verts, triangle_indices=faces,
                         vertex_normals=_vertex_normals(verts, faces), albedo_factor=color)
    return None


def log_model_geometry(rec, model: mujoco.MjModel, *, root: str = WORLD) -> list[str]:
    """Log every geom of `model` once (static) under its body; return the geom entity paths logged.

    Each geom is an entity ``<root>/<body>/<geom>`` with a static Transform3D (geom_pos, geom_quat
    relative to the body) and its shape in that frame (`geom_archetype`). Body entities ``<root>/<body>``
    are left for the per-frame body poses. Geoms that cannot be drawn (SDF) are skipped with one
    warning naming them. Also logs Z-up view coordinates at `root` (MuJoCo's convention)."""
    import rerun as rr

    rec.log(root, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    logged, skipped = [], []
    for i in range(model.ngeom):
        arch = geom_archetype(model, i)
        path = geom_entity(model, i, root)
        if arch is None:
            skipped.append(f"{path} (type {mujoco.mjtGeom(int(model.geom_type[i])).name})")
            continue
        rec.log(path, rr.Transform3D(translation=model.geom_pos[i],
                                     quaternion=wxyz_to_xyzw(model.geom_quat[i])), static=True)
        rec.log(path, arch, static=True)
        logged.append(path)
    if skipped:
        warnings.warn("recording: geoms not drawn: " + ", ".join(skipped), stacklevel=2)
    return logged


def log_body_poses(rec, model: mujoco.MjModel, poses: Poses, *, root: str = WORLD, times=None) -> None:
    """Transform3D columns (translation, quaternion) for every body but the world, one row per frame.
    `times`: the frames' `time_column` if already made."""
    import rerun as rr

    times = [time_column(poses.times_s) if times is None else times]
    xyzw = wxyz_to_xyzw(poses.xquat)
    for b in range(1, model.nbody):
        rec.send_columns(body_entity(model, b, root), indexes=times,
                         columns=rr.Transform3D.columns(translation=poses.xpos[:, b, :],
                                                        quaternion=xyzw[:, b, :]))


def _force_colors(force: np.ndarray, scale: float) -> np.ndarray:
    """Push (F > 0) → red, pull (F < 0) → blue, saturating from grey at |F| = scale."""
    f = np.clip(np.nan_to_num(force) / scale, -1.0, 1.0)[:, None]
    grey = np.array([150.0, 150.0, 150.0])
    red, blue = np.array([230.0, 40.0, 30.0]), np.array([30.0, 90.0, 230.0])
    rgb = np.where(f >= 0, grey + f * (red - grey), grey - f * (blue - grey))
    return np.column_stack([np.rint(rgb), np.full(len(f), 255)]).astype(np.uint8)


def tendon_strips(poses: Poses) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The line of action's strips of every frame, vectorised (no per-frame Python).

    Frame f's path is its first `tendon_npoints[f]` points; a pulley point (wrap_obj −2) is dropped and
    starts a new branch; branches of fewer than 2 points are dropped; a frame left with no branch gets
    one degenerate strip (its first point twice, or the origin), so that every frame has a row.
    Returns (points (M, 3) float32, points per strip (S,), strips per frame (F,)), strips in frame order."""
    pts = np.asarray(poses.tendon_points, dtype=np.float64)
    n_frames, n_max = pts.shape[0], pts.shape[1]
    npts = np.minimum(np.asarray(poses.tendon_npoints, dtype=np.int64), n_max)
    obj = np.asarray(poses.tendon_obj)
    valid = np.arange(n_max)[None, :] < npts[:, None]
    pulley = valid & (obj == -2)
    group = np.cumsum(pulley, axis=1)
    f_idx, p_idx = np.nonzero(valid & ~pulley)  # row-major: frame by frame, points in path order
    key = f_idx * (n_max + 1) + group[f_idx, p_idx]  # one key per (frame, branch)
    first = np.ones(len(key), dtype=bool)
    first[1:] = key[1:] != key[:-1]
    run = np.cumsum(first) - 1
    run_len = np.bincount(run, minlength=int(first.sum()))
    run_frame = f_idx[first]
    keep_run = run_len >= 2
    keep_pt = keep_run[run]
    per_frame = np.bincount(run_frame[keep_run], minlength=n_frames)
    empty = np.flatnonzero(per_frame == 0)
    first_pt = pts[empty, 0, :] if n_max else np.zeros((len(empty), 3))
    start = np.where(npts[empty, None] > 0, first_pt, 0.0)  # the degenerate strips' point
    points = np.concatenate([pts[f_idx[keep_pt], p_idx[keep_pt]], np.repeat(start, 2, axis=0)])
    point_frame = np.concatenate([f_idx[keep_pt], np.repeat(empty, 2)])
    lengths = np.concatenate([run_len[keep_run], np.full(len(empty), 2, dtype=np.int64)])
    strip_frame = np.concatenate([run_frame[keep_run], empty])
    points = points[np.argsort(point_frame, kind="stable")].astype(np.float32)
    lengths = lengths[np.argsort(strip_frame, kind="stable")]
    per_frame[empty] = 1
    return points, lengths, per_frame


def _strips_array(points: np.ndarray, lengths: np.ndarray):
    """Strips as the Arrow array LineStrips3D takes (list of 3-vectors), built without a Python loop."""
    import pyarrow as pa
    from rerun.components import LineStrip3DBatch

    offsets = np.zeros(len(lengths) + 1, dtype=np.int32)
    np.cumsum(lengths, out=offsets[1:])
    inner = pa.FixedSizeListArray.from_arrays(pa.array(np.ascontiguousarray(points, np.float32).ravel()), 3)
    return pa.ListArray.from_arrays(pa.array(offsets), inner).cast(LineStrip3DBatch._ARROW_DATATYPE)


def log_tendon(rec, model: mujoco.MjModel, poses: Poses, force_n: np.ndarray | None, *,
               root: str = WORLD, times=None) -> str | None:
    """The line of action: one line strip per frame through the tendon's path points (split at pulleys,
    `tendon_strips`), coloured by the force (push red, pull blue) and thickened with |force|. Returns the
    entity path. `times`: the frames' `time_column` if already made."""
    import rerun as rr

    if poses.tendon_points is None or poses.tendon is None or len(poses) == 0:
        return None
    tid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, poses.tendon)
    width = float(model.tendon_width[tid]) if tid >= 0 and model.tendon_width[tid] > 0 else 0.003
    points, lengths, counts = tendon_strips(poses)
    if force_n is None:
        force_n = np.zeros(len(poses))
    force_n = np.asarray(force_n, dtype=np.float64)
    scale = float(np.nanmax(np.abs(force_n))) if np.any(np.isfinite(force_n)) else 0.0
    scale = scale if scale > 0 else 1.0
    colors = np.repeat(_force_colors(force_n, scale), counts, axis=0)
    radii = np.repeat(width * (1.0 + 1.5 * np.abs(np.nan_to_num(force_n)) / scale), counts)
    path = tendon_entity(poses.tendon, root)
    if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "tendons") >= 0:  # keep clear of that body's frame
        path = f"{root}/_tendons/{_part(poses.tendon, 'tendon')}"
    cols = rr.LineStrips3D.columns(strips=_strips_array(points, lengths), colors=colors,
                                   radii=radii.astype(np.float32))
    rec.send_columns(path, indexes=[time_column(poses.times_s) if times is None else times],
                     columns=cols.partition(counts))
    return path


# ----------------------------------------------------------------------------------------------------
# Signals


@dataclass(frozen=True)
class Series:
    column: str  # traces column
    name: str  # legend name
    color: tuple[int, int, int] | None  # None: the viewer's choice
    width: float = 1.5
    visible: bool = True
    hidden_with: str | None = None  # logged hidden (visible_series false) when the traces have this column
    shown_with: str | None = None  # … and unless they have this one

    def shown(self, columns) -> bool:
        return self.visible and self.hidden_with not in columns and (self.shown_with is None
                                                                     or self.shown_with in columns)


@dataclass(frozen=True)
class Panel:
    key: str  # entity ``signals/<key>/...``
    title: str  # may contain {joint_unit}
    series: tuple[tuple[str, Series], ...]  # (entity name, series)
    step: bool = False  # step interpolation (flags)
    shown_with: str | None = None  # in the blueprint only when the traces have this column


#: The column only a run with a wearer has (the wrist angle the orthosis reconstructs): the tremor's
#: panel and the voluntary target are not drawn for the bench, whose traces hold zeros there.
WEARER_COLUMN = "wrist_angle_measured_rad"


_RED, _RED_L = (220, 50, 40), (245, 150, 130)
_BLUE, _BLUE_L = (40, 90, 220), (140, 180, 245)
_BLACK, _GREY, _GREEN = (30, 30, 30), (150, 150, 150), (40, 160, 70)
_ORANGE, _PURPLE = (240, 140, 20), (140, 70, 180)

PANELS: tuple[Panel, ...] = (
    Panel("pressure", "Chamber pressures: desired vs actual (Pa, absolute)", (
        ("a", Series("pressure_a_pa", "P_a actual", _RED, 2.0)),
        ("a_desired", Series("pressure_a_desired_pa", "P_a desired", _RED_L, 1.5)),
        ("b", Series("pressure_b_pa", "P_b actual", _BLUE, 2.0)),
        ("b_desired", Series("pressure_b_desired_pa", "P_b desired", _BLUE_L, 1.5)),
        ("a_measured", Series("pressure_a_measured_pa", "P_a measured", (200, 120, 110), 1.0, False)),
        ("b_measured", Series("pressure_b_measured_pa", "P_b measured", (110, 130, 200), 1.0, False)),
    )),
    Panel("force", "Cylinder force: desired vs actual (N)", (
        ("actual", Series("force_n", "F actual", _BLACK, 2.0)),
        ("desired", Series("force_desired_n", "F desired", _ORANGE, 1.5)),
    )),
    Panel("stiffness", "Cylinder stiffness: desired vs actual (N/m)", (
        ("actual", Series("stiffness_n_m", "K actual", _BLACK, 2.0)),
        ("desired", Series("stiffness_desired_n_m", "K desired", _PURPLE, 1.5)),
    )),
    Panel("valves", "Valves: commands and spool positions (normalised, -1 to 1)", (
        ("a_command", Series("valve_a_command", "u_a command", _RED_L, 1.0)),
        ("a_spool", Series("spool_a", "z_a spool", _RED, 2.0)),
        ("b_command", Series("valve_b_command", "u_b command", _BLUE_L, 1.0)),
        ("b_spool", Series("spool_b", "z_b spool", _BLUE, 2.0)),
    )),
    Panel("joint", "Joint: angle vs voluntary target ({joint_unit})", (
        ("angle", Series("joint_angle_rad", "joint angle", _BLACK, 2.0)),
        ("target", Series("voluntary_target_rad", "voluntary target", _GREEN, 1.5, shown_with=WEARER_COLUMN)),
        # the bench's load servo (m); a run with a wearer has none: its column holds zeros
        ("load_command", Series("load_command_m", "load servo target", _GREY, 1.0, hidden_with=WEARER_COLUMN)),
    )),
    Panel("piston", "Piston position (m from mid-stroke)", (
        ("position", Series("piston_position_m", "x_p actual", _BLACK, 2.0)),
        ("measured", Series("piston_position_measured_m", "x_p measured", _GREY, 1.0, False)),
    )),
    Panel("tremor", "Tremor torque (N·m)", (
        ("torque", Series("tremor_torque_nm", "tremor torque", _PURPLE, 1.5)),
        ("observer", Series("tremor_torque_estimate_nm", "observer's estimate (torque strategies)", _ORANGE, 1.0)),
    ), shown_with=WEARER_COLUMN),
    Panel("tremor_estimate", "Tremor estimator: frequency (Hz) and amplitude", (
        ("frequency_hz", Series("tremor_frequency_estimate_hz", "frequency estimate (Hz)", _ORANGE, 2.0)),
        ("frequency_true_hz", Series("tremor_frequency_hz", "frequency of the tremor (Hz)", _GREY, 1.0)),
        ("amplitude", Series("tremor_amplitude_estimate_rad", "amplitude estimate (rad)", _GREEN, 2.0)),
    )),
    Panel("air", "Air drawn from the supply (kg)", (
        ("supply_mass", Series("supply_mass_kg", "net air drawn", _GREEN, 2.0)),
    )),
    Panel("clipped", "Clipped request (1 = (Fd, Kd) outside what the cylinder can reach)", (
        ("flag", Series("clipped", "clipped", _RED, 1.5)),
    ), step=True),
)
#: traces columns that are not plotted (the time axis).
_NOT_SIGNALS = {"time_s"}


def signal_entity(panel: str) -> str:
    """Entity of a panel's series: ``signals/<panel>`` (one Scalars column, one instance per series)."""
    return f"{SIGNALS}/{panel}"


def other_entity(column: str) -> str:
    """Entity of a traces column no panel knows: ``signals/other/<column>``."""
    return f"{SIGNALS}/other/{_part(column, 'column')}"


def signal_layout(columns) -> list[tuple[str, Panel | None, list[tuple[str, Series]]]]:
    """How the traces `columns` (names) are logged: [(entity, panel or None, [(column, series), …])].

    One entity per panel that has at least one of its columns (`PANELS` order), its series in the
    panel's order, absent columns left out; then one entity per column no panel knows (`other_entity`,
    a single series named after the column). `time_s` is the time axis, not a signal."""
    present = set(columns)
    layout: list[tuple[str, Panel | None, list[tuple[str, Series]]]] = []
    known = set(_NOT_SIGNALS)
    for p in PANELS:
        members = [(s.column, s) for _, s in p.series if s.column in present]
        known.update(s.column for _, s in p.series)
        if members:
            layout.append((signal_entity(p.key), p, members))
    for col in columns:
        if col not in known:
            layout.append((other_entity(col), None, [(col, Series(col, col, None))]))
    return layout


def signal_columns(columns=None) -> dict[str, tuple[str, int]]:
    """traces column → (entity path, series index in that entity's Scalars) for the traces `columns`
    (default: every column a panel knows)."""
    if columns is None:
        columns = [s.column for p in PANELS for _, s in p.series]
    return {col: (entity, i) for entity, _, members in signal_layout(columns)
            for i, (col, _) in enumerate(members)}


def joint_unit_of(model: mujoco.MjModel) -> str:
    """'m' when the model's only 1-dof joints are slides (the bench), else 'rad'."""
    types = {int(t) for t in model.jnt_type}
    one_dof = types & {int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)}
    return "m" if one_dof == {int(mujoco.mjtJoint.mjJNT_SLIDE)} else "rad"


def _columns(traces: Any) -> dict[str, np.ndarray]:
    if isinstance(traces, Mapping):
        return {k: np.asarray(v) for k, v in traces.items()}
    if hasattr(traces, "columns") and isinstance(traces.columns, Mapping):  # sims.output.traces.Traces
        return {k: np.asarray(v) for k, v in traces.columns.items()}
    raise TypeError(f"traces must be a mapping of column name → array (got {type(traces).__name__})")


def _checked_columns(traces: Any) -> dict[str, np.ndarray]:
    cols = _columns(traces)
    if "time_s" not in cols:
        raise ValueError("traces need a 'time_s' column")
    n = len(cols["time_s"])
    bad = sorted(k for k, v in cols.items() if len(v) != n)
    if bad:
        raise ValueError(f"trace columns differ in length from time_s ({n}): {bad}")
    return cols


def log_signals(rec, traces: Mapping[str, np.ndarray], *, times=None) -> list[str]:
    """The traces at the full control rate, one entity per panel (`signal_layout`): a Scalars column
    with one instance per series, sent at once (one `send_columns` per panel), and a static SeriesLines
    naming, colouring and sizing each series (hidden ones: visible_series false; flags drawn as steps).
    `times`: the traces' `time_column` if already made. Returns the panel keys that got a series."""
    import rerun as rr

    cols = _checked_columns(traces)
    times = [time_column(cols["time_s"]) if times is None else times]
    present = []
    for path, panel, members in signal_layout(cols):
        series = [s for _, s in members]
        style = dict(names=[s.name for s in series])
        if panel is not None:
            style.update(colors=[s.color for s in series], widths=[s.width for s in series],
                         visible_series=[s.shown(cols) for s in series],
                         interpolation_mode="StepAfter" if panel.step else None)
            present.append(panel.key)
        rec.log(path, rr.SeriesLines(**style), static=True)
        if len(members) == 1:
            values = np.asarray(cols[members[0][0]], dtype=np.float64)
        else:  # (T, k): one row per tick, one instance per series
            values = np.column_stack([np.asarray(cols[c], dtype=np.float64) for c, _ in members])
        rec.send_columns(path, indexes=times, columns=rr.Scalars.columns(scalars=values))
    return present


# ----------------------------------------------------------------------------------------------------
# Blueprint


#: the default camera looks from this direction (world frame, Z up): in front of and beside the model,
#: from above, so that a limb along +x hanging from above is seen whole, with what sits on top of it
_EYE_DIRECTION = np.array([0.55, -1.0, 0.6])
#: eye distance from the scene's centre, in bounding radii (fits the viewer's default field of view)
_EYE_DISTANCE_RADII = 1.9


def default_eye(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """(eye position, look target) of the default 3D camera: framing every geom but planes and height
    fields (the floor) at the model's qpos0, from `_EYE_DIRECTION`."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    floor = (int(mujoco.mjtGeom.mjGEOM_PLANE), int(mujoco.mjtGeom.mjGEOM_HFIELD))
    keep = np.array([int(t) not in floor for t in model.geom_type], dtype=bool)
    if not keep.any():
        return np.array([1.0, -1.0, 1.0]), np.zeros(3)
    r = model.geom_rbound[keep][:, None]
    lo = np.min(data.geom_xpos[keep] - r, axis=0)
    hi = np.max(data.geom_xpos[keep] + r, axis=0)
    centre, radius = 0.5 * (lo + hi), max(0.5 * float(np.linalg.norm(hi - lo)), 1e-3)
    direction = _EYE_DIRECTION / np.linalg.norm(_EYE_DIRECTION)
    return centre + _EYE_DISTANCE_RADII * radius * direction, centre


def default_blueprint(panels: list[str] | None = None, *, joint_unit: str = "rad", title: str = "Scene",
                      summary: bool = False, tremor: bool = False, eye=None):
    """The 3D view (left) beside a grid of the signal panels (right); the time panel (collapsed to its
    play bar) below.

    `panels` are the panel keys to show (default: all of `PANELS`), in `PANELS` order. `summary`: the
    summary panel (`recording_answer.SUMMARY`) under the 3D view. `eye`: (position, look target) of
    the 3D camera (`default_eye`), or None for the viewer's own choice. `tremor` (a run with its baseline):
    a row above the grid answers how much tremor the orthosis took away — the tremor motion with and
    without the orthosis, the tremor torque beside it, and the spectrum."""
    import rerun.blueprint as rrb

    from orthosim.sims.output import recording_answer as A

    keys = [p.key for p in PANELS] if panels is None else list(panels)
    views = {p.key: rrb.TimeSeriesView(origin=f"{SIGNALS}/{p.key}", name=p.title.format(joint_unit=joint_unit),
                                       plot_legend=rrb.PlotLegend(corner="RightTop"))
             for p in PANELS if p.key in keys}
    controls = None if eye is None else rrb.EyeControls3D(position=eye[0], look_target=eye[1], eye_up=[0, 0, 1])
    scene = rrb.Spatial3DView(origin=WORLD, name=title, eye_controls=controls)
    left = rrb.Vertical(scene, rrb.TextDocumentView(origin=A.SUMMARY, name="Summary: checks and metrics"),
                        row_shares=[3, 2]) if summary else scene
    top = None
    if tremor:
        torque = [views.pop("tremor")] if "tremor" in views else []
        top = rrb.Horizontal(
            rrb.TimeSeriesView(origin=A.TREMOR_MOTION, name=A.TREMOR_MOTION_TITLE,
                               plot_legend=rrb.PlotLegend(corner="RightTop")),
            *torque,
            rrb.BarChartView(origin=A.SPECTRUM, name=A.SPECTRUM_TITLE, plot_legend=rrb.PlotLegend(corner="RightTop")),
            column_shares=[2, 1, 2] if torque else [1, 1])
    grid = rrb.Grid(*views.values(), grid_columns=3 if tremor else 2) if views else None
    right = rrb.Vertical(top, grid, row_shares=[2, 3]) if top is not None and grid is not None else (top or grid)
    layout = rrb.Horizontal(left, right, column_shares=[2, 3]) if right is not None else left
    return rrb.Blueprint(layout, rrb.BlueprintPanel(state="collapsed"),
                         rrb.SelectionPanel(state="collapsed"), rrb.TimePanel(state="collapsed"))


# ----------------------------------------------------------------------------------------------------
# Writing


def _as_poses(poses: Any) -> Poses | None:
    if poses is None or isinstance(poses, Poses):
        return poses
    if isinstance(poses, PoseSampler):
        return poses.poses()
    if isinstance(poses, Mapping):
        return Poses(**{k: (np.asarray(v) if k != "tendon" and v is not None else v)
                        for k, v in poses.items()})
    raise TypeError(f"poses must be Poses, a PoseSampler, a mapping or None (got {type(poses).__name__})")


def _frame_force(traces: dict[str, np.ndarray], poses: Poses) -> np.ndarray | None:
    """The traces' force_n at the frame times (the nearest tick)."""
    if poses.tendon_force_n is not None:
        return np.asarray(poses.tendon_force_n, dtype=np.float64)
    if "force_n" not in traces or len(traces["time_s"]) == 0:
        return None
    t = np.asarray(traces["time_s"], dtype=np.float64)
    idx = np.clip(np.searchsorted(t, poses.times_s), 0, len(t) - 1)
    prev = np.clip(idx - 1, 0, len(t) - 1)
    idx = np.where(np.abs(t[prev] - poses.times_s) < np.abs(t[idx] - poses.times_s), prev, idx)
    return np.asarray(traces["force_n"], dtype=np.float64)[idx]


def _lap(timings: dict | None, key: str, t0: float) -> float:
    now = time.perf_counter()
    if timings is not None:
        timings[key] = timings.get(key, 0.0) + now - t0
    return now


def write_recording(path: str | Path, model: mujoco.MjModel, traces: Any, poses: Any = None, *,
                    scenario_name: str, seed: int, tendon: str | None = "cylinder",
                    index: int | None = None, joint_unit: str | None = None, commit: bool = True,
                    timings: dict | None = None, baseline: Any = None, metrics: Any = None,
                    spectrum: Any = None) -> Path:
    """Write the run's recording to `path` (e.g. ``DIR/recording.rrd``) and return the path.

    model: the MjModel that ran. traces: mapping column → (T,) array (or `sims.output.traces.Traces`), with
    `time_s`; columns the panels know become series (missing ones produce no series). poses: a `Poses`,
    the `PoseSampler` itself, a mapping of `Poses` fields, or None (the model at qpos0, one frame at the
    first trace time). tendon: with poses=None, the spatial tendon drawn as the line of action; with a
    sampler, the tendon it sampled is drawn; None: no line of action.
    scenario_name/seed[/index]: the recording id (`recording_id`); application id `orthosim`.

    Atomic: the data go to ``<path>.partial`` in the same folder; after the footer is written
    (`disconnect`) the file is renamed to `path` (`os.replace`). On any exception (including
    KeyboardInterrupt) the partial file is removed and `path` is left as it was. Everything is sent
    columnar (`send_columns`), once. `commit=False` stops before the rename and returns the complete
    partial file (the recording writer process does this; its parent renames, `commit_recording`).
    `timings`, a dict, gets the seconds spent per stage (setup, geometry, poses, signals, answer, flush).

    baseline: the traces (mapping or `Traces`) of the run's orthosis-off baseline, or None; metrics: the
    run's metrics dict (as in metrics.json), a callable returning it (called once the scene and signals
    are logged: the writer process gets the metrics after the data), or None. With metrics, the
    recording gets the summary panel; with a baseline too, the tremor motion with and without the
    orthosis and its spectrum (`sims/output/recording_answer.py`). spectrum: the `SpectrumPlot` (or a callable
    returning it) if already computed — the writer process gets it from the run's process, which has
    scipy loaded — else it is computed here (`recording_answer.spectrum_plot`).

    This is the one implementation of the file's content: `orthosim run` calls it in the writer
    process (`sims/output/recording_writer.py`), tests and batch recordings in-process."""
    import rerun as rr

    t = time.perf_counter()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = partial_path(path)
    cols = _checked_columns(traces)
    poses = _as_poses(poses)
    if poses is None:
        t0 = float(cols["time_s"][0]) if len(cols["time_s"]) else 0.0
        poses = static_poses(model, time_s=t0, tendon=tendon)
    elif tendon is None:
        poses = Poses(poses.times_s, poses.xpos, poses.xquat)
    if poses.xpos.shape[1:] != (model.nbody, 3) or poses.xquat.shape[1:] != (model.nbody, 4):
        raise ValueError(f"poses: expected xpos (F, {model.nbody}, 3) and xquat (F, {model.nbody}, 4), "
                         f"got {poses.xpos.shape} and {poses.xquat.shape}")
    from orthosim.sims.output import recording_answer as A

    unit = joint_unit or joint_unit_of(model)
    panels = [p.key for p in PANELS if any(s.column in cols for _, s in p.series)
              and (p.shown_with is None or p.shown_with in cols)]
    tremor = baseline is not None and metrics is not None and A.has_tremor_motion(cols)
    baseline = A.baseline_columns(_columns(baseline)) if tremor else None
    name = f"{scenario_name} (seed {seed})" + ("" if index is None else f" #{index}")
    blueprint = default_blueprint(panels, joint_unit=unit, title=f"Scene: {name}", summary=metrics is not None,
                                  tremor=tremor, eye=default_eye(model))
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id(scenario_name, seed, index))
    try:
        rec.save(tmp, default_blueprint=blueprint)
        rec.send_recording_name(f"{scenario_name} seed {seed}" + ("" if index is None else f" #{index}"))
        rec.send_property("orthosim", rr.AnyValues(scenario=scenario_name, seed=int(seed),
                                                   index=-1 if index is None else int(index),
                                                   control_ticks=len(cols["time_s"]),
                                                   display_frames=len(poses)))
        t = _lap(timings, "setup", t)
        log_model_geometry(rec, model)
        t = _lap(timings, "geometry", t)
        frame_times = time_column(poses.times_s)
        log_body_poses(rec, model, poses, times=frame_times)
        log_tendon(rec, model, poses, _frame_force(cols, poses), times=frame_times)
        t = _lap(timings, "poses", t)
        log_signals(rec, cols)
        if tremor:
            A.log_tremor_motion(rec, cols, baseline)
        t = _lap(timings, "signals", t)
        if metrics is not None:
            got = metrics() if callable(metrics) else metrics
            t = _lap(timings, "metrics_wait", t)
            if tremor and got.get("lock_on_s") is not None:
                plot = spectrum() if callable(spectrum) else spectrum
                A.log_spectrum(rec, plot if plot is not None else A.spectrum_plot(cols, baseline, got))
            A.log_summary(rec, got, name)
            t = _lap(timings, "answer", t)
        rec.flush()
        rec.disconnect()  # writes the footer and closes the file
        t = _lap(timings, "flush", t)
        if commit:
            os.replace(tmp, path)
    except BaseException:
        try:
            rec.disconnect()
        finally:
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
        raise
    return path if commit else tmp


@contextlib.contextmanager
def recording_file(path: str | Path, blueprint, *, application_id: str = APPLICATION_ID,
                   recording_id: str | None = None):
    """A RecordingStream saving to `path`, atomically: ``with recording_file(path, bp) as rec: rec.log(...)``
    writes ``<path>.partial`` and renames it to `path` once the footer is written; an exception removes
    the partial file and leaves `path` as it was. For the recordings made from finished results
    (`orthosim compare`, the workflow pictures); a run's own recording is `write_recording`'s."""
    import rerun as rr

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = partial_path(path)
    rec = rr.RecordingStream(application_id, recording_id=recording_id)
    try:
        rec.save(tmp, default_blueprint=blueprint)
        yield rec
        rec.flush()
        rec.disconnect()  # writes the footer
        commit_recording(path)
    except BaseException:
        rec.disconnect()
        tmp.unlink(missing_ok=True)
        raise


def commit_recording(path: str | Path) -> Path:
    """Give a complete ``<path>.partial`` (footer written: `write_recording(..., commit=False)`) its
    final name `path`, replacing any previous file (`os.replace`: atomic within a folder)."""
    path = Path(path)
    os.replace(partial_path(path), path)
    return path


__all__ = ["APPLICATION_ID", "PANELS", "PoseSampler", "Poses", "RECORDING_FILENAME", "TIMELINE",
           "batch_recording_path", "body_entity", "commit_recording", "default_blueprint", "geom_entity",
           "geom_rgba", "log_model_geometry", "partial_path", "recording_file", "recording_id", "signal_columns",
           "signal_layout", "static_poses", "tendon_strips", "write_recording"]
