"""Rerun recordings (`orthosim.sims.recording`) and `orthosim view` (`orthosim.sims.view`).

Everything is read back with `rerun.chunk.RrdReader` (no display needed). Anything that runs the rerun
CLI gets HOME and the XDG folders pointed at a temporary directory (the CLI writes analytics there).
"""

from __future__ import annotations

import argparse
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

from orthosim.sims import recording as R  # noqa: E402
from orthosim.sims import view as V  # noqa: E402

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
        t, v = self.temporal(entity, "Scalars:scalars")
        return t, np.array([row[0] if row[0] is not None else np.nan for row in v], dtype=np.float64)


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


def test_sampler_skip_is_cheap(all_geoms_model):
    """Reported, loosely bounded: the per-tick cost the loop pays (budget ~15 µs of Python per tick)."""
    data = mujoco.MjData(all_geoms_model)
    mujoco.mj_forward(all_geoms_model, data)
    s = R.PoseSampler(all_geoms_model, 100.0, 2000.0, n_ticks=40000)
    t0 = time.perf_counter()
    for k in range(40000):
        s.maybe_record(0.0, data)
    per_tick_us = (time.perf_counter() - t0) / 40000 * 1e6
    print(f"PoseSampler.maybe_record: {per_tick_us:.2f} µs per tick on average (1 in {s.every} copies)")
    assert per_tick_us < 5.0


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


# ----------------------------------------------------------------------------------------------------
# signals, blueprint, file integrity


def test_signals_equal_traces_csv_columns(tmp_path):
    bench_model()
    from orthosim.sims.api import run_scenario
    from orthosim.sims.traces import Traces

    result = run_scenario("paper-fig4", duration_s=0.6, out_dir=tmp_path, rrd=False)
    model = mujoco.MjModel.from_xml_path(str(BENCH))
    path = R.write_recording(tmp_path / "recording.rrd", model, result.traces, None,
                             scenario_name="paper-fig4", seed=result.scenario.seed)
    csv = Traces.read_csv(tmp_path / "traces.csv")
    rb = Readback(path)
    mapping = R.signal_columns()
    expected_t = R._ns(csv["time_s"])
    checked = 0
    for column, entity in mapping.items():
        if column not in csv:
            assert "/" + entity not in rb.entities(), f"{entity} logged without a {column} column"
            continue
        t, v = rb.scalars("/" + entity)
        np.testing.assert_allclose(t, expected_t, atol=1)  # CSV time printed to 10 digits: ≤ 1 ns
        # traces.csv holds 10 significant digits; the recording the exact float64 → float32 precision
        np.testing.assert_allclose(v.astype(np.float32), csv[column].astype(np.float32), rtol=2e-7,
                                   atol=1e-30, equal_nan=True, err_msg=column)
        np.testing.assert_array_equal(v, np.asarray(result.traces[column], dtype=np.float64))  # exact
        checked += 1
    assert checked >= 20
    # the series carry names and colours
    assert rb.static("/signals/force/actual", "SeriesLines:names") == ["F actual"]
    assert rb.static("/signals/pressure/a_desired", "SeriesLines:names") == ["P_a desired"]
    # the bench is a slide: the joint panel says m
    bp = blueprint_view_names(path)
    assert "Joint: angle vs voluntary target (m)" in bp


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


def test_missing_optional_columns_give_no_series_and_extras_go_to_other(all_geoms_model, tmp_path):
    t = np.arange(10) * 1e-3
    traces = {"time_s": t, "force_n": t, "clipped": (t > 0.005).astype(float),
              "tremor_frequency_hz_est": np.full(10, 5.0), "my_extra": t * 2}
    path = R.write_recording(tmp_path / "r.rrd", all_geoms_model, traces, scenario_name="s", seed=0)
    ents = Readback(path).entities()
    assert {"/signals/force/actual", "/signals/clipped/flag", "/signals/tremor_estimate/frequency_hz",
            "/signals/other/my_extra"} <= ents
    assert "/signals/tremor_estimate/amplitude" not in ents and "/signals/force/desired" not in ents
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
        from orthosim.sims import recording as R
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
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="command")
    V.add_view_subcommand(sub)
    args = parser.parse_args(["view", *argv])
    import contextlib
    import io

    err = io.StringIO()
    old = dict(os.environ)
    try:
        if env is not None:
            os.environ.clear()
            os.environ.update(env)
        with contextlib.redirect_stderr(err):
            rc = args.func(args)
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
