"""`orthosim check`: run a suite of scenarios headless and hold their metrics to thresholds (for CI).

    orthosim check [SUITE] [--junit PATH] [--out DIR] [--jobs N] [--rrd] [--list]

SUITE is a built-in suite name (`default`, `quick`: files in `sims/suites/`) or the path of a suite TOML
file; without it the `default` suite runs. Each case runs a scenario (built-in name or a path relative
to the suite file) with optional `set` overrides and `duration_s`, then compares metrics.json values to
the case's thresholds. Prints a table (case, metric, op, threshold, measured, result) to stdout, one
progress line per finished case to stderr, writes `DIR/check.json` (a summary; default DIR
`runs/check/<suite>`) with each case's traces.csv and metrics.json under `DIR/<case>/`, and with
`--junit PATH` a JUnit XML file (one test case per case × threshold, named `<case>::<metric>`). Every
file is written whole or not at all (temporary name, then rename); Ctrl-C writes no summary and no JUnit.

Exit status: 0 every threshold held; 1 a threshold failed, a run went unstable or could not be carried
out; 2 bad input (the suite file, a case's scenario or `set`, a metric name, an operator: the message
names the field; no traceback); 130 interrupted.

The suite format, the metric names and the JUnit layout are described in docs/check.md.

The parser is built in sims/cli.py; `cmd_check(args)` runs the command and returns the exit status.
"""

from __future__ import annotations

import json
import math
import re
import sys
import time
import traceback
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, IO

from orthosim.sims.input import thresholds as thresholds_mod
from orthosim.sims.workflows.parallel import run_ordered
from orthosim.sims.input.thresholds import Threshold, fmt_value
from orthosim.sims.input.toml_table import ScenarioError, Table, builtin_stems, read_toml, require, resolve_file

if TYPE_CHECKING:  # the parser is built in sims/cli.py
    import argparse

SUITE_DIR = Path(__file__).resolve().parents[1] / "suites"
DEFAULT_SUITE = "default"
_CASE_NAME_RE = re.compile(r"^[A-Za-z0-9_+-]+$")
#: metrics.json entries that are not metrics (the scenario echoed back, the scenario's own verdicts).
_NOT_METRICS = ("scenario_config", "checks", "passed", "stable")
#: What `run_scenario` adds to metrics.json under `run` (known before the run, for validation).
_RUN_KEYS = ("wall_time_s", "simulated_s", "real_time_factor", "control_rate_hz", "physics_timestep_s",
             "physics_steps_per_tick", "seed")

_TOP_KEYS = ("name", "description", "scenario_checks", "case")
_CASE_KEYS = ("name", "description", "scenario", "set", "duration_s", "thresholds", "scenario_checks")


class SuiteError(ScenarioError):
    """A suite file, or a case in it, is invalid. The message names the key (e.g. `case[2].thresholds`)."""


# ----------------------------------------------------------------------------------------------------
# Suites


@dataclass(frozen=True)
class Case:
    """One scenario run of a suite and its thresholds (suite thresholds, then the scenario's checks)."""

    name: str
    scenario: str  # a built-in name or an absolute path
    overrides: tuple[str, ...] = ()
    duration_s: float | None = None
    thresholds: tuple[Threshold, ...] = ()
    description: str = ""
    metric_names: tuple[str, ...] | None = None  # known before running (None: validated after the run)

    def test_names(self) -> list[str]:
        """`<case>::<metric>`; a metric with several thresholds gets `<case>::<metric>[<op> <value>]`."""
        return [f"{self.name}::{n}" for n in thresholds_mod.names(self.thresholds)]


@dataclass(frozen=True)
class Suite:
    name: str
    description: str
    path: Path
    cases: tuple[Case, ...]


def builtin_suites() -> list[str]:
    """Names of the built-in suites (files in sims/suites/)."""
    return builtin_stems(SUITE_DIR)


