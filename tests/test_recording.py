"""Rerun recordings (`orthosim.sims.output.recording`) and `orthosim view` (`orthosim.sims.output.view`).

Everything is read back with `rerun.chunk.RrdReader` (no display needed). Anything that runs the rerun
CLI gets HOME and the XDG folders pointed at a temporary directory (the CLI writes analytics there).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time
from collections import defaultdict
from pathlib import Path

import mujoco
import numpy as np
import pytest

rr = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402

from orthosim.sims import cli  # noqa: E402
from orthosim.sims.output import recording as R  # noqa: E402
from orthosim.sims.output import view as V  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "models" / "bench.xml"

ALL_GEOMS_XML = """
<mujoco model="every geom type">
  <asset>
    <material name="red" rgba="0.8 0.1 0.1 1"/>
    <mesh name="tet" vertex="0 0 0  0.1 0 0  0 0.1 0  0 0 0.1"/>
    <hfield name="bumps" nrow="3" ncol="4" size="0.5 0.4 0.1 0.05"
            elevation="0 0.2 0.4 0.6  0.1 0.3 0.5 0.7  1 0.8 0.6 0.4"/>
  </asset>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.1" rgba="0.2 0.3 0.4 1"/>
    <geom name="patch" type="plane" size="0.3 0.2 0.1" pos="2 0 0"/>
    <geom name="terrain" type="hfield" hfield="bumps" pos="-2 0 0"/>
    <site name="anchor" pos="0 0 1"/>
    <body name="arm" pos="0 0 1" euler="0.3 0.2 0.1">
      <joint name="shoulder" type="hinge" axis="0 1 0"/>
      <geom name="upper" type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" material="red"/>
      <geom type="sphere" size="0.05" pos="0.3 0 0" rgba="0 1 0 1"/>
      <body name="hand" pos="0.3 0 0" quat="0.9 0.1 0.3 0.2">
        <joint name="wrist" type="hinge" axis="0 0 1"/>
        <geom name="palm" type="box" size="0.05 0.03 0.01" pos="0.06 0 0" euler="0 0.4 0"/>
        <geom name="egg" type="ellipsoid" size="0.02 0.03 0.04" pos="0.12 0.01 0"/>
        <geom name="can" type="cylinder" size="0.02 0.05" pos="0 0.05 0" euler="1 0 0"/>
        <geom name="tet" type="mesh" mesh="tet" pos="0.1 0.1 0.02" material="red"/>
        <site name="tip" pos="0.15 0 0"/>
      </body>
    </body>
    <body name="puck" pos="0.5 0.5 0.5">
      <freejoint/>
      <geom type="box" size="0.03 0.03 0.03" rgba="1 1 0 1"/>
    </body>
  </worldbody>
  <tendon>
    <spatial name="cylinder" width="0.004">
      <site site="anchor"/>
      <geom geom="can"/>
      <site site="tip"/>
    </spatial>
  </tendon>
</mujoco>
"""

ARCHETYPE_OF = {
    "mjGEOM_PLANE": "Mesh3D", "mjGEOM_HFIELD": "Mesh3D", "mjGEOM_SPHERE": "Ellipsoids3D",
    "mjGEOM_CAPSULE": "Capsules3D", "mjGEOM_ELLIPSOID": "Ellipsoids3D", "mjGEOM_CYLINDER": "Cylinders3D",
    "mjGEOM_BOX": "Boxes3D", "mjGEOM_MESH": "Mesh3D",
}


# ----------------------------------------------------------------------------------------------------
# helpers


def _home_env(home: Path) -> dict[str, str]:
    return dict(HOME=str(home), XDG_CONFIG_HOME=str(home / ".config"),
                XDG_DATA_HOME=str(home / ".local/share"), XDG_CACHE_HOME=str(home / ".cache"),
                XDG_STATE_HOME=str(home / ".local/state"))


@pytest.fixture(autouse=True)
def _isolated_home(tmp_path_factory, monkeypatch):
    """Every test here (and any rerun process it starts) sees a temporary HOME and XDG folders."""
    home = tmp_path_factory.mktemp("home")
    for key, value in _home_env(home).items():
        monkeypatch.setenv(key, value)


@pytest.fixture
def rerun_env(tmp_path):
    """Environment for the rerun CLI with HOME/XDG folders inside tmp_path."""
    home = tmp_path / "home"
    home.mkdir()
    return {**os.environ, **_home_env(home)}


class Readback:
    """Every chunk of a recording's first store, grouped by entity path."""

    def __init__(self, path: Path):
        self.path = path
        self.by_entity: dict[str, list] = defaultdict(list)
        for chunk in RrdReader(path).store().stream():
            rb = chunk.to_record_batch()
            self.by_entity[rb.schema.metadata[b"rerun:entity_path"].decode()].append(rb)

    def entities(self) -> set[str]:
        return set(self.by_entity)

    def components(self, entity: str) -> set[str]:
        return {n for rb in self.by_entity[entity] for n in rb.schema.names}

    def static(self, entity: str, component: str):
        """The component's value in the entity's static chunk (a python list of instances)."""
        for rb in self.by_entity[entity]:
            if component in rb.schema.names and "time" not in rb.schema.names:
                return rb.column(component).to_pylist()[-1]
        raise KeyError(f"{entity}:{component} (static)")

    def temporal(self, entity: str, component: str) -> tuple[np.ndarray, list]:
        """(times in ns, per-row values) over all the entity's chunks, sorted by time."""
        times, values = [], []
        for rb in self.by_entity[entity]:
            if component in rb.schema.names and "time" in rb.schema.names:
                times.append(np.asarray(rb.column("time").cast("int64").to_numpy()))
                values.extend(rb.column(component).to_pylist())
        if not times:
            raise KeyError(f"{entity}:{component} (temporal)")
        t = np.concatenate(times)
        order = np.argsort(t, kind="stable")
        return t[order], [values[i] for i in order]

    def scalars(self, entity: str) -> tuple[np.ndarray, np.ndarray]:
        """(times in ns, values (T, k): one column per series of the entity)."""
        t, v = self.temporal(entity, "Scalars:scalars")
        return t, np.array([[np.nan if x is None else x for x in row] for row in v], dtype=np.float64)

    def content(self) -> dict:
        """entity → component → sorted [(time or None, value)], without row ids and the start time."""
        out: dict = defaultdict(lambda: defaultdict(list))
        for entity, batches in self.by_entity.items():
            for rb in batches:
                times = rb.column("time").cast("int64").to_pylist() if "time" in rb.schema.names else None
                for name in rb.schema.names:
                    if name in ("time", "rerun.controls.RowId", "RecordingInfo:start_time"):
                        continue
                    values = rb.column(name).to_pylist()
                    out[entity][name].extend(zip(times or [None] * len(values), values))
        return {e: {c: sorted(v, key=lambda tv: -1 if tv[0] is None else tv[0]) for c, v in comps.items()}
                for e, comps in out.items()}


