"""Performance measurements and `orthosim bench`: one table of the benchmarks' speed figures from one run.

The measuring functions behind benchmarks/plugin_overhead.py, closed_loop.py, recording_overhead.py and
batch_throughput.py live here (those scripts are thin wrappers that print them as they always have);
`orthosim bench` runs them in sequence and prints, for users' machines:

- plugin overhead: µs per mj_step of the bench model with the pneumatic plugin versus native motors;
- single-run real-time factor of a paper-fig4 run, against bare physics (one mj_step call);
- single-run real-time factor with the Rerun recording (pose sampling, first `import rerun`,
  write_recording) against the same run without it;
- batched throughput (sim s per wall s, all members) of the closed loop against physics-only, at
  B = 1 and each batch size.

`--quick` uses short runs and small batches; `--json PATH` also writes the table as JSON.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

# ----------------------------------------------------------------------------------------------------
# Plugin versus native motor (benchmarks/plugin_overhead.py)

PLUGIN_STEPS = 5000
PLUGIN_REPEATS = 40


def bench_model_path() -> Path:
    """The built-in bench MJCF, found as scenarios find it (the wheel ships models/ as orthosim/models)."""
    from orthosim.sims.scenario import BUILTIN_MODELS, MODEL_DIR

    return MODEL_DIR / BUILTIN_MODELS["bench"]


def native_variant(spec):
    """The bench MjSpec with both plugin actuators replaced by motors on the same tendon, plugin removed."""
    import mujoco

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


def _prepared(model):
    import mujoco

    data = mujoco.MjData(model)
    data.ctrl[:2] = [0.3, -0.2]  # both valves open: flow through both chambers
    mujoco.mj_step(model, data, nstep=1000)  # warm up
    return data


def _time_steps(model, data, steps: int) -> float:
    import mujoco

    t0 = time.perf_counter()
    mujoco.mj_step(model, data, nstep=steps)
    return (time.perf_counter() - t0) / steps * 1e6


def integrator_name(model) -> str:
    import mujoco

    return mujoco.mjtIntegrator(model.opt.integrator).name.removeprefix("mjINT_")


def plugin_overhead(steps: int = PLUGIN_STEPS, repeats: int = PLUGIN_REPEATS) -> dict:
    """µs per mj_step of the bench model, plugin versus native motors: interleaved, best of `repeats`
    (the minimum is the estimate least disturbed by other load), on the bench's integrator and timestep."""
    import mujoco

    path = str(bench_model_path())
    plugin_model = mujoco.MjModel.from_xml_path(path)
    native_model = native_variant(mujoco.MjSpec.from_file(path)).compile()
    assert native_model.nplugin == 0 and native_model.na == 0
    plugin_data, native_data = _prepared(plugin_model), _prepared(native_model)
    plugin_us, native_us = [], []
    for _ in range(repeats):
        plugin_us.append(_time_steps(plugin_model, plugin_data, steps))
        native_us.append(_time_steps(native_model, native_data, steps))
    p, n = min(plugin_us), min(native_us)
    return {"plugin_us": p, "native_us": n, "ratio": p / n, "repeats": repeats, "steps": steps,
            "integrator": integrator_name(plugin_model), "timestep_s": float(plugin_model.opt.timestep)}


# ----------------------------------------------------------------------------------------------------
# Closed loop versus bare physics (benchmarks/closed_loop.py)


def bare_physics(scenario, n_ticks: int) -> tuple[float, float, int]:
    """Wall time of n_ticks ticks of the scenario's model with constant commands, as one
    mj_step(nstep=all) call and as one mj_step(nstep=N) call per tick; and N."""
    import mujoco

    from orthosim.sims import loop

    model = loop.build_model(scenario)
    nstep = loop.steps_per_tick(model, scenario.control_rate_hz)
    data = mujoco.MjData(model)
    data.act[model.actuator_actadr[:2]] = 1.7e5  # chambers near the run's pressures
    data.ctrl[:2] = 0.05
    t = time.perf_counter()
    mujoco.mj_step(model, data, nstep * n_ticks)
    one_call = time.perf_counter() - t
    mujoco.mj_resetData(model, data)
    data.ctrl[:2] = 0.05
    t = time.perf_counter()
    for _ in range(n_ticks):
        mujoco.mj_step(model, data, nstep)
    per_tick = time.perf_counter() - t
    return one_call, per_tick, nstep