def resolve_suite(name_or_path: str | Path | None) -> Path:
    text = DEFAULT_SUITE if name_or_path is None else str(name_or_path)
    return resolve_file(text, SUITE_DIR, "suite", SuiteError, "SUITE")


def load_suite(name_or_path: str | Path | None = None) -> Suite:
    """Read and validate a suite: its keys, every case's scenario (loaded with its `set` and duration,
    so a bad scenario stops the suite before anything runs), thresholds and metric names.
    Raises `SuiteError` (a `ScenarioError`, a `ValueError`) naming the key."""
    path = resolve_suite(name_or_path)
    try:
        return _suite(path, Table(read_toml(path, "SUITE"), ""))
    except ScenarioError as exc:
        raise exc.sourced(str(path), SuiteError) from None


def _suite(path: Path, top: Table) -> Suite:
    top.reject_unknown(_TOP_KEYS)
    name = top.get("name", "str", path.stem)
    require("name", name, bool(name.strip()), "a non-empty string")
    description = top.get("description", "str", "")
    default_checks = top.get("scenario_checks", "bool", True)
    if not top.has("case"):
        raise ScenarioError("case", message="no cases: expected at least one [[case]] table with a scenario")
    cases, seen = [], {}
    for i, t in enumerate(top.tables("case", "an array of [[case]] tables (at least one)")):
        case = _case(path, t, default_checks)
        if case.name in seen:
            raise ScenarioError(t.key("name"), case.name,
                                f"a name not used by another case (case[{seen[case.name]}] has it)")
        seen[case.name] = i
        cases.append(case)
    return Suite(name, description, path, tuple(cases))


def _case(path: Path, t: Table, default_checks: bool) -> Case:
    from orthosim.sims.input.scenario import builtin_names, load_scenario

    t.reject_unknown(_CASE_KEYS)
    if not t.has("scenario"):
        raise ScenarioError(t.key("scenario"), message=f"{t.key('scenario')} is missing: expected a built-in "
                            "scenario name or a path (relative to the suite file)")
    ref = t.get("scenario", "str")
    require(t.key("scenario"), ref, bool(ref.strip()), "a built-in scenario name or a path to a .toml file")
    if ref in builtin_names() and "/" not in ref and not ref.endswith(".toml"):
        scenario_ref = ref
    else:
        p = Path(ref).expanduser()
        p = p if p.is_absolute() else path.parent / p
        require(t.key("scenario"), ref, p.is_file(), "a built-in scenario (" + ", ".join(builtin_names())
                + ") or the path of an existing .toml file (relative to the suite file)")
        scenario_ref = str(p.resolve())
    name = t.get("name", "str", re.sub(r"[^A-Za-z0-9_+-]", "_", Path(ref).stem if ref.endswith(".toml") else ref))
    require(t.key("name"), name, bool(_CASE_NAME_RE.match(name)), "a name of letters, digits, '_', '+' and '-' "
            "(it names the test cases and the case's output folder)")
    description = t.get("description", "str", "")
    overrides = t.get("set", "strs", ())
    duration = t.get("duration_s", "float", None)
    if duration is not None:
        require(t.key("duration_s"), duration, 0 < duration <= 3600, "a duration in (0, 3600] s")
    checks = t.get("scenario_checks", "bool", default_checks)
    raw_thresholds = t.sub("thresholds")

    where = f"{path}: {t.path} ('{name}')"
    try:
        scenario = load_scenario(scenario_ref, overrides)
        if duration is not None:
            scenario = scenario.with_duration(duration)
            require(t.key("duration_s"), duration, scenario.transient_s < scenario.duration_s,
                    f"a duration longer than the scenario's metrics.transient_s ({scenario.transient_s:g} s)")
    except ScenarioError as exc:
        raise SuiteError(exc.key, exc.given, exc.expected, source=where, message=str(exc)) from None

    thresholds: list[Threshold] = []
    for metric, value in raw_thresholds.data.items():
        thresholds += thresholds_mod.parse(raw_thresholds.key(metric), metric, value)
    if checks:
        for th in scenario.checks:
            if not any((u.metric, u.op, u.value) == (th.metric, th.op, th.value) for u in thresholds):
                thresholds.append(th)
    require(raw_thresholds.path, raw_thresholds.data, bool(thresholds),
            "at least one threshold (the scenario has no [checks], or scenario_checks = false)")
    names = metric_names(scenario)
    if names is not None:
        for th in thresholds:
            if th.metric not in names:
                raise unknown_metric(raw_thresholds.key(th.metric), th.metric, names)
    return Case(name, scenario_ref, tuple(overrides), duration, tuple(thresholds), description,
                None if names is None else tuple(names))


