"""Recordings of the workflows' results, for `orthosim view`: the force-tracking Bode plot, the Monte
Carlo distributions and the check suite's summary. Each is made from the workflow's own output (a
metrics dict with `bode`, runs.csv rows with summary.json, check.json) and written atomically
(`recording.recording_file`); `sims/output/pictures_png.py` draws the same pictures as PNG files.

- Bode (`write_bode`, ``bode.rrd``): two 2D plots, amplitude (dB) and phase lag (°) against
  frequency on a log axis, one labelled point per measured step, with grid lines, the −3 dB line and
  the bandwidth. Rerun's plots have time on their x axis, so the frequency axis is drawn in a 2D view.
- Monte Carlo (`write_distributions`, ``distributions.rrd``): one histogram (BarChart over the
  metric's values) per metric of the summary, titled with its 5th, 50th and 95th percentiles, beside
  the summary table.
- Check suite (`write_check_summary`, ``check.rrd``): the table of every case × threshold with its
  verdict, and per case a bar of how many of its thresholds held.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

_GRID, _TEXT, _LINE, _MARK = (200, 200, 200), (120, 120, 120), (40, 90, 220), (220, 50, 40)
#: the Bode plots' scale: one decade of frequency is 1 unit across; 10 dB / 100° are 1 unit up
_DB_PER_UNIT, _DEG_PER_UNIT = 10.0, 100.0


def _blueprint(*views, column_shares=None):
    import rerun.blueprint as rrb

    return rrb.Blueprint(rrb.Horizontal(*views, column_shares=column_shares), rrb.BlueprintPanel(state="collapsed"),
                         rrb.SelectionPanel(state="collapsed"), rrb.TimePanel(state="hidden"))


def _log_axes(rec, root: str, f_hz: np.ndarray, y_ticks: Sequence[float], y_scale: float, y_unit: str) -> None:
    """Grid lines and tick labels of a plot with log-frequency x (1, 2, 5 per decade, covering `f_hz`)
    and linear y; y drawn upwards (screen y grows downwards: the plot stores −y)."""
    import rerun as rr

    y_lo, y_hi = -max(y_ticks) / y_scale, -min(y_ticks) / y_scale
    ticks = [m * 10.0 ** d for d in range(math.floor(math.log10(f_hz.min())), math.ceil(math.log10(f_hz.max())) + 1)
             for m in (1, 2, 5)]
    lo = max(t for t in ticks if t <= f_hz.min() * (1 + 1e-9))
    hi = min(t for t in ticks if t >= f_hz.max() * (1 - 1e-9))
    xs = [math.log10(t) for t in ticks if lo <= t <= hi]
    strips = [[[x, y_lo], [x, y_hi]] for x in xs] + [[[xs[0], -y / y_scale], [xs[-1], -y / y_scale]]
                                                      for y in y_ticks]
    rec.log(f"{root}/grid", rr.LineStrips2D(strips, colors=[_GRID], radii=0.002), static=True)
    rec.log(f"{root}/x_ticks", rr.Points2D([[x, y_hi + 0.04] for x in xs], radii=0.001, colors=[_TEXT],
                                           labels=[f"{10 ** x:g} Hz" for x in xs]), static=True)
    rec.log(f"{root}/y_ticks", rr.Points2D([[xs[0] - 0.08, -y / y_scale] for y in y_ticks], radii=0.001,
                                           colors=[_TEXT], labels=[f"{y:g}{y_unit}" for y in y_ticks]),
            static=True)


def write_bode(path: str | Path, metrics: Mapping[str, Any]) -> Path:
    """The Bode plot of a stepped-sine run's metrics (`bode` rows, `force_bandwidth_3db_hz`)."""
    import rerun as rr
    import rerun.blueprint as rrb

    from orthosim.sims.output.recording import recording_file

    rows = [r for r in metrics.get("bode") or [] if r.get("amplitude_db") is not None]
    if not rows:
        raise ValueError("the metrics have no Bode rows (a stepped-sine force reference is needed)")
    f = np.array([r["frequency_hz"] for r in rows], dtype=float)
    db = np.array([r["amplitude_db"] for r in rows], dtype=float)
    lag = np.array([r["phase_lag_deg"] for r in rows], dtype=float)
    x = np.log10(f)
    bw = metrics.get("force_bandwidth_3db_hz")
    db_ticks = sorted({0.0, -3.0, *np.arange(min(-6.0, 3 * math.floor(db.min() / 3)), 0.0, 3.0),
                       *([3.0] if db.max() > 0 else [])})
    lag_top = 45 * math.ceil(max(lag.max(), 1e-9) / 45)
    lag_ticks = [float(v) for v in np.arange(0, lag_top + 1, 15 if lag_top <= 90 else 45)]
    title = (f"−3 dB bandwidth {bw:.3g} Hz" if bw is not None
             else f"−3 dB bandwidth above {f.max():g} Hz")
    blueprint = _blueprint(
        rrb.Spatial2DView(origin="/bode/amplitude", name=f"Force tracking: amplitude (dB) vs frequency; {title}"),
        rrb.Spatial2DView(origin="/bode/phase", name="Force tracking: phase lag (°) vs frequency"))
    with recording_file(path, blueprint, application_id="orthosim_bode") as rec:
        for root, values, scale, ticks, unit in (("bode/amplitude", db, _DB_PER_UNIT, db_ticks, " dB"),
                                                 ("bode/phase", lag, _DEG_PER_UNIT, lag_ticks, "°")):
            _log_axes(rec, root, f, ticks, scale, unit)
            pts = np.column_stack([x, -values / scale])
            rec.log(f"{root}/curve", rr.LineStrips2D([pts], colors=[_LINE], radii=0.006), static=True)
            rec.log(f"{root}/steps", rr.Points2D(pts, colors=[_LINE], radii=0.015, show_labels=False,
                                                 labels=[f"{fi:g} Hz: {v:.3g}{unit}" for fi, v in zip(f, values)]),
                    static=True)  # the values on hover
        rec.log("bode/amplitude/minus_3db", rr.LineStrips2D([[[x.min(), 3 / _DB_PER_UNIT],
                                                               [x.max(), 3 / _DB_PER_UNIT]]],
                                                             colors=[_MARK], radii=0.004, labels=["−3 dB"]),
                static=True)
        if bw is not None:
            xb = math.log10(bw)
            rec.log("bode/amplitude/bandwidth", rr.Points2D([[xb, 3 / _DB_PER_UNIT]], colors=[_MARK], radii=0.025,
                                                            labels=[f"bandwidth {bw:.3g} Hz"]), static=True)
    return Path(path)


