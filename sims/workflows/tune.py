"""`orthosim tune`: search the suppression profile (and the active gain) for the best weighted objective
over several scenarios, on the batched closed loop (docs/tuning.md).

    orthosim tune tremor-severe tremor-voluntary --budget 160 --out runs/tune --seed 0
    orthosim tune ... --executor dask --scheduler tcp://HOST:8786

Optimiser: scipy's differential evolution, vectorised (`vectorized=True, updating="deferred"`): each
generation is one call with the whole population, its population × scenarios × tuning seeds simulations
split into one chunk per worker of a `concurrent.futures.Executor`, each chunk one `mujoco.batch.Batch`:
by default one spawned process per CPU, each running its chunk's batch on one thread (`--executor local`;
docs/tuning.md has why), or this process with one batch on every CPU (`--executor inline`), or Dask
distributed (`--executor dask`).

Objective (minimised) = mean over scenarios and tuning seeds of Σ weight × metric, the metrics being
those of `orthosim run` (`api.run_metrics` via `batch.run_batch`), plus a penalty for unstable runs (and,
if the tuning file sets one, for runs whose scenario `[checks]` fail).

Outputs in DIR: tuning.csv (every candidate, every metric), best.toml (a complete scenario file: the
first scenario with the best parameters; best-<scenario>.toml for each), tradeoff.rrd (Rerun: tremor
reduction vs resistance vs air, Pareto front marked), tuning.json (the summary, held-out table).
"""

from __future__ import annotations

import concurrent.futures
import csv
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from orthosim.sims.input.toml_table import ScenarioError, Table, read_toml, require

if TYPE_CHECKING:  # the parser is built in sims/cli.py
    import argparse

DEFAULT_TUNING = Path(__file__).resolve().parents[1] / "tuning" / "default.toml"
# metrics a weight may name (numeric entries of metrics.json for tremor scenarios)
WEIGHTABLE = ("tremor_reduction_fundamental_db", "tremor_reduction_harmonic2_db", "tremor_reduction_band_db",
              "tremor_amplitude_deg", "resistance_n_rms", "voluntary_error_deg", "voluntary_error_change_pct",
              "air_mean_slpm", "air_total_g", "peak_force_n", "clipped_fraction")
# written to tuning.csv per scenario
REPORTED = ("tremor_reduction_fundamental_db", "tremor_reduction_harmonic2_db", "resistance_n_rms",
            "voluntary_error_deg", "air_mean_slpm", "peak_force_n", "clipped_fraction", "stable", "passed")
TRADE = ("tremor_reduction_fundamental_db", "resistance_n_rms", "air_mean_slpm")
#: the scenario tables whose numeric keys `[bounds]` may search
TUNABLE_TABLES = ("profile", "cancel", "torque")


class TuningError(ScenarioError):
    """A bad tuning file or argument; the message names the key (or the argument)."""


# ----------------------------------------------------------------------------------------------------
# Tuning file


@dataclass
class Tuning:
    weights: dict[str, float]
    bounds: dict[str, tuple[float, float]]
    tune_seeds: list[int]
    held_out_seeds: list[int]
    population: int = 16
    mutation: tuple[float, float] = (0.5, 1.0)
    recombination: float = 0.7
    unstable_penalty: float = 100.0
    run_overrides: list[str] = field(default_factory=list)
    source: str = str(DEFAULT_TUNING)
    checks_penalty: float = 0.0
    protect_checks: bool = True
    validate_seeds: list[int] = field(default_factory=list)
    validate_top: int = 4

    def score(self, metrics: list[dict[str, Any]]) -> float:
        """The objective of one candidate's runs with this file's weights and penalties."""
        return objective(metrics, self.weights, self.unstable_penalty, self.checks_penalty)


def load_tuning(path: str | Path | None = None) -> Tuning:
    """The default tuning file, with the tables/keys of `path` (if given) replacing its own. Raises
    `TuningError` (a `ScenarioError`) naming the file and the key."""
    data = read_toml(DEFAULT_TUNING, "--tuning")
    source = str(DEFAULT_TUNING if path is None else path)
    try:
        if path is not None:
            _merge(data, Table(read_toml(Path(path), "--tuning"), ""))
        return _tuning(Table(data, ""), source)
    except ScenarioError as exc:
        raise exc.sourced(source, TuningError) from None


def _merge(data: dict[str, Any], user: Table) -> None:
    """A file's tables into the default's: `weights` and `bounds` whole, the others key by key."""
    user.reject_unknown(tuple(data))
    for name in user.data:
        table = user.sub(name)
        if name in ("weights", "bounds"):
            data[name] = table.data
        else:
            table.reject_unknown(tuple(data[name]))
            data[name].update(table.data)


