"""The answer in a run's recording (`orthosim.sims.output.recording_answer`): the baseline overlaid on the run,
the tremor spectrum with its bands, and the summary panel — read back with `rerun.chunk.RrdReader`."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

pytest.importorskip("rerun")

from orthosim.sims.output import recording_answer as A  # noqa: E402
from orthosim.sims.output import tremor_metrics as TM  # noqa: E402
from orthosim.sims.output.traces import Traces  # noqa: E402
from test_recording import Readback, blueprint_view_names  # noqa: E402


@pytest.fixture(scope="module")
def tremor_run(tmp_path_factory):
    """A short tremor-severe run with its automatic baseline, through `orthosim run`'s path."""
    from orthosim.sims.engine.api import run_scenario

    out = tmp_path_factory.mktemp("answer") / "run"
    try:
        result = run_scenario("tremor-severe", duration_s=3.0, out_dir=out)
    except Exception as exc:  # noqa: BLE001 - plugin not built/installed
        pytest.skip(f"tremor scenario does not run here: {exc}")
    return out, Readback(out / "recording.rrd"), json.loads((out / "metrics.json").read_text())


def _static(rb: Readback, entity: str, component: str):
    return rb.static(entity, component)


def test_baseline_and_run_tremor_motion_are_overlaid(tremor_run):
    out, rb, _ = tremor_run
    for name, folder in (("with_orthosis", out), ("without_orthosis", out / "baseline")):
        csv = Traces.read_csv(folder / "traces.csv")
        t, v = rb.scalars(f"/{A.TREMOR_MOTION}/{name}")
        np.testing.assert_allclose(t, np.rint(csv["time_s"] * 1e9), atol=1)
        expected = csv["joint_angle_rad"] - csv["voluntary_target_rad"]
        np.testing.assert_allclose(v[:, 0], expected, rtol=1e-6, atol=1e-12)
    # the two differ: the orthosis takes tremor away (once it cancels, after the calibration probe)
    t, on = rb.scalars(f"/{A.TREMOR_MOTION}/with_orthosis")
    _, off = rb.scalars(f"/{A.TREMOR_MOTION}/without_orthosis")
    late = t > 2e9
    assert np.std(on[late]) < 0.1 * np.std(off[late])


def test_spectrum_band_power_ratio_equals_the_metrics(tremor_run):
    _, rb, metrics = tremor_run
    spectra = {}
    for name in ("with_orthosis", "without_orthosis"):
        entity = f"/{A.SPECTRUM}/{name}"
        f = np.asarray(_static(rb, entity, "frequency_hz"))
        p = np.asarray(_static(rb, entity, "psd_rad2_hz"))
        bars = np.asarray(_static(rb, entity, "BarChart:values")[0]["buffer"], dtype=float)
        assert f[0] == 0 and f[-1] <= A.SPECTRUM_MAX_HZ and len(f) == len(p) == len(bars) > 20
        # the bars are the PSD in dB above the reference
        np.testing.assert_allclose(bars, 10 * np.log10(p * math.degrees(1) ** 2 / A.SPECTRUM_REF_DEG2_HZ),
                                   rtol=1e-5, atol=1e-4)
        spectra[name] = (f, p)
    (f, p_on), (_, p_off) = spectra["with_orthosis"], spectra["without_orthosis"]
    for key in ("fundamental", "harmonic2"):
        band = metrics[f"tremor_band_{key}_hz"]
        db = 10 * math.log10(TM.band_power(f, p_off, band) / TM.band_power(f, p_on, band))
        assert abs(db - metrics[f"tremor_reduction_{key}_db"]) < 0.1, key
        # the band is marked: one bar spanning it
        entity = f"/{A.SPECTRUM}/bands/{key}"
        centre = _static(rb, entity, "BarChart:abscissa")[0]["buffer"][0]
        width = _static(rb, entity, "BarChart:widths")[0]  # float32
        assert centre - width / 2 == pytest.approx(band[0], abs=1e-5)
        assert centre + width / 2 == pytest.approx(band[1], abs=1e-5)
    db = 10 * math.log10(TM.band_power(f, p_off, TM.BAND_HZ) / TM.band_power(f, p_on, TM.BAND_HZ))
    assert abs(db - metrics["tremor_reduction_band_db"]) < 0.1


def test_summary_holds_every_check_verdict_and_metric(tremor_run):
    _, rb, metrics = tremor_run
    text = _static(rb, f"/{A.SUMMARY}", "TextDocument:text")
    text = text[0] if isinstance(text, list) else text
    assert metrics["checks"], "tremor-severe has [checks]"
    for name, c in metrics["checks"].items():
        row = next(line for line in text.splitlines() if f"`{name}`" in line)
        assert ("ok" if c["passed"] else "FAILED") in row and f"{c['value']:.4g}" in row
    for key, value in metrics.items():
        if isinstance(value, float):
            assert f"| `{key}` | {value:.4g} |" in text, key
    assert ("PASSED" if metrics["passed"] else "FAILED") in text
    names = blueprint_view_names(rb.path)
    assert {A.SPECTRUM_TITLE, A.TREMOR_MOTION_TITLE, "Summary: checks and metrics"} <= names


def test_summary_renders_any_metric_and_a_failed_check():
    metrics = {"scenario": "s", "passed": False, "a_new_metric_db": 1.23456, "not_reported": None,
               "band_hz": [1.0, 2.5], "run": {"wall_time_s": 1.0},
               "checks": {"a_new_metric_db": {"metric": "a_new_metric_db", "threshold": ">= 3", "op": ">=",
                                              "limit": 3.0, "value": 1.23456, "passed": False}}}
    text = A.summary_markdown(metrics, "s (seed 0)")
    assert "**FAILED**: 0 of 1 checks hold" in text
    assert "| `a_new_metric_db` | >= 3 | 1.235 | **FAILED** |" in text
    assert "| `a_new_metric_db` | 1.235 |" in text and "| `band_hz` | 1 – 2.5 |" in text
    assert "not_reported" not in text and "wall_time_s" not in text


def test_bench_run_gets_a_summary_but_no_spectrum(tmp_path):
    from orthosim.sims.engine.api import run_scenario

    result = run_scenario("paper-fig4", duration_s=0.6, out_dir=tmp_path)
    rb = Readback(tmp_path / "recording.rrd")
    assert f"/{A.SUMMARY}" in rb.entities()
    assert not any(e.startswith(f"/{A.SPECTRUM}") or e.startswith(f"/{A.TREMOR_MOTION}") for e in rb.entities())
    text = _static(rb, f"/{A.SUMMARY}", "TextDocument:text")
    text = text[0] if isinstance(text, list) else text
    assert f"| `force_rms_error_n` | {result.metrics['force_rms_error_n']:.4g} |" in text
