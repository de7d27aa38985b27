"""orthosim tune (sims/workflows/tune.py): the objective uses orthosim run's metrics, best.toml round-trips through
run_scenario, bad tuning files exit 2 naming the key, and the worker-process and Dask executors give the
in-process result."""

from __future__ import annotations

import math

import numpy as np
import pytest

from orthosim.sims.engine.api import run_scenario
from orthosim.sims.input.scenario import ScenarioError, load_scenario
from orthosim.sims import cli
from orthosim.sims.workflows import tune as tune_mod

SHORT = ["duration_s=0.9", "metrics.lock_on_s=0.4", "orthosis.torque.identify=false"]  # cancelling from t = 0


def _tuning_file(tmp_path, extra: str = "") -> str:
    path = tmp_path / "tuning.toml"
    path.write_text(f"""
[run]
overrides = {SHORT!r}
[seeds]
tune = []  # each scenario's own seed: best.toml (which runs that seed) reproduces the csv row exactly
validate = []
held_out = [101]
[optimizer]
population = 5
[bounds]
"orthosis.torque.gain" = [0.7, 1.1]
"orthosis.torque.learning_rate" = [1e-3, 4e-3]
{extra}
""".replace("'", '"'))
    return str(path)


def _cli(argv):
    return tune_mod.cmd_tune(cli._build_parser().parse_args(["tune", *argv]))


def test_objective_is_made_of_orthosim_run_metrics():
    ov = SHORT + ["orthosis.torque.gain=0.9"]
    got, = tune_mod.evaluate_members([("tremor-voluntary", ov)])
    ref = run_scenario(load_scenario("tremor-voluntary", ov), rrd=False).metrics
    for key in tune_mod.WEIGHTABLE:
        if ref.get(key) is not None:
            assert got[key] == pytest.approx(ref[key], rel=1e-9, abs=1e-12), key
    w = {"tremor_reduction_fundamental_db": -1.0, "resistance_n_rms": 10.0, "air_mean_slpm": 0.5}
    expected = sum(wk * ref[k] for k, wk in w.items())
    assert tune_mod.objective([got], w, 100.0) == pytest.approx(expected, rel=1e-9)
    assert tune_mod.objective([dict(got, stable=False)], w, 100.0) == pytest.approx(expected + 100.0)
    # the scenario's [checks] as orthosim run decides them: a failed check costs checks_penalty
    assert got["passed"] == float(ref["passed"])
    failed, held = dict(got, passed=0.0), dict(got, passed=1.0)
    assert tune_mod.objective([failed, held], w, 100.0, 5.0) == pytest.approx(expected + 2.5)
    assert tune_mod.objective([dict(failed, stable=False)], w, 100.0, 5.0) == pytest.approx(expected + 100.0)


def test_a_fault_scenario_is_tuned_with_its_fault():
    """`orthosim tune fault-supply-drop` evaluates every candidate with the supply drop: the metrics of
    the tuning runs (one batch) are `orthosim run`'s of the scenario with its fault, not of the fault-free
    run (against the lower supply the valves open further: more air is drawn)."""
    fault = SHORT + ["world=ideal", "orthosis.torque.gain=0.9"]  # (no null leak: the fault's air shows)
    ov = fault + ['faults=[{kind="supply_drop", start_s=0.4, end_s=0.8, pressure_pa=4e5}]']
    got, = tune_mod.evaluate_members([("fault-supply-drop", ov)])
    ref = run_scenario(load_scenario("fault-supply-drop", ov), rrd=False).metrics
    free = run_scenario(load_scenario("fault-supply-drop", fault + ["faults=[]"]), rrd=False).metrics
    for key in tune_mod.WEIGHTABLE:
        if ref.get(key) is not None:
            assert got[key] == pytest.approx(ref[key], rel=1e-9, abs=1e-12), key
    assert got["air_mean_slpm"] > 1.1 * free["air_mean_slpm"]


def test_best_toml_of_a_fault_scenario_keeps_its_faults(tmp_path):
    """best.toml is the scenario file with the tuned keys: its `[[faults]]` are written too."""
    ov = ["orthosis.cancel.damping_n_s_per_m=300.0"]
    path = tmp_path / "best.toml"
    path.write_text(tune_mod.scenario_file("fault-vented", ov, "tuned"))
    tuned, given = load_scenario(path), load_scenario("fault-vented", ov)
    assert tuned.faults == given.faults and tuned.faults[0].kind == "vented"
    assert tuned.cancel == given.cancel


