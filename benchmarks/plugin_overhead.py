"""µs per mj_step of the bench model with the pneumatic plugin versus a native <motor> in its place.

The native variant is the same MjSpec with both plugin actuators replaced by motors on the same tendon
(and the plugin instance removed), so the difference is the plugin's own cost: its act_dot, force and
the six act states it adds to the integration. Both are timed in one run, interleaved, best of several
repeats (the minimum is the estimate least disturbed by other load on a shared machine), on the bench's
own integrator and timestep.

    python benchmarks/plugin_overhead.py
"""

import time
from pathlib import Path

import mujoco

BENCH = Path(__file__).resolve().parents[1] / "models" / "bench.xml"
STEPS = 5000
REPEATS = 40


def native_variant(spec: mujoco.MjSpec) -> mujoco.MjSpec:
    for act in list(spec.actuators):
        if act.plugin.active:
            name = act.name
            spec.delete(act)
            motor = spec.add_actuator(name=name, target="cylinder",
                                      trntype=mujoco.mjtTrn.mjTRN_TENDON)
            motor.set_to_motor()
            motor.ctrlrange = [-30, 30]
    for plugin in list(spec.plugins):
        spec.delete(plugin)
    return spec


def prepared(model: mujoco.MjModel) -> mujoco.MjData:
    data = mujoco.MjData(model)
    data.ctrl[:2] = [0.3, -0.2]  # both valves open: flow through both chambers
    mujoco.mj_step(model, data, nstep=1000)  # warm up
    return data


def time_steps(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    t0 = time.perf_counter()
    mujoco.mj_step(model, data, nstep=STEPS)
    return (time.perf_counter() - t0) / STEPS * 1e6


def main() -> None:
    plugin_model = mujoco.MjModel.from_xml_path(str(BENCH))
    native_model = native_variant(mujoco.MjSpec.from_file(str(BENCH))).compile()
    assert native_model.nplugin == 0 and native_model.na == 0
    plugin_data, native_data = prepared(plugin_model), prepared(native_model)
    plugin_us, native_us = [], []
    for _ in range(REPEATS):
        plugin_us.append(time_steps(plugin_model, plugin_data))
        native_us.append(time_steps(native_model, native_data))
    integrator = mujoco.mjtIntegrator(plugin_model.opt.integrator).name.removeprefix("mjINT_")
    p, n = min(plugin_us), min(native_us)
    print(f"bench model, {integrator}, timestep {plugin_model.opt.timestep:g} s, best of {REPEATS}")
    print(f"plugin : {p:.3f} µs per mj_step")
    print(f"native : {n:.3f} µs per mj_step")
    print(f"ratio  : {p / n:.3f} (plugin overhead {100 * (p / n - 1):+.1f} %)")


if __name__ == "__main__":
    main()