def quat_to_mat(q_xyzw) -> np.ndarray:
    x, y, z, w = q_xyzw
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.array([w, x, y, z], dtype=np.float64))
    return m.reshape(3, 3)


def simulate_with_sampler(model, n_ticks=400, nstep=2, control_rate_hz=1000.0, display_rate_hz=100.0,
                          ctrl=None):
    """A stand-in loop: tick at control_rate_hz; sample at the loop's read stage (after mj_step +
    mj_fwdPosition); keep the true geom poses of every sampled frame for comparison."""
    data = mujoco.MjData(model)
    data.qvel[:] = 0.7
    mujoco.mj_forward(model, data)
    sampler = R.PoseSampler(model, display_rate_hz, control_rate_hz, n_ticks=n_ticks)
    traces = defaultdict(list)
    truth_xpos, truth_xmat = [], []
    for k in range(n_ticks):
        before = sampler.n
        sampler.maybe_record(data.time, data)
        if sampler.n > before:
            truth_xpos.append(data.geom_xpos.copy())
            truth_xmat.append(data.geom_xmat.copy())
        traces["time_s"].append(data.time)
        traces["force_n"].append(8.0 * np.sin(2 * np.pi * 5 * data.time))
        traces["joint_angle_rad"].append(data.qpos[0])
        if ctrl is not None:
            ctrl(data, k)
        mujoco.mj_step(model, data, nstep)
        mujoco.mj_fwdPosition(model, data)
    traces = {k: np.asarray(v) for k, v in traces.items()}
    return sampler, traces, np.array(truth_xpos), np.array(truth_xmat)


@pytest.fixture(scope="module")
def all_geoms_model():
    return mujoco.MjModel.from_xml_string(ALL_GEOMS_XML)


@pytest.fixture(scope="module")
def all_geoms_recording(all_geoms_model, tmp_path_factory):
    sampler, traces, xpos, xmat = simulate_with_sampler(all_geoms_model)
    path = R.write_recording(tmp_path_factory.mktemp("rec") / "recording.rrd", all_geoms_model, traces,
                             sampler, scenario_name="all-geoms", seed=7)
    return path, sampler, traces, xpos, xmat


def bench_model():
    try:
        return mujoco.MjModel.from_xml_path(str(BENCH))
    except Exception as exc:  # noqa: BLE001 - plugin not built/installed
        pytest.skip(f"bench model does not load (plugin not installed?): {exc}")


# ----------------------------------------------------------------------------------------------------
# identity, sampler


def test_recording_id_is_deterministic_and_distinct():
    a = R.recording_id("paper-fig4", 1)
    assert a == R.recording_id("paper-fig4", 1)
    assert len({a, R.recording_id("paper-fig4", 2), R.recording_id("other", 1),
                R.recording_id("paper-fig4", 1, index=0)}) == 4


def test_sampler_takes_every_nth_tick_by_integer_count(all_geoms_model):
    s = R.PoseSampler(all_geoms_model, 60.0, 2000.0)
    assert s.every == 33 and s.display_rate_hz == pytest.approx(2000 / 33)
    data = mujoco.MjData(all_geoms_model)
    mujoco.mj_forward(all_geoms_model, data)
    n = 1000  # more than the initial capacity (64 frames) → grows
    for k in range(n * s.every):
        s.maybe_record(k * 5e-4, data)
    p = s.poses()
    assert len(p) == n
    np.testing.assert_array_equal(p.times_s, np.arange(n) * s.every * 5e-4)
    assert p.xpos.shape == (n, all_geoms_model.nbody, 3) and p.xquat.shape == (n, all_geoms_model.nbody, 4)
    assert p.tendon == "cylinder" and p.tendon_npoints[0] == data.ten_wrapnum[0]


