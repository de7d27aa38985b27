"""The `orthosim run` and `orthosim list` subcommands (wired into `orthosim.sims.cli`).

    orthosim run [SCENARIO] [--out DIR] [--duration S] [--set KEY=VALUE ...] [--no-rrd]
    orthosim list

`run` with no SCENARIO runs the default built-in (`scenario.DEFAULT_SCENARIO`). It writes
DIR/traces.csv and DIR/metrics.json (default DIR: runs/<scenario name>), each whole or not at all, and
prints a short summary; and the Rerun recording DIR/recording.rrd unless `--no-rrd`
(docs/recording.md; `orthosim view DIR` opens it).

Exit status: 0 success; 1 a check of the scenario's `[checks]` failed, the simulation went unstable, or
the run could not be carried out (e.g. the plugin is not installed); 2 bad input (a malformed scenario
or `--set`, an unknown name: the message names the key and what is allowed). User errors print one
message to stderr and no traceback; Ctrl-C stops the run without leaving files behind (exit 130).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the parser is built in sims/cli.py
    import argparse

COMMANDS = ("run", "list")


def dispatch(args: argparse.Namespace) -> int:
    return {"run": cmd_run, "list": cmd_list}[args.command](args)


def _error(command: str, message: str) -> None:
    print(f"orthosim {command}: error: {message}", file=sys.stderr)


def cmd_list(args: argparse.Namespace) -> int:
    from orthosim.sims.input.scenario import DEFAULT_SCENARIO, builtin_names, describe

    names = builtin_names()
    width = max((len(n) for n in names), default=0)
    for name in names:
        mark = " (default)" if name == DEFAULT_SCENARIO else ""
        print(f"{name:<{width}}  {describe(name)}{mark}")
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from orthosim.sims.engine.api import run_scenario
    from orthosim.sims.engine.loop import RunError
    from orthosim.sims.input.scenario import ScenarioError, load_scenario

    try:
        scenario = load_scenario(args.scenario, args.overrides)
        out = args.out if args.out is not None else Path("runs") / scenario.name
        result = run_scenario(scenario, out_dir=out, duration_s=args.duration, progress=True,
                              rrd=not args.no_rrd, baseline=args.baseline, engine=args.engine)
    except ScenarioError as exc:
        _error("run", str(exc))
        return 2
    except RunError as exc:
        _error("run", str(exc))
        return 1
    except KeyboardInterrupt:
        _error("run", "interrupted; no output files written")
        return 130
    print(summary(result))
    return 0 if result.passed else 1


def summary(result) -> str:
    """A few lines: what ran, the headline metrics, the checks, where the files are."""
    m = result.metrics

    def fmt(key: str, unit: str = "", digits: int = 3) -> str:
        v = m.get(key)
        return "n/a" if v is None else f"{v:.{digits}g}{unit}"

    lines = [f"{m['scenario']}: {m['duration_s']:g} s simulated, {m['orthosis_mode']}"
             + (f", {m['controller']}" if m.get("controller") else "")
             + f"; {m['run']['real_time_factor']:.1f}x real time"]
    if not m["stable"]:
        lines.append("  UNSTABLE: MuJoCo reported divergence or the state became non-finite")
    if "tremor_amplitude_deg" in m:
        lines.append(f"  strategy {m.get('strategy') or 'none (orthosis off)'}, estimator {m.get('estimator')}; "
                     f"baseline: {m.get('baseline') or 'none'}")
        lines.append(f"  tremor reduction {fmt('tremor_reduction_fundamental_db', ' dB')} at the fundamental, "
                     f"{fmt('tremor_reduction_harmonic2_db', ' dB')} at the 2nd harmonic, "
                     f"{fmt('tremor_reduction_band_db', ' dB')} over 3-12 Hz "
                     f"(tremor {fmt('tremor_amplitude_deg', '°')} RMS vs {fmt('tremor_amplitude_baseline_deg', '°')})")
        lines.append(f"  resistance to voluntary motion {fmt('resistance_n_rms', ' N')} RMS; voluntary error "
                     f"{fmt('voluntary_error_deg', '°')} vs {fmt('voluntary_error_baseline_deg', '°')} without "
                     f"the orthosis; estimator lock-on {fmt('estimator_lock_on_s', ' s')}, "
                     f"lag {fmt('estimator_lag_ms', ' ms')}")
    else:
        lines.append(f"  force error {fmt('force_rms_error_n', ' N')} RMS ({fmt('force_rms_error_pct', ' %')}), "
                     f"stiffness error {fmt('stiffness_rms_error_n_per_mm', ' N/mm')} RMS")
    if m.get("force_amplitude_ratio") is not None:
        lines.append(f"  force at {m['force_frequency_hz']:g} Hz: amplitude ratio "
                     f"{fmt('force_amplitude_ratio', '', 4)}, phase lag {fmt('force_phase_lag_deg', '°')}")
    if m.get("bode"):
        bw = m.get("force_bandwidth_3db_hz")
        lines.append("  force -3 dB bandwidth: " + (f"{bw:.3g} Hz" if bw is not None else
                                                     f"above {m['force_bandwidth_sweep_max_hz']:g} Hz"))
    lines.append(f"  air {fmt('air_mean_slpm', ' SLPM')}, clipped {fmt('clipped_fraction')}, "
                 f"peak force {fmt('peak_force_n', ' N')}")
    for c in m["checks"].values():
        value = "n/a" if c["value"] is None else f"{c['value']:.4g}"
        lines.append(f"  check {c['metric']} {c['threshold']}: {value} {'ok' if c['passed'] else 'FAILED'}")
    if result.out_dir is not None:
        written = [result.out_dir / n for n in ("traces.csv", "metrics.json", "recording.rrd", "baseline")]
        lines.append("  wrote " + ", ".join(str(p) for p in written if p.exists()))
    return "\n".join(lines)
