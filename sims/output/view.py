"""`orthosim view PATH`: open a recording in the Rerun viewer bundled with rerun-sdk.

PATH is a `.rrd` file, a run folder holding `recording.rrd`, a batch folder holding
`recording-<index>-seed<seed>.rrd` files (all of them are opened, each as its own recording), or a
workflow's folder holding its pictures (e.g. `tradeoff.rrd`, `distributions.rrd`, `check.rrd`).

- With a display: starts the native viewer (`rerun PATH…`) and returns when it is closed.
- Without one (Linux with neither DISPLAY nor WAYLAND_DISPLAY set) and without `--serve-web`: prints
  how to view the file on this machine and exits with status 2.
- `--serve-web`: runs `rerun --serve-web` — an HTTP server for the web viewer (default port 9090) and
  a gRPC server the page streams the recording from (default port 9876) — and prints the URL to open.
  Binds 127.0.0.1 unless `--bind` says otherwise; over SSH, forward both ports. Stop with Ctrl-C.

Exit status: 0 the viewer ran and exited normally, 1 the viewer failed, 2 bad input (missing, incomplete
or unreadable recording; no display).

The parser is built in `sims/cli.py`; `cmd_view(args)` runs the command.
"""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING
from urllib.parse import quote

from orthosim.sims.output.recording import PARTIAL_SUFFIX, RECORDING_FILENAME

if TYPE_CHECKING:  # the parser is built in sims/cli.py
    import argparse

DEFAULT_WEB_PORT = 9090
DEFAULT_GRPC_PORT = 9876
_MAGIC = b"RRF2"


class ViewError(ValueError):
    """The path does not lead to a complete, readable recording (the message says why)."""


# ----------------------------------------------------------------------------------------------------


def _check_rrd(path: Path) -> Path:
    if path.name.endswith(PARTIAL_SUFFIX):
        raise ViewError(f"{path} is an incomplete recording: the run crashed, was interrupted or is still "
                        f"writing it (a finished run renames it to "
                        f"{path.name[: -len(PARTIAL_SUFFIX)]})")
    try:
        with open(path, "rb") as f:
            head = f.read(4)
    except OSError as exc:
        raise ViewError(f"cannot read {path}: {exc.strerror or exc}") from None
    if head != _MAGIC:
        raise ViewError(f"{path} is not a Rerun recording (.rrd): it does not start with the RRD header")
    from rerun.chunk import RrdReader

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the reader warns about footer-less files; we say it below
            reader = RrdReader(path)
            if not reader.recordings():
                raise ViewError(f"{path} holds no recording")
    except ViewError:
        raise
    except Exception as exc:  # noqa: BLE001 - the reader raises RuntimeError/OSError/… for broken files
        raise ViewError(f"{path} is not a readable Rerun recording: {exc}") from None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            reader.store()  # needs the footer (manifest), which is written when the file is closed
    except Exception:  # noqa: BLE001
        raise ViewError(f"{path} has no RRD footer: it was not closed properly (a crashed or interrupted "
                        f"run?) and may be incomplete") from None
    return path


def resolve_recordings(path: str | Path) -> list[Path]:
    """The recording files PATH stands for (see the module doc); raises ViewError naming the problem."""
    p = Path(path)
    if not p.exists():
        raise ViewError(f"no such file or folder: {p}")
    if p.is_dir():
        main = p / RECORDING_FILENAME
        if main.is_file():
            return [_check_rrd(main)]
        batch = sorted(p.glob("recording-*.rrd"))
        if batch:
            return [_check_rrd(f) for f in batch]
        pictures = sorted(p.glob("*.rrd"))  # a workflow's picture: tradeoff.rrd, distributions.rrd, …
        if pictures:
            return [_check_rrd(f) for f in pictures]
        partial = sorted(p.glob(f"*.rrd{PARTIAL_SUFFIX}"))
        if partial:
            raise ViewError(f"{p} holds only an incomplete recording ({partial[0].name}): the run crashed, "
                            f"was interrupted or is still running")
        raise ViewError(f"no {RECORDING_FILENAME} in {p} (was the run made with --no-rrd?)")
    return [_check_rrd(p)]


