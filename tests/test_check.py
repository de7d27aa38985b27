"""`orthosim check`: suites, thresholds, table, JUnit XML, check.json, exit status 0 / 1 / 2 / 130.

The command is driven through `orthosim.sims.cli.main(["check", ...])` in this process or, for Ctrl-C
and tracebacks, `python -m orthosim.sims.cli check` in a subprocess. Simulations are kept short (0.7 s of paper-fig4, ~0.5 s of wall time each)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from orthosim.sims.workflows import check
from orthosim.sims import cli
from orthosim.sims.workflows.check import SuiteError, load_suite
from orthosim.sims.input.scenario import ScenarioError
from orthosim.sims.input.thresholds import Threshold, parse

SHORT = 0.7  # s: paper-fig4 with metrics.transient_s = 0.5 s


def main_for_tests(argv: list[str]) -> int:
    """`orthosim check ARGV...` in this process: its exit status (argparse's 2 for bad usage)."""
    try:
        return cli.main(["check", *argv])
    except SystemExit as exc:
        return int(exc.code or 0)


def write_suite(folder: Path, text: str, name: str = "suite.toml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


def junit_cases(path: Path) -> dict[str, ET.Element]:
    root = ET.parse(path).getroot()
    assert root.tag == "testsuites"
    (suite,) = root.findall("testsuite")
    return {tc.get("name"): tc for tc in suite.findall("testcase")}


def run_check(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "orthosim.sims.cli", "check", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=300)


# ----------------------------------------------------------------------------------------------------
# Thresholds and suites (no simulation)


@pytest.mark.parametrize(("text", "op", "value"), [
    ("<= 2", "<=", 2.0), (">=-3", ">=", -3.0), ("  < 1e-3 ", "<", 1e-3), ("> 0.5", ">", 0.5), ("≤ 4", "<=", 4.0),
])
def test_threshold_strings_parse(text, op, value):
    (t,) = parse("k", "m", text)
    assert (t.op, t.value) == (op, value)


@pytest.mark.parametrize("raw", ["== 2", "=< 2", "2", "<= two", "<= nan", "<= inf", "<=", "", 2, True, [], {"a": 1}])
def test_bad_threshold_names_the_key(raw):
    with pytest.raises(ScenarioError) as info:
        parse("case[0].thresholds.m", "m", raw)
    assert "case[0].thresholds.m" in str(info.value)


def test_threshold_messages():
    t = Threshold("force_rms_error_pct", "<=", 2.0, "2")
    assert t.holds(1.0) and not t.holds(2.31) and not t.holds(None) and not t.holds(float("nan"))
    assert t.message(2.31) == "measured 2.31 > 2 (threshold <= 2)"
    assert t.message(0.33) == "measured 0.33 (threshold <= 2)"
    assert "n/a" in t.message(None)
    assert Threshold("x", ">=", 20.0, "20").message(12.5) == "measured 12.5 < 20 (threshold >= 20)"


@pytest.mark.parametrize("name", ["default", "quick"])
def test_builtin_suites_are_valid_and_checked_before_running(name):
    suite = load_suite(name)
    assert suite.name == name and suite.cases
    from orthosim.sims.input.scenario import load_scenario

    for case in suite.cases:
        assert case.thresholds
        if load_scenario(case.scenario, case.overrides).has_wearer:
            assert case.metric_names is None  # tremor metrics are named only after the run
            continue
        assert case.metric_names is not None  # bench scenarios: names known before the run
        assert all(t.metric in case.metric_names for t in case.thresholds)
        assert len(set(case.test_names())) == len(case.test_names())
    assert load_suite(None).name == "default"


def test_quick_suite_is_short():
    simulated = 0.0
    for case in load_suite("quick").cases:
        from orthosim.sims.input.scenario import load_scenario

        s = load_scenario(case.scenario, case.overrides)
        simulated += s.settle_s + (case.duration_s or s.duration_s)
    # s simulated (tremor cases run their orthosis-off baseline too): < 30 s of wall time even at
    # 0.5x real time; measured 3.6 s wall on 2026-12-14
    assert simulated < 15.0


def test_flatten_and_compact_metric_names():
    flat = check.flatten_metrics({"a": 1, "b": None, "c": {"d": 2.5}, "bode": [{"x": 1}, {"x": 2}],
                                  "s": "text", "stable": True, "checks": {"y": 1}, "scenario_config": {"z": 1}})
    assert flat == {"a": 1.0, "b": None, "c.d": 2.5, "bode.0.x": 1.0, "bode.1.x": 2.0}
    assert check.compact_names(flat) == ["a", "b", "bode.N.x (N = 0…1)", "c.d"]


BAD_SUITES = [
    ("", "case", "no cases"),
    ("[[case]]\nscenario = 'paper-fig4'\n[[case]\n", "malformed TOML", ""),
    ("nmae = 'x'\n[[case]]\nscenario = 'paper-fig4'\n", "'nmae'", "did you mean 'name'"),
    ("[[case]]\nscenario = 'paper-fig4'\nthreshold = {}\n", "case[0].threshold", "did you mean 'case[0].thresholds'"),
    ("[[case]]\nthresholds = { force_rms_error_pct = '<= 2' }\n", "case[0].scenario", "missing"),
    ("[[case]]\nscenario = 'no-such-scenario'\n", "case[0].scenario", "no-such-scenario"),
    ("[[case]]\nscenario = 'paper-fig4'\nthresholds = { force_rms_eror_pct = '<= 2' }\n",
     "unknown metric 'force_rms_eror_pct'", "did you mean 'force_rms_error_pct'"),
    ("[[case]]\nscenario = 'force-sweep'\nthresholds = { 'bode.99.amplitude_db' = '>= -3' }\n",
     "bode.99.amplitude_db", "bode.N.amplitude_db (N = 0…13)"),
    ("[[case]]\nscenario = 'paper-fig4'\nthresholds = { force_rms_error_pct = '== 2' }\n",
     "case[0].thresholds.force_rms_error_pct", "OP NUMBER"),
    ("[[case]]\nscenario = 'paper-fig4'\nthresholds = { force_rms_error_pct = 2 }\n",
     "case[0].thresholds.force_rms_error_pct", '"<= 2"'),
    ("[[case]]\nscenario = 'paper-fig4'\nthresholds = { force_rms_error_pct_max = 2.0 }\n",
     "case[0].thresholds.force_rms_error_pct_max", 'write case[0].thresholds.force_rms_error_pct = "<= 2.0"'),
    ("[[case]]\nscenario = 'paper-fig4'\nset = ['checks.force_phase_lag_deg_min=-3.0']\n",
     "checks.force_phase_lag_deg_min", 'checks.force_phase_lag_deg = ">= -3.0"'),
    ("[[case]]\nscenario = 'paper-fig4'\nset = ['reference.force.amplitude_n=-3']\n",
     "reference.force.amplitude_n", "case[0] ('paper-fig4')"),
    ("[[case]]\nscenario = 'paper-fig4'\nset = 'controller.type=smc'\n", "case[0].set", "list"),
    ("[[case]]\nscenario = 'paper-fig4'\nset = ['controller.type=lqr']\n", "controller.type", "lqr"),
    ("[[case]]\nscenario = 'paper-fig4'\nduration_s = -1\n", "case[0].duration_s", "(0, 3600]"),
    ("[[case]]\nscenario = 'paper-fig4'\nduration_s = 0.3\n", "case[0].duration_s", "transient_s"),
    ("[[case]]\nscenario = 'paper-fig4'\nduration_s = '2'\n", "case[0].duration_s", "a number"),
    ("[[case]]\nscenario = 'paper-fig4'\nname = 'a b'\n", "case[0].name", "letters"),
    ("[[case]]\nscenario = 'paper-fig4'\n[[case]]\nscenario = 'paper-fig4'\n", "case[1].name", "case[0] has it"),
    ("[[case]]\nscenario = 'paper-fig4'\nscenario_checks = false\n", "case[0].thresholds", "at least one"),
    ("scenario_checks = 'yes'\n[[case]]\nscenario = 'paper-fig4'\n", "scenario_checks", "true or false"),
    ("case = 3\n", "case", "[[case]]"),
    ("[[case]]\nscenario = 'paper-fig4'\nthresholds = '<= 2'\n", "case[0].thresholds", "table"),
]


@pytest.mark.parametrize(("text", "named", "also"), BAD_SUITES)
def test_bad_suite_exits_2_naming_the_field(tmp_path, capsys, text, named, also):
    path = write_suite(tmp_path, text)
    with pytest.raises(SuiteError) as info:
        load_suite(path)
    assert named in str(info.value) and also in str(info.value)
    assert main_for_tests([str(path), "--out", str(tmp_path / "out"), "--junit", str(tmp_path / "j.xml")]) == 2
    err = capsys.readouterr().err
    assert named in err and "Traceback" not in err
    assert not (tmp_path / "j.xml").exists() and not (tmp_path / "out" / "check.json").exists()


def test_unknown_suite_and_bad_jobs_exit_2(tmp_path, capsys):
    assert main_for_tests(["no-such-suite"]) == 2
    assert "no-such-suite" in capsys.readouterr().err
    for jobs in ("0", "two", "-1"):
        assert main_for_tests(["quick", "--jobs", jobs]) == 2
        assert "--jobs" in capsys.readouterr().err


def test_list_prints_the_builtin_suites(capsys):
    assert main_for_tests(["--list"]) == 0
    out = capsys.readouterr().out
    assert "default" in out and "quick" in out and "(default)" in out


def test_scenario_relative_to_suite_file_and_scenario_checks(tmp_path):
    sub = tmp_path / "scen"
    sub.mkdir()
    (sub / "mine.toml").write_text("duration_s = 1.0\n[reference.force]\namplitude_n = 8.0\nfrequency_hz = 5.0\n"
                                   "[checks]\nforce_rms_error_pct = \"<= 2\"\n")
    path = write_suite(tmp_path, "[[case]]\nscenario = 'scen/mine.toml'\n"
                                 "[[case]]\nname = 'own'\nscenario = 'scen/mine.toml'\nscenario_checks = false\n"
                                 "thresholds = { force_rms_error_pct = '<= 2' }\n")
    a, b = load_suite(path).cases
    assert a.name == "mine" and a.scenario == str((sub / "mine.toml").resolve())
    assert [(t.metric, t.op, t.value, t.source) for t in a.thresholds] == [("force_rms_error_pct", "<=", 2.0, "scenario")]
    assert [t.source for t in b.thresholds] == ["suite"]


# ----------------------------------------------------------------------------------------------------
# Running (short simulations)

PASS_AND_FAIL = f"""
name = "demo"
[[case]]
name = "fig4"
scenario = "paper-fig4"
duration_s = {SHORT}
thresholds = {{ force_rms_error_pct = "<= 1.0", "run.real_time_factor" = "> 0" }}

[[case]]
name = "fig4-tight"
scenario = "paper-fig4"
duration_s = {SHORT}
scenario_checks = false
# tightened past what the project achieves (measured ~0.3 %)
thresholds = {{ force_rms_error_pct = "<= 0.01", force_phase_lag_deg = [">= -3", "<= 3"] }}
"""


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    """One run of a two-case suite (one case passes, one has a threshold tightened past what the project
    achieves), with two worker processes."""
    folder = tmp_path_factory.mktemp("check")
    path = write_suite(folder, PASS_AND_FAIL)
    r = run_check(str(path), "--jobs", "2", "--out", str(folder / "out"), "--junit", str(folder / "junit.xml"))
    return folder, r


def test_tightened_threshold_exits_1_and_names_the_failing_case(demo_run):
    folder, r = demo_run
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr
    cases = junit_cases(folder / "junit.xml")
    failed = {name: tc.find("failure") for name, tc in cases.items() if tc.find("failure") is not None}
    assert list(failed) == ["fig4-tight::force_rms_error_pct"]
    msg = failed["fig4-tight::force_rms_error_pct"].get("message")
    assert msg.startswith("measured 0.") and msg.endswith("> 0.01 (threshold <= 0.01)")
    # every other test passed, with the measured value in its output
    out = cases["fig4::force_rms_error_pct[<= 1.0]"].find("system-out").text
    assert out.startswith("measured 0.") and "(threshold <= 1.0)" in out
    # the table names it too
    row = next(line for line in r.stdout.splitlines() if line.startswith("fig4-tight") and "force_rms" in line)
    assert row.split()[-1] == "FAIL"


def test_junit_layout(demo_run):
    folder, _ = demo_run
    root = ET.parse(folder / "junit.xml").getroot()
    (suite,) = root.findall("testsuite")
    names = [tc.get("name") for tc in suite.findall("testcase")]
    assert names == [  # suite order whatever finished first; stable first, then suite thresholds, then [checks]
        "fig4::stable", "fig4::force_rms_error_pct[<= 1.0]", "fig4::run.real_time_factor",
        "fig4::force_rms_error_pct[<= 2]", "fig4::stiffness_rms_error_n_per_mm",
        "fig4::force_phase_lag_deg[<= 3]", "fig4::force_phase_lag_deg[>= -3]",
        "fig4-tight::stable", "fig4-tight::force_rms_error_pct",
        "fig4-tight::force_phase_lag_deg[>= -3]", "fig4-tight::force_phase_lag_deg[<= 3]",
    ]
    assert suite.get("name") == "demo" and suite.get("tests") == str(len(names))
    assert suite.get("failures") == "1" and suite.get("errors") == "0"
    assert {tc.get("classname") for tc in suite.findall("testcase")} == {"demo.fig4", "demo.fig4-tight"}
    assert float(suite.find("testcase[@name='fig4::stable']").get("time")) > 0


def test_summary_json_and_case_outputs(demo_run):
    folder, _ = demo_run
    out = folder / "out"
    summary = json.loads((out / "check.json").read_text())
    assert summary["suite"] == "demo" and summary["passed"] is False and summary["exit_status"] == 1
    assert summary["counts"] == {"tests": 11, "passed": 10, "failures": 1, "errors": 0} and summary["jobs"] == 2
    assert [c["name"] for c in summary["cases"]] == ["fig4", "fig4-tight"]
    fig4 = summary["cases"][0]
    assert fig4["passed"] is True and fig4["stable"] is True and fig4["duration_s"] == SHORT
    t = next(t for t in fig4["tests"] if t["name"] == "fig4::force_rms_error_pct[<= 1.0]")
    assert t["op"] == "<=" and t["threshold"] == "1.0" and 0 < t["measured"] < 1.0 and t["passed"] is True
    for case in ("fig4", "fig4-tight"):  # the runs' own outputs, no recording by default
        assert sorted(p.name for p in (out / case).iterdir()) == ["metrics.json", "traces.csv"]
    assert not [p for p in out.rglob("*") if p.name.startswith(".")]  # no temporary files left


def test_quick_suite_passes(tmp_path):
    """The suite CI runs on pull requests (.github/workflows/orthosim-check.yml)."""
    r = run_check("quick", "--jobs", "2", "--out", str(tmp_path / "out"), "--junit", str(tmp_path / "junit.xml"))
    assert r.returncode == 0, r.stdout + r.stderr
    cases = junit_cases(tmp_path / "junit.xml")
    assert cases and not [n for n, tc in cases.items() if tc.find("failure") is not None or tc.find("error") is not None]
    assert "-> PASS" in r.stdout


def test_run_error_is_an_error_testcase_and_exits_1(tmp_path, capsys):
    (tmp_path / "broken.xml").write_text("<mujoco><worldbody><body></mujoco>")
    (tmp_path / "broken.toml").write_text('model = "broken.xml"\nduration_s = 1.0\n'
                                          "[checks]\nforce_rms_error_n = \"<= 1\"\n")
    path = write_suite(tmp_path, "[[case]]\nscenario = 'broken.toml'\n")
    assert main_for_tests([str(path), "--out", str(tmp_path / "out"), "--junit", str(tmp_path / "j.xml")]) == 1
    captured = capsys.readouterr()
    assert "broken" in captured.err and "Traceback" not in captured.err
    cases = junit_cases(tmp_path / "j.xml")
    assert set(cases) == {"broken::stable", "broken::force_rms_error_n"}
    assert all(tc.find("error") is not None for tc in cases.values())
    assert "ERROR" in captured.out


def test_unknown_metric_found_after_the_run_exits_2(tmp_path, capsys, monkeypatch):
    """Scenarios whose metric names are only known after the run (tremor runs) are checked then."""
    monkeypatch.setattr(check, "metric_names", lambda scenario: None)
    path = write_suite(tmp_path, f"[[case]]\nscenario = 'paper-fig4'\nduration_s = {SHORT}\n"
                                 "thresholds = { tremor_reduction_db = '>= 20' }\n")
    assert main_for_tests([str(path), "--out", str(tmp_path / "out"), "--junit", str(tmp_path / "j.xml")]) == 2
    err = capsys.readouterr().err
    assert "unknown metric 'tremor_reduction_db'" in err and "force_rms_error_pct" in err
    assert not (tmp_path / "j.xml").exists() and not (tmp_path / "out" / "check.json").exists()


def test_ctrl_c_writes_no_summary_and_no_junit(tmp_path):
    path = write_suite(tmp_path, "".join(f"[[case]]\nname = 'c{i}'\nscenario = 'paper-fig4'\nduration_s = 60\n"
                                         for i in range(3)))
    for jobs in ("2", "1"):
        out, junit = tmp_path / f"out{jobs}", tmp_path / f"junit{jobs}.xml"
        p = subprocess.Popen([sys.executable, "-m", "orthosim.sims.cli", "check", str(path), "--jobs", jobs,
                              "--out", str(out), "--junit", str(junit)], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True,
                             preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        deadline = time.monotonic() + 60
        while not out.exists() and time.monotonic() < deadline:  # the suite is loaded: runs are starting
            time.sleep(0.05)
        time.sleep(1.5)
        p.send_signal(signal.SIGINT)
        stdout, stderr = p.communicate(timeout=60)
        assert p.returncode == 130, stderr
        assert "interrupted" in stderr and "Traceback" not in stderr
        assert not junit.exists() and not (out / "check.json").exists()
        assert not [q for q in out.rglob("*") if q.is_file()]  # no case finished, nothing half-written


@pytest.mark.skipif(not (os.environ.get("CI") or os.environ.get("ORTHOSIM_CHECK_DEFAULT") == "1"),
                    reason="the full default suite (~40 s): runs in CI, or set ORTHOSIM_CHECK_DEFAULT=1")
def test_default_suite_passes(tmp_path):
    r = run_check("--jobs", "2", "--out", str(tmp_path / "out"), "--junit", str(tmp_path / "junit.xml"))
    assert r.returncode == 0, r.stdout + r.stderr


def test_orthosim_check_through_the_cli(tmp_path):
    path = write_suite(tmp_path, PASS_AND_FAIL.replace("fig4-tight", "tight"))
    r = subprocess.run([sys.executable, "-m", "orthosim.sims.cli", "check", str(path), "--out", str(tmp_path / "o"),
                        "--junit", str(tmp_path / "j.xml")], capture_output=True, text=True, timeout=300)
    assert r.returncode == 1, r.stderr
    assert "tight::force_rms_error_pct" in (tmp_path / "j.xml").read_text()
    bad = write_suite(tmp_path, "[[case]]\nscenario = 'paper-fig4'\nthresholds = { nope = '<= 1' }\n", "bad.toml")
    r = subprocess.run([sys.executable, "-m", "orthosim.sims.cli", "check", str(bad)], capture_output=True,
                       text=True, timeout=120, cwd=tmp_path)
    assert r.returncode == 2 and "nope" in r.stderr and "Traceback" not in r.stderr
