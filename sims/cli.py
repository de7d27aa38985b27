"""The `orthosim` command line.

Exit status: 0 success, 1 a check failed, 2 bad usage or input (the message names what was wrong),
130 interrupted (Ctrl-C). User errors and Ctrl-C print one line to stderr, never a traceback.

The console script imports this module before `main` runs, so it imports nothing at its top but the
standard library's os, sys, signal and threading (sims/interrupt.py): argparse, the commands' modules
and what they import (numpy, mujoco, numba) are imported inside `main`, where a Ctrl-C is caught.
"""

from __future__ import annotations

import os
import sys

from orthosim.sims import interrupt


def _version() -> str:
    from importlib import metadata

    try:
        return metadata.version("orthosim")
    except metadata.PackageNotFoundError:
        return "unknown (not installed)"


def _build_parser() -> argparse.ArgumentParser:
    import argparse
    from pathlib import Path

    class _Parser(argparse.ArgumentParser):
        """argparse that exits with status 2 and one line of message on bad usage."""

        def error(self, message: str) -> None:  # type: ignore[override]
            self.print_usage(sys.stderr)
            self.exit(2, f"{self.prog}: error: {message}\n")

    parser = _Parser(prog="orthosim", description="Pneumatic tremor-suppression orthosis simulator.")
    parser.add_argument("--version", action="version", version=f"orthosim {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.add_parser("info", help="versions, plugin library and whether orthosim.pneumatic is registered")

    compare = sub.add_parser(
        "compare", help="overlay two or more run folders in one recording and print their metrics side by side",
        description="Overlay run folders (written by `orthosim run`) in one Rerun recording, aligned on "
                    "time, and print a table of their metrics with the differences from the first run. "
                    "The runs must cover the same ticks (same duration, settle time and control rate).")
    compare.add_argument("runs", nargs="+", metavar="RUN", help="run folders (traces.csv, metrics.json)")
    compare.add_argument("--out", type=Path, metavar="PATH", default=None,
                         help="the recording to write (default runs/compare/recording.rrd)")
    for add in (_add_run_and_list, _add_view, _add_check, _add_tune, _add_montecarlo, _add_bench):
        add(sub)
    return parser


# The subcommands' arguments (each command's module runs it: `cmd_<name>(args)`); each function imports
# what it uses, as `_build_parser` does (module docstring).


def _number(convert, allowed: str, ok):
    """An argparse `type=`: the text through `convert` (float, int), which `ok` must accept; the message
    says what is `allowed`."""
    def parse(text: str):
        import argparse

        try:
            value = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: expected {allowed}") from None
        if not ok(value):
            raise argparse.ArgumentTypeError(f"{text!r}: expected {allowed}")
        return value
    return parse


_duration_s = _number(float, "a duration in (0, 3600] s", lambda v: 0 < v <= 3600)  # NaN and inf fail too
_count = _number(int, "a whole number >= 1", lambda v: v >= 1)
_jobs = _number(int, "a whole number in [1, 256]", lambda v: 1 <= v <= 256)


def _add_run_and_list(subparsers) -> None:
    """`run` and `list` (sims/commands.py)."""
    from pathlib import Path

    run = subparsers.add_parser(
        "run", help="run a scenario (default: the default built-in) and write traces and metrics",
        description="Run a scenario: a built-in name (see `orthosim list`) or a path to a TOML file.")
    run.add_argument("scenario", nargs="?", metavar="SCENARIO",
                     help="built-in scenario name or path to a .toml file (default: the default built-in)")
    run.add_argument("--out", metavar="DIR", type=Path,
                     help="output folder for traces.csv and metrics.json (default: runs/<scenario name>)")
    run.add_argument("--duration", metavar="S", type=_duration_s, help="override duration_s (seconds)")
    run.add_argument("--set", dest="overrides", metavar="KEY=VALUE", action="extend", nargs="+",
                     default=[], help="override a scenario key, e.g. --set reference.force.amplitude_n=10 "
                                      "controller.type=smc (value: a TOML literal; put SCENARIO first)")
    run.add_argument("--no-rrd", action="store_true",
                     help="write no Rerun recording (DIR/recording.rrd)")
    run.add_argument("--baseline", metavar="DIR",
                     help="tremor scenarios: the orthosis-off run to compare against (a folder with "
                          "traces.csv), or 'none'; default: run it (same scenario and seed, "
                          "orthosis.mode = off) into DIR/baseline/")
    run.add_argument("--engine", choices=("auto", "python", "compiled"), default="auto",
                     help="bench scenarios: the compiled loop where it supports the run (auto, the default), "
                          "the Python loop, or the compiled loop or an error naming why not; the results "
                          "are the same (docs/running.md, 'The loop')")
    subparsers.add_parser("list", help="list the built-in scenarios",
                          description="List the built-in scenarios with their descriptions.")


def _add_view(subparsers) -> None:
    """`view` (sims/output/view.py)."""
    from orthosim.sims.output.view import DEFAULT_GRPC_PORT, DEFAULT_WEB_PORT

    p = subparsers.add_parser(
        "view", help="open a run's Rerun recording in the viewer (or serve the web viewer)",
        description="Open a Rerun recording: a .rrd file, a run folder containing recording.rrd, or a "
                    "batch folder of recording-*.rrd files. On a machine without a display use "
                    "--serve-web and open the printed URL in a browser.")
    p.add_argument("path", metavar="PATH", help=".rrd file or run folder")
    p.add_argument("--serve-web", action="store_true",
                   help="serve the web viewer over HTTP instead of opening a window (headless machines)")
    p.add_argument("--web-port", type=int, default=DEFAULT_WEB_PORT, metavar="PORT",
                   help=f"HTTP port of the web viewer (default {DEFAULT_WEB_PORT})")
    p.add_argument("--grpc-port", type=int, default=DEFAULT_GRPC_PORT, metavar="PORT",
                   help=f"gRPC port the web page streams the recording from (default {DEFAULT_GRPC_PORT})")
    p.add_argument("--bind", default="127.0.0.1", metavar="ADDR",
                   help="address the web/gRPC servers listen on (default 127.0.0.1; 0.0.0.0 for all "
                        "interfaces)")
    p.add_argument("--print-command", action="store_true",
                   help="print the rerun command that would run, and exit")


def _add_check(subparsers) -> None:
    """`check` (sims/workflows/check.py)."""
    from pathlib import Path

    from orthosim.sims.workflows.check import DEFAULT_SUITE, builtin_suites

    p = subparsers.add_parser(
        "check", help="run a suite of scenarios headless against thresholds (CI); exit 1 if one fails",
        description="Run a suite of scenarios headless and compare their metrics with thresholds. "
                    "SUITE: a built-in suite (" + ", ".join(builtin_suites()) + f"; default {DEFAULT_SUITE}) "
                    "or the path of a suite TOML file (docs/check.md). Exit status: 0 all thresholds held, "
                    "1 a threshold failed or a run was unstable or failed, 2 bad input.")
    p.add_argument("suite", nargs="?", metavar="SUITE",
                   help=f"built-in suite name or path to a suite .toml file (default: {DEFAULT_SUITE})")
    p.add_argument("--junit", metavar="PATH", type=Path, help="write a JUnit XML report to PATH")
    p.add_argument("--out", metavar="DIR", type=Path,
                   help="folder for check.json and each case's outputs in DIR/<case>/ "
                        "(default: runs/check/<suite name>)")
    p.add_argument("--jobs", "-j", metavar="N", type=_jobs, default=1,
                   help="run up to N cases at once in worker processes (default 1)")
    p.add_argument("--rrd", action="store_true", help="also write each case's Rerun recording (slower)")
    p.add_argument("--list", action="store_true", help="list the built-in suites and exit")


def _add_tune(subparsers) -> None:
    """`tune` (sims/workflows/tune.py)."""
    from pathlib import Path

    p = subparsers.add_parser(
        "tune", help="search the suppression profile for the best weighted objective over scenarios",
        description="Search the stiffness profile and the cancellation gain (bounds and objective weights "
                    "in a tuning TOML file, docs/tuning.md) with differential evolution on batched closed "
                    "loops; re-evaluate tuned vs default on held-out seeds. Writes DIR/tuning.csv, "
                    "DIR/best.toml, DIR/tradeoff.rrd, DIR/tuning.json. Exit status: 0 done, 1 a run failed, "
                    "2 bad input, 130 interrupted.")
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO", help="built-in names or scenario .toml paths")
    p.add_argument("--budget", type=int, default=160, metavar="N",
                   help="candidates to evaluate, each on every scenario and tuning seed (default 160)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR", help="output folder (default runs/tune)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="the optimiser's seed (default 0)")
    p.add_argument("--tuning", type=Path, default=None, metavar="FILE",
                   help="tuning TOML file (default: sims/tuning/default.toml)")
    p.add_argument("--executor", choices=("local", "inline", "dask"), default="local",
                   help="where candidates are evaluated (default local: one worker process per CPU, each "
                        "running its share of a generation as one batch; inline: this process, one batch "
                        "on every CPU; dask: a Dask distributed scheduler)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes of --executor local (default: one per CPU)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="Dask scheduler address (--executor dask)")


def _add_montecarlo(subparsers) -> None:
    """`montecarlo` (sims/workflows/montecarlo.py)."""
    from pathlib import Path

    p = subparsers.add_parser(
        "montecarlo", help="run a scenario many times with perturbed plant parameters; spread of the metrics",
        description="Monte Carlo over plant uncertainty (docs/robustness.md): run i uses "
                    "uncertainty.seed = FIRST + i; writes DIR/runs.csv and DIR/summary.json.")
    p.add_argument("scenario", nargs="?", metavar="SCENARIO",
                   help="built-in scenario name or .toml path (default: the default built-in)")
    p.add_argument("--runs", type=_count, default=200, metavar="N", help="number of runs (default 200)")
    p.add_argument("--jobs", type=_count, default=2, metavar="J", help="worker processes (default 2)")
    p.add_argument("--out", type=Path, metavar="DIR",
                   help="output folder (default: runs/montecarlo-<scenario name>)")
    p.add_argument("--first-draw", type=int, default=0, metavar="K", help="uncertainty seed of run 0")
    p.add_argument("--vary-seed", action="store_true",
                   help="also vary the scenario seed (tremor realisation, noise sequence) per run")
    p.add_argument("--duration", metavar="S", type=_duration_s, help="override duration_s (seconds)")
    p.add_argument("--set", dest="overrides", metavar="KEY=VALUE", action="extend", nargs="+", default=[],
                   help="override a scenario key, e.g. --set uncertainty.friction=2")
    p.add_argument("--png", type=Path, metavar="PATH",
                   help="also draw the distributions as a PNG (matplotlib: pip install \"orthosim[plot]\")")


def _add_bench(subparsers) -> None:
    """`bench` (sims/workflows/perf.py)."""
    from pathlib import Path

    p = subparsers.add_parser(
        "bench", help="print the performance table (plugin overhead, real-time factor, batch throughput)",
        description="Measure, in one run on this machine, the benchmarks' speed figures: µs per mj_step with "
                    "the plugin versus native motors, the real-time factor of a paper-fig4 run with and "
                    "without recording, and batched closed-loop throughput versus physics only; print them "
                    "as one table (each figure, its reference and their ratio). Default sizes take a few "
                    "minutes; --quick under a minute.")
    p.add_argument("--quick", action="store_true", help="short runs and small batches (noisier figures)")
    p.add_argument("--json", metavar="PATH", type=Path, help="also write the table as JSON to PATH")


def cmd_info(args: argparse.Namespace) -> int:
    """Print orthosim and MuJoCo versions, the plugin library, and whether the plugin works."""
    from orthosim.actuator import _registration as reg

    import mujoco  # runs the mujoco.plugins entry point

    ok, reason = reg.probe()
    print(f"orthosim {_version()}")
    print(f"mujoco {mujoco.mj_versionString()}")
    print(f"plugin library: {reg.library_path() or 'not found'}")
    print(f"plugin built against mujoco: {reg.built_against() or 'unknown'}")
    if ok:
        print(f"{reg.PLUGIN_NAME}: registered")
        return 0
    print(f"{reg.PLUGIN_NAME}: NOT registered: {reason}")
    return 1


def cmd_compare(args: argparse.Namespace) -> int:
    """Write the overlay recording of the runs and print their metrics table (sims/output/compare.py)."""
    from orthosim.sims.output import compare

    try:
        runs, path = compare.compare(args.runs, args.out or compare.DEFAULT_OUT)
    except compare.CompareError as exc:
        print(f"orthosim compare: error: {exc}", file=sys.stderr)
        return 2
    print(compare.table_text(runs))
    print(f"wrote {path} (orthosim view {path})")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run `orthosim ARGV` and return its exit status. A Ctrl-C that no command handles itself (while the
    modules are imported, the parser is built, the summary is printed) prints one line and returns 130.

    `argv` None: the program's own arguments, as the console script and `python -m` call it. Then Ctrl-C
    is also caught where Python would lose it (in an extension module's initialisation, in a callback
    from C: sims/interrupt.py), and once the command has returned a Ctrl-C ends the process at once
    (killed by SIGINT, the shell's status 130) instead of interrupting Python's shutdown with a
    traceback; MuJoCo loads no GL unless MUJOCO_GL says otherwise."""
    program = argv is None
    try:
        if program:
            # no command renders with MuJoCo: without this, `import mujoco` probes for GLFW in child
            # Pythons, which a terminal's Ctrl-C reaches too (each printing its own traceback)
            os.environ.setdefault("MUJOCO_GL", "disable")
            interrupt.install()
        return _main(argv)
    except KeyboardInterrupt:
        words = [a for a in (sys.argv[1:] if program else argv) if not a.startswith("-")]
        print(f"orthosim{' ' + words[0] if words else ''}: error: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader of stdout went away (`orthosim list | head`): stop quietly
        if program:  # and let Python's final flush of stdout write nowhere
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, as a program killed by it
    finally:
        if program:
            interrupt.ending = True
            interrupt.end()


def _main(argv: list[str] | None) -> int:
    parser = _build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    if args.command == "info":
        return cmd_info(args)
    if args.command == "compare":
        return cmd_compare(args)
    from orthosim.sims import commands

    if args.command in commands.COMMANDS:
        return commands.dispatch(args)
    if args.command == "view":
        from orthosim.sims.output.view import cmd_view

        return cmd_view(args)
    if args.command == "check":
        from orthosim.sims.workflows.check import cmd_check

        return cmd_check(args)
    if args.command == "tune":
        from orthosim.sims.workflows.tune import cmd_tune

        return cmd_tune(args)
    if args.command == "montecarlo":
        from orthosim.sims.workflows.montecarlo import cmd_montecarlo

        return cmd_montecarlo(args)
    if args.command == "bench":
        from orthosim.sims.workflows.perf import cmd_bench

        return cmd_bench(args)
    parser.error(f"unknown command {args.command!r}")
    return 2


if __name__ == "__main__":
    sys.exit(main())
