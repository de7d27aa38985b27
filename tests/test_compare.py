"""`orthosim compare` (`orthosim.sims.output.compare`): runs overlaid in one recording, the metrics table, and
runs that cannot be compared."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rerun")

from orthosim.sims.output import compare as C  # noqa: E402
from orthosim.sims.cli import main  # noqa: E402
from test_recording import Readback  # noqa: E402


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    from orthosim.sims.engine.api import run_scenario

    root = tmp_path_factory.mktemp("compare")
    out = {}
    for name, overrides, duration in (("bs", [], 0.6), ("pi", ["controller.type=pi"], 0.6),
                                      ("short", [], 0.55)):
        out[name] = run_scenario("paper-fig4", duration_s=duration, overrides=overrides, out_dir=root / name,
                                 rrd=False)
    return root, out


def test_compare_overlays_runs_aligned_on_time(runs, capsys):
    root, results = runs
    target = root / "cmp" / "recording.rrd"
    assert main(["compare", str(root / "bs"), str(root / "pi"), "--out", str(target)]) == 0
    rb = Readback(target)
    for label in ("bs", "pi"):
        t, v = rb.scalars(f"/signals/force/{label}")
        traces = results[label].traces
        np.testing.assert_allclose(t, np.rint(traces["time_s"] * 1e9), atol=1)
        np.testing.assert_allclose(v[:, 0], traces["force_n"], rtol=1e-9, atol=1e-12)  # CSV: 10 digits
        assert rb.static(f"/signals/force/{label}", "SeriesLines:names") == [f"F actual ({label})",
                                                                            f"F desired ({label})"]
    text = rb.static("/summary", "TextDocument:text")
    assert "force_rms_error_n" in (text[0] if isinstance(text, list) else text)
    # the terminal table: values and differences from the first run
    out = capsys.readouterr().out
    a, b = (results[k].metrics["force_rms_error_n"] for k in ("bs", "pi"))
    row = next(line for line in out.splitlines() if line.startswith("force_rms_error_n "))
    assert row.split()[1:] == [f"{a:.4g}", f"{b:.4g}", f"{b - a:+.4g}"]
    assert "controller: backstepping | pi" in out


def test_metrics_table_is_generic():
    runs = [C.Run(None, "a", None, {"new_metric": 1.0, "text": "x", "only_b": None}),
            C.Run(None, "b", None, {"new_metric": 3.5, "text": "y", "only_b": 2.0})]
    assert C.metrics_table(runs) == [("new_metric", [1.0, 3.5], [2.5]), ("only_b", [None, 2.0], [None])]
    assert C.setting_differences(runs) == [("text", ["x", "y"])]


def test_runs_with_different_ticks_exit_2_naming_why(runs, capsys):
    root, _ = runs
    assert main(["compare", str(root / "bs"), str(root / "short"), "--out", str(root / "x.rrd")]) == 2
    err = capsys.readouterr().err
    assert "cannot be compared: different ticks" in err and "short" in err and "Traceback" not in err
    assert not (root / "x.rrd").exists()
    assert main(["compare", str(root / "bs"), str(root / "missing")]) == 2
    assert "no traces.csv" in capsys.readouterr().err
    assert main(["compare", str(root / "bs")]) == 2
    assert "at least two" in capsys.readouterr().err