def test_tune_writes_outputs_and_best_toml_round_trips(tmp_path, capsys):
    out = tmp_path / "out"
    rc = _cli(["tremor-severe", "tremor-voluntary", "--budget", "5", "--out", str(out),
               "--tuning", _tuning_file(tmp_path)])
    assert rc == 0, capsys.readouterr().err
    for name in ("tuning.csv", "best.toml", "best-tremor-voluntary.toml", "tradeoff.rrd", "tuning.json"):
        assert (out / name).is_file(), name
    rows = list(__import__("csv").DictReader(open(out / "tuning.csv")))
    assert len(rows) == 5
    assert float(rows[0]["orthosis.torque.gain"]) == 1.0  # the default is candidate 0
    best = min(rows, key=lambda r: float(r["objective"]))
    again = run_scenario(out / "best.toml", rrd=False).metrics
    for key in ("tremor_reduction_fundamental_db", "resistance_n_rms", "air_mean_slpm"):
        assert again[key] == pytest.approx(float(best[f"tremor-severe.{key}"]), rel=1e-8), key
    text = capsys.readouterr().out
    assert "held-out seeds [101]" in text and "| all | objective |" in text
    mask = tune_mod.pareto_mask(np.array([[0, 1], [1, 0], [1, 1], [np.nan, 0]], dtype=float))
    assert mask.tolist() == [True, True, False, False]


class _Synthetic(tune_mod.InlineExecutor):
    """Runs nothing: each member's metrics are made from its `orthosis.torque.gain` (reduction 30·gain dB,
    the scenario's check at 25 dB), so that the objective below prefers what the check forbids."""

    def submit(self, fn, members, nthread=0):
        def metrics():
            out = []
            for _, overrides in members:
                gain = float(next(o.split("=")[1] for o in overrides if o.startswith("orthosis.torque.gain=")))
                db = 30.0 * gain
                out.append({"tremor_reduction_fundamental_db": db, "resistance_n_rms": 0.1, "air_mean_slpm": 2.0,
                            "stable": 1.0, "passed": float(db >= 25.0),
                            "margins": {"tremor_reduction_fundamental_db": (db - 25.0) / 25.0}})
            return out
        return super().submit(metrics)


@pytest.mark.parametrize("protect", [True, False])
def test_the_checks_the_default_passes_bind_the_search(tmp_path, protect):
    """With `optimizer.protect_checks` the best candidate passes the check the default passes, although
    the weights reward failing it; without, the search finds the failing corner (the test can fail)."""
    path = tmp_path / "t.toml"
    path.write_text(f"""
[weights]
tremor_reduction_fundamental_db = 1.0
[seeds]
tune = [1, 2]
validate = []
held_out = []
[optimizer]
population = 6
protect_checks = {str(protect).lower()}
[bounds]
"orthosis.torque.gain" = [0.5, 1.05]
""")
    summary = tune_mod.tune(["tremor-severe"], tune_mod.load_tuning(path), budget=60, out=tmp_path / "o",
                            executor=_Synthetic(), log=lambda *a: None)
    gain = summary["best"]["orthosis.torque.gain"]
    if protect:
        assert 25.0 / 30.0 <= gain < 0.9  # feasible, and pushed towards the check's edge
    else:
        assert gain < 25.0 / 30.0


class _Overfit(tune_mod.InlineExecutor):
    """Runs nothing: reduction 30·gain dB on the tuning seeds, but on the validation seeds (≥ 4) it falls
    by 40 dB per unit of gain above 0.9 — what the tuning seeds reward does not carry over."""

    def submit(self, fn, members, nthread=0):
        def metrics():
            out = []
            for _, overrides in members:
                get = dict(o.split("=", 1) for o in overrides)
                gain, seed = float(get["orthosis.torque.gain"]), int(get["seed"])
                db = 30.0 * gain - (40.0 * max(0.0, gain - 0.9) if seed >= 4 else 0.0)
                out.append({"tremor_reduction_fundamental_db": db, "resistance_n_rms": 0.1, "air_mean_slpm": 2.0,
                            "stable": 1.0, "passed": float(db >= 25.0),
                            "margins": {"tremor_reduction_fundamental_db": (db - 25.0) / 25.0}})
            return out
        return super().submit(metrics)


