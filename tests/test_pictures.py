"""The workflow pictures (`orthosim.sims.output.pictures`, `pictures_png`), read back from the recordings."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("rerun")

from orthosim.sims.output import pictures as P  # noqa: E402
from orthosim.sims.output import view as V  # noqa: E402
from test_recording import Readback  # noqa: E402

BODE = {"bode": [{"frequency_hz": f, "amplitude_db": db, "phase_lag_deg": lag}
                 for f, db, lag in ((1.0, 0.0, 1.0), (10.0, -0.5, 10.0), (50.0, -2.0, 40.0), (100.0, -6.0, 80.0))],
        "force_bandwidth_3db_hz": 62.0}


def test_bode_points_are_the_metrics_on_a_log_axis(tmp_path):
    path = P.write_bode(tmp_path / "bode.rrd", BODE)
    rb = Readback(path)
    pts = np.array(rb.static("/bode/amplitude/steps", "Points2D:positions"))
    np.testing.assert_allclose(pts[:, 0], np.log10([1, 10, 50, 100]), rtol=1e-6)
    np.testing.assert_allclose(-pts[:, 1] * P._DB_PER_UNIT, [0, -0.5, -2, -6], atol=1e-5)
    lag = np.array(rb.static("/bode/phase/steps", "Points2D:positions"))
    np.testing.assert_allclose(-lag[:, 1] * P._DEG_PER_UNIT, [1, 10, 40, 80], atol=1e-4)
    assert rb.static("/bode/amplitude/bandwidth", "Points2D:labels") == ["bandwidth 62 Hz"]
    assert V.resolve_recordings(tmp_path) == [path]  # orthosim view DIR opens it
    with pytest.raises(ValueError, match="no Bode rows"):
        P.write_bode(tmp_path / "none.rrd", {"bode": None})


def test_distributions_are_histograms_of_the_finished_runs(tmp_path):
    rng = np.random.default_rng(0)
    values = rng.normal(20, 2, 40)
    rows = [{"status": "ok", "tremor_reduction_fundamental_db": v} for v in values]
    rows.append({"status": "error", "error": "boom", "draw": 40, "tremor_reduction_fundamental_db": None})
    summary = {"scenario": "s", "runs": 41, "finished": 40, "failures": 1, "checks_passed": 40,
               "failed_runs": [{"draw": 40, "status": "error", "error": "boom"}],
               "metrics": {"tremor_reduction_fundamental_db": {"n": 40, "mean": 20.0, "std": 2.0,
                                                               "p5": 17.0, "p50": 20.0, "p95": 23.0}}}
    rb = Readback(P.write_distributions(tmp_path / "distributions.rrd", rows, summary))
    counts = rb.static("/distributions/tremor_reduction_fundamental_db", "BarChart:values")[0]["buffer"]
    centres = rb.static("/distributions/tremor_reduction_fundamental_db", "BarChart:abscissa")[0]["buffer"]
    assert sum(counts) == 40  # every finished run, in a bin
    assert len(centres) >= 5 and min(centres) < values.mean() < max(centres)
    text = rb.static("/summary", "TextDocument:text")
    assert "draw 40: error: boom" in (text[0] if isinstance(text, list) else text)


def test_check_summary_lists_every_threshold_verdict(tmp_path):
    summary = {"suite": "quick", "passed": False, "counts": {"cases": 2, "failed": 1},
               "cases": [{"name": "a", "error": None, "tests": [
                   {"metric": "m1", "op": "<=", "threshold": 2, "measured": 1.5, "passed": True},
                   {"metric": "m2", "op": ">=", "threshold": 10, "measured": 3.0, "passed": False}]},
                         {"name": "b", "error": None, "tests": [
                             {"metric": "m1", "op": "<=", "threshold": 2, "measured": 1.0, "passed": True}]}]}
    rb = Readback(P.write_check_summary(tmp_path / "check.rrd", summary))
    text = rb.static("/summary", "TextDocument:text")
    text = text[0] if isinstance(text, list) else text
    assert "| a | `m2` | >= 10 | 3 | **FAILED** |" in text and "| b | `m1` | <= 2 | 1 | ok |" in text
    assert rb.static("/thresholds/held", "BarChart:values")[0]["buffer"] == [1.0, 1.0]
    assert rb.static("/thresholds/failed", "BarChart:values")[0]["buffer"] == [1.0, 0.0]


def test_png_export(tmp_path):
    pytest.importorskip("matplotlib")
    from orthosim.sims.output.pictures_png import bode_png

    path = bode_png(tmp_path / "bode.png", BODE)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_montecarlo_writes_its_distributions(tmp_path):
    from orthosim.sims.cli import main

    assert main(["montecarlo", "paper-fig4", "--runs", "2", "--jobs", "1", "--duration", "0.6",
                 "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    rb = Readback(tmp_path / "distributions.rrd")
    for k, s in summary["metrics"].items():
        assert sum(rb.static(f"/distributions/{k}", "BarChart:values")[0]["buffer"]) == s["n"]
