"""The forearm–wrist–hand model wearing the orthosis (models/forearm_orthosis.xml) compiles, has the
geometry its README states, and stays stable when every actuator is driven."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

MODELS = Path(__file__).resolve().parents[1] / "models"
MODEL = MODELS / "forearm_orthosis.xml"
SCENE = MODELS / "forearm_orthosis_scene.xml"
STROKE_M = 50.8e-3
CONTROL_DT = 5e-4  # 2 kHz zero-order hold, as the controllers (4 physics steps)
DURATION_S = 2.0
ANGLE_TOL_RAD = 0.02  # joint limits are soft: allow a small overshoot
TENDON_TOL_M = 2e-3  # tendon limit (end-stop) is soft too


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(MODEL))


def _neutral(model: mujoco.MjModel) -> mujoco.MjData:
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.keyframe("neutral").id)
    mujoco.mj_forward(model, data)
    return data


def _moment_arm(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    """∂(tendon length)/∂(wrist angle) (m/rad) from chamber a's row of actuator_moment (gear 1)."""
    moment = np.zeros((model.nu, model.nv))
    mujoco.mju_sparse2dense(moment, data.actuator_moment, data.moment_rownnz, data.moment_rowadr,
                            data.moment_colind)
    chamber_a = model.actuator("chamber_a").id
    return moment[chamber_a, model.joint("wrist").dofadr[0]] / model.actuator_gear[chamber_a, 0]


