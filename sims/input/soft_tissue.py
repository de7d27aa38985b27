"""Soft tissue and straps under the cuffs: the scenario table `[cuffs]`, a compliant coupling of each cuff
to its bone (docs/robustness.md, "Soft tissue under the cuffs"; sources in models/README.md).

    [cuffs]
    compliant = true                        # default false: the cuffs are rigid parts of the bones
    along_n_per_mm = 2.2                    # along the bone (the cylinder's line of action at neutral)
    across_n_per_mm = 3.5                   # dorsopalmar, across the line
    rotation_n_m_per_deg = 0.2              # about the flexion axis, through the cuff's centre
    along_damping_n_s_per_m = 12.0
    across_damping_n_s_per_m = 19.0
    rotation_damping_n_m_s_per_rad = 0.06

With `compliant`, each cuff of a wearer model (`CUFFS`: the bodies carrying the cylinder's pivots) gets
three joints to its parent bone, at the cuff body's frame: a slide along x (the bone), a slide along z
(dorsal) and a hinge about y (the flexion axis), each a linear spring and damper at rest in the fitted
posture (qpos 0). The orthosis still senses only its own piston: its piston-to-wrist-angle map is the
rigid-cuff one, so the tissue's deformation reads as wrist motion; the metrics use the bones' wrist angle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

#: The cuff bodies of the built-in wearer model, proximal first.
CUFFS = ("forearm_cuff", "hand_cuff")
#: The three couplings of a cuff: (joint name suffix, type, axis).
COUPLINGS = (("along", mujoco.mjtJoint.mjJNT_SLIDE, (1.0, 0.0, 0.0)),
             ("across", mujoco.mjtJoint.mjJNT_SLIDE, (0.0, 0.0, 1.0)),
             ("rotation", mujoco.mjtJoint.mjJNT_HINGE, (0.0, 1.0, 0.0)))


@dataclass(frozen=True)
class Cuffs:
    """Validated `[cuffs]` (see the module docstring); stiffness in the file's units, damping SI."""

    compliant: bool = False
    along_n_per_mm: float = 2.2
    across_n_per_mm: float = 3.5
    rotation_n_m_per_deg: float = 0.2
    along_damping_n_s_per_m: float = 12.0
    across_damping_n_s_per_m: float = 19.0
    rotation_damping_n_m_s_per_rad: float = 0.06

    def stiffness_si(self) -> dict[str, float]:
        """{coupling: stiffness} in N/m and N·m/rad."""
        return {"along": self.along_n_per_mm * 1e3, "across": self.across_n_per_mm * 1e3,
                "rotation": self.rotation_n_m_per_deg * 180.0 / math.pi}

    def damping_si(self) -> dict[str, float]:
        """{coupling: damping} in N·s/m and N·m·s/rad."""
        return {"along": self.along_damping_n_s_per_m, "across": self.across_damping_n_s_per_m,
                "rotation": self.rotation_damping_n_m_s_per_rad}


#: Allowed ranges (low, high). The stiffness caps keep the cuffs' own modes (the 50 g hand cuff and rod:
#: ω = √(k/m)) below ω·dt ≈ 0.8 at the models' 0.5 ms step: joint springs are explicit in MuJoCo.
_RANGES = {"along_n_per_mm": (0.01, 100.0), "across_n_per_mm": (0.01, 100.0),
           "rotation_n_m_per_deg": (1e-4, 2.0), "along_damping_n_s_per_m": (0.0, 1e3),
           "across_damping_n_s_per_m": (0.0, 1e3), "rotation_damping_n_m_s_per_rad": (0.0, 10.0)}


def parse(table: Any, key: str = "cuffs") -> Cuffs:
    """Validate a `[cuffs]` table; raises `ScenarioError` naming the key."""
    from orthosim.sims.input.toml_table import ScenarioError, Table

    t = Table(table, key)
    t.reject_unknown(("compliant",) + tuple(_RANGES))
    values: dict[str, Any] = {"compliant": t.get("compliant", "bool", False)}
    for name, (lo, hi) in _RANGES.items():
        if t.has(name):
            v = t.get(name, "float")
            if not lo <= v <= hi:
                raise ScenarioError(t.key(name), v, f"a value in [{lo:g}, {hi:g}]")
            values[name] = v
    return Cuffs(**values)


def joint_name(cuff: str, coupling: str) -> str:
    return f"{cuff}_{coupling}"


def attach(spec: mujoco.MjSpec, cuffs: Cuffs) -> None:
    """Give each cuff body its three compliant joints (in place, before compiling); keyframes keep their
    values and put the new joints at 0."""
    from orthosim.sims.engine.loop import RunError

    bodies = [spec.body(name) for name in CUFFS]
    missing = [name for name, b in zip(CUFFS, bodies) if b is None]
    if missing:
        raise RunError(f"cuffs.compliant needs the cuff bodies {', '.join(CUFFS)} (missing: {', '.join(missing)}; "
                       f"models/README.md)")
    before = _keyframe_qpos(spec)
    k, c = cuffs.stiffness_si(), cuffs.damping_si()
    for name, body in zip(CUFFS, bodies):
        for coupling, kind, axis in COUPLINGS:
            body.add_joint(name=joint_name(name, coupling), type=kind, axis=list(axis), pos=[0.0, 0.0, 0.0],
                           stiffness=[k[coupling], 0.0, 0.0], damping=[c[coupling], 0.0, 0.0], springref=0.0)
    _restore_keyframes(spec, before)


def _keyframe_qpos(spec) -> list[dict[str, np.ndarray]]:
    """Each keyframe's qpos by joint name (the joints' order in the compiled model)."""
    if not len(spec.keys):
        return []
    model = spec.compile()
    out = []
    for key in spec.keys:
        q = np.asarray(key.qpos, dtype=float)
        out.append({model.joint(j).name: q[model.jnt_qposadr[j]:model.jnt_qposadr[j] + _width(model, j)]
                    for j in range(model.njnt)} if q.size == model.nq else {})
    return out


def _width(model, j: int) -> int:
    return {int(mujoco.mjtJoint.mjJNT_FREE): 7, int(mujoco.mjtJoint.mjJNT_BALL): 4}.get(int(model.jnt_type[j]), 1)


def _restore_keyframes(spec, before) -> None:
    if not before:
        return
    for key, values in zip(spec.keys, before):
        if values:
            key.qpos = []  # qpos0 while the new layout compiles
    model = spec.compile()
    for key, values in zip(spec.keys, before):
        if not values:
            continue
        q = np.zeros(model.nq)
        for j in range(model.njnt):
            name = model.joint(j).name
            if name in values:
                q[model.jnt_qposadr[j]:model.jnt_qposadr[j] + _width(model, j)] = values[name]
        key.qpos = q


__all__ = ["COUPLINGS", "CUFFS", "Cuffs", "attach", "joint_name", "parse"]