def closed_loop(duration_s: float = 20.0, scenario_name: str = "paper-fig4") -> dict:
    """Real-time factor of one run (wall time: model compile, set-up and loop; simulated time includes
    the settling period) and bare physics of the same model and timestep over as many ticks."""
    from orthosim.sims.api import run_scenario
    from orthosim.sims.scenario import load_scenario

    scenario = load_scenario(scenario_name).with_duration(duration_s)
    result = run_scenario(scenario, rrd=False)
    run = result.metrics["run"]
    n_ticks = len(result.traces)
    one_call, per_tick, nstep = bare_physics(scenario, n_ticks)
    sim = n_ticks / scenario.control_rate_hz
    return {"scenario": scenario, "result": result, "run": run, "n_ticks": n_ticks, "simulated_s": sim,
            "wall_s": run["wall_time_s"], "real_time_factor": run["real_time_factor"],
            "bare_one_call_s": one_call, "bare_per_tick_s": per_tick, "nstep": nstep,
            "bare_one_call_rtf": sim / one_call, "bare_per_tick_rtf": sim / per_tick,
            "bare_us_per_step": 1e6 * one_call / (n_ticks * nstep)}


# ----------------------------------------------------------------------------------------------------
# Recording overhead (benchmarks/recording_overhead.py)

RECORDING_SCENARIO = "paper-fig4"


def hooked_run(duration_s: float, display_rate_hz: float, out_dir: Path, scenario_name: str = RECORDING_SCENARIO):
    """run_scenario (rrd=False) with a PoseSampler fed by MujocoPlant.read, where the loop reads the
    tick's state. Returns (result, wall time, sampler, model, data)."""
    from orthosim.sims import loop as loop_mod
    from orthosim.sims import recording as R
    from orthosim.sims.api import run_scenario
    from orthosim.sims.scenario import load_scenario

    holder: dict = {}
    original_init, original_read = loop_mod.MujocoPlant.__init__, loop_mod.MujocoPlant.read

    def init(self, model):
        original_init(self, model)
        holder["sampler"] = R.PoseSampler(model, display_rate_hz, holder["rate"])
        holder["model"], holder["data"] = model, self.data

    def read(self):
        d = self.data
        holder["sampler"].maybe_record(d.time, d)
        return original_read(self)

    holder["rate"] = load_scenario(scenario_name).control_rate_hz
    loop_mod.MujocoPlant.__init__, loop_mod.MujocoPlant.read = init, read
    try:
        t0 = time.perf_counter()
        result = run_scenario(scenario_name, duration_s=duration_s, out_dir=out_dir, rrd=False)
        wall = time.perf_counter() - t0
    finally:
        loop_mod.MujocoPlant.__init__, loop_mod.MujocoPlant.read = original_init, original_read
    return result, wall, holder["sampler"], holder["model"], holder["data"]


def sampler_cost(sampler, model, data, n_ticks: int) -> float:
    """Wall time of `maybe_record` replayed n_ticks times on the final MjData (the loop's per-call work)."""
    from orthosim.sims import recording as R

    replay = R.PoseSampler(model, sampler.display_rate_hz, sampler.display_rate_hz * sampler.every,
                           tendon=sampler.tendon_name)
    t0 = time.perf_counter()
    for _ in range(n_ticks):
        replay.maybe_record(data.time, data)
    return time.perf_counter() - t0