def unknown_metric(key: str, metric: str, names: Iterable[str], source: str | None = None) -> SuiteError:
    import difflib

    names = list(names)
    close = difflib.get_close_matches(metric, names, n=1, cutoff=0.6)
    hint = f"; did you mean '{close[0]}'?" if close else ""
    return SuiteError(key, metric, source=source,
                      message=f"{key}: unknown metric '{metric}'{hint} (metrics of this "
                              f"scenario: {', '.join(compact_names(names))})")


# ----------------------------------------------------------------------------------------------------
# Metric names: the numeric leaves of metrics.json, nested keys (and list indices) dotted


def flatten_metrics(metrics: dict[str, Any]) -> dict[str, Any]:
    """{'run.real_time_factor': 4.4, 'bode.3.amplitude_db': -0.02, 'force_rms_error_pct': 0.33, ...}:
    every number or null of metrics.json except the scenario echo (`scenario_config`) and the
    verdicts (`checks`, `passed`, `stable`); booleans and strings are left out."""
    out: dict[str, Any] = {}

    def walk(value: Any, key: str) -> None:
        if isinstance(value, dict):
            for k, v in value.items():
                walk(v, f"{key}.{k}" if key else str(k))
        elif isinstance(value, (list, tuple)):
            for i, v in enumerate(value):
                walk(v, f"{key}.{i}")
        elif isinstance(value, bool) or isinstance(value, str):
            return
        elif value is None:
            out[key] = None
        else:
            try:
                out[key] = float(value)
            except (TypeError, ValueError):
                return

    for k, v in metrics.items():
        if k not in _NOT_METRICS:
            walk(v, k)
    return out


def compact_names(names: Iterable[str]) -> list[str]:
    """Metric names for messages: list indices folded, `bode.N.amplitude_db (N = 0…13)`."""
    groups: dict[str, list[int]] = {}
    order: list[str] = []
    for n in names:
        parts = n.split(".")
        idx = [int(p) for p in parts if p.isdigit()]
        pattern = ".".join("N" if p.isdigit() else p for p in parts)
        if pattern not in groups:
            groups[pattern] = []
            order.append(pattern)
        groups[pattern] += idx[:1]
    out = []
    for pattern in sorted(order):
        idx = groups[pattern]
        out.append(f"{pattern} (N = {min(idx)}…{max(idx)})" if "N" in pattern.split(".") and idx else pattern)
    return out


def metric_names(scenario) -> list[str] | None:
    """The metric names metrics.json will have for `scenario`, computed by `metrics.compute` on
    synthetic (all-zero) traces of the scenario's length, plus the `run.*` entries; None for tremor
    scenarios (a model with a wearer: `run_scenario` adds the tremor metrics) or when the synthetic
    traces do not suffice: the names are then checked against the real metrics.json after the run."""
    import warnings

    import numpy as np

    if getattr(scenario, "has_wearer", False):
        return None  # run_scenario adds the tremor metrics (against a baseline run): known after the run
    try:
        from orthosim.sims.output import metrics as metrics_mod
        from orthosim.sims.output.traces import EXTRA_COLUMNS, TRACE_COLUMNS, Traces

        dt = scenario.control_dt_s
        n = int(round((scenario.settle_s + scenario.duration_s) / dt))
        t = -scenario.settle_s + dt * np.arange(n)
        cols = {c: np.zeros(n) for c in TRACE_COLUMNS + EXTRA_COLUMNS}
        cols["time_s"] = t
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            m = metrics_mod.compute(Traces(cols), scenario, stable=True)
    except Exception:  # noqa: BLE001 — a scenario kind the synthetic traces do not cover
        return None
    m["run"] = {k: 0.0 for k in _RUN_KEYS}
    return sorted(flatten_metrics(m))