def test_sampler_copies_only_every_nth_tick_into_its_preallocation(all_geoms_model):
    """What the loop pays per tick is a countdown, and a copy every `every` ticks into arrays sized
    from n_ticks up front (the cost in µs is the benchmark's, not a test's)."""
    data = mujoco.MjData(all_geoms_model)
    mujoco.mj_forward(all_geoms_model, data)
    s = R.PoseSampler(all_geoms_model, 100.0, 2000.0, n_ticks=40000)
    buffers = s._xpos
    for k in range(40000):
        s.maybe_record(k * 5e-4, data)
    assert s.every == 20 and s.n == 2000 and s._xpos is buffers  # never reallocated
    np.testing.assert_array_equal(s.poses().times_s, np.arange(2000) * 20 * 5e-4)


# ----------------------------------------------------------------------------------------------------
# geometry and poses


def test_every_geom_type_is_logged_under_its_body(all_geoms_model, all_geoms_recording):
    path, *_ = all_geoms_recording
    rb = Readback(path)
    m = all_geoms_model
    types = {mujoco.mjtGeom(int(t)).name for t in m.geom_type}
    assert set(ARCHETYPE_OF) <= types  # the test model really has every drawable type
    for g in range(m.ngeom):
        ent = "/" + R.geom_entity(m, g)
        kind = ARCHETYPE_OF[mujoco.mjtGeom(int(m.geom_type[g])).name]
        comps = rb.components(ent)
        assert any(c.startswith(kind + ":") for c in comps), (ent, comps)
        assert "Transform3D:translation" in comps
        body = m.body(int(m.geom_bodyid[g])).name
        assert ent.startswith(f"/world/{body}/")
    assert "/world/arm/upper" in rb.entities() and "/world/hand/geom_{}".format(4) not in rb.entities()
    assert "/world/arm/geom_4" in rb.entities()  # unnamed geoms: geom_<id>


def test_geom_colours_follow_mujoco_rules(all_geoms_model, all_geoms_recording):
    path, *_ = all_geoms_recording
    rb = Readback(path)
    m = all_geoms_model

    def rgba_u32(rgba):
        r, g, b, a = (int(round(c * 255)) for c in rgba)
        return (r << 24) | (g << 16) | (b << 8) | a

    # material only → material colour; own rgba → own colour
    assert rb.static("/world/arm/upper", "Capsules3D:colors") == [rgba_u32((0.8, 0.1, 0.1, 1))]
    assert rb.static("/world/arm/geom_4", "Ellipsoids3D:colors") == [rgba_u32((0, 1, 0, 1))]
    assert rb.static("/world/hand/tet", "Mesh3D:albedo_factor") == [rgba_u32((0.8, 0.1, 0.1, 1))]
    mesh = rb.static("/world/hand/tet", "Mesh3D:vertex_positions")
    np.testing.assert_allclose(mesh, m.mesh_vert[: m.mesh_vertnum[0]], rtol=1e-6)


def test_body_poses_reproduce_mujoco_geom_poses(all_geoms_model, all_geoms_recording):
    path, sampler, traces, xpos, xmat = all_geoms_recording
    rb = Readback(path)
    m = all_geoms_model
    frames = len(xpos)
    assert frames == sampler.n == 40
    for g in range(m.ngeom):
        ent = "/" + R.geom_entity(m, g)
        gp = np.array(rb.static(ent, "Transform3D:translation")[0])
        gq = quat_to_mat(rb.static(ent, "Transform3D:quaternion")[0])
        b = int(m.geom_bodyid[g])
        if b == 0:
            bt = np.zeros((frames, 3))
            bq = [np.eye(3)] * frames
        else:
            t, tr = rb.temporal("/" + R.body_entity(m, b), "Transform3D:translation")
            _, qu = rb.temporal("/" + R.body_entity(m, b), "Transform3D:quaternion")
            np.testing.assert_array_equal(t, R._ns(sampler.poses().times_s))
            bt = np.array([row[0] for row in tr])
            bq = [quat_to_mat(row[0]) for row in qu]
        for f in range(frames):
            world_pos = bq[f] @ gp + bt[f]
            world_rot = bq[f] @ gq
            np.testing.assert_allclose(world_pos, xpos[f, g], atol=2e-6, err_msg=f"{ent} frame {f}")
            np.testing.assert_allclose(world_rot, xmat[f, g].reshape(3, 3), atol=2e-6, err_msg=ent)


def test_capsule_is_shifted_to_mujoco_centre(all_geoms_model, all_geoms_recording):
    rb = Readback(all_geoms_recording[0])
    half = all_geoms_model.geom("upper").size[1]
    assert rb.static("/world/arm/upper", "Capsules3D:lengths") == [pytest.approx(2 * half)]
    np.testing.assert_allclose(rb.static("/world/arm/upper", "Capsules3D:translations"),
                               [[0, 0, -half]], atol=1e-7)


