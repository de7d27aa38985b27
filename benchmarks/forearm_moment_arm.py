"""Moment arm of the orthosis cylinder about the wrist, and tendon length, versus wrist angle.

Reads the moment arm from MuJoCo itself (chamber a's row of `actuator_moment`, which for a tendon
actuator with gear 1 is the tendon Jacobian ∂L/∂q_wrist), so the table describes the model exactly as
compiled. Positive: extending the tendon (chamber a pushing) flexes the wrist.
Also finds, by bisection, the wrist angles at which the tendon reaches its range ends (the cylinder's
end-stops). The elbow stays at its neutral angle (the tendon does not span it).

    python benchmarks/forearm_moment_arm.py [MODEL.xml]
"""

import math
import sys
from pathlib import Path

import mujoco
import numpy as np

MODEL = Path(__file__).resolve().parents[1] / "models" / "forearm_orthosis.xml"
ANGLES_DEG = range(-70, 71, 10)


def tendon_state(model: mujoco.MjModel, data: mujoco.MjData, wrist_rad: float) -> tuple[float, float]:
    """(tendon length in m, moment arm about the wrist in m) at `wrist_rad`, other joints neutral.

    The moment arm is chamber a's row of `actuator_moment` divided by its gear (1 in the product model;
    a scratch copy with motors in place of the plugin may use another gear)."""
    data.qpos[:] = model.qpos0
    data.qpos[model.joint("wrist").qposadr[0]] = wrist_rad
    mujoco.mj_forward(model, data)
    moment = np.zeros((model.nu, model.nv))
    mujoco.mju_sparse2dense(moment, data.actuator_moment, data.moment_rownnz, data.moment_rowadr,
                            data.moment_colind)
    chamber_a = model.actuator("chamber_a").id
    arm = moment[chamber_a, model.joint("wrist").dofadr[0]] / model.actuator_gear[chamber_a, 0]
    return float(data.ten_length[model.tendon("cylinder").id]), float(arm)


def angle_at_length(model, data, length: float, lo: float, hi: float) -> float:
    """Wrist angle (rad) in [lo, hi] at which the tendon has `length` (length is monotonic there)."""
    f_lo = tendon_state(model, data, lo)[0] - length
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        f_mid = tendon_state(model, data, mid)[0] - length
        if (f_mid > 0) == (f_lo > 0):
            lo, f_lo = mid, f_mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def main() -> None:
    path = sys.argv[1] if len(sys.argv) > 1 else str(MODEL)
    model = mujoco.MjModel.from_xml_path(path)
    data = mujoco.MjData(model)
    tendon = model.tendon("cylinder")
    lo, hi = model.tendon_range[tendon.id]
    centre = 0.5 * (lo + hi)
    wrist_lo, wrist_hi = model.joint("wrist").range
    print(f"model {Path(path).name}: wrist positive = flexion; moment arm = dL/dq (m per rad)")
    print(f"tendon range {lo:.4f} … {hi:.4f} m (width {1e3 * (hi - lo):.2f} mm), centre {centre:.4f} m")
    print(f"{'wrist °':>8} {'length mm':>10} {'xp mm':>8} {'moment arm mm':>14}")
    for deg in ANGLES_DEG:
        length, arm = tendon_state(model, data, math.radians(deg))
        inside = "" if lo <= length <= hi else "  (beyond end-stop)"
        print(f"{deg:8d} {1e3 * length:10.2f} {1e3 * (length - centre):8.2f} {1e3 * arm:14.2f}{inside}")
    ext = angle_at_length(model, data, lo, wrist_lo, 0.0)
    flx = angle_at_length(model, data, hi, 0.0, wrist_hi)
    print(f"end-stops: retracted (L = {lo:.4f}) at wrist {math.degrees(ext):+.1f}° (extension), "
          f"extended (L = {hi:.4f}) at wrist {math.degrees(flx):+.1f}° (flexion)")
    l40 = [tendon_state(model, data, math.radians(a))[0] for a in (-40, 40)]
    print(f"±40° of wrist: tendon {1e3 * (l40[0] - centre):+.2f} … {1e3 * (l40[1] - centre):+.2f} mm "
          f"({1e3 * (l40[1] - l40[0]):.2f} mm of the {1e3 * (hi - lo):.1f} mm stroke)")


if __name__ == "__main__":
    main()