# ----------------------------------------------------------------------------------------------------
# Running


@dataclass
class CaseResult:
    case: Case
    metrics: dict[str, Any] = field(default_factory=dict)  # flattened
    stable: bool | None = None
    wall_time_s: float = 0.0
    real_time_factor: float | None = None
    error: str | None = None  # the run could not be carried out
    error_kind: str | None = None  # "input" (bad scenario at run time) | "run" | "crash"
    error_detail: str = ""  # traceback of a crash
    out_dir: str | None = None

    @property
    def rows(self) -> list[dict[str, Any]]:
        """One row per test: `stable` first, then each threshold."""
        out = []
        stable_ok = self.error is None and bool(self.stable)
        out.append({"name": f"{self.case.name}::stable", "metric": "stable", "op": "==", "threshold": "true",
                    "measured": None if self.error else self.stable, "passed": stable_ok,
                    "source": "run", "error": self.error,
                    "message": (f"run error: {self.error}" if self.error else
                                "stable" if self.stable else
                                "measured false (MuJoCo reported divergence or the state became "
                                "non-finite) (threshold == true)")})
        for name, t in zip(self.case.test_names(), self.case.thresholds):
            value = self.metrics.get(t.metric)
            out.append({"name": name, "metric": t.metric, "op": t.op, "threshold": t.text, "measured": value,
                        "passed": self.error is None and t.holds(value), "source": t.source,
                        "error": self.error,
                        "message": f"run error: {self.error}" if self.error else t.message(value)})
        return out

    @property
    def passed(self) -> bool:
        return all(r["passed"] for r in self.rows)


@dataclass
class SuiteResult:
    suite: Suite
    cases: list[CaseResult]
    wall_time_s: float
    jobs: int
    started: str

    @property
    def rows(self) -> list[dict[str, Any]]:
        return [r for c in self.cases for r in c.rows]

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.cases)

    def counts(self) -> dict[str, int]:
        rows = self.rows
        errors = sum(1 for r in rows if r["error"])
        failures = sum(1 for r in rows if not r["passed"] and not r["error"])
        return {"tests": len(rows), "passed": sum(1 for r in rows if r["passed"]), "failures": failures,
                "errors": errors}


def _case_spec(case: Case, out_dir: Path | None, rrd: bool) -> dict[str, Any]:
    return {"scenario": case.scenario, "overrides": list(case.overrides), "duration_s": case.duration_s,
            "out_dir": None if out_dir is None else str(out_dir / case.name), "rrd": rrd}


