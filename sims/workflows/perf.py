"""Performance measurements and `orthosim bench`: one table of the benchmarks' speed figures from one run.

The measuring functions behind benchmarks/plugin_overhead.py, closed_loop.py, recording_overhead.py and
batch_throughput.py live here (those scripts are thin wrappers that print them as they always have);
`orthosim bench` runs them in sequence and prints, for users' machines:

- plugin overhead: µs per mj_step of the bench model with the pneumatic plugin versus native motors;
- single-run real-time factor of a paper-fig4 run, against bare physics (one mj_step call);
- single-run real-time factor with the Rerun recording (pose sampling in the loop, and the writer
  process that imports rerun and writes the file alongside the run) against the same run without it;
- batched throughput (sim s per wall s, all members) of the closed loop against physics-only, at
  B = 1 and each batch size.

`--quick` uses short runs and small batches; `--json PATH` also writes the table as JSON.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # the parser is built in sims/cli.py
    import argparse

# ----------------------------------------------------------------------------------------------------
# Plugin versus native motor (benchmarks/plugin_overhead.py)

PLUGIN_STEPS = 5000
PLUGIN_REPEATS = 40


def bench_model_path() -> Path:
    """The built-in bench MJCF, found as scenarios find it (the wheel ships models/ as orthosim/models)."""
    from orthosim.sims.input.scenario import BUILTIN_MODELS, MODEL_DIR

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


def plugin_overhead(steps: int = PLUGIN_STEPS, repeats: int = PLUGIN_REPEATS, variants=None) -> dict:
    """µs per mj_step of the bench model, plugin versus native motors: interleaved, best of `repeats`
    (the minimum is the estimate least disturbed by other load), on the bench's integrator and timestep.
    `variants` ({name: function editing the bench's MjSpec in place}) are timed in the same rounds;
    their µs are under "variants_us"."""
    import mujoco

    path = str(bench_model_path())
    models = {"plugin": mujoco.MjModel.from_xml_path(path),
              "native": native_variant(mujoco.MjSpec.from_file(path)).compile()}
    assert models["native"].nplugin == 0 and models["native"].na == 0
    for name, edit in (variants or {}).items():
        spec = mujoco.MjSpec.from_file(path)
        edit(spec)
        models[name] = spec.compile()
    datas = {name: _prepared(model) for name, model in models.items()}
    us = {name: [] for name in models}
    for _ in range(repeats):
        for name, model in models.items():
            us[name].append(_time_steps(model, datas[name], steps))
    best = {name: min(t) for name, t in us.items()}
    p, n = best.pop("plugin"), best.pop("native")
    return {"plugin_us": p, "native_us": n, "ratio": p / n, "repeats": repeats, "steps": steps,
            "integrator": integrator_name(models["plugin"]),
            "timestep_s": float(models["plugin"].opt.timestep), "variants_us": best}


# ----------------------------------------------------------------------------------------------------
# Closed loop versus bare physics (benchmarks/closed_loop.py)


def bare_physics(scenario, n_ticks: int) -> tuple[float, float, int]:
    """Wall time of n_ticks ticks of the scenario's model with constant commands, as one
    mj_step(nstep=all) call and as one mj_step(nstep=N) call per tick; and N."""
    import mujoco

    from orthosim.sims.engine import loop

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


def replayed_physics(sim) -> float:
    """Wall time of a run's physics alone: its model reset at the run's first recorded chamber pressures and
    stepped through the run's recorded valve and load commands (N steps per tick, one compiled loop on
    MuJoCo's C step, no controller or sensors): what the closed loop cannot avoid, with the commands that
    make the plugin's chamber integration work as hard as in the run (constant commands let it coast)."""
    from orthosim.sims.engine import loop, mujoco_c

    rec, refs = sim.ticks, sim.refs
    plant = loop.MujocoPlant(sim.model)
    plant.reset(float(refs.times_s[0]), rec.pressure_pa[0] - plant.atm_pa, refs.load_position_m[0])
    idx, columns = list(plant.chambers), [rec.valve_command[:, 0, 0], rec.valve_command[:, 0, 1]]
    if plant.load_actuator is not None:
        idx.append(plant.load_actuator)
        columns.append(refs.load_position_m[:, 0])
    commands = np.stack(columns, axis=1)
    d = plant.data
    t = time.perf_counter()
    mujoco_c.replay(sim.model._address, d._address, d.ctrl, np.array(idx, dtype=np.int64), commands, sim.nstep)
    wall = time.perf_counter() - t
    if not np.isfinite(d.act).all():
        raise RuntimeError("the replayed physics diverged")
    return wall


CLOSED_LOOP_REPEATS = 3
CLOSED_LOOP_ENGINES = ("compiled", "python")


def closed_loop(duration_s: float = 20.0, scenario_name: str = "paper-fig4",
                repeats: int = CLOSED_LOOP_REPEATS, overrides: tuple[str, ...] = ()) -> dict:
    """Real-time factor of a run (wall time: model compile, set-up and loop; simulated time includes the
    settling period) with each loop (`CLOSED_LOOP_ENGINES`: the compiled bench loop, the Python loop), bare
    physics of the same model and timestep over as many ticks, and the run's own physics replayed
    (`replayed_physics`). After a short warm-up run of each loop (numba's cache, first-touch memory),
    `repeats` rounds alternate the runs and the physics measurements and the fastest of each is reported
    (this machine is shared: its speed varies by tens of percent from minute to minute); `walls_s` lists
    every run. The top-level keys describe the compiled loop's run, `engines` both; `overrides` as `--set`."""
    from orthosim.sims.engine.api import run_scenario
    from orthosim.sims.engine.loop import simulate
    from orthosim.sims.input.scenario import load_scenario

    scenario = load_scenario(scenario_name, list(overrides)).with_duration(duration_s)
    for engine in CLOSED_LOOP_ENGINES:
        run_scenario(scenario.with_duration(min(duration_s, 0.5)), rrd=False, engine=engine)
    walls = {e: [] for e in CLOSED_LOOP_ENGINES}
    results, one_calls, per_ticks, replays = {}, [], [], []
    commanded = simulate(scenario, engine="compiled")  # the commands replayed (the same in every run)
    for _ in range(max(1, repeats)):
        for engine in CLOSED_LOOP_ENGINES:
            r = run_scenario(scenario, rrd=False, engine=engine)
            walls[engine].append(r.metrics["run"]["wall_time_s"])
            if walls[engine][-1] == min(walls[engine]):
                results[engine] = r
        one_call, per_tick, nstep = bare_physics(scenario, len(r.traces))
        one_calls.append(one_call)
        per_ticks.append(per_tick)
        replays.append(replayed_physics(commanded))
    result = results["compiled"]
    run = result.metrics["run"]
    n_ticks = len(result.traces)
    one_call, per_tick, replay = min(one_calls), min(per_ticks), min(replays)
    sim = n_ticks / scenario.control_rate_hz
    engines = {e: {"wall_s": min(w), "walls_s": w, "real_time_factor": sim / min(w),
                   "over_bare_one_call": min(w) / one_call, "over_replayed_physics": min(w) / replay}
               for e, w in walls.items()}
    return {"scenario": scenario, "result": result, "run": run, "n_ticks": n_ticks, "simulated_s": sim,
            "wall_s": run["wall_time_s"], "real_time_factor": run["real_time_factor"], "walls_s": walls["compiled"],
            "repeats": len(walls["compiled"]), "engines": engines, "bare_one_call_s": one_call,
            "bare_per_tick_s": per_tick, "nstep": nstep, "replayed_physics_s": replay,
            "bare_one_call_rtf": sim / one_call, "bare_per_tick_rtf": sim / per_tick,
            "bare_us_per_step": 1e6 * one_call / (n_ticks * nstep)}


# ----------------------------------------------------------------------------------------------------
# Recording overhead (benchmarks/recording_overhead.py)

RECORDING_SCENARIO = "paper-fig4"


RECORDING_REPEATS = 8
RECORDING_TARGET_S = 10.0  # the run length the < 10 % overhead target is stated for


def sampler_cost(sampler, model, data, n_ticks: int) -> float:
    """Wall time of `maybe_record` replayed n_ticks times on one MjData (the loop's per-call work)."""
    from orthosim.sims.output import recording as R

    replay = R.PoseSampler(model, sampler.display_rate_hz, sampler.display_rate_hz * sampler.every,
                           tendon=sampler.tendon_name)
    t0 = time.perf_counter()
    for _ in range(n_ticks):
        replay.maybe_record(data.time, data)
    return time.perf_counter() - t0


def _cpu_busy_s() -> float | None:
    """CPU seconds all processes have used since boot (Linux /proc/stat; None elsewhere)."""
    try:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    return (sum(v[:8]) - v[3] - v[4]) / os.sysconf("SC_CLK_TCK")  # all but idle and iowait


def recording_overhead(duration_s: float = 10.0, repeats: int = RECORDING_REPEATS,
                       tmp: Path | None = None) -> dict:
    """What the Rerun recording adds to a run, measured end to end in one invocation.

    Whole `run_scenario(RECORDING_SCENARIO, duration_s, out_dir=…)` calls with rrd=True and rrd=False,
    alternated: one warm-up pair (not counted), then `repeats` pairs, each pair in alternating order.
    The minimum of each is the estimate least disturbed by other load on a shared machine;
    ratio = min(rrd=True) / min(rrd=False) − 1. Everything the recording costs the caller is inside:
    pose sampling in the loop, starting the writer process, the hand-over, and waiting for it at the end
    (or the in-process write, if the writer process could not start). The writer's `stats` of the
    fastest rrd=True run (`recording_writer.ChildRecording`) give the breakdown."""
    import mujoco

    from orthosim.sims.engine import loop
    from orthosim.sims.output import recording as R
    from orthosim.sims.output import recording_writer as RW
    from orthosim.sims.engine.api import run_scenario

    if repeats < 1:
        raise ValueError(f"repeats must be >= 1 (got {repeats!r})")
    jobs: list = []
    start = RW.start_recording

    def spy(*args, **kwargs):  # keep each run's recording job, for its stats
        job = start(*args, **kwargs)
        jobs.append(job)
        return job

    walls: dict[bool, list[float]] = {True: [], False: []}
    loops: dict[bool, list[float]] = {True: [], False: []}  # the simulate() part of each wall time
    runs: list[tuple[float, dict, float]] = []  # rrd=True: (wall, stats, file MB)
    busy0, own0, t_start = _cpu_busy_s(), sum(os.times()[:2]), time.perf_counter()
    with tempfile.TemporaryDirectory() as own:
        root = Path(tmp if tmp is not None else own)
        RW.start_recording = spy
        try:
            for k in range(repeats + 1):
                for rrd in ((True, False) if k % 2 else (False, True)):
                    out = root / f"run-{k}-{'rrd' if rrd else 'no-rrd'}"
                    t0 = time.perf_counter()
                    result = run_scenario(RECORDING_SCENARIO, duration_s=duration_s, out_dir=out, rrd=rrd)
                    wall = time.perf_counter() - t0
                    rrd_file = out / R.RECORDING_FILENAME
                    if rrd_file.exists() != rrd:
                        raise RuntimeError(f"run_scenario(rrd={rrd}) {'wrote no' if rrd else 'wrote a'} "
                                           f"{rrd_file}")
                    if k == 0:
                        continue  # warm-up pair
                    walls[rrd].append(wall)
                    loops[rrd].append(result.metrics["run"]["wall_time_s"])
                    if rrd:
                        runs.append((wall, jobs[-1].stats, rrd_file.stat().st_size / 1e6))
                    else:
                        base_result = result
        finally:
            RW.start_recording = start
    elapsed = time.perf_counter() - t_start
    busy1, own1 = _cpu_busy_s(), sum(os.times()[:2])
    writers = sum((job.stats.get("child") or {}).get("cpu_s", 0.0) for job in jobs)
    other_cores = (None if busy0 is None or busy1 is None else
                   max(0.0, (busy1 - busy0) - (own1 - own0) - writers) / elapsed)
    with_s, without_s = min(walls[True]), min(walls[False])
    _, stats, size_mb = min(runs, key=lambda r: r[0])
    scenario = base_result.scenario
    model = loop.build_model(scenario)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    n_ticks = len(base_result.traces)
    sampler = R.PoseSampler(model, control_rate_hz=scenario.control_rate_hz, n_ticks=n_ticks)
    t_sample = sampler_cost(sampler, model, data, n_ticks)
    child = stats.get("child") or {}
    simulated = base_result.metrics["run"]["simulated_s"]
    return {"result": base_result, "n_ticks": n_ticks, "model": model, "sampler": sampler,
            "frames": -(-n_ticks // sampler.every),
            "columns": sum(1 for c in base_result.traces.names if c != "time_s"),
            "repeats": repeats, "walls_with": walls[True], "walls_without": walls[False],
            "loops_with": loops[True], "loops_without": loops[False],
            "with_s": with_s, "without_s": without_s, "ratio": with_s / without_s - 1.0,
            "mode": stats.get("mode"), "stats": stats, "sample_s": t_sample, "size_mb": size_mb,
            "import_s": child.get("import_s", 0.0), "write_s": child.get("write_s", 0.0),
            "wait_s": stats.get("wait_s", 0.0), "simulated_s": simulated, "other_cores": other_cores,
            "cpu_count": os.cpu_count(),
            "rtf_without": simulated / without_s, "rtf_with": simulated / with_s}


# ----------------------------------------------------------------------------------------------------
# Batched throughput versus physics-only (benchmarks/batch_throughput.py)

BATCH_SIZES = (16, 64, 256)


def physics_only(model, batch_size: int, n_ticks: int, nstep: int, nthread: int) -> float:
    """Wall time of n_ticks ticks of constant commands (apply + advance) on one plant."""
    from orthosim.sims.engine.batch import BatchForearmPlant
    from orthosim.sims.engine.loop import ForearmPlant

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
    from orthosim.sims.engine.loop import build_model, steps_per_tick, tick_times
    from orthosim.sims.input.scenario import load_scenario

    # one model serves every member: the ideal world (the realistic one draws a model per seed)
    overrides = ["world=ideal", f"duration_s={duration_s}", f"metrics.lock_on_s={min(2.0, duration_s / 2)}"]
    if timestep_s is not None:
        overrides.append(f"physics.timestep_s={timestep_s!r}")
    base = load_scenario("tremor-severe", overrides)
    model = build_model(base)
    nstep = steps_per_tick(model, base.control_rate_hz)
    n_ticks = len(tick_times(base))
    return base, model, nstep, n_ticks, n_ticks * base.control_dt_s


BATCH_REPEATS = 2


@functools.lru_cache(maxsize=4)
def _cached_setup(duration_s: float, timestep_s: float | None):
    return batch_setup(duration_s, timestep_s)


def simulate_seeds(duration_s: float, timestep_s: float | None, seeds: tuple[int, ...]) -> int:
    """One batch of the benchmark's scenario with these seeds on one thread (a worker process's share);
    returns how many members went unstable."""
    from orthosim.sims.engine.batch import simulate_batch

    base, model, *_ = _cached_setup(duration_s, timestep_s)
    sims = simulate_batch([dataclasses.replace(base, seed=s) for s in seeds], nthread=1, model=model)
    return sum(bool(s.ticks.unstable) for s in sims)


def _pid_after(wait_s: float) -> int:
    time.sleep(wait_s)
    return os.getpid()


def _warm_worker(duration_s: float, timestep_s: float | None) -> None:
    """Kernels loaded, and the measured runs' scenario and model built (the in-process runs get theirs)."""
    _cached_setup(duration_s, timestep_s)
    simulate_seeds(min(duration_s, 0.1), timestep_s, (0, 1))


def batch_throughput(duration_s: float = 1.0, sizes=BATCH_SIZES, timestep_s: float | None = None,
                     nthread: int = 0, setup=None, repeats: int = BATCH_REPEATS,
                     workers: int | None = None) -> list[tuple[int, float, float | None, float]]:
    """(B, closed loop sim s / wall s, the same B split over worker processes, physics-only sim s / wall s)
    for B = 1 (`loop.simulate`; no split) and each size (`batch.simulate_batch`, seeds 0…B−1); every
    member's settle + duration counted.

    The split is `orthosim tune`'s local executor: `workers` spawned processes (default one per CPU,
    started and warmed before timing, as they stay up for a whole search), each simulating its B / workers
    members as one batch on one thread. Each figure is the fastest of `repeats` measurements, the three
    alternating (the machine is shared; its speed varies by tens of percent between minutes)."""
    from orthosim.sims.engine.batch import simulate_batch
    from orthosim.sims.engine.loop import simulate
    from orthosim.sims.workflows.parallel import process_pool

    base, model, nstep, n_ticks, sim_s = setup or batch_setup(duration_s, timestep_s)
    simulate(base.with_duration(min(duration_s, 0.5)))  # compile/warm the kernels
    workers = workers or os.cpu_count() or 1
    pool = process_pool(workers, _warm_worker, (duration_s, timestep_s))
    try:
        for _ in range(20):  # until every worker has started and warmed (each runs a task of its own)
            if len(set(pool.map(_pid_after, [0.2] * workers))) == workers:
                break

        def split(b: int) -> None:  # B members over min(B, workers) workers
            parts = [tuple(range(b))[w::workers] for w in range(min(b, workers))]
            list(pool.map(simulate_seeds, [duration_s] * len(parts), [timestep_s] * len(parts), parts))

        def best(b: int, closed_run) -> tuple[int, float, float | None, float]:
            closed, procs, physics = [], [], []
            for _ in range(max(1, repeats)):
                t0 = time.perf_counter()
                closed_run()
                closed.append(time.perf_counter() - t0)
                if b > 1:
                    t0 = time.perf_counter()
                    split(b)
                    procs.append(time.perf_counter() - t0)
                physics.append(physics_only(model, b, n_ticks, nstep, 1 if b == 1 else nthread))
            return b, b * sim_s / min(closed), b * sim_s / min(procs) if procs else None, b * sim_s / min(physics)

        rows = [best(1, lambda: simulate(base))]
        for b in sizes:
            members = [dataclasses.replace(base, seed=i) for i in range(b)]
            rows.append(best(b, lambda members=members: simulate_batch(members, nthread=nthread, model=model)))
    finally:
        pool.shutdown(wait=True)
    return rows


# ----------------------------------------------------------------------------------------------------
# orthosim bench


@dataclasses.dataclass(frozen=True)
class BenchSizes:
    """Run sizes of `orthosim bench`."""

    plugin_steps: int = PLUGIN_STEPS
    plugin_repeats: int = PLUGIN_REPEATS
    closed_loop_s: float = 20.0
    recording_s: float = RECORDING_TARGET_S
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
                     f"compiled closed loop costs {c['wall_s'] / c['bare_one_call_s']:.2f}x bare physics "
                     f"({c['wall_s'] / c['replayed_physics_s']:.2f}x its own physics replayed; the Python "
                     f"loop {c['engines']['python']['over_bare_one_call']:.1f}x)"))

    say(f"recording overhead (paper-fig4, {sizes.recording_s:g} s)")
    r = recording_overhead(sizes.recording_s)
    rows.append(_row("single_rtf_recording", f"single run real-time factor, paper-fig4 {sizes.recording_s:g} s, "
                     "with recording", r["rtf_with"], "x", "same run without recording", r["rtf_without"],
                     f"recording overhead {r['ratio']:.1%} (target < 10 % at the default 10 s"
                     + ("" if sizes.recording_s >= RECORDING_TARGET_S else
                        "; a shorter run is dominated by the writer's fixed start-up")
                     + f"; the writer process: import rerun {r['import_s'] * 1e3:.0f} ms, write "
                     f"{r['write_s'] * 1e3:.0f} ms, alongside the run)"))

    say(f"batched throughput (tremor-severe, {sizes.batch_s:g} s, B = 1, "
        + ", ".join(map(str, sizes.batch_sizes)) + ")")
    setup = batch_setup(sizes.batch_s)
    base, model, nstep, n_ticks, sim_s = setup
    models["tremor-severe"] = {"integrator": integrator_name(model), "timestep_s": float(model.opt.timestep),
                               "steps_per_tick": nstep, "control_rate_hz": base.control_rate_hz}
    for b, closed, procs, physics in batch_throughput(sizes.batch_s, sizes.batch_sizes, nthread=sizes.nthread,
                                                      setup=setup):
        label = "single (B = 1)" if b == 1 else f"batch of {b}"
        rows.append(_row(f"throughput_b{b}", f"closed-loop throughput, tremor-severe, {label}", closed,
                         "sim s / wall s", "physics only", physics,
                         f"{sim_s:g} s simulated per member" + ("" if b == 1 else
                         f", one process, nthread {sizes.nthread or os.cpu_count()}")))
        if procs is not None:
            rows.append(_row(f"throughput_b{b}_workers", f"closed-loop throughput, tremor-severe, {label} split "
                             "over worker processes", procs, "sim s / wall s", "physics only", physics,
                             f"one process per CPU ({os.cpu_count()}), each its share as one batch on one "
                             "thread (orthosim tune's local executor)"))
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
    """The bench report as JSON, whole or not at all."""
    from orthosim.sims.output.traces import atomic_write_text

    return atomic_write_text(path, json.dumps(report, indent=2) + "\n")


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