def test_tendon_line_of_action_follows_wrap_points_and_force(all_geoms_model, all_geoms_recording):
    path, sampler, traces, *_ = all_geoms_recording
    rb = Readback(path)
    t, strips = rb.temporal("/world/tendons/cylinder", "LineStrips3D:strips")
    _, colors = rb.temporal("/world/tendons/cylinder", "LineStrips3D:colors")
    p = sampler.poses()
    assert len(t) == len(p)
    for f in range(len(p)):
        n = p.tendon_npoints[f]
        np.testing.assert_allclose(np.array(strips[f][0]), p.tendon_points[f, :n], atol=1e-6)
    # force from traces at the frame times: push → red dominant, pull → blue dominant
    force = traces["force_n"][:: sampler.every]
    for f in range(len(p)):
        c = colors[f][0]
        r, b = (c >> 24) & 255, (c >> 8) & 255
        if force[f] > 1:
            assert r > b
        elif force[f] < -1:
            assert b > r


def reference_strips(poses):
    """The line of action's strips frame by frame, as a direct reading of the rule (pulleys split the
    path, branches of < 2 points dropped, a frame with none gets its first point twice)."""
    strips, counts = [], []
    for f in range(len(poses)):
        n = int(poses.tendon_npoints[f])
        pts, obj = poses.tendon_points[f, :n], poses.tendon_obj[f, :n]
        branches, current = [], []
        for p, o in zip(pts, obj):
            if o == -2:
                branches.append(current)
                current = []
            else:
                current.append(p)
        branches.append(current)
        branches = [np.array(b) for b in branches if len(b) >= 2]
        if not branches:
            branches = [np.repeat(pts[:1] if n else np.zeros((1, 3)), 2, axis=0)]
        strips.extend(branches)
        counts.append(len(branches))
    return strips, counts


def test_tendon_strips_split_at_pulleys_like_the_rule():
    rng = np.random.default_rng(3)
    frames, p_max = 300, 7
    npts = rng.integers(0, p_max + 1, frames)
    obj = np.where(rng.random((frames, p_max)) < 0.25, -2, rng.integers(-1, 3, (frames, p_max)))
    poses = R.Poses(np.arange(frames) * 0.01, np.zeros((frames, 1, 3)), np.zeros((frames, 1, 4)),
                    rng.normal(size=(frames, p_max, 3)), npts, obj, None, "cylinder")
    points, lengths, per_frame = R.tendon_strips(poses)
    strips, counts = reference_strips(poses)
    np.testing.assert_array_equal(per_frame, counts)
    np.testing.assert_array_equal(lengths, [len(s) for s in strips])
    np.testing.assert_allclose(points, np.concatenate(strips).astype(np.float32))
    assert (per_frame >= 1).all() and {0, p_max} <= set(npts.tolist())  # empty and full frames covered


# ----------------------------------------------------------------------------------------------------
# signals, blueprint, file integrity


def check_signals_equal_traces(rb: Readback, csv, exact=None) -> int:
    """Every traces.csv column but time_s is one series of its panel's entity, equal to the CSV to
    float32 (the CSV holds 10 significant digits) and, given `exact` traces, equal to them exactly;
    each entity's SeriesLines names exactly its series. Returns the number of columns checked."""
    mapping = R.signal_columns(csv.names)
    assert set(mapping) == set(csv.names) - {"time_s"}
    expected_t = R._ns(csv["time_s"])
    for entity, panel, members in R.signal_layout(csv.names):
        assert rb.static("/" + entity, "SeriesLines:names") == [s.name for _, s in members]
    for column, (entity, i) in mapping.items():
        t, v = rb.scalars("/" + entity)
        np.testing.assert_allclose(t, expected_t, atol=1)  # CSV time printed to 10 digits: ≤ 1 ns
        np.testing.assert_allclose(v[:, i].astype(np.float32), csv[column].astype(np.float32), rtol=2e-7,
                                   atol=1e-30, equal_nan=True, err_msg=column)
        if exact is not None:
            np.testing.assert_array_equal(v[:, i], np.asarray(exact[column], dtype=np.float64))
    return len(mapping)


def test_signals_equal_traces_csv_columns(tmp_path):
    bench_model()
    from orthosim.sims.engine.api import run_scenario
    from orthosim.sims.output.traces import Traces

    result = run_scenario("paper-fig4", duration_s=0.6, out_dir=tmp_path, rrd=False)
    model = mujoco.MjModel.from_xml_path(str(BENCH))
    path = R.write_recording(tmp_path / "recording.rrd", model, result.traces, None,
                             scenario_name="paper-fig4", seed=result.scenario.seed)
    csv = Traces.read_csv(tmp_path / "traces.csv")
    rb = Readback(path)
    assert check_signals_equal_traces(rb, csv, exact=result.traces) >= 20
    # one entity per panel, its series in the panel's order; columns no panel knows under other/
    signals = {e for e in rb.entities() if e.startswith("/signals/")}
    assert signals == {"/" + e for e, _, _ in R.signal_layout(csv.names)}
    assert {"/signals/force", "/signals/pressure", "/signals/other/joint_velocity_rad_s"} <= signals
    assert rb.static("/signals/force", "SeriesLines:names") == ["F actual", "F desired"]
    assert rb.static("/signals/pressure", "SeriesLines:visible_series") == [True] * 4 + [False] * 2
    # angle, load servo; the voluntary target (a wearer's, zeros on the bench) hidden
    assert rb.static("/signals/joint", "SeriesLines:visible_series") == [True, False, True]
    # the bench is a slide: the joint panel says m
    bp = blueprint_view_names(path)
    assert "Joint: angle vs voluntary target (m)" in bp