def _overfit_db(gain):
    return 30.0 * gain - 40.0 * max(0.0, gain - 0.9)


def test_the_validation_seeds_keep_no_candidate_worse_than_the_default(tmp_path):
    """The search's best on the tuning seeds is worse than the default on the validation seeds in the
    checked metric; the candidate kept is at least as good as the default there (or the default)."""
    path = tmp_path / "t.toml"
    path.write_text("""
[weights]
tremor_reduction_fundamental_db = -1.0
[seeds]
tune = [1, 2]
validate = [4, 5]
held_out = []
[optimizer]
population = 6
validate_top = 3
[bounds]
"orthosis.torque.gain" = [0.5, 1.05]
""")
    summary = tune_mod.tune(["tremor-severe"], tune_mod.load_tuning(path), budget=36, out=tmp_path / "o",
                            executor=_Overfit(), log=lambda *a: None)
    val = summary["validation"]
    assert val["candidates"][0]["worse_than_default"] == ["tremor_reduction_fundamental_db"]
    kept = summary["best"]["orthosis.torque.gain"]
    assert _overfit_db(kept) >= _overfit_db(1.0)  # the default's gain is 1.0


@pytest.mark.parametrize("extra, key", [
    ('[weights]\nresistance_n = 1.0', "weights.resistance_n"),
    ('[penalty]\nunstable = "x"', "penalty.unstable"),
    ('[optimizer]\npopsize = 3', None),
    ('[penalty]\nfailed_checks = -1.0', "penalty.failed_checks"),
    ('[optimizer]\nprotect_checks = 1', "optimizer.protect_checks"),
    ('[optimizer]\nvalidate_top = 0', "optimizer.validate_top"),
    ('[seeds]\nvalidate = [-1]', "seeds.validate"),
    ('[bounds]\n"orthosis.wearer.x" = [1.0, 2.0]', "bounds.orthosis.wearer.x"),
])
def test_bad_tuning_file_exits_2_naming_the_key(tmp_path, capsys, extra, key):
    path = tmp_path / "bad.toml"
    path.write_text(extra)
    assert _cli(["tremor-severe", "--budget", "5", "--out", str(tmp_path / "o"), "--tuning", str(path)]) == 2
    err = capsys.readouterr().err
    assert (key or "optimizer.popsize") in err


