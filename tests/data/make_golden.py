"""Record golden outputs of the model functions, eq. 17, the three controllers and the sensors.

    python tests/data/make_golden.py        # rewrites tests/data/golden_*.npz

The files were produced ONCE from the numpy implementation (before the numba kernels replaced it) and
are committed; tests/test_fast_path.py replays the stored inputs through the current implementation and
requires the stored outputs to 1e-10 relative (the model functions to 1e-13). Re-run this script only
when a result is meant to change, and say why in the commit.

Inputs are seeded and cover the regimes: pressures near and past atmosphere and supply (exact ties
included), the piston inside, at and past both end-stops, references whose eq. 17 pressures leave the
reachable box (stiffness and force clipping), valve spools across the dead zone and saturated.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from orthosim.actuator import PneumaticParams
from orthosim import actuator as pn
from orthosim.control import SensorConfig, SensorSuite, desired_pressures, make_controller
from orthosim.control.types import Measurement, Reference

HERE = Path(__file__).resolve().parent
P = PneumaticParams()
P_ALT = P.with_values(gamma=1.3, critical_ratio=0.45, supply_pressure=7e5, alpha_in=1.2,
                      dead_volume_b=0.8e-6, valve_tau=2e-3)
DT = 5e-4
STEPS, B = 200, 3
PATM, PS = P.supply.atm_pressure, P.supply.supply_pressure
REF_FIELDS = ("force_n", "force_rate_n_s", "force_accel_n_s2", "stiffness_n_m", "stiffness_rate_n_m_s",
              "stiffness_accel_n_m_s2")


def controller_inputs(seed: int = 2024) -> dict[str, np.ndarray]:
    """(STEPS, B, …) inputs. Row 0: a smooth fig.-4-like run near the operating point (the controller in
    its normal regime); row 1: random over the whole range; row 2: extremes and exact ties."""
    rng = np.random.default_rng(seed)
    t = np.arange(STEPS) * DT
    w, wk = 2 * np.pi * 5, 2 * np.pi * 1
    p = np.empty((STEPS, B, 2))
    x, v, a = (np.empty((STEPS, B)) for _ in range(3))
    ref = {k: np.empty((STEPS, B)) for k in REF_FIELDS}
    p0 = desired_pressures(P, 0.0, 1100.0, 0.0).pressure_pa
    # row 0: smooth
    p[:, 0] = p0 + np.stack([8 / P.cylinder.area_a_m2 * np.sin(w * t) * 0.9,
                             -8 / P.cylinder.area_b_m2 * np.sin(w * t) * 0.9], 1) + rng.normal(0, 300, (STEPS, 2))
    x[:, 0] = 2e-3 * np.sin(2 * np.pi * 3 * t)
    v[:, 0] = 2e-3 * 2 * np.pi * 3 * np.cos(2 * np.pi * 3 * t) + rng.normal(0, 5e-3, STEPS)
    a[:, 0] = -2e-3 * (2 * np.pi * 3) ** 2 * np.sin(2 * np.pi * 3 * t) + rng.normal(0, 3, STEPS)
    for k, val in zip(REF_FIELDS, (8 * np.sin(w * t), 8 * w * np.cos(w * t), -8 * w * w * np.sin(w * t),
                                   1100 + 150 * np.sin(wk * t), 150 * wk * np.cos(wk * t),
                                   -150 * wk * wk * np.sin(wk * t))):
        ref[k][:, 0] = val
    # row 1: random over the whole range
    p[:, 1] = rng.uniform(0.8e5, 6.3e5, (STEPS, 2))
    x[:, 1] = rng.uniform(-0.028, 0.028, STEPS)
    v[:, 1] = rng.normal(0, 0.1, STEPS)
    a[:, 1] = rng.normal(0, 10, STEPS)
    for k, scale in zip(REF_FIELDS, (15, 300, 1e4, None, 800, 1e4)):
        ref[k][:, 1] = rng.uniform(300, 3500, STEPS) if scale is None else rng.normal(0, scale, STEPS)
    # row 2: extremes, exact ties with the port pressures and the end-stops
    special_p = np.array([PATM, PS, PATM * (1 + 1e-4), PS * (1 - 1e-3), PATM * 0.995, PS * 1.01, 0.0,
                          PATM * 1.005, PS * 0.992, 3e5])
    p[:, 2] = rng.choice(special_p, (STEPS, 2))
    half = P.cylinder.stroke / 2
    x[:, 2] = rng.choice([-half, half, 0.0, -0.03, 0.03, 0.9 * half], STEPS)
    v[:, 2] = rng.choice([0.0, 0.3, -0.3], STEPS)
    a[:, 2] = rng.choice([0.0, 50.0, -50.0], STEPS)
    for k, choices in zip(REF_FIELDS, ([-60, -20, 0, 20, 25, 60], [0, 5, -5], [0, 1e3], [700, 1100, 3000],
                                       [0, 3, -3], [0, 1e3])):
        ref[k][:, 2] = rng.choice(np.asarray(choices, dtype=float), STEPS)
    return dict(pressure_pa=p, position_m=x, velocity_m_s=v, acceleration_m_s2=a, **ref)


def run_controller(kind: str, inputs: dict[str, np.ndarray], params: PneumaticParams = P,
                   **options) -> dict[str, np.ndarray]:
    c = make_controller(kind, params, DT, batch_size=B, **options)
    out: dict[str, list] = {}
    for i in range(STEPS):
        m = Measurement(i * DT, inputs["pressure_pa"][i].copy(), inputs["position_m"][i].copy(),
                        inputs["velocity_m_s"][i].copy(), inputs["acceleration_m_s2"][i].copy())
        r = Reference(*(inputs[k][i].copy() for k in REF_FIELDS))
        o = c.step(m, r)
        rec = dict(valve_command=o.valve_command, pressure_desired_pa=o.pressure_desired_pa,
                   clipped=o.clipped, integral=c.integral)
        for k, val in getattr(c, "diagnostics", {}).items():
            rec["diag_" + k] = val
        for k, val in rec.items():
            out.setdefault(k, []).append(np.array(val, copy=True))
    return {k: np.array(v) for k, v in out.items()}


def desired_inputs(seed: int = 7, n: int = 600) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    half = P.cylinder.stroke / 2
    x = rng.uniform(-0.028, 0.028, n)
    x[::17] = half
    x[5::17] = -half
    return dict(force_n=rng.uniform(-50, 50, n), stiffness_n_m=rng.uniform(200, 4000, n), xp_m=x,
                force_rate_n_s=rng.normal(0, 300, n), force_accel_n_s2=rng.normal(0, 1e4, n),
                stiffness_rate_n_m_s=rng.normal(0, 800, n), stiffness_accel_n_m_s2=rng.normal(0, 1e4, n),
                xp_dot_m_s=rng.normal(0, 0.1, n), xp_ddot_m_s2=rng.normal(0, 10, n))


def run_desired(inputs, params=P, margin_pa=0.0):
    kw = dict(inputs)
    d = desired_pressures(params, kw.pop("force_n"), kw.pop("stiffness_n_m"), kw.pop("xp_m"),
                          margin_pa=margin_pa, **kw)
    return dict(pressure_pa=d.pressure_pa, rate_pa_s=d.rate_pa_s, accel_pa_s2=d.accel_pa_s2,
                clipped=d.clipped, force_clipped=d.force_clipped)


def sensor_inputs(seed: int = 3) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    p = rng.uniform(-1e4, 7.2e5, (STEPS, B, 2))  # past both ends of the sensor range too
    x = 0.02 * np.sin(np.arange(STEPS) * DT * 2 * np.pi * 4)[:, None] + rng.normal(0, 1e-3, (STEPS, B))
    x[::13, 1] = 0.03
    x[::11, 2] = -0.03
    return dict(pressure_pa=p, position_m=x)


SENSOR_CONFIGS = {
    "default": SensorConfig(),
    "block7": SensorConfig(noise_block=7, estimator_jerk_psd=1e3),
    "ideal": SensorConfig.ideal(),
}


def run_sensors(name: str, inputs) -> dict[str, np.ndarray]:
    s = SensorSuite(SENSOR_CONFIGS[name], DT, B, seed=5)
    out: dict[str, list] = {k: [] for k in ("pressure_pa", "position_m", "velocity_m_s", "acceleration_m_s2")}
    for i in range(STEPS):
        m = s.measure(i * DT, inputs["pressure_pa"][i], inputs["position_m"][i])
        for k in out:
            out[k].append(np.array(getattr(m, k), copy=True))
    return {k: np.array(v) for k, v in out.items()}


def model_inputs(seed: int = 11, n: int = 400) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    half = P.cylinder.stroke / 2
    p = rng.uniform(-2e4, 7.5e5, n)
    p[::9] = PATM
    p[1::9] = PS
    p[2::9] = PS * rng.uniform(0.985, 1.0, len(p[2::9]))
    z = rng.uniform(-1.3, 1.3, n)
    z[::7] = 0.0
    z[1::7] = rng.uniform(-0.15, 0.15, len(z[1::7]))
    z[2::7] = 1.0
    x = rng.uniform(-0.03, 0.03, n)
    x[::5] = half
    x[1::5] = -half
    pu = rng.uniform(1e4, 8e5, n)
    ratio = rng.choice([rng.uniform(0, 1), rng.uniform(0.98, 1.0), 0.528, 0.99, 1.0, 0.0], n)
    return dict(p=p, p2=rng.uniform(0.9e5, 6.5e5, n), z=z, x=x, xd=rng.choice([0.0, 0.2, -0.2], n) + rng.normal(0, 0.1, n),
                vol=rng.uniform(0.5e-6, 4e-6, n), vol_rate=rng.normal(0, 3e-6, n),
                mdot=rng.normal(0, 1e-4, n), u=rng.uniform(-2, 2, n), pu=pu, pd=pu * ratio,
                s=rng.uniform(-1.2, 1.2, n))


def run_model(inp, params=P) -> dict[str, np.ndarray]:
    p, z, x, xd = inp["p"], inp["z"], inp["x"], inp["xd"]
    out = {}
    out["clipped_position"] = pn.clipped_position(params, x)
    out["chamber_volumes"] = np.array(pn.chamber_volumes(params, x))
    out["chamber_volume_rates"] = np.array(pn.chamber_volume_rates(params, x, xd))
    out["unsigned_valve_area"] = pn.unsigned_valve_area(params.valve.valve_area, inp["s"])
    out["valve_area"] = pn.valve_area(params, z)
    out["valve_area_derivative"] = pn.valve_area_derivative(params, z)
    out["flow_function"] = pn.flow_function(params, inp["pu"], inp["pd"])
    out["flow_function_partials"] = np.array(pn.flow_function_partials(params, inp["pu"], inp["pd"]))
    out["valve_mass_flow"] = np.array(pn.valve_mass_flow(params, p, z))
    out["pressure_rate"] = pn.pressure_rate(params, p, inp["vol"], inp["vol_rate"], inp["mdot"])
    out["pressure_rate_isothermal"] = pn.pressure_rate(params, p, inp["vol"], inp["vol_rate"], inp["mdot"],
                                                       thermo=pn.Thermo.isothermal())
    out["clip_command"] = pn.clip_command(inp["u"], (-0.8, 1.5))
    out["spool_rate"] = pn.spool_rate(params, z, pn.clip_command(inp["u"]))
    out["force"] = pn.force(params, p, inp["p2"])
    out["actuator_forces"] = np.array(pn.actuator_forces(params, p - PATM, inp["p2"] - PATM))
    out["stiffness"] = pn.stiffness(params, p, inp["p2"], x)
    m = len(p) // 2
    act = np.stack([np.stack([p[:m] - PATM, z[:m], inp["mdot"][:m]], -1),
                    np.stack([inp["p2"][:m] - PATM, z[m:2 * m], inp["mdot"][m:2 * m]], -1)], 1)
    out["act_dot"] = pn.act_dot(params, act, x[:m], xd[:m], np.stack([inp["u"][:m], inp["u"][m:2 * m]], -1),
                                ctrlrange=(-0.9, 1.0))
    return out


def _prefixed(prefix, d):
    return {f"{prefix}{k}": np.asarray(v) for k, v in d.items()}


def main() -> None:
    ci = controller_inputs()
    ctl = _prefixed("in_", ci)
    for kind in ("backstepping", "smc", "pi"):
        ctl |= _prefixed(f"{kind}_", run_controller(kind, ci))
    # non-default options and parameters: matched α, a margin, lambda = 0 (no integral limit)
    ctl |= _prefixed("backstepping_alt_", run_controller("backstepping", ci, P_ALT, alpha_in=1.4,
                                                          alpha_volume=1.2, pressure_margin_pa=3e3,
                                                          mu_floor_fraction=0.2))
    ctl |= _prefixed("backstepping_nolambda_", run_controller("backstepping", ci, lambda_1_s=0.0))
    ctl |= _prefixed("smc_alt_", run_controller("smc", ci, P_ALT, lambda_1_s=0.0, alpha_out=1.3))
    ctl |= _prefixed("pi_alt_", run_controller("pi", ci, P_ALT, pressure_margin_pa=1e4, kp_per_pa=2e-5))
    np.savez_compressed(HERE / "golden_controllers.npz", **ctl)

    di = desired_inputs()
    des = _prefixed("in_", di) | _prefixed("default_", run_desired(di))
    des |= _prefixed("alt_", run_desired(di, P_ALT, margin_pa=5e3))
    np.savez_compressed(HERE / "golden_desired.npz", **des)

    si = sensor_inputs()
    sen = _prefixed("in_", si)
    for name in SENSOR_CONFIGS:
        sen |= _prefixed(f"{name}_", run_sensors(name, si))
    np.savez_compressed(HERE / "golden_sensors.npz", **sen)

    mi = model_inputs()
    mod = _prefixed("in_", mi) | _prefixed("default_", run_model(mi)) | _prefixed("alt_", run_model(mi, P_ALT))
    np.savez_compressed(HERE / "golden_model.npz", **mod)
    for f in sorted(HERE.glob("golden_*.npz")):
        print(f"{f.name}: {f.stat().st_size / 1024:.0f} KiB")


if __name__ == "__main__":
    main()