def test_wearer_runs_fill_the_tremor_panels(tmp_path):
    """The panels name the columns a wearer run really has (the estimator's outputs among them)."""
    from orthosim.sims.engine.api import run_scenario

    try:
        result = run_scenario("tremor-severe", duration_s=3.0, baseline="none", rrd=False)
    except Exception as exc:  # noqa: BLE001 - plugin not built/installed
        pytest.skip(f"tremor scenario does not run here: {exc}")
    layout = {entity: [c for c, _ in members] for entity, _, members in R.signal_layout(result.traces.names)}
    assert layout["signals/tremor_estimate"] == ["tremor_frequency_estimate_hz", "tremor_frequency_hz",
                                                 "tremor_amplitude_estimate_rad"]
    assert layout["signals/tremor"] == ["tremor_torque_nm", "tremor_torque_estimate_nm"]  # the torque strategy's
    assert layout["signals/joint"] == ["joint_angle_rad", "voluntary_target_rad", "load_command_m"]
    # the forearm has no load servo: its (zero) target is logged but hidden
    from orthosim.sims.engine.loop import build_model

    path = R.write_recording(tmp_path / "recording.rrd", build_model(result.scenario), result.traces, None,
                             scenario_name="tremor-severe", seed=result.scenario.seed)
    assert Readback(path).static("/signals/joint", "SeriesLines:visible_series") == [True, True, False]


def blueprint_view_names(path: Path) -> set[str]:
    reader = RrdReader(path)
    names = set()
    for entry in reader.blueprints():
        for chunk in reader.store(store=entry).stream():
            rb = chunk.to_record_batch()
            if "ViewBlueprint:display_name" in rb.schema.names:
                for row in rb.column("ViewBlueprint:display_name").to_pylist():
                    names.update(row if isinstance(row, list) else [row])
    return names


def test_blueprint_is_embedded_with_3d_view_and_panels(all_geoms_recording):
    path = all_geoms_recording[0]
    reader = RrdReader(path)
    bps = reader.blueprints()
    assert len(bps) == 1 and bps[0].application_id == R.APPLICATION_ID
    rec = reader.recordings()
    assert len(rec) == 1 and rec[0].application_id == "orthosim"
    assert rec[0].recording_id == R.recording_id("all-geoms", 7)
    names = blueprint_view_names(path)
    assert "Scene: all-geoms (seed 7)" in names
    assert "Cylinder force: desired vs actual (N)" in names
    # panels without any of their columns in the traces are left out
    assert not any(n.startswith("Chamber pressures") for n in names)
    assert not any(n.startswith("Tremor estimator") for n in names)


@pytest.mark.parametrize("wearer", [False, True], ids=["bench", "wearer"])
def test_the_tremor_panel_and_the_voluntary_target_are_a_wearer_runs(all_geoms_model, tmp_path, wearer):
    """The bench's traces carry the contract's tremor torque and voluntary target as zeros: logged, but the
    tremor panel is not in the layout and the target is hidden; a run with a wearer shows both."""
    t = np.arange(10) * 1e-3
    traces = {"time_s": t, "joint_angle_rad": t, "voluntary_target_rad": 0 * t, "load_command_m": t,
              "tremor_torque_nm": 0 * t} | ({R.WEARER_COLUMN: t} if wearer else {})
    path = R.write_recording(tmp_path / "r.rrd", all_geoms_model, traces, scenario_name="s", seed=0)
    names = blueprint_view_names(path)
    assert any(n.startswith("Tremor torque") for n in names) == wearer
    rb = Readback(path)
    assert "/signals/tremor" in rb.entities()
    assert list(rb.static("/signals/joint", "SeriesLines:visible_series")) == [True, wearer, not wearer]


def test_missing_optional_columns_give_no_series_and_extras_go_to_other(all_geoms_model, tmp_path):
    t = np.arange(10) * 1e-3
    traces = {"time_s": t, "force_n": t, "clipped": (t > 0.005).astype(float),
              "tremor_frequency_estimate_hz": np.full(10, 5.0), "my_extra": t * 2}
    path = R.write_recording(tmp_path / "r.rrd", all_geoms_model, traces, scenario_name="s", seed=0)
    rb = Readback(path)
    ents = rb.entities()
    assert {e for e in ents if e.startswith("/signals/")} == {
        "/signals/force", "/signals/clipped", "/signals/tremor_estimate", "/signals/other/my_extra"}
    assert rb.static("/signals/force", "SeriesLines:names") == ["F actual"]  # no F desired column
    assert rb.static("/signals/tremor_estimate", "SeriesLines:names") == ["frequency estimate (Hz)"]
    assert rb.static("/signals/clipped", "SeriesLines:interpolation_mode") is not None  # steps
    np.testing.assert_array_equal(rb.scalars("/signals/other/my_extra")[1][:, 0], t * 2)
    assert rb.scalars("/signals/force")[1].shape == (10, 1)
    assert "/world/arm" in ents  # poses=None: one frame of the model at qpos0


def test_rrd_verify_passes(all_geoms_recording, rerun_env):
    out = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(all_geoms_recording[0])],
                         env=rerun_env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "verified without error" in out.stdout + out.stderr


