"""The answer in a run's recording: its orthosis-off baseline, the tremor spectrum and a summary panel.

Logged by `recording.write_recording` beside the 3D scene and the signal panels:

- ``signals/tremor_motion/with_orthosis`` and ``.../without_orthosis``: the wrist's tremor motion
  (`tremor_metrics.tremor_motion`: wrist angle − voluntary target, rad) of the run and of its baseline,
  each a Scalars column on the timeline `time` (each on its own ticks), one view overlaying both.
- ``spectrum/with_orthosis`` and ``spectrum/without_orthosis``: the Welch PSD of that motion over the
  metrics window (t ≥ `lock_on_s`), from `tremor_metrics.psd` — the PSD the tremor-reduction metrics are
  computed from — up to `SPECTRUM_MAX_HZ`. Each entity holds a static BarChart over a frequency abscissa
  (per Welch bin, a bar without the orthosis and one with it, in dB above `SPECTRUM_REF_DEG2_HZ`), and the same spectrum as
  plain numbers (static AnyValues `frequency_hz`, `psd_rad2_hz`). A BarChart, not a time series: a time
  series view plots against the viewer's one global timeline, so a spectrum on a frequency timeline would
  be empty whenever the time signals are shown. ``spectrum/bands/fundamental`` and ``.../harmonic2``:
  one translucent bar each, spanning the metrics' fundamental and 2nd-harmonic bands.
- ``summary``: a static TextDocument (markdown): the scenario, each `[checks]` verdict and every scalar
  metric of the metrics dict, rendered generically (whatever metric names the run reports).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

SUMMARY = "summary"
SPECTRUM = "spectrum"
TREMOR_MOTION = "signals/tremor_motion"
SPECTRUM_MAX_HZ = 20.0
#: the spectrum bars' 0 dB, (1 mdeg)²/Hz: fixed, so that bars of different runs compare
SPECTRUM_REF_DEG2_HZ = 1e-6
#: the columns of a baseline run the recording needs (the tremor motion)
BASELINE_COLUMNS = ("time_s", "joint_angle_rad", "voluntary_target_rad")

_RUN, _BASE = (220, 50, 40), (150, 150, 150)
_BAND_COLORS = {"fundamental": (240, 140, 20, 70), "harmonic2": (140, 70, 180, 70)}
_BAND_TITLES = {"fundamental": "fundamental band", "harmonic2": "2nd-harmonic band"}


def has_tremor_motion(columns) -> bool:
    return all(c in columns for c in BASELINE_COLUMNS)


def baseline_columns(traces: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The baseline's columns the recording uses (`BASELINE_COLUMNS`), as float arrays."""
    return {c: np.asarray(traces[c], dtype=np.float64) for c in BASELINE_COLUMNS}


def log_tremor_motion(rec, traces: Mapping[str, np.ndarray], baseline: Mapping[str, np.ndarray]) -> None:
    """The run's and the baseline's tremor motion, each on its own time column (see the module doc)."""
    import rerun as rr

    from orthosim.sims.output.recording import time_column
    from orthosim.sims.output.tremor_metrics import tremor_motion

    for name, cols, color, label in (("without_orthosis", baseline, _BASE, "without the orthosis"),
                                     ("with_orthosis", traces, _RUN, "with the orthosis")):
        path = f"{TREMOR_MOTION}/{name}"
        rec.log(path, rr.SeriesLines(names=[label], colors=[color], widths=[2.0 if cols is traces else 1.5]),
                static=True)
        rec.send_columns(path, indexes=[time_column(cols["time_s"])],
                         columns=rr.Scalars.columns(scalars=tremor_motion(cols)))


@dataclass
class SpectrumPlot:
    """The two spectra over the metrics window and the bands, as logged (see the module doc)."""

    frequency_hz: np.ndarray  # (F,) Welch bins up to SPECTRUM_MAX_HZ
    psd_run_rad2_hz: np.ndarray  # (F,)
    psd_baseline_rad2_hz: np.ndarray  # (F,)
    bands_hz: dict[str, tuple[float, float]]  # "fundamental" / "harmonic2" → (lo, hi)


def bars_db(psd_rad2_hz: np.ndarray) -> np.ndarray:
    """Bar heights of a PSD (rad²/Hz): dB above `SPECTRUM_REF_DEG2_HZ`."""
    return 10.0 * np.log10(np.maximum(psd_rad2_hz, 1e-300) * math.degrees(1.0) ** 2 / SPECTRUM_REF_DEG2_HZ)


def spectrum_plot(traces, baseline, metrics: Mapping[str, Any]) -> SpectrumPlot:
    """The spectra of the run and its baseline over t ≥ metrics["lock_on_s"] (`tremor_metrics.psd`)
    and the metrics' bands (`tremor_band_fundamental_hz`, `tremor_band_harmonic2_hz`, where present)."""
    from orthosim.sims.output.tremor_metrics import psd, tremor_motion

    spectra = []
    for cols in (traces, baseline):
        t = np.asarray(cols["time_s"], dtype=np.float64)
        w = t >= float(metrics["lock_on_s"]) - 1e-12  # the metrics' window (tremor_metrics.compute)
        spectra.append(psd(t[w], tremor_motion(cols)[w]))
    (f, p_run), (_, p_base) = spectra
    keep = f <= SPECTRUM_MAX_HZ + 1e-9
    f, p_run, p_base = f[keep], p_run[keep], p_base[keep]
    bands = {name: tuple(float(x) for x in metrics[f"tremor_band_{name}_hz"])
             for name in _BAND_COLORS if metrics.get(f"tremor_band_{name}_hz")}
    return SpectrumPlot(f, p_run, p_base, bands)


