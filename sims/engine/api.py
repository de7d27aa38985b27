"""Python API: run a scenario as `orthosim run` does.

    from orthosim.sims import run_scenario
    result = run_scenario("paper-fig4", duration_s=2.0, overrides=["reference.force.amplitude_n=10"])
    result.metrics["force_rms_error_pct"], result.traces["force_n"]

`run_scenario(..., out_dir=DIR)` also writes DIR/traces.csv and DIR/metrics.json (each whole or not at
all), and the Rerun recording DIR/recording.rrd unless `rrd=False` (written to a partial name and
renamed once its footer is written; see docs/recording.md).
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from orthosim.sims.output import metrics as metrics_mod
from orthosim.sims.input import thresholds
from orthosim.sims.engine.loop import simulate
from orthosim.sims.input.scenario import Scenario, load_scenario
from orthosim.sims.output.traces import Traces, from_simulation


@dataclass
class RunResult:
    """Traces (one row per control tick), metrics (as in metrics.json) and the scenario that ran."""

    traces: Traces
    metrics: dict[str, Any]
    scenario: Scenario
    out_dir: Path | None = None

    @property
    def passed(self) -> bool:
        """The run was stable and every `[checks]` bound held."""
        return bool(self.metrics.get("passed", False))


class ProgressBar:
    """A one-line progress bar on a terminal's stderr; prints nothing when stderr is not a terminal."""

    def __init__(self, label: str, simulated_s: float, stream=None, width: int = 30):
        self.stream = stream or sys.stderr
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self.label, self.simulated_s, self.width = label, simulated_s, width
        self.start = time.perf_counter()
        self.last = -1.0

    def __call__(self, k: int, n: int) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if k < n and now - self.last < 0.1:
            return
        self.last = now
        frac = k / n if n else 1.0
        filled = int(round(frac * self.width))
        wall = now - self.start
        rtf = f"{frac * self.simulated_s / wall:5.1f}x real time" if wall > 0 and k else ""
        self.stream.write(f"\r{self.label} [{'#' * filled}{'.' * (self.width - filled)}] "
                          f"{100 * frac:3.0f}% {rtf}")
        if k >= n:
            self.stream.write("\n")
        self.stream.flush()


def run_scenario(scenario_or_name: Scenario | str | Path | None = None, *, out_dir: str | Path | None = None,
                 duration_s: float | None = None, overrides: Sequence[str] = (),
                 progress: bool | Callable[[int, int], None] = False, rrd: bool = True,
                 controller=None, sensors=None, baseline: "str | Path | Traces | RunResult | None" = None,
                 engine: str = "auto") -> RunResult:
    """Run a scenario (a `Scenario`, a built-in name, a TOML path, or None for the default built-in).

    `overrides` are `key.path=value` strings as for `--set` (names/paths only); `duration_s` replaces
    the scenario's. `progress=True` shows a bar on a terminal's stderr (a callable `(k, n)` is called
    instead). `controller` / `sensors` replace the scenario's (stand-ins for tests and benchmarks).
    Raises `ScenarioError` (a ValueError naming the key) for bad input, `RunError` if the run cannot
    be set up. With `out_dir`, writes traces.csv and metrics.json there, each atomically, and with `rrd`
    the Rerun recording recording.rrd.

    Tremor scenarios (a model with a wearer) also get the tremor metrics against a baseline:
    `baseline` = a run folder (with traces.csv), its `Traces` or `RunResult`, or "none"; by default the
    scenario's `baseline` key decides ("auto": the same scenario and seed with `orthosis.mode = "off"`
    is run first — with `out_dir` it is written to DIR/baseline/ — unless this run is itself off, when
    it is its own baseline). `engine` picks a bench run's loop (`loop.ENGINES`: "auto", the compiled
    bench loop where it supports the run; "python"; "compiled"): the results are the same."""
    if isinstance(scenario_or_name, Scenario):
        if overrides:
            raise TypeError("overrides apply to scenario files: pass a name or a path, or use "
                            "dataclasses.replace on the Scenario")
        scenario = scenario_or_name
    else:
        scenario = load_scenario(scenario_or_name, overrides)
    if duration_s is not None:
        scenario = scenario.with_duration(duration_s)
        if scenario.transient_s >= scenario.duration_s:
            from orthosim.sims.input.scenario import ScenarioError

            raise ScenarioError("--duration", duration_s, f"a duration longer than metrics.transient_s "
                                f"({scenario.transient_s:g} s)")
        if scenario.has_wearer and scenario.lock_on_s + 0.5 > scenario.duration_s:
            from orthosim.sims.input.scenario import ScenarioError

            raise ScenarioError("--duration", duration_s, f"a duration at least 0.5 s longer than "
                                f"metrics.lock_on_s ({scenario.lock_on_s:g} s)")
    callback = progress if callable(progress) else (
        ProgressBar(scenario.name, scenario.settle_s + scenario.duration_s) if progress else None)

    record_rrd = rrd and out_dir is not None
    recording = None
    if record_rrd:  # the writer process imports rerun while we simulate (sims/output/recording_writer.py)
        from orthosim.sims.output import recording_writer

        recording = recording_writer.start_recording(Path(out_dir) / "recording.rrd",
                                                     scenario_name=scenario.name, seed=scenario.seed,
                                                     tremor=scenario.has_wearer)
    try:
        return _run(scenario, out_dir, controller, sensors, callback, progress, baseline, recording, engine)
    except BaseException:
        if recording is not None:
            recording.abort()  # no recording.rrd from a run that failed or was interrupted
        raise