def test_failed_write_leaves_no_file_and_keeps_the_old_one(all_geoms_model, tmp_path, monkeypatch):
    target = tmp_path / "recording.rrd"
    target.write_bytes(b"old")

    def boom(*a, **k):
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(R, "log_signals", boom)
    with pytest.raises(RuntimeError, match="disk on fire"):
        R.write_recording(target, all_geoms_model, {"time_s": np.zeros(3)}, scenario_name="s", seed=0)
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["recording.rrd"]


def test_crashed_process_leaves_only_a_partial_file(tmp_path, rerun_env):
    """A run killed mid-write (os._exit, no cleanup) leaves recording.rrd.partial, never recording.rrd;
    `orthosim view` refuses the folder with a clear message."""
    script = textwrap.dedent(f"""
        import os, mujoco, numpy as np
        from orthosim.sims.output import recording as R
        model = mujoco.MjModel.from_xml_string({ALL_GEOMS_XML!r})
        def crash(*a, **k):
            os._exit(3)
        R.log_signals = crash
        R.write_recording({str(tmp_path / 'recording.rrd')!r}, model, {{"time_s": np.zeros(3)}},
                          scenario_name="s", seed=0)
    """)
    out = subprocess.run([sys.executable, "-c", script], env=rerun_env, capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 3, out.stderr
    names = sorted(p.name for p in tmp_path.iterdir() if p.name != "home")
    assert names == ["recording.rrd.partial"]
    verify = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(tmp_path / names[0])],
                            env=rerun_env, capture_output=True, text=True, timeout=60)
    assert verify.returncode != 0  # no footer: the partial file does not claim to be complete
    rc, err = run_view([str(tmp_path)])
    assert rc == 2 and "incomplete recording" in err


def test_bench_model_poses_and_line_of_action(tmp_path, rerun_env):
    model = bench_model()
    load = model.actuator("load_servo").id

    def drive(data, k):
        data.ctrl[load] = 0.01 * np.sin(2 * np.pi * 2 * data.time)

    sampler, traces, xpos, xmat = simulate_with_sampler(model, n_ticks=200, nstep=5, ctrl=drive)
    path = R.write_recording(tmp_path / "recording.rrd", model, traces, sampler,
                             scenario_name="bench", seed=1)
    rb = Readback(path)
    assert {"/world/cylinder_body/barrel", "/world/cylinder_body/rail", "/world/load/load_mass",
            "/world/load/rod", "/world/tendons/cylinder"} <= rb.entities()
    _, tr = rb.temporal("/world/load", "Transform3D:translation")
    g = model.geom("load_mass").id
    np.testing.assert_allclose(np.array([row[0] for row in tr]), xpos[:, g], atol=2e-6)
    _, strips = rb.temporal("/world/tendons/cylinder", "LineStrips3D:strips")
    ends = np.array([s[0][-1] for s in strips])  # the last path point: site rod_end
    assert np.ptp(ends[:, 0]) > 0.005  # the rod end moves with the load
    assert rb.static("/world/cylinder_body/barrel", "Cylinders3D:lengths") == [pytest.approx(0.09)]
    out = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(path)], env=rerun_env,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stdout + out.stderr


# ----------------------------------------------------------------------------------------------------
# orthosim view


def run_view(argv: list[str], env: dict | None = None) -> tuple[int, str]:
    args = cli._build_parser().parse_args(["view", *argv])
    import contextlib
    import io

    err = io.StringIO()
    old = dict(os.environ)
    try:
        if env is not None:
            os.environ.clear()
            os.environ.update(env)
        with contextlib.redirect_stderr(err):
            rc = V.cmd_view(args)
    finally:
        os.environ.clear()
        os.environ.update(old)
    return rc, err.getvalue()


def test_view_without_display_explains_serve_web(all_geoms_recording, monkeypatch):
    run_dir = all_geoms_recording[0].parent
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    called = []
    monkeypatch.setattr(V.subprocess, "call", lambda *a, **k: called.append(a) or 0)
    rc, err = run_view([str(run_dir)], env=env)
    if sys.platform.startswith("linux"):
        assert rc == 2 and not called
        assert "no display" in err and "--serve-web" in err and "ssh -L 9090" in err


def test_view_bad_paths_exit_2(tmp_path):
    rc, err = run_view([str(tmp_path / "missing.rrd")])
    assert rc == 2 and "no such file" in err
    rc, err = run_view([str(tmp_path)])
    assert rc == 2 and "no recording.rrd" in err
    junk = tmp_path / "junk.rrd"
    junk.write_bytes(b"not a recording at all")
    rc, err = run_view([str(junk)])
    assert rc == 2 and "not a Rerun recording" in err