def _seeds(t: Table, name: str) -> list[int]:
    seeds = t.get(name, "ints")
    for i, v in enumerate(seeds):
        require(f"{t.key(name)}[{i}]", v, v >= 0, "an integer >= 0")
    return list(seeds)


def _tuning(top: Table, source: str) -> Tuning:
    w = top.sub("weights")
    w.reject_unknown(WEIGHTABLE)
    weights = {k: w.get(k, "float") for k in w.data}
    require("weights", w.data, bool(weights), "at least one weight")
    b = top.sub("bounds")
    bounds = {}
    for k in b.data:
        parts = k.split(".")
        if not (len(parts) == 3 and parts[0] == "orthosis" and parts[1] in TUNABLE_TABLES):
            raise ScenarioError(b.key(k), message=f"{b.key(k)}: expected a parameter of "
                                + ", ".join("orthosis." + t for t in TUNABLE_TABLES))
        lo_hi = b.get(k, "floats")
        require(b.key(k), b.data[k], len(lo_hi) == 2 and lo_hi[0] < lo_hi[1], "[low, high] with low < high")
        bounds[k] = lo_hi
    require("bounds", b.data, bool(bounds), "at least one parameter")
    opt = top.sub("optimizer")
    opt.choice("method", ("differential_evolution",))
    pop = opt.get("population", "int")
    require(opt.key("population"), pop, pop >= 5, "an integer >= 5 (scipy needs more than 4)")
    mut = opt.get("mutation", "floats")
    require(opt.key("mutation"), list(mut), len(mut) == 2 and 0 <= mut[0] <= mut[1] < 2,
            "[low, high] with 0 <= low <= high < 2")
    rec = opt.get("recombination", "float")
    require(opt.key("recombination"), rec, 0 <= rec <= 1, "a number in [0, 1]")
    protect = opt.get("protect_checks", "bool")
    top_n = opt.get("validate_top", "int")
    require(opt.key("validate_top"), top_n, top_n >= 1, "an integer >= 1")
    run = top.sub("run")
    overrides = run.get("overrides", "strs", ())
    for i, o in enumerate(overrides):
        require(f"{run.key('overrides')}[{i}]", o, "=" in o, 'a "key=value" string')
    penalty = top.sub("penalty")
    unstable = penalty.get("unstable", "float")
    checks_penalty = penalty.get("failed_checks", "float")
    require(penalty.key("failed_checks"), checks_penalty, checks_penalty >= 0, "a number >= 0")
    seeds = top.sub("seeds")
    return Tuning(weights, bounds, _seeds(seeds, "tune"), _seeds(seeds, "held_out"), pop, mut, rec, unstable,
                  list(overrides), source, checks_penalty, protect, _seeds(seeds, "validate"), top_n)


# ----------------------------------------------------------------------------------------------------
# Evaluation (runs on the executor: plain data in and out)

_BASELINES: dict = {}  # per process: orthosis-off traces by what they depend on (batch._baseline_key)


def _fmt(v: float) -> str:
    return repr(float(v))


def member_overrides(keys, x, seed: int | None, run_overrides) -> list[str]:
    out = list(run_overrides) + [f"{k}={_fmt(v)}" for k, v in zip(keys, x)]
    if seed is not None:
        out.append(f"seed={seed}")
    return out


def evaluate_members(members: list[tuple[str, list[str]]], nthread: int = 0) -> list[dict[str, Any]]:
    """Run [(scenario name or path, overrides)] as one batch; return each member's numeric metrics.
    A top-level function of plain data, so that any executor (Dask included) can run it."""
    from orthosim.sims.engine.batch import run_batch
    from orthosim.sims.input.scenario import load_scenario

    scenarios = [load_scenario(name, ov) for name, ov in members]
    results = run_batch(scenarios, nthread=nthread, baselines=_BASELINES)
    out = []
    for _, m in results:
        row = {k: (None if m.get(k) is None else float(m[k])) for k in WEIGHTABLE + ("stable", "passed") if k in m}
        row["margins"] = check_margins(m.get("checks") or {})
        out.append(row)
    return out


def check_margins(checks: dict[str, Any]) -> dict[str, float]:
    """Each `[checks]` entry's margin, relative to its limit: ≥ 0 when it holds (−1 for a missing or
    non-finite value, or an unstable run)."""
    out = {}
    for key, c in checks.items():
        value, limit = c["value"], c["limit"]
        if key == "stable" or value is None or not math.isfinite(value):
            out[key] = 0.0 if c["passed"] else -1.0
            continue
        gap = value - limit if c["op"] in (">=", ">") else limit - value
        out[key] = gap / max(abs(limit), 1e-9)
    return out


