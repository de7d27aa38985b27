"""The workflow pictures of `sims/output/pictures.py` as PNG files, for papers and reports, drawn with
matplotlib — an optional dependency: ``pip install "orthosim[plot]"`` (the recordings need only Rerun;
a static figure needs a plotting library, and matplotlib is the one most users already have).

`bode_png(path, metrics)` (semilog Bode plot of a stepped-sine run) and `distributions_png(path, rows,
summary)` (a histogram per Monte Carlo metric, the same bins as the recording: `pictures.histogram`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np


class PlotExtraMissing(ImportError):
    """matplotlib is not installed (the message says how to install it)."""


def require_matplotlib():
    """matplotlib.pyplot on the non-interactive Agg backend; raises `PlotExtraMissing` if absent."""
    try:
        import matplotlib
    except ImportError:
        raise PlotExtraMissing('--png needs matplotlib: pip install "orthosim[plot]" (or pip install '
                               'matplotlib)') from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path) -> Path:
    from orthosim.sims.output.traces import atomic_write

    return atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=150), binary=True)


def bode_png(path, metrics: Mapping[str, Any]) -> Path:
    plt = require_matplotlib()
    rows = [r for r in metrics.get("bode") or [] if r.get("amplitude_db") is not None]
    if not rows:
        raise ValueError("the metrics have no Bode rows (a stepped-sine force reference is needed)")
    f = [r["frequency_hz"] for r in rows]
    fig, (amp, phase) = plt.subplots(2, 1, sharex=True, figsize=(6, 5), constrained_layout=True)
    amp.semilogx(f, [r["amplitude_db"] for r in rows], "o-")
    amp.axhline(-3, color="tab:red", lw=1, ls="--", label="−3 dB")
    bw = metrics.get("force_bandwidth_3db_hz")
    if bw is not None:
        amp.axvline(bw, color="tab:red", lw=1, label=f"bandwidth {bw:.3g} Hz")
    amp.set_ylabel("amplitude (dB)")
    amp.legend()
    phase.semilogx(f, [r["phase_lag_deg"] for r in rows], "o-")
    phase.set_ylabel("phase lag (°)")
    phase.set_xlabel("frequency (Hz)")
    for ax in (amp, phase):
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle("Force tracking (desired → actual cylinder force)")
    try:
        return _save(fig, path)
    finally:
        plt.close(fig)


def distributions_png(path, rows: Sequence[Mapping[str, Any]], summary: Mapping[str, Any]) -> Path:
    from orthosim.sims.output.pictures import histogram, montecarlo_metrics

    plt = require_matplotlib()
    values = {k: v for k, v in montecarlo_metrics(rows, summary).items() if len(v)}
    cols = 3
    n_rows = max(1, math.ceil(len(values) / cols))
    fig, axes = plt.subplots(n_rows, cols, figsize=(4 * cols, 2.6 * n_rows), constrained_layout=True, squeeze=False)
    for ax, (k, v) in zip(axes.flat, values.items()):
        counts, edges = histogram(v)
        ax.bar(0.5 * (edges[1:] + edges[:-1]), counts, width=np.diff(edges) * 0.9)
        s = summary["metrics"][k]
        for q, style in (("p5", ":"), ("p50", "-"), ("p95", ":")):
            ax.axvline(s[q], color="tab:red", ls=style, lw=1)
        ax.set_title(f"{k}\np5 {s['p5']:.3g}, p50 {s['p50']:.3g}, p95 {s['p95']:.3g}", fontsize=8)
        ax.set_ylabel("runs")
    for ax in list(axes.flat)[len(values):]:
        ax.set_visible(False)
    fig.suptitle(f"Monte Carlo: {summary.get('scenario')} ({summary.get('finished')} of {summary.get('runs')} "
                 f"runs finished)")
    try:
        return _save(fig, path)
    finally:
        plt.close(fig)


__all__ = ["PlotExtraMissing", "bode_png", "distributions_png", "require_matplotlib"]
