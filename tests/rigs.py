"""Minimal MJCF rigs around one `orthosim.pneumatic` cylinder, for physics and accuracy tests.

- `blocked`: the tendon runs between two world-fixed sites, so the piston cannot move (V̇ = 0 exactly)
  and sits at `xp`.
- `gliding`: the rod end is a frictionless slider of huge mass with no gravity, so the piston moves at
  constant velocity whatever the cylinder pushes (1e9 kg: 30 N shifts it by < 1e-8 m in 1 s). That
  prescribes xp(t) = xp0 + v·t for comparisons with an independent integration.
"""

from __future__ import annotations

import mujoco
import numpy as np

STROKE_M = 50.8e-3
MID_M = 0.15  # tendon length at mid-stroke


def _config_xml(config: dict[str, object] | None) -> str:
    return "".join(f'<config key="{k}" value="{v}"/>' for k, v in (config or {}).items())


def rig_xml(kind: str, *, config=None, xp_m: float = 0.0, timestep: float = 1e-4,
            integrator: str = "RK4", mass_kg: float = 1e9) -> str:
    """MJCF text of a `blocked` or `gliding` rig (see module docstring)."""
    lo, hi = MID_M - STROKE_M / 2, MID_M + STROKE_M / 2
    if kind == "blocked":
        end = f'<site name="rod_end" pos="{MID_M + xp_m} 0 0"/>'
    elif kind == "gliding":
        end = (f'<body name="rod" pos="{MID_M} 0 0"><joint name="slide" type="slide" axis="1 0 0"/>'
               f'<geom type="sphere" size="0.005" mass="{mass_kg}"/>'
               '<site name="rod_end"/></body>')
    else:
        raise ValueError(f"unknown rig kind {kind!r}")
    return f"""
<mujoco>
  <option timestep="{timestep}" integrator="{integrator}" gravity="0 0 0"/>
  <extension><plugin plugin="orthosim.pneumatic">
    <instance name="cylinder">{_config_xml(config)}</instance>
  </plugin></extension>
  <worldbody><site name="base" pos="0 0 0"/>{end}</worldbody>
  <tendon><spatial name="cylinder" range="{lo!r} {hi!r}">
    <site site="base"/><site site="rod_end"/></spatial></tendon>
  <actuator>
    <plugin name="chamber_a" instance="cylinder" tendon="cylinder" actdim="3" ctrlrange="-1 1"/>
    <plugin name="chamber_b" instance="cylinder" tendon="cylinder" actdim="3" ctrlrange="-1 1"/>
  </actuator>
</mujoco>"""


def rig(kind: str, **kwargs) -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = mujoco.MjModel.from_xml_string(rig_xml(kind, **kwargs))
    return model, mujoco.MjData(model)


def piston_position(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    """xp = tendon length − range centre (valid after mj_forward or mj_step's position stage)."""
    return float(data.ten_length[0] - model.tendon_range[0].mean())


def chamber_state(data: mujoco.MjData) -> np.ndarray:
    """act reshaped to (2, 3): [gauge pressure, z, supply air] per chamber."""
    return data.act.reshape(2, 3).copy()


# ----------------------------------------------------------------------------------------------------
# Integration accuracy: MuJoCo against a tight scipy integration of the Python reference

CONTROL_DT_S = 5e-4  # 2 kHz zero-order hold
ACCURACY_DURATION_S = 0.4
ACCURACY_X0_M, ACCURACY_V_M_S = -0.01, 0.05
ACCURACY_P0_GAUGE_PA = (2.0e5, 2.0e5)


def accuracy_commands(t_s: np.ndarray) -> np.ndarray:
    """Valve commands (n, 2) held over each control tick: both ports, the dead zone, 5 and 23 Hz."""
    w = 2 * np.pi * t_s
    return np.stack([0.6 * np.sin(5 * w) + 0.2 * np.sin(23 * w),
                     -0.6 * np.sin(5 * w + 0.3) + 0.15 * np.cos(23 * w)], axis=-1)


def accuracy_ticks() -> np.ndarray:
    return np.arange(int(round(ACCURACY_DURATION_S / CONTROL_DT_S))) * CONTROL_DT_S


def reference_pressures(params=None) -> np.ndarray:
    """Absolute chamber pressures (n, 2) at the end of each tick, by solve_ivp (Radau, rtol 1e-9)."""
    from scipy.integrate import solve_ivp

    from orthosim import actuator as pn

    params = params or pn.PneumaticParams()
    ticks = accuracy_ticks()
    commands = accuracy_commands(ticks)
    y = np.zeros(6)
    y[[0, 3]] = ACCURACY_P0_GAUGE_PA
    out = np.empty((ticks.size, 2))
    for k, (t0, u) in enumerate(zip(ticks, commands)):
        def rhs(t, state, u=u):  # vectorised: state (6, k) → (6, k)
            xp = np.full(state.shape[1], ACCURACY_X0_M + ACCURACY_V_M_S * t)
            act = state.T.reshape(-1, 2, 3)
            return pn.act_dot(params, act, xp, np.full_like(xp, ACCURACY_V_M_S), u).reshape(-1, 6).T

        sol = solve_ivp(rhs, (t0, t0 + CONTROL_DT_S), y, method="Radau", rtol=1e-9,
                        atol=[1e-3, 1e-11, 1e-15] * 2, vectorized=True)
        y = sol.y[:, -1]
        out[k] = y[[0, 3]] + params.supply.atm_pressure
    return out


def mujoco_pressures(integrator: int, timestep: float) -> np.ndarray:
    """The same trajectory integrated by MuJoCo (`mjtIntegrator` value) on the gliding rig:
    absolute pressures (n, 2) at the end of each tick."""
    from orthosim import actuator as pn

    model, data = rig("gliding")
    model.opt.integrator = int(integrator)
    model.opt.timestep = timestep
    nstep = int(round(CONTROL_DT_S / timestep))
    if abs(nstep * timestep - CONTROL_DT_S) > 1e-12:
        raise ValueError(f"timestep {timestep} does not divide the control period {CONTROL_DT_S}")
    data.qpos[0] = ACCURACY_X0_M
    data.qvel[0] = ACCURACY_V_M_S
    data.act[[0, 3]] = ACCURACY_P0_GAUGE_PA
    commands = accuracy_commands(accuracy_ticks())
    out = np.empty((commands.shape[0], 2))
    atm = pn.PneumaticParams.from_model(model).supply.atm_pressure
    for k, u in enumerate(commands):
        data.ctrl[:] = u
        mujoco.mj_step(model, data, nstep=nstep)
        out[k] = data.act[[0, 3]] + atm
    return out