class InlineExecutor(concurrent.futures.Executor):
    """`--executor inline`: runs each task at submit, in this process (the batch's threads use the CPUs)."""

    def submit(self, fn, /, *args, **kwargs):
        fut: concurrent.futures.Future = concurrent.futures.Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # noqa: BLE001 - handed to the caller through the future
            fut.set_exception(exc)
        return fut


def objective(metrics: list[dict[str, Any]], weights: dict[str, float], penalty: float,
              checks_penalty: float = 0.0) -> float:
    """Mean over the runs of Σ weight × metric, + `penalty` for a run unstable or with a missing or
    non-finite weighted metric, else + `checks_penalty` for a stable run whose scenario `[checks]` did not
    all hold (`passed` false, as `orthosim run`'s exit status 1)."""
    total = 0.0
    for m in metrics:
        bad = not m.get("stable", True)
        value = 0.0
        for k, w in weights.items():
            v = m.get(k)
            if v is None or not math.isfinite(v):
                bad = True
                continue
            value += w * v
        failed = not bad and m.get("passed") is not None and not m["passed"]
        total += value + (penalty if bad else 0.0) + (checks_penalty if failed else 0.0)
    return total / len(metrics)


class Evaluator:
    """Candidates (S, D) → objectives (S,), every run recorded once (`rows`, in the order run). Members of
    one call form one batch per chunk; `chunks` splits a call over the executor's workers, each batch on
    `nthread` threads (0: all CPUs). With `protect` set (`protect_checks`), `constraints` gives the
    margins of the `[checks]` that the default passes, for scipy's `NonlinearConstraint`; a candidate's
    runs are made once, for whichever of the two asks first."""

    def __init__(self, scenarios: list[str], tuning: Tuning, executor=None, chunks: int = 1,
                 progress=None, nthread: int = 0):
        self.scenarios, self.tuning = scenarios, tuning
        self.keys = list(tuning.bounds)
        self.executor = executor or InlineExecutor()
        self.chunks = max(1, chunks)
        self.nthread = nthread
        self.rows: list[dict[str, Any]] = []
        self.progress = progress
        self.generation = 0
        self.protect: list[list[str]] | None = None  # per run (scenario × seed), the checks kept
        self._done: dict[bytes, tuple[list[dict], float]] = {}

    def runs(self, X: np.ndarray, seeds: list[int] | None) -> list[list[dict]]:
        """Per candidate, the metrics of every (scenario, seed) run."""
        seeds = seeds or [None]
        members, owner = [], []
        for i, x in enumerate(X):
            for name in self.scenarios:
                for seed in seeds:
                    members.append((name, member_overrides(self.keys, x, seed, self.tuning.run_overrides)))
                    owner.append(i)
        n = len(members)
        size = -(-n // self.chunks)
        futures = [self.executor.submit(evaluate_members, members[j:j + size], self.nthread)
                   for j in range(0, n, size)]
        flat = [m for f in futures for m in f.result()]
        out: list[list[dict]] = [[] for _ in range(len(X))]
        for i, m in zip(owner, flat):
            out[i].append(m)
        return out

    def _evaluated(self, XT: np.ndarray) -> list[tuple[list[dict], float]]:
        """(runs, objective) of each candidate of scipy's (D, S), running those not run yet as one call
        (one generation: their rows are recorded, the progress bar told)."""
        X = np.atleast_2d(np.asarray(XT, dtype=float).T)
        new = [x for x in X if x.tobytes() not in self._done]
        new = list({x.tobytes(): x for x in new}.values())
        if new:
            per = self.runs(np.stack(new), self.tuning.tune_seeds)
            for x, p in zip(new, per):
                value = self.tuning.score(p)
                self._done[x.tobytes()] = (p, value)
                self.rows.append(self._row(len(self.rows), self.generation, x, p, value))
            self.generation += 1
            if self.progress is not None:
                self.progress(self)
        return [self._done[x.tobytes()] for x in X]

    def __call__(self, XT: np.ndarray) -> np.ndarray:
        return np.array([value for _, value in self._evaluated(XT)])

    def _margins(self, per: list[dict]) -> list[float]:
        """One candidate's margins of the protected checks, run by run, and of each run's stability (an
        unstable run has a `stable` check that failed)."""
        return [v for m, keys in zip(per, self.protect)
                for v in [m["margins"].get(key, -1.0) for key in keys] + [m["margins"].get("stable", 0.0)]]

    def constraints(self, XT: np.ndarray) -> np.ndarray:
        """(M, S): per candidate the margins of the protected checks (≥ 0 where they hold)."""
        return np.array([self._margins(per) for per, _ in self._evaluated(XT)]).T

    def protect_checks(self, x_default: np.ndarray) -> int:
        """Protect, run by run, the `[checks]` the default `x_default` passes; returns how many."""
        per, _ = self._evaluated(x_default[:, None])[0]
        self.protect = [[k for k, v in m["margins"].items() if v >= 0] for m in per]
        return sum(len(k) for k in self.protect)

    def feasible(self, row: dict[str, Any]) -> bool:
        """The candidate passes every protected check (True without protection)."""
        if self.protect is None:
            return True
        per, _ = self._done[np.array([row[k] for k in self.keys]).tobytes()]
        return all(v >= 0 for v in self._margins(per))

    def _row(self, index, generation, x, per, value) -> dict[str, Any]:
        row: dict[str, Any] = {"candidate": index, "generation": generation}
        row.update({k: float(v) for k, v in zip(self.keys, x)})
        row["objective"] = float(value)
        nseed = max(1, len(self.tuning.tune_seeds))
        for key in REPORTED:
            vals = [m.get(key) for m in per]
            row[f"mean.{key}"] = _mean(vals)
        for j, name in enumerate(self.scenarios):
            chunk = per[j * nseed:(j + 1) * nseed]
            for key in REPORTED:
                row[f"{Path(name).stem}.{key}"] = _mean([m.get(key) for m in chunk])
        return row

    @property
    def best(self) -> dict[str, Any]:
        """The least objective among the candidates that pass the protected checks (all, if none does)."""
        return self.ranked()[0]

    def ranked(self) -> list[dict[str, Any]]:
        """The candidates that pass the protected checks (all, if none does), least objective first."""
        ok = [r for r in self.rows if self.feasible(r)] or self.rows
        return sorted(ok, key=lambda r: r["objective"])

    def validate(self, x_default: np.ndarray, default_row: dict[str, Any] | None) -> dict[str, Any]:
        """Re-run the default and the `validate_top` best candidates on the validation seeds; the
        candidate kept is the least validation objective among those that, on every scenario, are at least
        as good as the default in each `[checks]` metric (mean margin over the seeds) and pass every check
        the default passes there, seed by seed — the default itself if none is. Returns the summary's
        `validation` entry, with `chosen` the row kept."""
        seeds = self.tuning.validate_seeds
        top = [r for r in self.ranked() if default_row is None or r["candidate"] != default_row["candidate"]]
        top = top[:self.tuning.validate_top]
        X = np.stack([x_default] + [np.array([r[k] for k in self.keys]) for r in top])
        per = self.runs(X, seeds)
        base, entries, chosen, chosen_value = per[0], [], default_row, math.inf
        for row, runs in zip(top, per[1:]):
            value = self.tuning.score(runs)
            worse = _worse_than(runs, base, len(seeds))
            entries.append({"candidate": row["candidate"], "objective": value, "worse_than_default": worse})
            if not worse and value < chosen_value:
                chosen, chosen_value = row, value
        return {"seeds": seeds, "default_objective": self.tuning.score(base), "candidates": entries,
                "chosen": chosen}


def _worse_than(runs: list[dict], base: list[dict], nseed: int) -> list[str]:
    """The `[checks]` a candidate's runs do worse in than the default's (`base`), run for run in the same
    order (scenario × seed): a check the default passes on a run and the candidate fails there, or a
    lower mean margin over a scenario's seeds."""
    worse = set()
    for j in range(0, len(runs), max(1, nseed)):
        cand, dflt = runs[j:j + nseed], base[j:j + nseed]
        for key in dflt[0]["margins"]:
            c = [m["margins"].get(key, -1.0) for m in cand]
            d = [m["margins"][key] for m in dflt]
            if any(dv >= 0 > cv for cv, dv in zip(c, d)) or np.mean(c) < np.mean(d):
                worse.add(key)
    return sorted(worse)


def _mean(vals):
    vals = [float(v) for v in vals if v is not None]
    return float(np.mean(vals)) if vals else float("nan")


# ----------------------------------------------------------------------------------------------------
# Outputs


def pareto_mask(points: np.ndarray) -> np.ndarray:
    """Rows not dominated by another (every column minimised)."""
    n = len(points)
    keep = np.ones(n, bool)
    for i in range(n):
        if not np.all(np.isfinite(points[i])):
            keep[i] = False
            continue
        dominated = np.all(points <= points[i], axis=1) & np.any(points < points[i], axis=1)
        keep[i] = not dominated.any()
    return keep


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    """tuning.csv, whole or not at all."""
    from orthosim.sims.output.traces import atomic_write

    def write(f) -> None:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.10g}" if isinstance(v, float) else v) for k, v in r.items()})

    atomic_write(path, write)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v) if not isinstance(v, float) or math.isfinite(v) else ("nan" if v != v else
                                                                              ("inf" if v > 0 else "-inf"))
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(i) for i in v) + "]"
    if isinstance(v, dict):  # an inline table: an entry of an array of tables, e.g. [[faults]]
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {v!r} as TOML")