def run_case(spec: dict[str, Any]) -> dict[str, Any]:
    """Run one case (in this process or a worker): the flattened metrics, or the error."""
    from orthosim.sims.engine.api import run_scenario
    from orthosim.sims.engine.loop import RunError

    t0 = time.perf_counter()
    out: dict[str, Any] = {"out_dir": spec["out_dir"]}
    try:
        result = run_scenario(spec["scenario"], overrides=spec["overrides"], duration_s=spec["duration_s"],
                              out_dir=spec["out_dir"], rrd=spec["rrd"])
    except ScenarioError as exc:
        return {**out, "error": _one_line(exc), "error_kind": "input", "wall_time_s": time.perf_counter() - t0}
    except RunError as exc:
        return {**out, "error": _one_line(exc), "error_kind": "run", "wall_time_s": time.perf_counter() - t0}
    except Exception as exc:  # noqa: BLE001 — reported as a test error (with the traceback in the JUnit)
        return {**out, "error": f"{type(exc).__name__}: {_one_line(exc)}", "error_kind": "crash",
                "error_detail": traceback.format_exc(), "wall_time_s": time.perf_counter() - t0}
    m = result.metrics
    run = m.get("run") or {}
    return {**out, "metrics": flatten_metrics(m), "stable": bool(m.get("stable", False)),
            "wall_time_s": time.perf_counter() - t0,
            "real_time_factor": run.get("real_time_factor"), "error": None}


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def run_suite(suite: Suite, *, jobs: int = 1, out_dir: str | Path | None = None, rrd: bool = False,
              progress: IO[str] | None = None) -> SuiteResult:
    """Run every case (in `jobs` worker processes when > 1; results in suite order). `out_dir`: each
    case's traces.csv / metrics.json (and recording.rrd with `rrd`) under out_dir/<case>/. `progress`: a
    stream for one line per finished case. Raises `SuiteError` when a case's metric is unknown (checked
    against the real metrics.json when it could not be checked before) or a scenario turns out invalid at
    run time; KeyboardInterrupt propagates after the workers are stopped."""
    import datetime

    out = None if out_dir is None else Path(out_dir)
    specs = [_case_spec(c, out, rrd) for c in suite.cases]
    started = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    t0 = time.perf_counter()
    raw: list[dict[str, Any] | None] = [None] * len(specs)
    n = len(specs)

    def report(i: int) -> None:
        if progress is None:
            return
        r = raw[i]
        case = suite.cases[i]
        status = f"ERROR ({r['error']})" if r.get("error") else ""
        if not status:
            res = _result(case, r)
            bad = [row["name"].split("::", 1)[1] for row in res.rows if not row["passed"]]
            status = "PASS" if not bad else "FAIL: " + ", ".join(bad)
        print(f"[{sum(x is not None for x in raw)}/{n}] {case.name}: {status} ({r['wall_time_s']:.1f} s)",
              file=progress, flush=True)

    jobs = max(1, min(int(jobs), n))

    def crash(i: int, exc: BaseException) -> dict[str, Any]:
        return {"out_dir": specs[i]["out_dir"], "error": f"{type(exc).__name__}: {exc}",
                "error_kind": "crash", "wall_time_s": 0.0,
                "error_detail": "".join(traceback.format_exception(exc))}

    run_ordered(run_case, specs, raw, jobs, report=report, crash=crash)

    results = [_result(c, r) for c, r in zip(suite.cases, raw)]
    for res in results:
        if res.error_kind == "input":
            raise SuiteError(res.case.name, source=str(suite.path),
                             message=f"case '{res.case.name}': {res.error}")
        if res.error is None and res.case.metric_names is None:
            for t in res.case.thresholds:
                if t.metric not in res.metrics:
                    i = suite.cases.index(res.case)
                    raise unknown_metric(f"case[{i}].thresholds.{t.metric}", t.metric, res.metrics,
                                         str(suite.path))
    return SuiteResult(suite, results, time.perf_counter() - t0, jobs, started)


def _result(case: Case, r: dict[str, Any]) -> CaseResult:
    return CaseResult(case, metrics=r.get("metrics", {}), stable=r.get("stable"),
                      wall_time_s=float(r.get("wall_time_s", 0.0)), real_time_factor=r.get("real_time_factor"),
                      error=r.get("error"), error_kind=r.get("error_kind"),
                      error_detail=r.get("error_detail", ""), out_dir=r.get("out_dir"))


# ----------------------------------------------------------------------------------------------------
# Output: table, JUnit XML, check.json