def test_view_truncated_file_exit_2(all_geoms_recording, tmp_path):
    data = all_geoms_recording[0].read_bytes()
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(data[: len(data) // 2])
    rc, err = run_view([str(cut)])
    assert rc == 2 and ("not a readable" in err or "no RRD footer" in err)


def test_view_commands(all_geoms_recording, tmp_path, monkeypatch):
    path = all_geoms_recording[0]
    assert V.resolve_recordings(path.parent) == [path]
    cmd = V.viewer_command([path], serve_web=True, web_port=9191, grpc_port=9877)
    assert cmd[:3] == [sys.executable, "-m", "rerun"]
    assert cmd[3:] == ["--serve-web", "--web-viewer-port", "9191", "--port", "9877", "--bind",
                       "127.0.0.1", str(path)]
    calls = []
    monkeypatch.setattr(V.subprocess, "call", lambda c: calls.append(c) or 0)
    rc, err = run_view([str(path), "--serve-web", "--web-port", "9191", "--grpc-port", "9877"],
                       env={k: v for k, v in os.environ.items() if k != "DISPLAY"})
    assert rc == 0 and calls == [cmd]
    assert "http://localhost:9191/?url=rerun%2Bhttp%3A%2F%2Flocalhost%3A9877%2Fproxy" in err
    # a batch folder opens every run's file
    batch = tmp_path / "batch"
    batch.mkdir()
    for i in range(2):
        dst = R.batch_recording_path(batch, i, 10 + i)
        dst.write_bytes(path.read_bytes())
    assert [p.name for p in V.resolve_recordings(batch)] == ["recording-0000-seed10.rrd",
                                                            "recording-0001-seed11.rrd"]


# ----------------------------------------------------------------------------------------------------
# the writer process (sims/output/recording_writer.py): what `orthosim run` uses


from orthosim.sims.output import recording_writer as RW  # noqa: E402


@pytest.fixture
def jobs(monkeypatch):
    """Every recording job run_scenario starts, with what was handed over to it."""
    started = []
    original = RW.start_recording

    def spy(*args, **kwargs):
        job = original(*args, **kwargs)
        hand_over = job.hand_over

        def capture(model, traces, poses, **answer):
            job.handed = (model, traces, poses)
            job.answer = answer
            return hand_over(model, traces, poses, **answer)

        job.hand_over = capture
        started.append(job)
        return job

    monkeypatch.setattr(RW, "start_recording", spy)
    return started


def files_in(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_writer_process_writes_the_same_recording_as_in_process(all_geoms_model, tmp_path):
    """Every geom type, body poses and the line of action through the .mjb hand-over: the child's file
    holds exactly what write_recording in this process writes from the same inputs."""
    sampler, traces, *_ = simulate_with_sampler(all_geoms_model)
    traces["my_extra"] = traces["force_n"] * 2
    job = RW.start_recording(tmp_path / "child" / "recording.rrd", scenario_name="all-geoms", seed=7)
    assert isinstance(job, RW.ChildRecording)
    job.hand_over(all_geoms_model, traces, sampler)
    child = job.finish()
    assert job.stats["mode"] == "child" and job.proc.wait(timeout=60) == 0
    assert files_in(child.parent) == ["recording.rrd"]
    local = R.write_recording(tmp_path / "local" / "recording.rrd", all_geoms_model, traces, sampler,
                              scenario_name="all-geoms", seed=7)
    a, b = Readback(child), Readback(local)
    assert a.entities() == b.entities()
    assert a.content() == b.content()
    assert blueprint_view_names(child) == blueprint_view_names(local)
    assert RrdReader(child).recordings() == RrdReader(local).recordings()


def test_run_scenario_records_through_the_writer_process(tmp_path, jobs, rerun_env):
    bench_model()
    from orthosim.sims.engine.api import run_scenario
    from orthosim.sims.output.traces import Traces

    # the ideal world: no NaN in the first row (with a tick of delay the desired pressures start at NaN,
    # which the content comparison below would read as a difference)
    result = run_scenario("paper-fig4", duration_s=0.6, out_dir=tmp_path / "run", overrides=["world=ideal"])
    (job,) = jobs
    assert job.stats["mode"] == "child" and job.proc.wait(timeout=60) == 0
    assert files_in(tmp_path / "run") == ["metrics.json", "recording.rrd", "traces.csv"]
    path = tmp_path / "run" / "recording.rrd"
    rb = Readback(path)
    csv = Traces.read_csv(tmp_path / "run" / "traces.csv")
    assert check_signals_equal_traces(rb, csv, exact=result.traces) >= 20
    model, traces, poses = job.handed
    assert job.answer == {"baseline": None, "metrics_to_follow": True}
    local = R.write_recording(tmp_path / "local.rrd", model, traces, poses, scenario_name="paper-fig4",
                              seed=result.scenario.seed, metrics=RW._json_safe(result.metrics))
    assert rb.entities() == Readback(local).entities()
    assert rb.content() == Readback(local).content()
    out = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(path)], env=rerun_env,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stdout + out.stderr


def test_child_error_is_raised_and_leaves_no_recording(all_geoms_model, tmp_path):
    target = tmp_path / "recording.rrd"
    target.write_bytes(b"old")
    job = RW.start_recording(target, scenario_name="s", seed=0)
    job.hand_over(all_geoms_model, {"time_s": np.zeros(3), "force_n": np.zeros(2)}, None)
    with pytest.raises(RW.RecordingError, match=r"recording\.rrd was not written: ValueError: .*differ in length"):
        job.finish()
    assert job.proc.returncode == 1
    assert files_in(tmp_path) == ["recording.rrd"] and target.read_bytes() == b"old"


@pytest.fixture
def broken_rerun(tmp_path, monkeypatch):
    """The writer process finds a `rerun` that cannot be imported (PYTHONPATH is inherited)."""
    fake = tmp_path / "fake-site"
    (fake / "rerun").mkdir(parents=True)
    (fake / "rerun" / "__init__.py").write_text('raise ImportError("no rerun here (test)")\n')
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(fake), os.environ.get("PYTHONPATH")])))