def _toml_key(key: str) -> str:
    """A bare key, or a quoted one when it has other characters than letters, digits, _ and -."""
    return key if key.replace("_", "").replace("-", "").isalnum() else json.dumps(key)


def dump_toml(data: dict[str, Any], header: str = "") -> str:
    """A TOML document of nested tables of numbers, strings, booleans, lists and inline tables."""
    lines = [header.rstrip()] if header else []

    def table(d: dict, prefix: tuple[str, ...]) -> None:
        scalars = {k: v for k, v in d.items() if not isinstance(v, dict)}
        subs = {k: v for k, v in d.items() if isinstance(v, dict)}
        if prefix and (scalars or not subs):
            lines.append("")
            lines.append("[" + ".".join(_toml_key(p) for p in prefix) + "]")
        for k, v in scalars.items():
            lines.append(f"{k} = {_toml_value(v)}")
        for k, v in subs.items():
            table(v, prefix + (k,))

    table(data, ())
    return "\n".join(lines) + "\n"


def scenario_file(name: str, overrides: list[str], title: str) -> str:
    """The scenario file `name` (built-in or path) with `overrides` applied, as TOML text."""
    from orthosim.sims.input.scenario import apply_overrides, resolve

    path = resolve(name)
    data = apply_overrides(read_toml(path), overrides)
    data["name"] = f"{data.get('name', path.stem)}-tuned"
    model = data.get("model")
    if isinstance(model, str) and (model.endswith(".xml") and not Path(model).is_absolute()):
        data["model"] = str((path.parent / model).resolve())
    return dump_toml(data, header=f"# {title}\n# from {path}\n")