def recording_overhead(duration_s: float = 10.0, display_rate_hz: float | None = None,
                       tmp: Path | None = None) -> dict:
    """What the Rerun recording adds to one run, measured in that run: pose sampling, the first
    `import rerun`, write_recording; ratio = their sum / (run wall time − sampling)."""
    from orthosim.sims import recording as R

    if display_rate_hz is None:
        display_rate_hz = R.DEFAULT_DISPLAY_RATE_HZ
    with tempfile.TemporaryDirectory() as own:
        tmp = Path(tmp if tmp is not None else own)
        result, wall, sampler, model, data = hooked_run(duration_s, display_rate_hz, tmp)
        n_ticks = len(result.traces)
        t_sample = sampler_cost(sampler, model, data, n_ticks)
        t0 = time.perf_counter()
        import rerun  # noqa: F401 - first import (pyarrow, native bindings): part of the recording's cost

        t_import = time.perf_counter() - t0
        t0 = time.perf_counter()
        path = R.write_recording(tmp / R.RECORDING_FILENAME, model, result.traces, sampler,
                                 scenario_name=RECORDING_SCENARIO, seed=result.scenario.seed)
        t_write = time.perf_counter() - t0
        size_mb = path.stat().st_size / 1e6
    np.testing.assert_equal(sampler.n, -(-n_ticks // sampler.every))
    base = wall - t_sample
    simulated = result.metrics["run"]["simulated_s"]
    recording = t_sample + t_import + t_write
    return {"result": result, "n_ticks": n_ticks, "sampler": sampler, "model": model,
            "columns": sum(1 for c in result.traces.names if c != "time_s"),
            "wall_s": wall, "base_s": base, "sample_s": t_sample, "import_s": t_import, "write_s": t_write,
            "size_mb": size_mb, "ratio": recording / base, "simulated_s": simulated,
            "rtf_without": simulated / base, "rtf_with": simulated / (base + recording)}


# ----------------------------------------------------------------------------------------------------
# Batched throughput versus physics-only (benchmarks/batch_throughput.py)

BATCH_SIZES = (16, 64, 256)


def physics_only(model, batch_size: int, n_ticks: int, nstep: int, nthread: int) -> float:
    """Wall time of n_ticks ticks of constant commands (apply + advance) on one plant."""
    from orthosim.sims.batch import BatchForearmPlant
    from orthosim.sims.loop import ForearmPlant

    if batch_size == 1:
        plant = ForearmPlant(model)
        plant.reset(0.0, np.full((1, 2), 1e5), np.zeros(1), np.zeros((1, 3)), model.qpos0.copy())
    else:
        plant = BatchForearmPlant(model, batch_size, nthread)
        plant.reset(0.0, np.full((batch_size, 2), 1e5), np.zeros(batch_size), np.zeros((batch_size, 3)),
                    model.qpos0.copy())
    valves = np.full((batch_size, 2), 0.05)
    wearer = np.zeros((batch_size, 3))
    t0 = time.perf_counter()
    for _ in range(n_ticks):
        plant.apply(valves, wearer)
        plant.advance(nstep)
    return time.perf_counter() - t0


def batch_setup(duration_s: float, timestep_s: float | None = None):
    """The tremor-severe scenario of the batch benchmark, its model, steps per tick, ticks and sim s per run."""
    from orthosim.sims.loop import build_model, steps_per_tick, tick_times
    from orthosim.sims.scenario import load_scenario

    overrides = [f"duration_s={duration_s}", f"metrics.lock_on_s={min(2.0, duration_s / 2)}"]
    if timestep_s is not None:
        overrides.append(f"physics.timestep_s={timestep_s!r}")
    base = load_scenario("tremor-severe", overrides)
    model = build_model(base)
    nstep = steps_per_tick(model, base.control_rate_hz)
    n_ticks = len(tick_times(base))
    return base, model, nstep, n_ticks, n_ticks * base.control_dt_s


def batch_throughput(duration_s: float = 1.0, sizes=BATCH_SIZES, timestep_s: float | None = None,
                     nthread: int = 0, setup=None) -> list[tuple[int, float, float]]:
    """(B, closed loop sim s / wall s, physics-only sim s / wall s) for B = 1 (`loop.simulate`) and each
    size (`batch.simulate_batch`, seeds 0…B−1); every member's settle + duration counted."""
    from orthosim.sims.batch import simulate_batch
    from orthosim.sims.loop import simulate

    base, model, nstep, n_ticks, sim_s = setup or batch_setup(duration_s, timestep_s)
    simulate(base.with_duration(min(duration_s, 0.5)))  # compile/warm the kernels
    t0 = time.perf_counter()
    simulate(base)
    closed = time.perf_counter() - t0
    rows = [(1, sim_s / closed, sim_s / physics_only(model, 1, n_ticks, nstep, 1))]
    for b in sizes:
        members = [dataclasses.replace(base, seed=i) for i in range(b)]
        t0 = time.perf_counter()
        simulate_batch(members, nthread=nthread, model=model)
        closed = time.perf_counter() - t0
        rows.append((b, b * sim_s / closed, b * sim_s / physics_only(model, b, n_ticks, nstep, nthread)))
    return rows


# ----------------------------------------------------------------------------------------------------
# orthosim bench


@dataclasses.dataclass(frozen=True)
class BenchSizes:
    """Run sizes of `orthosim bench`."""

    plugin_steps: int = PLUGIN_STEPS
    plugin_repeats: int = PLUGIN_REPEATS
    closed_loop_s: float = 20.0
    recording_s: float = 10.0
    batch_s: float = 1.0
    batch_sizes: tuple[int, ...] = BATCH_SIZES
    nthread: int = 0


DEFAULT = BenchSizes()  # the benchmarks' defaults: ≈ 2 minutes on 2 cores
QUICK = BenchSizes(plugin_steps=2000, plugin_repeats=20, closed_loop_s=5.0, recording_s=5.0, batch_s=0.3,
                   batch_sizes=(16, 64))  # ≈ 20–30 s


def _version() -> str:
    from importlib import metadata

    try:
        return metadata.version("orthosim")
    except metadata.PackageNotFoundError:
        return "unknown (not installed)"


def machine() -> dict:
    import mujoco

    return {"cpu_count": os.cpu_count(), "processor": platform.processor() or platform.machine(),
            "platform": platform.platform(), "python": platform.python_version(),
            "mujoco": mujoco.mj_versionString(), "orthosim": _version()}


def _row(key, figure, value, unit, reference, ref_value, note="") -> dict:
    return {"key": key, "figure": figure, "value": float(value), "unit": unit, "reference": reference,
            "reference_value": float(ref_value), "ratio": float(value) / float(ref_value), "note": note}


def run_bench(sizes: BenchSizes = DEFAULT, progress=None) -> dict:
    """Measure every figure of `orthosim bench`; returns {"machine", "sizes", "models", "rows", "wall_s"}.

    Rows: each figure's value, its reference figure and ratio = value / reference."""
    say = progress or (lambda msg: None)
    t_start = time.perf_counter()
    rows, models = [], {}

    say(f"plugin overhead ({sizes.plugin_repeats} × {sizes.plugin_steps} steps per model)")
    p = plugin_overhead(sizes.plugin_steps, sizes.plugin_repeats)
    models["bench"] = {"integrator": p["integrator"], "timestep_s": p["timestep_s"]}
    rows.append(_row("plugin_step_us", "bench model mj_step, pneumatic plugin", p["plugin_us"], "µs",
                     "native motors", p["native_us"],
                     f"plugin overhead {100 * (p['ratio'] - 1):+.1f} %, best of {p['repeats']}"))

    say(f"closed loop (paper-fig4, {sizes.closed_loop_s:g} s)")
    c = closed_loop(sizes.closed_loop_s)
    models["paper-fig4"] = {"integrator": c["run"]["integrator"], "timestep_s": c["run"]["physics_timestep_s"],
                            "steps_per_tick": c["nstep"], "control_rate_hz": c["run"]["control_rate_hz"]}
    rows.append(_row("single_rtf", f"single run real-time factor, paper-fig4 {sizes.closed_loop_s:g} s, "
                     "no recording", c["real_time_factor"], "x", "bare physics, one mj_step call",
                     c["bare_one_call_rtf"],
                     f"closed loop costs {c['wall_s'] / c['bare_one_call_s']:.1f}x bare physics "
                     f"({c['wall_s'] / c['bare_per_tick_s']:.1f}x per-tick mj_step calls)"))

    say(f"recording overhead (paper-fig4, {sizes.recording_s:g} s)")
    r = recording_overhead(sizes.recording_s)
    rows.append(_row("single_rtf_recording", f"single run real-time factor, paper-fig4 {sizes.recording_s:g} s, "
                     "with recording", r["rtf_with"], "x", "same run without recording", r["rtf_without"],
                     f"recording overhead {r['ratio']:.1%} (target < 10 %; import rerun "
                     f"{r['import_s'] * 1e3:.0f} ms, write {r['write_s'] * 1e3:.0f} ms)"))

    say(f"batched throughput (tremor-severe, {sizes.batch_s:g} s, B = 1, "
        + ", ".join(map(str, sizes.batch_sizes)) + ")")
    setup = batch_setup(sizes.batch_s)
    base, model, nstep, n_ticks, sim_s = setup
    models["tremor-severe"] = {"integrator": integrator_name(model), "timestep_s": float(model.opt.timestep),
                               "steps_per_tick": nstep, "control_rate_hz": base.control_rate_hz}
    for b, closed, physics in batch_throughput(sizes.batch_s, sizes.batch_sizes, nthread=sizes.nthread,
                                               setup=setup):
        label = "single (B = 1)" if b == 1 else f"batch of {b}"
        rows.append(_row(f"throughput_b{b}", f"closed-loop throughput, tremor-severe, {label}", closed,
                         "sim s / wall s", "physics only", physics,
                         f"{sim_s:g} s simulated per member" + ("" if b == 1 else
                         f", nthread {sizes.nthread or os.cpu_count()}")))
    return {"machine": machine(), "sizes": dataclasses.asdict(sizes), "models": models, "rows": rows,
            "wall_s": time.perf_counter() - t_start}


def _fmt(v: float) -> str:
    return f"{v:.3g}" if abs(v) < 100 else f"{v:.0f}"


def format_table(report: dict) -> str:
    m = report["machine"]
    lines = [f"orthosim {m['orthosim']}, mujoco {m['mujoco']}, Python {m['python']}, {m['cpu_count']} CPUs "
             f"({m['processor']}; {m['platform']})"]
    for name, info in report["models"].items():
        extra = f", {info['steps_per_tick']} steps per tick at {info['control_rate_hz']:g} Hz" \
            if "steps_per_tick" in info else ""
        lines.append(f"{name + ' model' if name == 'bench' else name}: {info['integrator']}, timestep {info['timestep_s']:g} s{extra}")
    lines += ["", "| figure | value | reference | ratio | note |", "|---|---:|---:|---:|---|"]
    for r in report["rows"]:
        lines.append(f"| {r['figure']} | {_fmt(r['value'])} {r['unit']} | {r['reference']}: "
                     f"{_fmt(r['reference_value'])} {r['unit']} | {r['ratio']:.3f} | {r['note']} |")
    lines += ["", f"ratio = value / reference; {report['wall_s']:.0f} s wall for the whole bench."]
    return "\n".join(lines)


def write_json(report: dict, path: Path) -> Path:
    path = Path(path)
    if path.parent and not path.parent.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".partial")
    tmp.write_text(json.dumps(report, indent=2) + "\n")
    os.replace(tmp, path)
    return path


def add_bench_subcommand(subparsers) -> argparse.ArgumentParser:
    """Register `bench` on the `orthosim` parser's subparsers."""
    p = subparsers.add_parser(
        "bench", help="print the performance table (plugin overhead, real-time factor, batch throughput)",
        description="Measure, in one run on this machine, the benchmarks' speed figures: µs per mj_step with "
                    "the plugin versus native motors, the real-time factor of a paper-fig4 run with and "
                    "without recording, and batched closed-loop throughput versus physics only; print them "
                    "as one table (each figure, its reference and their ratio). Default sizes take a few "
                    "minutes; --quick under a minute.")
    p.add_argument("--quick", action="store_true", help="short runs and small batches (noisier figures)")
    p.add_argument("--json", metavar="PATH", type=Path, help="also write the table as JSON to PATH")
    return p


def cmd_bench(args: argparse.Namespace) -> int:
    sizes = QUICK if args.quick else DEFAULT
    np.seterr(all="ignore")
    try:
        report = run_bench(sizes, progress=lambda msg: print(f"bench: {msg} …", file=sys.stderr, flush=True))
    except Exception as exc:  # noqa: BLE001 - one line, never a traceback (sims/cli.py)
        print(f"orthosim bench: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    bad = [r["key"] for r in report["rows"]
           if not all(math.isfinite(r[k]) and r[k] > 0 for k in ("value", "reference_value", "ratio"))]
    print(format_table(report))
    if args.json is not None:
        try:
            write_json(report, args.json)
        except OSError as exc:
            print(f"orthosim bench: error: cannot write {args.json}: {exc}", file=sys.stderr)
            return 2
    if bad:
        print(f"orthosim bench: error: non-positive or non-finite figures: {', '.join(bad)}", file=sys.stderr)
        return 1
    return 0