def _run(scenario, out_dir, controller, sensors, callback, progress, baseline, recording, engine) -> RunResult:
    """run_scenario's body once the recording (if any) has been started."""
    base_traces, base_source, base_result = None, None, None
    if scenario.has_wearer:
        base_traces, base_source, base_result = _baseline(scenario, baseline, out_dir, progress)

    t0 = time.perf_counter()
    sim = simulate(scenario, controller=controller, sensors=sensors, progress=callback,
                   poses=recording is not None, engine=engine)
    wall = time.perf_counter() - t0
    traces = simulation_traces(sim)
    if recording is not None:  # the writer logs and saves while we compute metrics and write traces.csv
        recording.hand_over(sim.model, traces, sim.poses, baseline=base_traces, metrics_to_follow=True)
    metrics = run_metrics(traces, scenario, stable=not sim.ticks.unstable, baseline_traces=base_traces,
                          baseline_source=base_source,
                          baseline_metrics=None if base_result is None else base_result.metrics,
                          observer=sim_observer(sim))
    simulated = len(traces) * scenario.control_dt_s
    metrics["run"] = {
        "wall_time_s": wall,
        "simulated_s": simulated,
        "real_time_factor": simulated / wall if wall > 0 else None,
        "control_rate_hz": scenario.control_rate_hz,
        "physics_timestep_s": float(sim.model.opt.timestep),
        "physics_steps_per_tick": sim.nstep,
        "integrator": _integrator_name(sim.model),
        "seed": scenario.seed,
    }
    metrics["scenario_config"] = _scenario_dict(scenario)
    if scenario.uncertainty is not None or scenario.faults:  # docs/robustness.md
        from orthosim.sims.input import faults as faults_mod
        from orthosim.sims.input import uncertainty as uncertainty_mod

        drawn = uncertainty_mod.describe(scenario, sim.params, sim.model)
        if drawn is not None:
            metrics["uncertainty"] = drawn
        if scenario.faults:
            metrics["faults"] = faults_mod.fault_metrics(traces, scenario, base_traces)

    if recording is not None:  # for the recording's summary and spectrum (the writer is still logging)
        recording.hand_over_metrics(metrics)
    out = None
    if out_dir is not None:
        out = Path(out_dir)
        if base_result is not None and base_result.out_dir is not None and str(base_source).startswith("auto"):
            _write_outputs(base_result.out_dir, base_result.traces, base_result.metrics)
        _write_outputs(out, traces, metrics)
        if recording is not None:  # returns once recording.rrd is complete (renamed from .partial)
            from orthosim.sims.engine.loop import RunError
            from orthosim.sims.output.recording_writer import RecordingError

            try:
                recording.finish()
            except RecordingError as exc:
                raise RunError(str(exc)) from exc
    return RunResult(traces, metrics, scenario, out)


def sim_observer(sim) -> dict | None:
    """The torque strategies' wrist model and actuator response of a simulation (docs/tremor.md), or None."""
    observer = getattr(getattr(sim, "wearer", None), "observer", None)
    return observer[0] if observer else None


