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
    from orthosim.sims import commands  # `run` and `list` (sims/commands.py)
    from orthosim.sims.check import add_check_subcommand  # `check` (sims/check.py)
    from orthosim.sims.montecarlo import add_montecarlo_subcommand  # `montecarlo` (sims/montecarlo.py)
    from orthosim.sims.perf import add_bench_subcommand  # `bench` (sims/perf.py)
    from orthosim.sims.tune import add_tune_subcommand  # `tune` (sims/tune.py)
    from orthosim.sims.view import add_view_subcommand  # `view` (sims/view.py)

    compare = sub.add_parser(
        "compare", help="overlay two or more run folders in one recording and print their metrics side by side",
        description="Overlay run folders (written by `orthosim run`) in one Rerun recording, aligned on "
                    "time, and print a table of their metrics with the differences from the first run. "
                    "The runs must cover the same ticks (same duration, settle time and control rate).")
    compare.add_argument("runs", nargs="+", metavar="RUN", help="run folders (traces.csv, metrics.json)")
    compare.add_argument("--out", type=Path, metavar="PATH", default=None,
                         help="the recording to write (default runs/compare/recording.rrd)")
    commands.add_subparsers(sub)
    add_view_subcommand(sub)
    add_check_subcommand(sub)
    add_tune_subcommand(sub)
    add_montecarlo_subcommand(sub)
    add_bench_subcommand(sub)
    return parser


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
    """Write the overlay recording of the runs and print their metrics table (sims/compare.py)."""
    from orthosim.sims import compare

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
        from orthosim.sims.view import cmd_view

        return cmd_view(args)
    if args.command == "check":
        from orthosim.sims.check import cmd_check

        return cmd_check(args)
    if args.command == "tune":
        from orthosim.sims.tune import cmd_tune

        return cmd_tune(args)
    if args.command == "montecarlo":
        from orthosim.sims.montecarlo import cmd_montecarlo

        return cmd_montecarlo(args)
    if args.command == "bench":
        from orthosim.sims.perf import cmd_bench

        return cmd_bench(args)
    parser.error(f"unknown command {args.command!r}")
    return 2


if __name__ == "__main__":
    sys.exit(main())
