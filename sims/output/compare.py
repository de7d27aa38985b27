"""`orthosim compare RUN RUN [RUN ...]`: two or more run folders overlaid in one recording, and their
metrics side by side on the terminal.

Each RUN is a folder written by `orthosim run` (traces.csv and metrics.json). The runs must cover the
same control ticks (same duration, settle time and control rate: their `time_s` columns equal), so
that they align on the recording's timeline `time`; otherwise `CompareError` names the two runs and
how their ticks differ (the CLI exits 2). The recording (default runs/compare/recording.rrd, for
`orthosim view runs/compare`) holds, per signal panel of `recording.PANELS`, one view overlaying every
run's series (``signals/<panel>/<run>``, one colour per run), the wrist tremor motion of runs with a
wearer (``signals/tremor_motion/<run>``), and the metrics table (``summary``). The table's rows are
every numeric top-level metric any run reports, in the runs' own order: each run's value and its
difference from the first run.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

DEFAULT_OUT = Path("runs") / "compare" / "recording.rrd"
#: one colour per run, in the order given
RUN_COLORS = ((220, 50, 40), (40, 90, 220), (40, 160, 70), (240, 140, 20), (140, 70, 180), (30, 30, 30))


class CompareError(ValueError):
    """The runs cannot be compared (the message says which and why)."""


@dataclass
class Run:
    folder: Path
    label: str
    traces: Any  # sims.output.traces.Traces
    metrics: dict[str, Any]


def load_runs(folders: Sequence[str | Path]) -> list[Run]:
    """The runs in `folders`, checked to be comparable (see the module doc)."""
    from orthosim.sims.output.traces import Traces

    if len(folders) < 2:
        raise CompareError("give at least two run folders")
    runs = []
    for folder in map(Path, folders):
        for name in ("traces.csv", "metrics.json"):
            if not (folder / name).is_file():
                raise CompareError(f"{folder}: no {name} (a folder written by `orthosim run` is needed)")
        try:
            metrics = json.loads((folder / "metrics.json").read_text())
            traces = Traces.read_csv(folder / "traces.csv")
        except (OSError, ValueError) as exc:
            raise CompareError(f"{folder}: cannot be read: {exc}") from None
        runs.append(Run(folder, _label(folder, [r.label for r in runs]), traces, metrics))
    first = runs[0]
    for other in runs[1:]:
        a, b = np.asarray(first.traces["time_s"]), np.asarray(other.traces["time_s"])
        if len(a) != len(b) or not np.allclose(a, b, rtol=0, atol=1e-9):
            raise CompareError(f"{first.folder} and {other.folder} cannot be compared: different ticks "
                               f"({_ticks(a)} vs {_ticks(b)}); compare runs of the same duration, settle time "
                               f"and control rate")
    return runs


def _label(folder: Path, taken: list[str]) -> str:
    label = folder.resolve().name or str(folder)
    parts = folder.resolve().parts
    k = 2
    while label in taken and k <= len(parts):  # runs/a/x and runs/b/x: "a/x", "b/x"
        label = "/".join(parts[-k:])
        k += 1
    return label


def _ticks(t: np.ndarray) -> str:
    if len(t) < 2:
        return f"{len(t)} ticks"
    return f"{len(t)} ticks, t = {t[0]:g} … {t[-1]:g} s at {1 / float(np.median(np.diff(t))):g} Hz"


# ----------------------------------------------------------------------------------------------------
# The metrics table


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value) if math.isfinite(value) else None


def metrics_table(runs: Sequence[Run]) -> list[tuple[str, list[float | None], list[float | None]]]:
    """[(metric, value per run, difference from the first run per later run)], for every top-level
    metric that is a number in at least one run, in first-seen order."""
    keys: dict[str, None] = {}
    for r in runs:
        keys.update({k: None for k, v in r.metrics.items() if _number(v) is not None})
    rows = []
    for k in keys:
        values = [_number(r.metrics.get(k)) for r in runs]
        diffs = [None if v is None or values[0] is None else v - values[0] for v in values[1:]]
        rows.append((k, values, diffs))
    return rows


def setting_differences(runs: Sequence[Run]) -> list[tuple[str, list[str]]]:
    """[(field, value per run)] for the top-level text and yes/no fields (scenario, strategy, …) that
    differ between the runs."""
    keys: dict[str, None] = {}
    for r in runs:
        keys.update({k: None for k, v in r.metrics.items() if isinstance(v, (str, bool))})
    rows = [(k, [str(r.metrics.get(k, "n/a")) for r in runs]) for k in keys]
    return [(k, v) for k, v in rows if len(set(v)) > 1]


def _fmt(x: float | None, signed: bool = False) -> str:
    return "n/a" if x is None else f"{x:+.4g}" if signed else f"{x:.4g}"


def _header(runs: Sequence[Run]) -> list[str]:
    head = ["metric", runs[0].label]
    for r in runs[1:]:
        head += [r.label, f"Δ {r.label}"]
    return head


def _cells(runs, rows) -> list[list[str]]:
    out = []
    for key, values, diffs in rows:
        line = [key, _fmt(values[0])]
        for v, d in zip(values[1:], diffs):
            line += [_fmt(v), _fmt(d, signed=True)]
        out.append(line)
    return out


def table_text(runs: Sequence[Run]) -> str:
    """The metrics table for the terminal (Δ: the difference from the first run)."""
    lines = [_header(runs)] + _cells(runs, metrics_table(runs))
    widths = [max(len(row[i]) for row in lines) for i in range(len(lines[0]))]
    settings = [f"{k}: " + " | ".join(v) for k, v in setting_differences(runs)]
    return "\n".join(settings + ["  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                                           for i, (c, w) in enumerate(zip(row, widths))) for row in lines])


def table_markdown(runs: Sequence[Run]) -> str:
    head = _header(runs)
    lines = ["# Compared runs", ""]
    lines += [f"- {k}: " + " \\| ".join(v) for k, v in setting_differences(runs)]
    lines += ["", "Δ: the difference from the first run.", "",
             "| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    lines += ["| " + " | ".join([f"`{row[0]}`", *row[1:]]) + " |" for row in _cells(runs, metrics_table(runs))]
    lines += ["", "Folders: " + ", ".join(f"{r.label} = `{r.folder}`" for r in runs)]
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------------------------------
# The recording


def write_comparison(path: str | Path, runs: Sequence[Run]) -> Path:
    """The overlay recording (see the module doc), written atomically (`recording.recording_file`)."""
    import rerun as rr
    import rerun.blueprint as rrb

    from orthosim.sims.output import recording as R
    from orthosim.sims.output import recording_answer as A

    panels = []  # (entity, title), in PANELS order, those any run has
    for p in R.PANELS:
        if any(any(s.column in r.traces.columns for _, s in p.series) for r in runs):
            panels.append((R.signal_entity(p.key), p.title.format(joint_unit="rad")))
    tremor = [r for r in runs if A.has_tremor_motion(r.traces.columns)]
    if tremor:
        panels.insert(0, (A.TREMOR_MOTION, "Wrist tremor motion (rad, wrist angle − voluntary target)"))
    views = [rrb.TimeSeriesView(origin=e, name=t, plot_legend=rrb.PlotLegend(corner="RightTop")) for e, t in panels]
    blueprint = rrb.Blueprint(
        rrb.Horizontal(rrb.TextDocumentView(origin=A.SUMMARY, name="Metrics of the compared runs"),
                       rrb.Grid(*views, grid_columns=3), column_shares=[1, 3]),
        rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed"))
    with R.recording_file(path, blueprint) as rec:
        rec.send_recording_name("compare: " + " vs ".join(r.label for r in runs))
        times = R.time_column(runs[0].traces["time_s"])  # the same ticks in every run (load_runs)
        for i, run in enumerate(runs):
            color = RUN_COLORS[i % len(RUN_COLORS)]
            part = rr.escape_entity_path_part(run.label)
            cols = run.traces.columns
            for entity, panel, members in R.signal_layout(list(cols)):
                if panel is None:
                    continue
                series = [s for _, s in members]
                rec.log(f"{entity}/{part}", rr.SeriesLines(names=[f"{s.name} ({run.label})" for s in series],
                                                           colors=[color] * len(series),
                                                           widths=[s.width for s in series],
                                                           visible_series=[s.visible and s.hidden_with not in cols
                                                                           for s in series]), static=True)
                values = np.column_stack([np.asarray(cols[c], dtype=np.float64) for c, _ in members])
                rec.send_columns(f"{entity}/{part}", indexes=[times], columns=rr.Scalars.columns(scalars=values))
            if A.has_tremor_motion(cols):
                from orthosim.sims.output.tremor_metrics import tremor_motion

                rec.log(f"{A.TREMOR_MOTION}/{part}", rr.SeriesLines(names=[run.label], colors=[color]), static=True)
                rec.send_columns(f"{A.TREMOR_MOTION}/{part}", indexes=[times],
                                 columns=rr.Scalars.columns(scalars=tremor_motion(cols)))
        rec.log(A.SUMMARY, rr.TextDocument(table_markdown(runs), media_type=rr.MediaType.MARKDOWN), static=True)
    return Path(path)


def compare(folders: Sequence[str | Path], out: str | Path = DEFAULT_OUT) -> tuple[list[Run], Path]:
    """Load and check the runs, write the overlay recording to `out`; returns (runs, path)."""
    runs = load_runs(folders)
    return runs, write_comparison(out, runs)


__all__ = ["CompareError", "DEFAULT_OUT", "Run", "compare", "load_runs", "metrics_table", "setting_differences",
           "table_markdown",
           "table_text", "write_comparison"]