def write_tradeoff(path: Path, rows: list[dict[str, Any]], best_index: int, default_index: int) -> None:
    """Rerun recording of the trade-off: two 2D views (reduction vs resistance, reduction vs air),
    candidates coloured by objective, the Pareto front (over all three) in red, best and default marked,
    and a note on how to read them.
    Written to ``<path>.partial`` and renamed when complete (removed on any exception)."""
    import rerun as rr
    import rerun.blueprint as rrb

    from orthosim.sims.output.recording import recording_file

    pts = np.array([[r[f"mean.{k}"] for k in TRADE] for r in rows], dtype=float)
    obj = np.array([r["objective"] for r in rows], dtype=float)
    front = pareto_mask(np.column_stack([-pts[:, 0], pts[:, 1], pts[:, 2]]))
    ok = np.all(np.isfinite(pts), axis=1)
    o = obj[ok]
    span = (np.nanmax(o) - np.nanmin(o)) if o.size else 1.0
    rank = np.clip((obj - (np.nanmin(o) if o.size else 0)) / (span or 1.0), 0, 1)
    colors = np.column_stack([80 + 100 * rank, 120 + 100 * (1 - rank), 255 - 100 * rank]).astype(np.uint8)
    views = {"reduction_vs_resistance": (1, "resistance N RMS"), "reduction_vs_air": (2, "air SLPM")}
    blueprint = rrb.Blueprint(rrb.Vertical(rrb.Horizontal(*[
        rrb.Spatial2DView(origin=f"/{v}", name=f"tremor reduction dB (up) vs {label}")
        for v, (_, label) in views.items()]), rrb.TextDocumentView(origin="/legend", name="How to read"),
        row_shares=[5, 1]), rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="hidden"))
    with recording_file(path, blueprint, application_id="orthosim_tune") as rec:
        for view, (col, label) in views.items():
            # screen y grows downwards: plot −dB so that more reduction is higher
            xy = np.column_stack([pts[:, col], -pts[:, 0]])
            scale = np.array([1.0 if col == 1 else 0.1, 1.0 / 20.0])  # comparable axes: ~1 N, ~10 SLPM, ~20 dB
            xy_s = (xy * scale)[ok]
            rec.log(f"{view}/candidates", rr.Points2D(xy_s, colors=colors[ok], radii=0.004, show_labels=False,
                                                      labels=[f"#{r['candidate']} J={r['objective']:.2f}"
                                                              for r, k in zip(rows, ok) if k]))
            # the front over three objectives: points (a line through its projection would zigzag)
            rec.log(f"{view}/pareto", rr.Points2D((xy * scale)[front & ok], colors=[255, 40, 40], radii=0.008))
            for idx, name, color in ((best_index, "best", [255, 215, 0]), (default_index, "default", [255, 255, 255])):
                if ok[idx]:
                    rec.log(f"{view}/{name}", rr.Points2D((xy * scale)[idx:idx + 1], colors=[color], radii=0.012,
                                                          labels=[f"{name}: {pts[idx, 0]:.1f} dB, {pts[idx, 1]:.2f} N, "
                                                                  f"{pts[idx, 2]:.2f} SLPM"]))
        rec.log("legend", rr.TextDocument(
            "Each point is a candidate (its number and objective J on hover), coloured by J from light blue "
            "(lowest) to mauve (highest); up: more tremor reduction (dB ×1/20), across: resistance (N) or air (SLPM ×0.1). "
            "Red: the Pareto front over (reduction, resistance, air); gold: the best objective; white: "
            "the default profile."), static=True)