# ----------------------------------------------------------------------------------------------------
# Monte Carlo


def histogram(values: np.ndarray, bins: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(counts, bin edges) of `values` (finite ones): numpy's 'auto' bin count, at least 5 bins."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if bins is None:
        bins = max(5, len(np.histogram_bin_edges(v, bins="auto")) - 1) if len(v) > 1 else 5
    lo, hi = (float(v.min()), float(v.max())) if len(v) else (0.0, 1.0)
    if hi <= lo:
        lo, hi = lo - 0.5 * (abs(lo) or 1.0), hi + 0.5 * (abs(hi) or 1.0)
    return np.histogram(v, bins=bins, range=(lo, hi))


def montecarlo_metrics(rows: Sequence[Mapping[str, Any]], summary: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """metric → values over the runs that finished, for every metric of summary.json."""
    ok = [r for r in rows if r.get("status") == "ok"]
    out = {}
    for k in summary.get("metrics", {}):
        out[k] = np.array([float(r[k]) for r in ok if r.get(k) not in (None, "")], dtype=float)
    return out


def montecarlo_markdown(summary: Mapping[str, Any]) -> str:
    lines = [f"# Monte Carlo: {summary.get('scenario')}", "",
             f"{summary.get('runs')} runs, {summary.get('finished')} finished, {summary.get('failures')} failed; "
             f"checks held in {summary.get('checks_passed')}", "",
             "| metric | n | mean | std | p5 | p50 | p95 |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for k, s in summary.get("metrics", {}).items():
        lines.append(f"| `{k}` | {s['n']} | " + " | ".join(f"{s[q]:.4g}" for q in ("mean", "std", "p5", "p50", "p95"))
                     + " |")
    for r in summary.get("failed_runs", []):
        lines.append(f"\n- draw {r['draw']}: {r['status']}: {r['error']}")
    return "\n".join(lines) + "\n"


def write_distributions(path: str | Path, rows: Sequence[Mapping[str, Any]], summary: Mapping[str, Any]) -> Path:
    """The Monte Carlo distributions (see the module doc)."""
    import rerun as rr
    import rerun.blueprint as rrb

    from orthosim.sims.output.recording import recording_file

    values = montecarlo_metrics(rows, summary)
    stats = summary.get("metrics", {})
    views = [rrb.BarChartView(origin=f"/distributions/{k}", plot_legend=rrb.PlotLegend(visible=False),
                              name=f"{k}: p5 {stats[k]['p5']:.3g}, p50 {stats[k]['p50']:.3g}, p95 {stats[k]['p95']:.3g}")
             for k in values if len(values[k])]
    blueprint = _blueprint(rrb.TextDocumentView(origin="/summary", name="Monte Carlo summary"),
                           rrb.Grid(*views, grid_columns=3), column_shares=[1, 3])
    with recording_file(path, blueprint, application_id="orthosim_montecarlo") as rec:
        for k, v in values.items():
            if not len(v):
                continue
            counts, edges = histogram(v)
            rec.log(f"distributions/{k}", rr.BarChart(counts.astype(float), abscissa=0.5 * (edges[1:] + edges[:-1]),
                                                      widths=np.diff(edges) * 0.9, color=_LINE), static=True)
        rec.log("summary", rr.TextDocument(montecarlo_markdown(summary), media_type=rr.MediaType.MARKDOWN),
                static=True)
    return Path(path)


# ----------------------------------------------------------------------------------------------------
# Check suite


def check_markdown(summary: Mapping[str, Any]) -> str:
    c = summary.get("counts", {})
    lines = [f"# Check suite `{summary.get('suite')}`: {'PASSED' if summary.get('passed') else 'FAILED'}", "",
             ", ".join(f"{v} {k}" for k, v in c.items()), "",
             "| case | metric | threshold | measured | verdict |", "| --- | --- | --- | --- | --- |"]
    for case in summary.get("cases", []):
        if case.get("error"):
            lines.append(f"| {case['name']} | | | | **error**: {case['error']} |")
        for t in case.get("tests", []):
            m = t.get("measured")
            lines.append(f"| {case['name']} | `{t['metric']}` | {t['op']} {t['threshold']} | "
                         f"{'n/a' if m is None else f'{m:.4g}' if isinstance(m, float) else m} | "
                         f"{'ok' if t['passed'] else '**FAILED**'} |")
    return "\n".join(lines) + "\n"


def write_check_summary(path: str | Path, summary: Mapping[str, Any]) -> Path:
    """The check suite's summary (check.json's content; see the module doc)."""
    import rerun as rr
    import rerun.blueprint as rrb

    from orthosim.sims.output.recording import recording_file

    cases = summary.get("cases", [])
    held = np.array([sum(bool(t["passed"]) for t in c.get("tests", [])) for c in cases], dtype=float)
    failed = np.array([len(c.get("tests", [])) for c in cases], dtype=float) - held
    index = np.arange(len(cases), dtype=float)
    names = ", ".join(f"{i}: {c['name']}" for i, c in enumerate(cases))
    blueprint = _blueprint(rrb.TextDocumentView(origin="/summary", name="Check suite"),
                           rrb.BarChartView(origin="/thresholds",
                                            name=f"Thresholds held (green) and failed (red) per case ({names})"),
                           column_shares=[3, 2])
    with recording_file(path, blueprint, application_id="orthosim_check") as rec:
        rec.log("summary", rr.TextDocument(check_markdown(summary), media_type=rr.MediaType.MARKDOWN), static=True)
        if len(cases):
            rec.log("thresholds/held", rr.BarChart(held, abscissa=index - 0.2, widths=np.full(len(cases), 0.4),
                                                   color=(40, 160, 70)), static=True)
            rec.log("thresholds/failed", rr.BarChart(failed, abscissa=index + 0.2, widths=np.full(len(cases), 0.4),
                                                     color=_MARK), static=True)
    return Path(path)


__all__ = ["check_markdown", "histogram", "montecarlo_markdown", "montecarlo_metrics", "write_bode",
           "write_check_summary", "write_distributions"]