def format_table(result: SuiteResult) -> str:
    header = ("case", "metric", "op", "threshold", "measured", "result")
    rows = []
    for r in result.rows:
        verdict = "ERROR" if r["error"] else ("PASS" if r["passed"] else "FAIL")
        rows.append((r["name"].split("::", 1)[0], r["name"].split("::", 1)[1], r["op"], r["threshold"],
                     "-" if r["error"] else fmt_value(r["measured"]), verdict))
    widths = [max(len(str(x[i])) for x in [header, *rows]) for i in range(len(header))]
    lines = ["  ".join(str(x).ljust(w) for x, w in zip(row, widths)).rstrip() for row in [header, *rows]]
    lines.insert(1, "  ".join("-" * w for w in widths))
    c = result.counts()
    lines.append("")
    lines.append(f"{result.suite.name}: {c['passed']}/{c['tests']} passed, {c['failures']} failed, "
                 f"{c['errors']} errors; {len(result.cases)} cases in {result.wall_time_s:.1f} s "
                 f"(jobs {result.jobs}) -> {'PASS' if result.passed else 'FAIL'}")
    return "\n".join(lines)


def junit_xml(result: SuiteResult) -> str:
    """One <testsuite> (the suite) in <testsuites>; a <testcase> per case × threshold plus
    `<case>::stable`, classname `<suite>.<case>`. The run's wall time is on `<case>::stable` (evaluating a
    threshold takes no time). A failed threshold has `<failure message="measured 2.31 > 2 (threshold <= 2)">`;
    a run that could not be carried out gives `<error>` on each of its tests; the measured value of a passing
    test is in its <system-out>."""
    import socket
    import xml.etree.ElementTree as ET

    c = result.counts()
    root = ET.Element("testsuites", name="orthosim check", tests=str(c["tests"]), failures=str(c["failures"]),
                      errors=str(c["errors"]), time=f"{result.wall_time_s:.3f}")
    ts = ET.SubElement(root, "testsuite", name=result.suite.name, tests=str(c["tests"]),
                       failures=str(c["failures"]), errors=str(c["errors"]), skipped="0",
                       time=f"{result.wall_time_s:.3f}", timestamp=result.started, hostname=socket.gethostname())
    props = ET.SubElement(ts, "properties")
    for k, v in (("suite_file", str(result.suite.path)), ("jobs", str(result.jobs)),
                 ("orthosim_version", _version())):
        ET.SubElement(props, "property", name=k, value=v)
    for case_result in result.cases:
        case = case_result.case
        for i, r in enumerate(case_result.rows):
            tc = ET.SubElement(ts, "testcase", classname=f"{result.suite.name}.{case.name}", name=r["name"],
                               time=f"{case_result.wall_time_s if i == 0 else 0.0:.3f}")
            context = (f"case {case.name}: scenario {case.scenario}"
                       + (f", set {' '.join(case.overrides)}" if case.overrides else "")
                       + (f", duration {case.duration_s:g} s" if case.duration_s is not None else "")
                       + {"scenario": "; threshold from the scenario's [checks]", "suite": "; threshold from the suite",
                          "run": "; checked for every case"}[r["source"]])
            if r["error"]:
                el = ET.SubElement(tc, "error", message=r["message"], type=case_result.error_kind or "error")
                el.text = context + ("\n" + case_result.error_detail if case_result.error_detail else "")
            elif not r["passed"]:
                el = ET.SubElement(tc, "failure", message=r["message"], type="threshold")
                el.text = context
            else:
                ET.SubElement(tc, "system-out").text = f"{r['message']}\n{context}"
    ET.indent(root)
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def summary_json(result: SuiteResult) -> dict[str, Any]:
    c = result.counts()
    cases = []
    for cr in result.cases:
        case = cr.case
        tests = [{k: r[k] for k in ("name", "metric", "op", "threshold", "measured", "passed", "source",
                                    "message")} for r in cr.rows]
        for t in tests:
            m = t["measured"]
            if isinstance(m, float) and not math.isfinite(m):
                t["measured"] = None
        cases.append({"name": case.name, "scenario": case.scenario, "set": list(case.overrides),
                      "duration_s": case.duration_s, "passed": cr.passed, "stable": cr.stable,
                      "wall_time_s": cr.wall_time_s, "real_time_factor": cr.real_time_factor,
                      "error": cr.error, "out_dir": cr.out_dir, "tests": tests})
    return {"suite": result.suite.name, "suite_file": str(result.suite.path), "passed": result.passed,
            "exit_status": 0 if result.passed else 1, "started": result.started,
            "wall_time_s": result.wall_time_s, "jobs": result.jobs, "orthosim_version": _version(),
            "counts": c, "cases": cases}