def has_display(environ: Mapping[str, str] | None = None, platform: str | None = None) -> bool:
    """False on Linux/BSD when neither DISPLAY nor WAYLAND_DISPLAY is set; True elsewhere."""
    env = os.environ if environ is None else environ
    plat = sys.platform if platform is None else platform
    if plat.startswith(("win", "darwin", "cygwin")):
        return True
    return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))


def rerun_executable() -> list[str]:
    """How to start the rerun CLI bundled with the installed rerun-sdk (same interpreter)."""
    return [sys.executable, "-m", "rerun"]


def viewer_command(paths: Sequence[Path], *, serve_web: bool = False, web_port: int = DEFAULT_WEB_PORT,
                   grpc_port: int = DEFAULT_GRPC_PORT, bind: str = "127.0.0.1") -> list[str]:
    """The rerun command line that opens `paths` (natively, or served to a browser)."""
    cmd = rerun_executable()
    if serve_web:
        cmd += ["--serve-web", "--web-viewer-port", str(web_port), "--port", str(grpc_port), "--bind", bind]
    return cmd + [str(p) for p in paths]


def web_url(web_port: int = DEFAULT_WEB_PORT, grpc_port: int = DEFAULT_GRPC_PORT) -> str:
    proxy = f"rerun+http://localhost:{grpc_port}/proxy"
    return f"http://localhost:{web_port}/?url={quote(proxy, safe='')}"


def headless_message(path: str, web_port: int = DEFAULT_WEB_PORT, grpc_port: int = DEFAULT_GRPC_PORT) -> str:
    return (
        "orthosim view: no display (neither DISPLAY nor WAYLAND_DISPLAY is set), so the native viewer "
        "cannot open a window here.\n"
        "Serve the web viewer instead and open it in a browser:\n"
        f"    orthosim view {path} --serve-web\n"
        f"    then open {web_url(web_port, grpc_port)}\n"
        "From another computer, forward both ports over SSH first:\n"
        f"    ssh -L {web_port}:localhost:{web_port} -L {grpc_port}:localhost:{grpc_port} USER@HOST\n"
        "Or copy the .rrd file to a machine with a display and run `rerun FILE.rrd` there "
        "(pip install rerun-sdk==0.41.0; the viewer must match the SDK version that wrote the file)."
    )


def cmd_view(args: argparse.Namespace) -> int:
    """Run `orthosim view` (see the module doc). Returns the exit status."""
    try:
        paths = resolve_recordings(args.path)
    except ViewError as exc:
        print(f"orthosim view: {exc}", file=sys.stderr)
        return 2
    serve = bool(getattr(args, "serve_web", False))
    web_port = int(getattr(args, "web_port", DEFAULT_WEB_PORT))
    grpc_port = int(getattr(args, "grpc_port", DEFAULT_GRPC_PORT))
    cmd = viewer_command(paths, serve_web=serve, web_port=web_port, grpc_port=grpc_port,
                         bind=getattr(args, "bind", "127.0.0.1"))
    if getattr(args, "print_command", False):
        print(" ".join(cmd))
        return 0
    if not serve and not has_display():
        print(headless_message(str(args.path), web_port, grpc_port), file=sys.stderr)
        return 2
    if serve:
        print(f"Serving {len(paths)} recording(s) to the web viewer: open {web_url(web_port, grpc_port)}\n"
              f"(over SSH: ssh -L {web_port}:localhost:{web_port} -L {grpc_port}:localhost:{grpc_port} "
              f"USER@HOST). Ctrl-C stops the server.", file=sys.stderr)
    try:
        rc = subprocess.call(cmd)
    except KeyboardInterrupt:
        return 0
    except OSError as exc:
        print(f"orthosim view: cannot start the Rerun viewer ({' '.join(cmd[:3])}): {exc}", file=sys.stderr)
        return 1
    return 0 if rc in (0, -2, 130) else 1