# ----------------------------------------------------------------------------------------------------
# The command


def default_point(scenario: str, keys: list[str], run_overrides) -> np.ndarray:
    """The scenario's own values of the searched keys."""
    from orthosim.sims.input.scenario import load_scenario

    from orthosim.control.torque_observer import TorqueOptions

    s = load_scenario(scenario, run_overrides)
    out = []
    for k in keys:
        section, name = k.split(".")[1:3]
        obj = getattr(s, section)
        v = getattr(TorqueOptions() if obj is None and section == "torque" else obj, name)
        out.append(float("nan") if v is None else float(v))
    return np.array(out)


def validate_bounds(scenarios: list[str], tuning: Tuning) -> None:
    """Every scenario loads with the run overrides and each bound's low and high (ScenarioError names the key)."""
    from orthosim.sims.input.scenario import load_scenario

    keys = list(tuning.bounds)
    for name in scenarios:
        for corner in (0, 1):
            load_scenario(name, member_overrides(keys, [tuning.bounds[k][corner] for k in keys], None,
                                                 tuning.run_overrides))


def tune(scenarios: list[str], tuning: Tuning, *, budget: int, out: Path, seed: int = 0, executor=None,
         chunks: int = 1, nthread: int = 0, log=print, bar=None) -> dict[str, Any]:
    """Run the search and the held-out evaluation; write the outputs; return the summary."""
    from scipy.optimize import NonlinearConstraint, differential_evolution
    from scipy.stats import qmc

    from orthosim.sims.engine.batch import check_batchable
    from orthosim.sims.input.scenario import load_scenario
    from orthosim.sims.output.traces import atomic_write_text

    validate_bounds(scenarios, tuning)
    check_batchable([load_scenario(n, tuning.run_overrides) for n in scenarios])
    keys = list(tuning.bounds)
    lo = np.array([tuning.bounds[k][0] for k in keys])
    hi = np.array([tuning.bounds[k][1] for k in keys])
    x_default = default_point(scenarios[0], keys, tuning.run_overrides)
    if budget < tuning.population:
        raise TuningError("--budget", budget, f"at least optimizer.population = {tuning.population} candidates "
                          "(one generation)")
    pop = tuning.population
    generations = max(0, budget // pop - 1)
    init = qmc.LatinHypercube(d=len(keys), seed=seed).random(pop) * (hi - lo) + lo
    if np.all(np.isfinite(x_default)) and np.all((x_default >= lo) & (x_default <= hi)):
        init[0] = x_default
        default_in = True
    else:
        default_in = False
        log(f"note: the default profile {dict(zip(keys, x_default))} lies outside the bounds; it is evaluated "
            "on the held-out seeds only")
    ev = Evaluator(scenarios, tuning, executor, chunks, progress=bar, nthread=nthread)
    t0 = time.perf_counter()
    constraints = ()
    if default_in and tuning.protect_checks:  # the [checks] the default passes bind every candidate
        if ev.protect_checks(x_default):
            constraints = (NonlinearConstraint(ev.constraints, 0.0, np.inf),)
    differential_evolution(ev, list(zip(lo, hi)), init=init, maxiter=generations, popsize=1, tol=0, atol=0,
                           mutation=tuning.mutation, recombination=tuning.recombination, seed=seed,
                           polish=False, vectorized=True, updating="deferred", constraints=constraints)
    search_s = time.perf_counter() - t0
    best, validation = ev.best, None
    t_val = time.perf_counter()
    if tuning.validate_seeds and np.all(np.isfinite(x_default)):
        default_row = ev.rows[0] if default_in else None
        validation = ev.validate(x_default, default_row)
        if validation["chosen"] is None:  # the default lies outside the bounds and nothing beat it
            validation["chosen"] = best
            log("note: no candidate is at least as good as the default on the validation seeds; the default "
                "lies outside the bounds, so best.toml holds the search's best")
        elif validation["chosen"] is default_row:
            log(f"note: no candidate is at least as good as the default on the validation seeds "
                f"{tuning.validate_seeds}; best.toml holds the default")
        best = validation["chosen"]
    validate_s = time.perf_counter() - t_val
    x_best = np.array([best[k] for k in keys])

    # held-out: tuned vs default on seeds not tuned on, all in one call
    t1 = time.perf_counter()
    held = tuning.held_out_seeds
    held_rows = {}
    if held:
        per = ev.runs(np.stack([x_best, x_default]) if default_in or np.all(np.isfinite(x_default))
                      else x_best[None], held)
        for label, p in zip(("tuned", "default"), per):
            entry = {"objective": tuning.score(p)}
            for j, name in enumerate(scenarios):
                chunk = p[j * len(held):(j + 1) * len(held)]
                entry[Path(name).stem] = {k: _mean([m.get(k) for m in chunk]) for k in REPORTED}
            held_rows[label] = entry
    held_s = time.perf_counter() - t1

    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "tuning.csv", ev.rows)
    tuned_overrides = tuning.run_overrides + [f"{k}={_fmt(v)}" for k, v in zip(keys, x_best)]
    for i, name in enumerate(scenarios):
        text = scenario_file(name, tuned_overrides,
                             f"orthosim tune: best of {len(ev.rows)} candidates on {', '.join(scenarios)} "
                             f"(objective {best['objective']:.4g}, candidate #{best['candidate']})")
        atomic_write_text(out / f"best-{Path(name).stem}.toml", text)
        if i == 0:
            atomic_write_text(out / "best.toml", text)
    default_index = 0 if default_in else best["candidate"]
    write_tradeoff(out / "tradeoff.rrd", ev.rows, best["candidate"], default_index)
    summary = {
        "scenarios": scenarios, "budget": budget, "candidates": len(ev.rows), "generations": ev.generation,
        "population": pop, "seed": seed, "tuning_file": tuning.source, "weights": tuning.weights,
        "bounds": {k: list(v) for k, v in tuning.bounds.items()}, "tune_seeds": tuning.tune_seeds,
        "held_out_seeds": held, "best": best, "default": dict(zip(keys, map(float, x_default))),
        "validation": validation,
        "default_candidate": ev.rows[0] if default_in else None, "held_out": held_rows,
        "search_wall_s": search_s, "validation_wall_s": validate_s, "held_out_wall_s": held_s,
    }
    atomic_write_text(out / "tuning.json", json.dumps(summary, indent=2, default=float))
    return summary


