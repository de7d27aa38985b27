"""Guards: a blown-up run stops with an error naming the time and the quantity, and writes no files;
Ctrl-C (a KeyboardInterrupt from the progress callback or while writing) leaves complete files or none."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys

import numpy as np
import pytest

from orthosim.control.types import ControlOutput
from orthosim.sims.engine import api
from orthosim.sims.output import metrics as metrics_mod
from orthosim.sims.engine.api import run_scenario
from orthosim.sims.engine.loop import Guard, MujocoPlant, RunError, SimulationDiverged, build_model
from orthosim.sims.input.scenario import load_scenario


def fig4(duration=0.3, *overrides):
    s = load_scenario("paper-fig4", list(overrides))
    return dataclasses.replace(s, duration_s=duration, settle_s=0.05, transient_s=0.0)


def tremor(duration=0.8):
    s = load_scenario("tremor-severe")
    return dataclasses.replace(s, duration_s=duration, settle_s=0.05, transient_s=0.2, lock_on_s=0.2, checks=())


def files(path):
    return sorted(str(p.relative_to(path)) for p in path.rglob("*")) if path.exists() else []


class NaNController:
    """Stand-in: a sane command, then NaN from tick `at` on."""

    def __init__(self, at=100):
        self.at, self.k = at, 0

    def reset(self, batch_size):
        self.k, self.b = 0, batch_size

    def step(self, m, r):
        self.k += 1
        u = np.full((self.b, 2), np.nan if self.k > self.at else 0.0)
        return ControlOutput(u, np.full((self.b, 2), 2e5), np.zeros(self.b, bool))


def test_huge_timestep_blows_up_with_the_time_and_quantity_named_and_no_files(tmp_path):
    s = fig4(1.0, "physics.timestep_s=0.01", "control_rate_hz=100")
    with pytest.raises(SimulationDiverged) as info:
        run_scenario(s, out_dir=tmp_path / "out", rrd=False)
    e = info.value
    assert isinstance(e, RunError)
    assert "simulation diverged at t = " in str(e) and e.quantity in str(e)
    assert -s.settle_s <= e.time_s <= s.duration_s
    # a guarded quantity leaves its bounds at a check before MuJoCo's bad-qacc reset (with the plugin's
    # L-stable chamber integration it is the stiff load servo's joint, not a pressure)
    assert (e.quantity.startswith("chamber") or e.quantity.startswith("qvel of joint")
            or "mjWARN_BADQACC" in e.quantity)
    assert files(tmp_path / "out") == []


def test_nan_command_from_a_controller_is_named(tmp_path):
    s = fig4(0.3)
    with pytest.raises(SimulationDiverged) as info:
        run_scenario(s, out_dir=tmp_path / "out", rrd=False, controller=NaNController(at=100))
    e = info.value
    # tick 100 is t = −0.05 + 100 × 0.5 ms = 0 s; the check after it is at most 5 ms later
    assert 0.0 <= e.time_s <= 0.0055
    assert "mjWARN_BADCTRL" in str(e) and "chamber_a" in str(e)
    assert files(tmp_path / "out") == []


@pytest.mark.parametrize("where, value, named", [
    ("act", np.nan, "chamber a gauge pressure"),
    ("act", 1e8, "chamber a gauge pressure"),
    ("act", -3e5, "chamber a gauge pressure"),
    ("spool", 50.0, "chamber b spool"),
    ("mass", np.inf, "chamber a supply air drawn"),
    ("qpos", np.inf, "qpos of joint"),
    ("qvel", 1e6, "qvel of joint"),
])
def test_guard_names_each_quantity(where, value, named):
    model = build_model(load_scenario("paper-fig4"))
    plant = MujocoPlant(model)
    guard = Guard(plant)
    guard.check(0.0)  # a fresh state passes
    d = plant.data
    if where == "act":
        d.act[plant.pressure_idx[0]] = value
    elif where == "spool":
        d.act[plant.spool_idx[1]] = value
    elif where == "mass":
        d.act[plant.mass_idx[0]] = value
    elif where == "qpos":
        d.qpos[plant.qpos_adr] = value
    else:
        d.qvel[plant.dof_adr] = value
    with pytest.raises(SimulationDiverged, match="at t = 1.2500 s") as info:
        guard.check(1.25)
    assert named in info.value.quantity


def test_cli_exits_1_with_the_message_and_no_traceback(tmp_path):
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    r = subprocess.run([sys.executable, "-m", "orthosim.sims.cli", "run", "paper-fig4", "--out", str(out),
                        "--duration", "1", "--no-rrd", "--set", "physics.timestep_s=0.01", "control_rate_hz=100"],
                       capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "orthosim run: error: simulation diverged at t = " in r.stderr
    assert "Traceback" not in r.stderr
    assert files(out) == []


class Interrupt:
    """A progress callback that raises KeyboardInterrupt at the `call`-th call past half the run."""

    def __init__(self, call=1):
        self.call, self.n = call, 0

    def __call__(self, k, n):
        if k > n // 2:
            self.n += 1
            if self.n == self.call:
                raise KeyboardInterrupt


def test_ctrl_c_in_the_baseline_or_in_the_main_run_leaves_no_files(tmp_path):
    # the baseline (orthosis off) runs first: interrupt it
    out = tmp_path / "baseline"
    with pytest.raises(KeyboardInterrupt):
        run_scenario(tremor(), out_dir=out, rrd=False, progress=Interrupt(1))
    assert files(out) == []
    # main run: let the baseline finish, interrupt the main run
    calls = {"n": 0}

    def main_only(k, n):
        if k == 0:
            calls["n"] += 1
        if calls["n"] == 2 and k > n // 2:
            raise KeyboardInterrupt

    out = tmp_path / "main"
    with pytest.raises(KeyboardInterrupt):
        run_scenario(tremor(), out_dir=out, rrd=False, progress=main_only)
    assert files(out) == []  # not even the finished baseline


def test_ctrl_c_while_writing_leaves_no_files(tmp_path, monkeypatch):
    def interrupted(metrics, path):
        raise KeyboardInterrupt

    monkeypatch.setattr(metrics_mod, "write_json", interrupted)
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        run_scenario(fig4(0.2), out_dir=out, rrd=False)
    assert files(out) == []


def test_a_completed_tremor_run_writes_the_baseline_and_the_run(tmp_path):
    out = tmp_path / "out"
    r = run_scenario(tremor(), out_dir=out, rrd=False)
    assert files(out) == ["baseline", "baseline/metrics.json", "baseline/traces.csv", "metrics.json",
                          "traces.csv"]
    assert r.metrics["stable"]


def test_cli_ctrl_c_exits_130_without_files(tmp_path, monkeypatch, capsys):
    from orthosim.sims.cli import main

    def interrupt(self, k, n):
        if k > n // 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(api.ProgressBar, "__call__", interrupt)
    out = tmp_path / "out"
    assert main(["run", "paper-fig4", "--out", str(out), "--duration", "0.7", "--no-rrd"]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert files(out) == []