def run_metrics(traces: Traces, scenario: Scenario, *, stable: bool, baseline_traces: Traces | None = None,
                baseline_source: str | None = None, baseline_metrics: dict | None = None,
                observer: dict | None = None) -> dict[str, Any]:
    """metrics.json's metrics of one run (without `run` and `scenario_config`), as `orthosim run`
    computes them: the bench metrics, and for tremor scenarios the tremor metrics against
    `baseline_traces` (`baseline_source` "self": the run is its own baseline), the torque observer's
    summary (`observer`, `sim_observer`) and the checks.
    The batched runner (`batch.run_batch`) and `orthosim tune` call this same function."""
    metrics = metrics_mod.compute(traces, scenario, stable=stable)
    if scenario.has_wearer:
        from orthosim.sims.output import tremor_metrics

        if baseline_source == "self":
            baseline_traces = traces
        try:
            metrics.update(tremor_metrics.compute(traces, scenario, baseline_traces))
        except ValueError as exc:
            from orthosim.sims.input.scenario import ScenarioError

            raise ScenarioError("baseline", message=f"baseline {baseline_source}: {exc}") from None
        metrics["baseline"] = baseline_source
        if baseline_metrics is not None:
            metrics["baseline_run"] = {k: baseline_metrics.get(k) for k in (
                "tremor_amplitude_deg", "voluntary_error_deg", "resistance_n_rms", "estimator_lock_on_s",
                "estimator_lag_ms")}
        if observer is not None:
            metrics["torque_observer"] = observer
        metrics_mod.apply_checks(metrics, scenario, stable=stable)
    return metrics


def simulation_traces(sim) -> Traces:
    """Traces of a simulation; wearer runs add the voluntary/tremor columns (`loop.wearer_columns`)."""
    traces = from_simulation(sim)
    if getattr(sim, "wearer", None) is None:
        return traces
    from orthosim.sims.engine.loop import wearer_columns

    cols = dict(traces.columns)
    cols.update(wearer_columns(sim))
    return Traces(cols)


def _baseline(scenario: Scenario, baseline, out_dir, progress):
    """(traces, description, RunResult or None) of the baseline; ("self") when the run is its own."""
    if baseline is None:
        baseline = scenario.baseline
    if isinstance(baseline, RunResult):
        return baseline.traces, "given", baseline
    if isinstance(baseline, Traces):
        return baseline, "given", None
    text = str(baseline)
    if text == "none":
        return None, None, None
    if text == "auto":
        if scenario.orthosis_mode == "off":
            return None, "self", None
        off = scenario.orthosis_off()
        sub = None if out_dir is None else Path(out_dir) / "baseline"
        cb = progress if callable(progress) else (
            ProgressBar(f"{scenario.name} (baseline, orthosis off)", off.settle_s + off.duration_s)
            if progress else None)
        # written to DIR/baseline/ only once the main run has finished too (run_scenario), so that an
        # error or Ctrl-C in the main run leaves no files
        result = run_scenario(off, rrd=False, progress=cb or False)
        result.out_dir = sub
        return result.traces, "auto (same scenario and seed, orthosis.mode = off)", result
    path = Path(text).expanduser()
    csv = path / "traces.csv" if path.is_dir() else path
    if not csv.is_file():
        from orthosim.sims.input.scenario import ScenarioError

        raise ScenarioError("baseline", text, '"auto", "none" or a run folder containing traces.csv')
    return Traces.read_csv(csv), str(path), None


def _write_outputs(out: Path, traces: Traces, metrics: dict[str, Any]) -> None:
    """traces.csv and metrics.json as a pair: both are written under temporary names first and renamed
    only when both are complete, so an interruption leaves neither half-written nor one without the other
    (short of a crash between the two renames)."""
    import os
    import secrets

    tag = secrets.token_hex(4)
    staged = [(out / f".traces.csv.{tag}.part", out / "traces.csv"),
              (out / f".metrics.json.{tag}.part", out / "metrics.json")]
    try:
        traces.write_csv(staged[0][0])
        metrics_mod.write_json(metrics, staged[1][0])
        for tmp, final in staged:
            os.replace(tmp, final)
    finally:
        for tmp, _ in staged:
            tmp.unlink(missing_ok=True)


def _integrator_name(model) -> str:
    import mujoco

    return mujoco.mjtIntegrator(model.opt.integrator).name.removeprefix("mjINT_")


def _scenario_dict(scenario: Scenario) -> dict[str, Any]:
    """The validated scenario as plain data (stored in metrics.json for provenance)."""
    d = dataclasses.asdict(scenario)
    for key in ("sensors", "plant", "tremor", "voluntary", "estimator_options"):
        d[key] = dict(d[key])
    d["checks"] = thresholds.as_toml(scenario.checks)
    d["controller"]["options"] = dict(d["controller"]["options"])
    return d