def log_spectrum(rec, plot: SpectrumPlot) -> None:
    """The spectra as grouped bars (per Welch bin: without the orthosis left, with it right) and the
    bands as translucent bars behind them, all static (see the module doc)."""
    import rerun as rr

    f = plot.frequency_hz
    bin_hz = float(f[1] - f[0]) if len(f) > 1 else 1.0
    top = 0.0
    for name, p, color, side in (("without_orthosis", plot.psd_baseline_rad2_hz, _BASE, -1),
                                 ("with_orthosis", plot.psd_run_rad2_hz, _RUN, 1)):
        bars = bars_db(p)
        top = max(top, float(np.max(bars)))
        path = f"{SPECTRUM}/{name}"
        rec.log(path, rr.BarChart(bars, abscissa=f + side * 0.2 * bin_hz, widths=np.full(len(f), 0.4 * bin_hz),
                                  color=color), static=True)
        rec.log(path, rr.AnyValues(frequency_hz=f, psd_rad2_hz=p), static=True)
    for name, (lo, hi) in plot.bands_hz.items():
        rec.log(f"{SPECTRUM}/bands/{name}", rr.BarChart([top], abscissa=[0.5 * (lo + hi)], widths=[hi - lo],
                                                        color=_BAND_COLORS[name]), static=True)


SPECTRUM_TITLE = f"Tremor spectrum: PSD (dB re {SPECTRUM_REF_DEG2_HZ:g} deg²/Hz) vs frequency (Hz)"
TREMOR_MOTION_TITLE = "Wrist tremor (rad): with vs without the orthosis"


# ----------------------------------------------------------------------------------------------------
# The summary panel


def _fmt(value: Any) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return f"{float(value):.4g}" if math.isfinite(value) else str(float(value))
    if isinstance(value, (list, tuple)):
        return " – ".join(_fmt(v) for v in value)
    return str(value).replace("|", "\\|")


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def _headline_order(keys: list[str], checks: Mapping[str, Any]) -> list[str]:
    """Metrics bounded by a check first, then the rest, each in the metrics' own order."""
    checked = {c.get("metric") for c in checks.values()}
    return sorted(keys, key=lambda k: k not in checked)


def summary_markdown(metrics: Mapping[str, Any], title: str) -> str:
    """The summary panel: `title`, the verdict, each check, the run's descriptive fields and every
    numeric (or numeric-list) top-level metric. Nested tables (run timing, the scenario's config, …)
    stay in metrics.json."""
    checks = metrics.get("checks") or {}
    passed = metrics.get("passed")
    lines = [f"# {title}", ""]
    if passed is not None:
        lines += [f"**{'PASSED' if passed else 'FAILED'}**" + (f": {sum(c.get('passed', False) for c in checks.values())}"
                                                            f" of {len(checks)} checks hold" if checks else ""), ""]
    if checks:
        lines += ["| check | threshold | value | verdict |", "| --- | --- | --- | --- |"]
        for c in checks.values():
            lines.append(f"| `{c.get('metric')}` | {c.get('threshold')} | {_fmt(c.get('value'))} | "
                         f"{'ok' if c.get('passed') else '**FAILED**'} |")
        lines.append("")
    text = [(k, v) for k, v in metrics.items()
            if (isinstance(v, str) or isinstance(v, (bool, np.bool_))) and k != "passed"]
    if text:
        lines += ["| run | |", "| --- | --- |"] + [f"| {k} | {_fmt(v)} |" for k, v in text] + [""]
    numeric = [k for k, v in metrics.items()  # metrics a run does not report (None) are left out
               if _is_number(v) or (isinstance(v, (list, tuple)) and v and all(_is_number(x) for x in v))]
    if numeric:
        lines += ["| metric | value |", "| --- | --- |"]
        lines += [f"| `{k}` | {_fmt(metrics[k])} |" for k in _headline_order(numeric, checks)]
    return "\n".join(lines) + "\n"


def log_summary(rec, metrics: Mapping[str, Any], title: str) -> None:
    import rerun as rr

    rec.log(SUMMARY, rr.TextDocument(summary_markdown(metrics, title), media_type=rr.MediaType.MARKDOWN),
            static=True)


__all__ = ["BASELINE_COLUMNS", "SPECTRUM", "SPECTRUM_REF_DEG2_HZ", "SUMMARY", "SpectrumPlot", "TREMOR_MOTION",
           "bars_db", "baseline_columns", "log_spectrum", "log_summary", "log_tremor_motion", "spectrum_plot", "summary_markdown"]