def _write_text(path: Path, text: str) -> None:
    from orthosim.sims.output.traces import atomic_write

    atomic_write(path, lambda f: f.write(text))


def _version() -> str:
    from importlib import metadata

    try:
        return metadata.version("orthosim")
    except metadata.PackageNotFoundError:
        return "unknown"


# ----------------------------------------------------------------------------------------------------
# Command line (the parser: sims/cli.py)


def _error(message: str) -> None:
    print(f"orthosim check: error: {message}", file=sys.stderr)


def cmd_check(args: argparse.Namespace) -> int:
    """`orthosim check`: 0 all thresholds held, 1 a threshold failed / unstable / run error, 2 bad input,
    130 interrupted (no check.json, no JUnit)."""
    try:
        return _cmd_check(args)
    except KeyboardInterrupt:
        _error("interrupted; no check.json or JUnit report written")
        return 130


def _cmd_check(args: argparse.Namespace) -> int:
    if getattr(args, "list", False):
        for name in builtin_suites():
            try:
                data = read_toml(SUITE_DIR / f"{name}.toml", "SUITE")
                desc = str(data.get("description", "")).strip().splitlines()[0] if data.get("description") else ""
                ncases = len(data.get("case", []))
            except ScenarioError:
                desc, ncases = "(unreadable)", 0
            mark = " (default)" if name == DEFAULT_SUITE else ""
            print(f"{name:<8} {ncases:>2} cases  {desc}{mark}")
        return 0
    try:
        suite = load_suite(args.suite)
    except ScenarioError as exc:
        _error(str(exc))
        return 2
    out = args.out if args.out is not None else Path("runs") / "check" / re.sub(r"[^A-Za-z0-9_+.-]", "_", suite.name).lstrip(".")
    targets = [("--out", out)] + ([("--junit", args.junit.parent)] if args.junit is not None else [])
    for flag, folder in targets:
        try:
            Path(folder).mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            _error(f"{flag} = {str(folder)!r}: expected a folder that can be created ({exc.strerror})")
            return 2
    if args.junit is not None and args.junit.is_dir():
        _error(f"--junit = {str(args.junit)!r}: expected a file path, not a folder")
        return 2
    print(f"orthosim check: suite {suite.name} ({suite.path}), {len(suite.cases)} cases, jobs {args.jobs}",
          file=sys.stderr, flush=True)
    try:
        result = run_suite(suite, jobs=args.jobs, out_dir=out, rrd=args.rrd, progress=sys.stderr)
    except ScenarioError as exc:
        _error(str(exc))
        return 2
    print(format_table(result))
    for cr in result.cases:
        if cr.error:
            _error(f"case '{cr.case.name}': {cr.error}")
    try:
        summary = summary_json(result)
        _write_text(out / "check.json", json.dumps(summary, indent=2, allow_nan=False) + "\n")
        from orthosim.sims.output.pictures import write_check_summary  # for `orthosim view OUT`

        written = [out / "check.json", write_check_summary(out / "check.rrd", summary)]
        if args.junit is not None:
            _write_text(args.junit, junit_xml(result))
            written.append(args.junit)
    except OSError as exc:
        _error(f"could not write the report: {exc}")
        return 1
    print("wrote " + ", ".join(str(p) for p in written))
    return 0 if result.passed else 1
