"""`orthosim run` / `orthosim list` as a user runs them (subprocess): outputs and exit codes 0 / 1 / 2."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from orthosim.sims.output.traces import TRACE_COLUMNS


def orthosim(*args, cwd=None, timeout=120):
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.run([sys.executable, "-m", "orthosim.sims.cli", *args], capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=timeout)


def test_a_reader_that_went_away_ends_the_command_quietly():
    """`orthosim list | head -1`: stdout's reader closes the pipe; the command stops with 141 (128 +
    SIGPIPE) and no traceback. Here the pipe has no reader before the command writes."""
    read_end, write_end = os.pipe()
    p = subprocess.Popen([sys.executable, "-m", "orthosim.sims.cli", "list"], stdout=write_end,
                         stderr=subprocess.PIPE, text=True)
    os.close(write_end)
    os.close(read_end)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 141 and "Traceback" not in err and "BrokenPipe" not in err, err


def test_list_prints_every_builtin_with_its_description():
    r = orthosim("list")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    for name in ("paper-fig4", "paper-fig4-moving", "force-sweep", "tremor-mild", "tremor-severe",
                 "tremor-drift", "tremor-voluntary", "tremor-replay"):
        row = next(line for line in lines if line.split()[0] == name)
        assert len(row.split()) > 2  # a description follows
    assert "(default)" in next(line for line in lines if line.startswith("tremor-severe "))
    assert sum("(default)" in line for line in lines) == 1


def test_run_writes_whole_files_and_exits_0(tmp_path):
    out = tmp_path / "out"
    r = orthosim("run", "paper-fig4", "--out", str(out), "--duration", "0.7", "--no-rrd")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "traces.csv"]  # no temp files left
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["scenario"] == "paper-fig4" and metrics["passed"] is True
    lines = (out / "traces.csv").read_text().splitlines()
    assert lines[0].split(",")[: len(TRACE_COLUMNS)] == list(TRACE_COLUMNS)
    assert len(lines) == 1 + round((0.2 + 0.7) * 2000)  # header + one row per tick incl. settling
    assert all(len(line.split(",")) == len(lines[0].split(",")) for line in lines[1:])
    assert r.stderr == ""  # no progress bar when stderr is not a terminal
    assert "paper-fig4" in r.stdout


def test_run_without_scenario_runs_the_default(tmp_path):
    """The default is tremor-severe; a short run with no baseline keeps it quick (its [checks] need the
    baseline's reductions, so they fail on missing values: exit status 1, files written)."""
    r = orthosim("run", "--duration", "2.5", "--baseline", "none", "--no-rrd",
                 "--set", "metrics.lock_on_s=1.0", cwd=tmp_path)
    assert r.returncode in (0, 1), r.stderr
    m = json.loads((tmp_path / "runs" / "tremor-severe" / "metrics.json").read_text())
    assert m["scenario"] == "tremor-severe" and m["tremor_reduction_fundamental_db"] is None
    assert "Traceback" not in r.stderr


def test_failed_check_exits_1(tmp_path):
    r = orthosim("run", "paper-fig4", "--out", str(tmp_path), "--duration", "0.7",
                 "--set", "checks.force_rms_error_pct=<= 0.0001")
    assert r.returncode == 1, r.stderr
    assert "FAILED" in r.stdout and "Traceback" not in r.stderr
    assert json.loads((tmp_path / "metrics.json").read_text())["passed"] is False


@pytest.mark.parametrize("args, named", [
    (["run", "no-such-scenario"], "no-such-scenario"),
    (["run", "paper-fig4", "--set", "reference.force.amplitude_n=-3"], "reference.force.amplitude_n"),
    (["run", "paper-fig4", "--set", "reference.force.amplitud_n=3"], "reference.force.amplitude_n"),
    (["run", "--set", "controller.type=lqr"], "controller.type"),
    (["run", "--set", "orthosis.strategy=brace"], "orthosis.strategy"),
    (["run", "--set", "orthosis.profile.dampin_n_s_per_m=3"], "orthosis.profile.damping_n_s_per_m"),
    (["run", "--set", "orthosis.profile.kind=ramp"], "orthosis.profile.kind"),
    (["run", "--set", "tremor.frequency_hz=30"], "tremor.frequency_hz"),
    (["run", "--set", "orthosis.estimator=kalman"], "orthosis.estimator.kind"),
    (["run", "--set", "reference.force.amplitude_n=3"], "reference"),
    (["run", "--set", "novalue"], "KEY=VALUE"),
    (["run", "--duration", "abc"], "--duration"),
    (["run", "--duration", "-1"], "--duration"),
    (["run", "--set", "duration_s=\"x\""], "duration_s"),
    (["bogus"], "invalid choice"),
])
def test_bad_input_exits_2_with_a_message_naming_the_field(tmp_path, args, named):
    r = orthosim(*args, cwd=tmp_path)
    assert r.returncode == 2
    assert named in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "runs").exists()


def test_malformed_scenario_file_exits_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("duration_s = 1\n[reference.force\n")
    r = orthosim("run", str(bad), cwd=tmp_path)
    assert r.returncode == 2 and "malformed TOML" in r.stderr and "Traceback" not in r.stderr
    wrong = tmp_path / "wrong.toml"
    wrong.write_text('duration_s = 1\n[reference.force]\namplitude_n = "8"\nfrequency_hz = 5\n')
    r = orthosim("run", str(wrong), cwd=tmp_path)
    assert r.returncode == 2 and "reference.force.amplitude_n" in r.stderr and "a number" in r.stderr


def _mapped(pid: int, name: str) -> bool:
    try:
        return name in Path(f"/proc/{pid}/maps").read_text()
    except OSError:  # the process has ended
        return False


CONSOLE_SCRIPT = Path(sys.executable).with_name("orthosim")


@pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="watches /proc/PID/maps (Linux)")
@pytest.mark.parametrize("entry, delay_s", [("script", 0.1), ("script", 0.3), ("script", 0.6), ("-m", 0.3)])
def test_ctrl_c_while_importing_exits_130_with_one_line(tmp_path, entry, delay_s):
    """Ctrl-C (SIGINT to the process group, as a terminal sends it) delay_s after `orthosim run` starts,
    while it imports numpy, mujoco, numba, scipy. Not before `main` runs (the interpreter's own start-up
    is Python's): that numpy, imported only inside `main`, is mapped tells that it does. On a loaded
    machine the run may have got further by then: the outcome must be the same."""
    if entry == "script" and not CONSOLE_SCRIPT.exists():
        pytest.skip(f"no console script {CONSOLE_SCRIPT} (not installed with pip)")
    cmd = [str(CONSOLE_SCRIPT)] if entry == "script" else [sys.executable, "-m", "orthosim.sims.cli"]
    out = tmp_path / "out"
    start = time.monotonic()
    p = subprocess.Popen([*cmd, "run", "tremor-severe", "--no-rrd", "--out", str(out)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        while (time.monotonic() - start < delay_s or not _mapped(p.pid, "numpy")) and p.poll() is None:
            time.sleep(0.005)
        assert p.poll() is None, f"ended before the interrupt: {p.communicate()}"
        os.killpg(p.pid, signal.SIGINT)
        stdout, stderr = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 130, stderr
    assert len(stderr.splitlines()) == 1 and "Traceback" not in stderr, stderr
    assert stderr.startswith("orthosim run: error: interrupted") and stdout == ""
    assert not out.exists() or not any(out.iterdir())
