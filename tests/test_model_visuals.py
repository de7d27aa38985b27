"""What the forearm orthosis looks like: visual shapes that read as a forearm and a hand, and a default
3D camera (`recording.default_eye`) that frames the whole model. Measured with MuJoCo's own ray casts
(`mj_ray`), independent of how the geoms are written."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np

from orthosim.sims.output import recording as R

MODEL = Path(__file__).resolve().parents[1] / "models" / "forearm_orthosis.xml"


def _model():
    import orthosim.actuator  # noqa: F401 - registers the plugin

    model = mujoco.MjModel.from_xml_path(str(MODEL))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def _width_across(model, data, body: str, x: float) -> float:
    """Width (m, along y) of the body's skin geoms at `x` along its frame's x axis, by two ray casts."""
    b = model.body(body).id
    skin = {i for i in range(model.ngeom) if model.geom_bodyid[i] == b and model.geom_matid[i] == model.material("skin").id}
    point = data.xpos[b] + data.xmat[b].reshape(3, 3) @ np.array([x, 0.0, 0.0])
    hits = []
    for sign in (1.0, -1.0):
        start = point + np.array([0.0, sign * 0.2, 0.0])
        gid = np.zeros(1, dtype=np.int32)
        d = mujoco.mj_ray(model, data, start, np.array([0.0, -sign, 0.0]), None, 1, -1, gid)
        assert d >= 0 and int(gid[0]) in skin, (body, x)
        hits.append(0.2 - d)
    return sum(hits)


def test_forearm_tapers_to_a_wrist_not_a_point():
    model, data = _model()
    wrist_x = float(model.body("hand").pos[0])  # the wrist joint, in the forearm frame
    widths = [_width_across(model, data, "forearm", f * wrist_x) for f in (0.3, 0.6, 0.9, 0.98)]
    assert widths[0] > 0.07  # the muscle belly near the elbow
    assert all(a >= b for a, b in zip(widths, widths[1:]))  # tapering towards the wrist ...
    assert widths[-1] > 0.035  # ... into a wrist some 4 cm across, not a point


def test_hand_is_wider_than_the_wrist_and_reaches_the_fingertips():
    model, data = _model()
    wrist = _width_across(model, data, "forearm", 0.98 * float(model.body("hand").pos[0]))
    assert _width_across(model, data, "hand", 0.08) > 1.5 * wrist  # the palm, beyond the cuff
    assert _width_across(model, data, "hand", 0.16) > 0.04  # the fingers, 16 cm from the wrist


def test_default_camera_frames_every_geom():
    model, data = _model()
    eye, target = R.default_eye(model)
    axis = (target - eye) / np.linalg.norm(target - eye)
    half_fov = math.radians(25)  # inside Rerun's default vertical field of view
    for i in range(model.ngeom):
        if model.geom_type[i] == mujoco.mjtGeom.mjGEOM_PLANE:
            continue
        to = data.geom_xpos[i] - eye
        dist = float(np.linalg.norm(to))
        off_axis = math.acos(float(np.clip(to @ axis / dist, -1, 1)))
        assert off_axis + math.asin(min(1.0, model.geom_rbound[i] / dist)) < half_fov, model.geom(i).name
    # and is not far away: the model fills a good part of the view
    assert np.linalg.norm(target - eye) < 1.5
