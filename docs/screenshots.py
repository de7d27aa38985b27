"""Screenshots of recordings in the Rerun web viewer, for docs/images/ (headless Chromium).

    python docs/screenshots.py OUT.png RECORDING [--wait S] [--size 1600x1000]
    python docs/screenshots.py --docs        # every picture of docs/recording.md, into docs/images/

Serves RECORDING (a .rrd file or a run folder) as `orthosim view --serve-web` does (same
`sims/output/view.py` command line, on free ports), opens the viewer in headless Chromium driven by Playwright
(`pip install playwright`; the browser is the system's: `--chromium PATH`, default `chromium` on PATH,
e.g. Debian's `apt-get install chromium`; Playwright's own browser download is not needed), with
``&renderer=webgl`` (software WebGL: SwiftShader), waits until the recording has streamed in and the
viewer has drawn it (`--wait` seconds, then until two shots 5 s apart are the same), and saves a PNG.
`--docs` makes the runs of docs/recording.md in a temporary folder and takes each of its pictures.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_port(port: int, timeout_s: float = 60.0) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.2)
    raise TimeoutError(f"nothing listens on port {port} after {timeout_s:g} s")


def screenshot(recording: str, out: Path, *, wait_s: float = 20.0, size=(1600, 1000),
               chromium: str | None = None, settle_s: float = 5.0, timeout_s: float = 180.0) -> Path:
    from playwright.sync_api import sync_playwright

    from orthosim.sims.output.view import resolve_recordings, viewer_command, web_url

    exe = chromium or shutil.which("chromium") or shutil.which("chromium-browser")
    if not exe:
        raise SystemExit("no chromium on PATH: install it (apt-get install chromium) or pass --chromium PATH")
    web, grpc = _free_port(), _free_port()
    cmd = viewer_command(resolve_recordings(recording), serve_web=True, web_port=web, grpc_port=grpc)
    with tempfile.TemporaryDirectory(prefix="orthosim-shot-") as home:  # the rerun CLI writes analytics
        env = dict(os.environ, HOME=home, XDG_CONFIG_HOME=home, XDG_DATA_HOME=home, XDG_CACHE_HOME=home)
        # its own session: `python -m rerun` starts the viewer binary as a child, stopped with the group
        server = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                  start_new_session=True)
        try:
            _wait_port(web)
            _wait_port(grpc)
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path=exe, headless=True,
                                            args=["--use-gl=angle", "--use-angle=swiftshader",
                                                  "--enable-unsafe-swiftshader", "--no-sandbox"])
                page = browser.new_page(viewport={"width": size[0], "height": size[1]})
                page.goto(web_url(web, grpc) + "&renderer=webgl")
                page.wait_for_selector("canvas", timeout=60_000)
                out.parent.mkdir(parents=True, exist_ok=True)
                # streaming in and drawing take real time (tens of seconds with software WebGL on a
                # busy machine): wait `wait_s`, then until two shots `settle_s` apart are identical
                page.wait_for_timeout(int(wait_s * 1000))
                shot, end = page.screenshot(), time.monotonic() + timeout_s
                while time.monotonic() < end:
                    page.wait_for_timeout(int(settle_s * 1000))
                    previous, shot = shot, page.screenshot()
                    if shot == previous:
                        break
                out.write_bytes(shot)
                browser.close()
        finally:
            os.killpg(server.pid, signal.SIGTERM)
            server.wait(timeout=30)
    return out


IMAGES = Path(__file__).resolve().parent / "images"
#: (picture, the commands that make its recording, the recording) — run in a temporary folder
DOC_PICTURES = (
    ("run.png", [["orthosim", "run", "tremor-severe", "--out", "runs/severe"]], "runs/severe"),
    ("compare.png", [["orthosim", "run", "tremor-severe", "--out", "runs/severe-stiffness",
                      "--set", "orthosis.strategy=stiffness", "--no-rrd"],
                     ["orthosim", "compare", "runs/severe", "runs/severe-stiffness"]], "runs/compare"),
    ("bode.png", [["python", str(Path(__file__).resolve().parents[1] / "benchmarks" / "bode.py"),
                   "--out", "runs/bode"]], "runs/bode/bode.rrd"),
    ("montecarlo.png", [["orthosim", "montecarlo", "tremor-severe", "--runs", "8", "--duration", "4",
                         "--out", "runs/montecarlo"]], "runs/montecarlo"),
    ("check.png", [["orthosim", "check", "quick", "--out", "runs/check"]], "runs/check"),
)


def doc_pictures(wait_s: float, chromium: str | None) -> None:
    with tempfile.TemporaryDirectory(prefix="orthosim-pictures-") as work:
        for name, commands, recording in DOC_PICTURES:
            for cmd in commands:  # exit status 1 (a check failed) still writes everything
                if subprocess.run([sys.executable if cmd[0] == "python" else cmd[0], *cmd[1:]], cwd=work,
                                  stdout=subprocess.DEVNULL).returncode not in (0, 1):
                    raise SystemExit(f"failed: {' '.join(cmd)}")
            print(screenshot(str(Path(work) / recording), IMAGES / name, wait_s=wait_s, chromium=chromium))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path, nargs="?", help="PNG to write")
    ap.add_argument("recording", nargs="?", help=".rrd file or run folder")
    ap.add_argument("--docs", action="store_true", help="make every picture of docs/recording.md")
    ap.add_argument("--wait", type=float, default=20.0, help="seconds to wait before comparing shots")
    ap.add_argument("--size", default="1600x1000", help="viewport WIDTHxHEIGHT in pixels")
    ap.add_argument("--chromium", help="the Chromium executable (default: chromium on PATH)")
    args = ap.parse_args(argv)
    if args.docs:
        doc_pictures(args.wait, args.chromium)
        return 0
    if args.out is None or args.recording is None:
        ap.error("give OUT.png and RECORDING, or --docs")
    w, h = (int(x) for x in args.size.split("x"))
    print(screenshot(args.recording, args.out, wait_s=args.wait, size=(w, h), chromium=args.chromium))
    return 0


if __name__ == "__main__":
    sys.exit(main())