def report(summary: dict[str, Any]) -> str:
    """The tuned-vs-default table on the held-out seeds, markdown."""
    lines = []
    best = summary["best"]
    lines.append(f"best candidate #{best['candidate']} (objective {best['objective']:.3f} on the tuning seeds):")
    for k in summary["bounds"]:
        lines.append(f"  {k} = {best[k]:.4g}   (default {summary['default'][k]:.4g})")
    val = summary.get("validation")
    if val:
        lines.append(f"validation seeds {val['seeds']}: default objective {val['default_objective']:.3f}")
        for c in val["candidates"]:
            verdict = ("worse than the default in " + ", ".join(c["worse_than_default"])
                       if c["worse_than_default"] else "at least as good as the default in every check")
            lines.append(f"  candidate #{c['candidate']}: objective {c['objective']:.3f}, {verdict}")
    held = summary["held_out"]
    if not held:
        return "\n".join(lines)
    lines.append("")
    lines.append(f"held-out seeds {summary['held_out_seeds']} (means):")
    lines.append("| scenario | metric | default | tuned |")
    lines.append("|---|---|---|---|")
    d, t = held["default"], held.get("tuned")
    lines.append(f"| all | objective | {d['objective']:.3f} | {t['objective']:.3f} |")
    for name in summary["scenarios"]:
        stem = Path(name).stem
        for k in ("tremor_reduction_fundamental_db", "tremor_reduction_harmonic2_db", "resistance_n_rms",
                  "air_mean_slpm", "voluntary_error_deg"):
            lines.append(f"| {stem} | {k} | {d[stem][k]:.3f} | {t[stem][k]:.3f} |")
        lines.append(f"| {stem} | runs passing its [checks] | {d[stem]['passed']:.0%} | {t[stem]['passed']:.0%} |")
    return "\n".join(lines)