def test_bad_bound_key_exits_2(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text('[bounds]\n"orthosis.profile.dampin_n_s_per_m" = [1.0, 2.0]\n')
    assert _cli(["tremor-severe", "--budget", "16", "--out", str(tmp_path / "o"), "--tuning", str(path)]) == 2
    assert "dampin_n_s_per_m" in capsys.readouterr().err


def test_dask_executor_matches_local(tmp_path):
    distributed = pytest.importorskip("distributed", reason="Dask distributed is an optional extra "
                                      "(pip install 'orthosim[dask]'); not installed here")
    tuning = tune_mod.load_tuning(_tuning_file(tmp_path))
    X = np.array([[1.0, 2e-3], [0.9, 3e-3], [0.8, 1.5e-3]])
    local = tune_mod.Evaluator(["tremor-severe", "tremor-voluntary"], tuning)
    local_runs = local.runs(X, [1])
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl, \
            distributed.Client(cl) as client:
        ev = tune_mod.Evaluator(["tremor-severe", "tremor-voluntary"], tuning, client.get_executor(pure=False),
                                chunks=2)
        dask_runs = ev.runs(X, [1])
    _same_runs(local_runs, dask_runs)


def _same_runs(a_runs, b_runs) -> None:
    for a_list, b_list in zip(a_runs, b_runs, strict=True):
        for a, b in zip(a_list, b_list, strict=True):
            for k, v in a.items():
                if isinstance(v, dict):  # the checks' margins
                    assert v.keys() == b[k].keys() and all(math.isclose(v[c], b[k][c], rel_tol=1e-12, abs_tol=1e-15)
                                                           for c in v), k
                    continue
                assert (v is None and b[k] is None) or math.isclose(v, b[k], rel_tol=1e-12, abs_tol=1e-15), k


def test_worker_processes_match_inline(tmp_path):
    """`--executor local`: the generation split over 2 spawned workers, one-thread batches, same metrics."""
    tuning = tune_mod.load_tuning(_tuning_file(tmp_path))
    X = np.array([[1.0, 2e-3], [0.9, 3e-3], [0.8, 1.5e-3]])
    inline = tune_mod.make_executor("inline")
    assert (inline.chunks, inline.nthread) == (1, 0)
    want = tune_mod.Evaluator(["tremor-severe", "tremor-voluntary"], tuning, inline.executor).runs(X, [1])
    workers = tune_mod.make_executor("local", workers=2)
    try:
        assert (workers.chunks, workers.nthread) == (2, 1)
        ev = tune_mod.Evaluator(["tremor-severe", "tremor-voluntary"], tuning, workers.executor,
                                workers.chunks, nthread=workers.nthread)
        got = ev.runs(X, [1])
        # a worker's scenario error reaches this process whole (key and message), not as a pickling error
        with pytest.raises(ScenarioError, match="duration_s = -1.0: expected") as info:
            workers.executor.submit(tune_mod.evaluate_members, [("tremor-severe", ["duration_s=-1.0"])], 1).result()
        assert info.value.key == "duration_s"
    finally:
        workers.close(True)
    _same_runs(want, got)


@pytest.mark.parametrize("argv", [["--workers", "0"], ["--workers", "2", "--executor", "inline"]])
def test_bad_workers_exit_2(tmp_path, capsys, argv):
    assert _cli(["tremor-severe", "--budget", "5", "--out", str(tmp_path / "o"), *argv]) == 2
    assert "--workers" in capsys.readouterr().err


def test_outputs_are_whole_or_absent(tmp_path, monkeypatch):
    """tradeoff.rrd is written under .partial and renamed when complete; a failure leaves neither."""
    import rerun as rr

    rows = [{"candidate": i, "objective": -float(i), **{f"mean.{k}": 1.0 + i for k in tune_mod.TRADE}}
            for i in range(3)]
    path = tmp_path / "tradeoff.rrd"
    tune_mod.write_tradeoff(path, rows, 2, 0)
    assert path.stat().st_size > 0 and not list(tmp_path.glob("*.partial"))

    def broken(self, *args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(rr.RecordingStream, "log", broken)
    again = tmp_path / "again.rrd"
    with pytest.raises(RuntimeError, match="disk full"):
        tune_mod.write_tradeoff(again, rows, 2, 0)
    assert not again.exists() and not list(tmp_path.glob("*.partial"))
    tune_mod.write_csv(tmp_path / "t.csv", rows)
    assert (tmp_path / "t.csv").read_text().startswith("candidate,objective,")


def test_ctrl_c_exits_130_and_stops_the_workers(tmp_path, monkeypatch, capsys):
    closed = []

    def fake_make_executor(kind, scheduler=None, workers=None):
        return tune_mod.Workers(tune_mod.InlineExecutor(), 1, 0, closed.append)

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(tune_mod, "make_executor", fake_make_executor)
    monkeypatch.setattr(tune_mod, "tune", interrupted)
    assert _cli(["tremor-severe", "--budget", "5", "--out", str(tmp_path / "o")]) == 130
    assert closed == [False]  # stopped now, not waited for
    assert "interrupted" in capsys.readouterr().err


def test_check_margins_follow_each_thresholds_operator():
    checks = {"a": {"metric": "a", "threshold": ">= 25", "op": ">=", "limit": 25.0, "value": 30.0, "passed": True},
              "b": {"metric": "b", "threshold": "<= 0.5", "op": "<=", "limit": 0.5, "value": 0.6, "passed": False},
              "stable": {"metric": "stable", "threshold": "== true", "op": "==", "limit": True, "value": False,
                         "passed": False}}
    assert tune_mod.check_margins(checks) == {"a": pytest.approx(0.2), "b": pytest.approx(-0.2), "stable": -1.0}