def _mechanical_energy(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    """Kinetic + gravity + joint-spring energy (J), plus the springs of the muscles' kp (J)."""
    mujoco.mj_energyPos(model, data)
    mujoco.mj_energyVel(model, data)
    energy = data.energy[0] + data.energy[1]
    for name in ("elbow_muscle", "wrist_muscle"):
        act = model.actuator(name)
        q = data.qpos[model.jnt_qposadr[act.trnid[0]]]
        energy += 0.5 * act.gainprm[0] * (data.ctrl[act.id] - q) ** 2
    return float(energy)


def test_model_and_scene_compile(model):
    scene = mujoco.MjModel.from_xml_path(str(SCENE))
    assert scene.nu == model.nu == 5
    names = [model.actuator(i).name for i in range(model.nu)]
    assert names == ["chamber_a", "chamber_b", "elbow_muscle", "wrist_muscle", "tremor"]
    assert model.na == 6  # two chambers × (pressure, spool, air drawn)
    for body in ("upper_arm", "forearm", "hand", "forearm_cuff", "hand_cuff"):
        model.body(body)
    assert model.opt.gravity[2] < -9


def test_end_stops_are_the_stroke_centred_on_the_neutral_wrist(model):
    data = _neutral(model)
    lo, hi = model.tendon_range[model.tendon("cylinder").id]
    assert hi - lo == pytest.approx(STROKE_M, rel=1e-9)
    assert data.ten_length[model.tendon("cylinder").id] == pytest.approx(0.5 * (lo + hi), abs=1e-9)


def test_moment_arm_about_the_wrist_is_about_3_cm_and_chamber_a_flexes(model):
    data = _neutral(model)
    arm = _moment_arm(model, data)
    assert 0.025 <= arm <= 0.035
    # the tendon does not span the elbow
    moment = np.zeros((model.nu, model.nv))
    mujoco.mju_sparse2dense(moment, data.actuator_moment, data.moment_rownnz, data.moment_rowadr,
                            data.moment_colind)
    assert moment[model.actuator("chamber_a").id, model.joint("elbow").dofadr[0]] == 0
    # over ±40° of wrist motion the arm stays positive and the length monotonic
    for deg in (-40, -20, 20, 40):
        data.qpos[model.joint("wrist").qposadr[0]] = np.radians(deg)
        mujoco.mj_forward(model, data)
        assert 0.02 <= _moment_arm(model, data) <= 0.031


def test_neutral_keyframe_is_a_static_equilibrium(model):
    data = _neutral(model)
    np.testing.assert_allclose(data.qacc, 0, atol=0.01)  # rad/s²; ctrl offsets are rounded
    mujoco.mj_step(model, data, nstep=10000)  # 1 s
    np.testing.assert_allclose(data.qpos, 0, atol=2e-3)


def _drive(model: mujoco.MjModel, data: mujoco.MjData, t: float, rng: np.random.Generator) -> None:
    """Every actuator: valves sinusoidal + noise (pushing in phase with the wrist muscle, so the piston
    meets both end-stops), muscles tracking sinusoids, a severe 6 Hz tremor with a 2nd harmonic."""
    hold = model.key("neutral").ctrl
    w = 2 * np.pi
    noise = rng.uniform(-0.3, 0.3, 2)
    data.ctrl[0] = np.clip(0.8 * np.sin(w * 1.0 * t) + 0.2 * np.sin(w * 7 * t) + noise[0], -1, 1)
    data.ctrl[1] = np.clip(-0.8 * np.sin(w * 1.0 * t + 0.3) + noise[1], -1, 1)
    data.ctrl[2] = hold[2] + 0.5 * np.sin(w * 0.5 * t)
    data.ctrl[3] = hold[3] + 1.2 * np.sin(w * 1.0 * t)
    data.ctrl[4] = 0.3 * np.sin(w * 6.0 * t) + 0.06 * np.sin(w * 12.0 * t)


def test_stays_stable_with_every_actuator_driven(model):
    data = _neutral(model)
    rng = np.random.default_rng(0)
    nstep = round(CONTROL_DT / model.opt.timestep)
    jnt = [model.joint(n) for n in ("elbow", "wrist")]
    ten = model.tendon("cylinder").id
    lo, hi = model.tendon_range[ten]
    e0 = _mechanical_energy(model, data)
    q, length, energy, kinetic, pressure = [], [], [], [], []
    for _ in range(round(DURATION_S / CONTROL_DT)):
        _drive(model, data, data.time, rng)
        mujoco.mj_step(model, data, nstep=nstep)
        assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))
        assert np.all(np.isfinite(data.act))
        mujoco.mj_forward(model, data)  # tendon length and energy at the current qpos
        q.append([data.qpos[j.qposadr[0]] for j in jnt])
        length.append(data.ten_length[ten])
        energy.append(_mechanical_energy(model, data) - e0)
        kinetic.append(data.energy[1])
        pressure.append(data.act[[0, 3]])
    q, length, energy, kinetic, pressure = map(np.asarray, (q, length, energy, kinetic, pressure))
    for i, j in enumerate(jnt):
        assert np.all(q[:, i] >= j.range[0] - ANGLE_TOL_RAD), j.name
        assert np.all(q[:, i] <= j.range[1] + ANGLE_TOL_RAD), j.name
    assert np.all(length >= lo - TENDON_TOL_M) and np.all(length <= hi + TENDON_TOL_M)
    assert [w.number for w in data.warning] == [0] * len(data.warning)
    # energy bounded: kinetic energy below 2 J (this drive's fastest swings reach about 0.6 J), total
    # change within the few J that gravity and the muscle springs can store over the ROM
    assert np.max(kinetic) < 2.0 and np.max(np.abs(energy)) < 10
    # the drive really exercised the model: the wrist swung and the piston met an end-stop
    assert np.ptp(q[:, 1]) > 0.5
    assert length.max() > hi or length.min() < lo  # beyond the range: the tendon limit was active
    assert np.ptp(pressure) > 1e5  # chamber pressures moved (Pa)


def test_released_passive_arm_loses_energy(model):
    """Chambers vented, muscles at fixed targets, no tremor: released from a deflected posture, the
    mechanical energy (with the muscles' springs) never rises above its initial value."""
    data = _neutral(model)
    data.qpos[model.joint("elbow").qposadr[0]] = -0.3
    data.qpos[model.joint("wrist").qposadr[0]] = 0.5
    data.ctrl[:2] = -1  # valves to exhaust: chambers at atmosphere
    data.ctrl[4] = 0
    mujoco.mj_forward(model, data)
    e0 = _mechanical_energy(model, data)
    energy = []
    for _ in range(400):  # 2 s
        mujoco.mj_step(model, data, nstep=50)
        mujoco.mj_forward(model, data)
        energy.append(_mechanical_energy(model, data))
    energy = np.asarray(energy)
    assert np.all(energy <= e0 + 1e-3)
    assert energy[-1] < e0 - 0.01  # dissipated
    assert np.max(np.abs(data.qvel)) < 0.05  # settled