class TuneBar:
    """Progress on stderr: candidates evaluated of the budget and the best objective so far (a redrawn
    line on a terminal, one line per generation otherwise)."""

    def __init__(self, budget: int, stream=None):
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.budget, self.start = budget, time.perf_counter()

    def __call__(self, ev: Evaluator) -> None:
        n = len(ev.rows)
        frac = min(1.0, n / self.budget)
        filled = int(round(frac * 30))
        best = ev.best
        text = (f"tune [{'#' * filled}{'.' * (30 - filled)}] {n}/{self.budget} candidates, "
                f"best J = {best['objective']:.3f} (#{best['candidate']}), {time.perf_counter() - self.start:.0f} s")
        self.stream.write(("\r" + text) if self.tty else text + "\n")
        if self.tty and n >= self.budget:
            self.stream.write("\n")
        self.stream.flush()


@dataclass
class Workers:
    """Where `orthosim tune` evaluates: the executor, chunks per generation, threads per chunk's batch,
    and `close(ok)` (ok False: stop the workers now, e.g. on Ctrl-C)."""

    executor: concurrent.futures.Executor
    chunks: int
    nthread: int
    close: Any


def make_executor(kind: str, scheduler: str | None = None, workers: int | None = None) -> Workers:
    """`--executor`: local (`workers` spawned processes, default one per CPU, one chunk each, each chunk's
    batch on one thread), inline (this process, one batch per generation on every CPU) or dask (a
    `distributed.Client`'s concurrent.futures executor, one chunk per worker thread, one thread each)."""
    if workers is not None and (kind != "local" or workers < 1):
        raise TuningError("--workers", workers, "an integer >= 1, with --executor local")
    if kind == "inline":
        return Workers(InlineExecutor(), 1, 0, lambda ok: None)
    if kind == "local":
        from orthosim.sims.workflows.parallel import process_pool, terminate

        n = workers or os.cpu_count() or 1
        pool = process_pool(n)
        return Workers(pool, n, 1, lambda ok: pool.shutdown(wait=True) if ok else terminate(pool))
    try:
        from distributed import Client
    except ImportError:
        raise TuningError("--executor", message="--executor dask needs Dask distributed: "
                          "pip install 'orthosim[dask]'") from None
    if not scheduler:
        raise TuningError("--scheduler", message="--executor dask: expected --scheduler ADDRESS "
                          "(e.g. tcp://host:8786)")
    client = Client(scheduler)
    nthreads = sum(client.nthreads().values()) or 1
    return Workers(client.get_executor(pure=False), nthreads, 1, lambda ok: client.close())


def cmd_tune(args: argparse.Namespace) -> int:
    from orthosim.sims.engine.loop import RunError

    def error(msg: str, code: int) -> int:
        print(f"orthosim tune: error: {msg}", file=sys.stderr)
        return code

    workers, ok = None, False
    try:
        if args.budget < 4:
            raise TuningError("--budget", args.budget, "at least 4 candidates")
        tuning = load_tuning(args.tuning)
        workers = make_executor(args.executor, args.scheduler, args.workers)
        out = args.out or Path("runs") / "tune"
        summary = tune(list(args.scenarios), tuning, budget=args.budget, out=out, seed=args.seed,
                       executor=workers.executor, chunks=workers.chunks, nthread=workers.nthread,
                       bar=TuneBar(args.budget))
        ok = True
    except ScenarioError as exc:  # a TuningError too
        return error(str(exc), 2)
    except (RunError, RuntimeError, OSError) as exc:
        return error(str(exc), 1)
    except KeyboardInterrupt:
        return error("interrupted; the workers were stopped (outputs are written only at the end)", 130)
    finally:
        if workers is not None:
            workers.close(ok)
    print(report(summary))
    print(f"\nsearch {summary['search_wall_s']:.0f} s, validation {summary['validation_wall_s']:.0f} s, "
          f"held-out {summary['held_out_wall_s']:.0f} s; wrote "
          f"{out}/tuning.csv, best.toml, tradeoff.rrd, tuning.json")
    return 0


__all__ = ["Evaluator", "InlineExecutor", "Tuning", "TuningError", "cmd_tune",
           "evaluate_members", "load_tuning", "objective", "pareto_mask", "report", "tune"]