def test_cli_reports_a_failing_writer_in_one_line_and_leaves_no_recording(tmp_path, broken_rerun, capsys):
    bench_model()
    from orthosim.sims import cli

    out = tmp_path / "run"
    code = cli.main(["run", "paper-fig4", "--duration", "0.6", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 1
    assert "orthosim run: error:" in err and "the Rerun SDK cannot be imported" in err
    assert "no rerun here (test)" in err and "--no-rrd" in err and "Traceback" not in err
    assert not list(out.glob("recording.rrd*"))


def test_fallback_in_process_when_no_subprocess_can_start(tmp_path, jobs, monkeypatch):
    bench_model()
    from orthosim.sims.engine.api import run_scenario
    from orthosim.sims.output.traces import Traces

    def forbidden(*args, **kwargs):
        raise PermissionError("subprocesses are not allowed here (test)")

    monkeypatch.setattr(RW.subprocess, "Popen", forbidden)
    result = run_scenario("paper-fig4", duration_s=0.6, out_dir=tmp_path)
    (job,) = jobs
    assert job.stats["mode"] == "in-process" and "not allowed here" in job.stats["fallback_reason"]
    assert files_in(tmp_path) == ["metrics.json", "recording.rrd", "traces.csv"]
    csv = Traces.read_csv(tmp_path / "traces.csv")
    assert check_signals_equal_traces(Readback(tmp_path / "recording.rrd"), csv, exact=result.traces) >= 20


def test_fallback_in_process_when_the_child_cannot_run_orthosim(all_geoms_model, tmp_path):
    """A child that exits before saying hello (here: an interpreter that exits at once) is a child that
    could not start: the recording is written in-process instead."""
    sampler, traces, *_ = simulate_with_sampler(all_geoms_model)
    job = RW.ChildRecording(tmp_path / "recording.rrd", scenario_name="s", seed=0,
                            command=[sys.executable, "-c", "import sys; sys.exit(3)"])
    job.hand_over(all_geoms_model, traces, sampler)
    path = job.finish()
    assert job.stats["mode"] == "fallback" and "exit status 3" in job.stats["fallback_reason"]
    assert files_in(tmp_path) == ["recording.rrd"]
    assert "/world/tendons/cylinder" in Readback(path).entities()


def test_interrupted_run_stops_the_writer_and_leaves_no_recording(tmp_path, jobs):
    bench_model()
    from orthosim.sims.engine.api import run_scenario

    def interrupt(k, n):
        if k > n // 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_scenario("paper-fig4", duration_s=0.6, out_dir=tmp_path / "run", progress=interrupt)
    (job,) = jobs
    assert job.proc.poll() is not None  # stopped, not left running
    assert not (tmp_path / "run").exists() or not list((tmp_path / "run").glob("recording.rrd*"))


def _wait_gone(pid: int, timeout_s: float = 60.0) -> bool:
    """True once process `pid` has exited (or is a zombie: its parent is dead, nobody reaps it)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except (FileNotFoundError, ProcessLookupError):
            return True
        except OSError:
            state = ""
        if state == "Z":
            return True
        if not Path("/proc").is_dir():  # not Linux: fall back to signal 0
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                return True
        time.sleep(0.05)
    return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc; SIGKILL semantics")
@pytest.mark.parametrize("when", ["before hand-over", "after hand-over"])
def test_killed_run_leaves_no_recording(tmp_path, when):
    """The parent dies with SIGKILL (no cleanup at all): the writer sees its stdin or its status pipe
    close, exits, and leaves no recording.rrd (nor, before the hand-over, a partial file)."""
    target = tmp_path / "out" / "recording.rrd"
    # after hand-over: once the writer is ready, so that it is writing recording.rrd.partial when the
    # parent dies, and finds nobody to tell it is done
    hand_over = ("while b'ready' not in job.proc.stdout.readline(): pass\n"
                 "job.hand_over(model, {'time_s': np.arange(20000) * 1e-3, 'force_n': np.zeros(20000)}, None)\n"
                 "job._sender.join()\n" if when == "after hand-over" else "")
    script = textwrap.dedent(f"""
        import os, signal, sys, mujoco, numpy as np
        from orthosim.sims.output import recording_writer as RW
        model = mujoco.MjModel.from_xml_string({ALL_GEOMS_XML!r})
        job = RW.start_recording({str(target)!r}, scenario_name="s", seed=0)
        print(job.proc.pid, flush=True)
    """) + hand_over + "os.kill(os.getpid(), signal.SIGKILL)\n"
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert out.returncode == -9, out.stderr
    child = int(out.stdout.split()[0])
    assert _wait_gone(child), "the writer process outlived its parent"
    assert not target.exists()
    if when == "before hand-over":
        assert not target.with_name("recording.rrd.partial").exists()
    # after hand-over the writer may finish and announce "done" while the parent is still alive (a loaded
    # machine can delay the parent's SIGKILL past the write): then a complete .partial stays behind, which
    # is the documented outcome of a killed run (never a recording.rrd)
