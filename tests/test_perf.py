"""`orthosim bench` (sims/workflows/perf.py): every row of the performance table, with positive finite figures.

Tiny run sizes; no timing thresholds (the figures depend on the machine)."""

from __future__ import annotations

import contextlib
import io
import json
import math

import pytest

from orthosim.sims import cli
from orthosim.sims.workflows import perf

TINY = perf.BenchSizes(plugin_steps=200, plugin_repeats=2, closed_loop_s=1.0, recording_s=1.0, batch_s=0.1,
                       batch_sizes=(2, 3), nthread=1)
ROW_KEYS = ["plugin_step_us", "single_rtf", "single_rtf_recording", "throughput_b1", "throughput_b2",
            "throughput_b2_workers", "throughput_b3", "throughput_b3_workers"]


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    """`orthosim bench --quick --json PATH` through the CLI, with --quick's sizes made tiny."""
    path = tmp_path_factory.mktemp("bench") / "bench.json"
    mp = pytest.MonkeyPatch()
    mp.setattr(perf, "QUICK", TINY)
    out = io.StringIO()
    try:
        with contextlib.redirect_stdout(out):
            code = cli.main(["bench", "--quick", "--json", str(path)])
    finally:
        mp.undo()
    return code, path, out.getvalue()


def test_bench_exits_0_and_writes_every_row_with_positive_finite_numbers(bench):
    code, path, _ = bench
    assert code == 0
    report = json.loads(path.read_text())
    assert [r["key"] for r in report["rows"]] == ROW_KEYS
    for r in report["rows"]:
        for k in ("value", "reference_value", "ratio"):
            assert math.isfinite(r[k]) and r[k] > 0, (r["key"], k, r[k])
        assert r["ratio"] == pytest.approx(r["value"] / r["reference_value"])
        assert r["figure"] and r["unit"] and r["reference"]
    assert report["sizes"]["batch_sizes"] == [2, 3]
    m = report["machine"]
    assert m["cpu_count"] >= 1 and m["mujoco"] and m["orthosim"]
    for name in ("bench", "paper-fig4", "tremor-severe"):
        assert report["models"][name]["timestep_s"] > 0 and report["models"][name]["integrator"]


def test_bench_prints_the_table_it_writes(bench):
    _, path, printed = bench
    text = perf.format_table(json.loads(path.read_text()))
    assert printed.strip() == text.strip()
    lines = text.splitlines()
    assert "| figure | value | reference | ratio | note |" in lines
    assert sum(line.startswith("| ") for line in lines) == 1 + len(ROW_KEYS)
    assert "CPUs" in lines[0] and "mujoco" in lines[0]
    assert any(line.startswith("bench model: ") and "timestep" in line for line in lines)


def test_bench_is_a_subcommand_with_its_options():
    args = cli._build_parser().parse_args(["bench", "--quick", "--json", "out.json"])
    assert args.command == "bench" and args.quick and str(args.json) == "out.json"
    assert cli._build_parser().parse_args(["bench"]).quick is False


def test_batch_split_with_more_workers_than_members():
    """B members over min(B, workers) worker processes: every figure positive and finite."""
    (b1, *_), (b, closed, workers, physics) = perf.batch_throughput(0.05, sizes=(2,), nthread=1, repeats=1,
                                                                    workers=3)
    assert (b1, b) == (1, 2)
    assert all(math.isfinite(v) and v > 0 for v in (closed, workers, physics))
