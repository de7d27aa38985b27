"""The recording writer process: `orthosim run` writes DIR/recording.rrd off the simulation's critical path.

Writing a recording costs a fixed ~0.3–0.4 s to import the Rerun SDK (pyarrow and native bindings) and
some tens of ms to log and save; on a run of about half a second that would be most of the run again.
So `run_scenario` starts this module as a child process when the run starts (`start_recording`, with
``subprocess``: ``sys.executable -m orthosim.sims.output.recording_writer``; not multiprocessing, so it works
whatever the parent's main module is). While the parent simulates, the child imports rerun on the other
core and pays the first-call costs of `recording.write_recording` (`_warm_up`). When the loop has
finished, the parent hands over the model (as .mjb, `mj_saveModel`: exactly the model that ran), the
traces and the sampled poses as raw numpy buffers through the child's stdin (`ChildRecording.hand_over`,
sent by a thread, so the parent goes straight on to the metrics and traces.csv); the child builds the 3D
scene from that model, logs everything and writes ``recording.rrd.partial`` with its footer — the same
`write_recording` as in-process, with ``commit=False``. The parent waits for the child's word at the end
(`finish`) and only then renames the file to ``recording.rrd``.

Contract (as for the in-process write): `run_scenario` returns only once DIR/recording.rrd is complete;
an error in the child is raised in the parent as `RecordingError` with the child's message (the CLI
prints one line and exits 1) and leaves no recording.rrd; a run that fails or is interrupted before the
end kills the child and removes the partial file; a run killed outright (SIGKILL) leaves no
recording.rrd: only the parent renames, and the child, seeing its stdin or its status pipe close,
exits and removes its partial file. If the child cannot be started (no subprocesses allowed, or the
interpreter cannot import orthosim), the recording is written in-process as before
(`InProcessRecording`): slower, the same file.

The child runs in its own session (own process group: a terminal's Ctrl-C reaches only the parent,
which stops it; own Linux autogroup: on a busy machine its CPU time is not taken out of the parent's
share), and with one BLAS/OpenMP thread and no GL (`_CHILD_ENV`). It is not pinned to a CPU nor
given a lower priority: measured, neither helped (with the machine busy, a lower priority only moves
its import after the loop, onto the run's path).

Protocol (private to this module):

- parent → child, stdin, binary: frames, each a JSON header line followed by the raw bytes of the
  arrays it lists (`_write_frame` / `_read_frame`). Frame 1 ``{"kind": "start", ...}``: target path,
  scenario name, seed, batch index, tendon. Frame 2 ``{"kind": "data", "arrays": [...]}``: the model's
  .mjb, the traces columns (``traces/<name>``, CSV order) and the `Poses` fields (``poses/<field>``).
  End of file instead of a frame: the parent gave up; the child exits without writing anything.
- child → parent, stdout, one JSON object per line: ``hello`` (the interpreter and orthosim imported),
  ``ready`` (rerun imported and warmed up), then ``done`` (the partial file is complete; with the
  child's timings and any warnings, which the parent re-issues) or ``error`` (type, message and the
  stage it failed in). The child's own stdout and stderr go to a temporary file, which the parent reads
  only to explain a child that died without a word.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

MODULE = "orthosim.sims.output.recording_writer"
#: The child's environment on top of ours. It never renders (skip loading GL at `import mujoco`), and
#: does no heavy maths: one thread for OpenBLAS/OpenMP/MKL and Arrow's pool, whose worker threads would
#: otherwise spin up at `import numpy` on the core the parent simulates on (import rerun: ~110 % CPU).
_CHILD_ENV = {"MUJOCO_GL": "disable", "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
              "MKL_NUM_THREADS": "1"}


class RecordingError(RuntimeError):
    """The recording could not be written (the message says why; no recording.rrd was left)."""


# ----------------------------------------------------------------------------------------------------
# Framing (both sides)


def _write_frame(stream, header: dict[str, Any], arrays: list[tuple[str, np.ndarray]] = ()) -> None:
    arrays = [(key, np.ascontiguousarray(a)) for key, a in arrays]
    head = dict(header, arrays=[{"key": k, "dtype": a.dtype.str, "shape": list(a.shape)} for k, a in arrays])
    stream.write(json.dumps(head).encode() + b"\n")
    for _, a in arrays:
        if a.nbytes:
            stream.write(memoryview(a).cast("B"))
    stream.flush()


def _read_exact(stream, buf: memoryview) -> None:
    got = 0
    while got < len(buf):
        n = stream.readinto(buf[got:])
        if not n:
            raise EOFError("the parent closed the pipe in the middle of a frame")
        got += n


def _read_frame(stream) -> tuple[dict[str, Any], dict[str, np.ndarray]] | None:
    """(header, {key: array}), or None at end of file."""
    line = stream.readline()
    if not line:
        return None
    header = json.loads(line)
    arrays = {}
    for spec in header.pop("arrays", []):
        a = np.empty(spec["shape"], dtype=np.dtype(spec["dtype"]))
        if a.nbytes:
            _read_exact(stream, memoryview(a).cast("B"))
        arrays[spec["key"]] = a
    return header, arrays


def _json_safe(metrics) -> dict[str, Any]:
    """The metrics as metrics.json holds them (NaN → null, numpy scalars → Python)."""
    from orthosim.sims.output.metrics import json_safe

    return json_safe(metrics)


def _model_bytes(model) -> np.ndarray:
    import mujoco

    buf = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buf)
    return buf


def _model_from_bytes(buf: np.ndarray):
    import mujoco

    return mujoco.MjModel.from_binary_path("model.mjb", {"model.mjb": buf.tobytes()})


# ----------------------------------------------------------------------------------------------------
# Parent side


class InProcessRecording:
    """The fallback: `write_recording` in this process at `finish` (the recording's whole cost is then on
    the run's critical path). Same interface as `ChildRecording`."""

    mode = "in-process"

    def __init__(self, path: Path, *, scenario_name: str, seed: int, index: int | None = None,
                 tendon: str | None = "cylinder", reason: str | None = None):
        self.path, self.scenario_name, self.seed, self.index, self.tendon = path, scenario_name, seed, index, tendon
        self.stats: dict[str, Any] = {"mode": self.mode, "fallback_reason": reason}
        self._args = None
        self._answer: dict[str, Any] = {}

    def hand_over(self, model, traces, poses, *, baseline=None, metrics_to_follow: bool = False) -> None:
        self._args = (model, traces, poses)
        self._answer = {"baseline": baseline}

    def hand_over_metrics(self, metrics) -> None:
        self._answer["metrics"] = _json_safe(metrics)

    def finish(self) -> Path:
        from orthosim.sims.output.recording import write_recording

        if self._args is None:
            raise RecordingError("nothing to record: hand_over was not called")
        model, traces, poses = self._args
        t0 = time.perf_counter()
        timings: dict[str, float] = {}
        try:
            path = write_recording(self.path, model, traces, poses, scenario_name=self.scenario_name,
                                   seed=self.seed, index=self.index, tendon=self.tendon, timings=timings,
                                   **self._answer)
        except Exception as exc:  # noqa: BLE001 - as from the writer process: one clear error
            stage = "import rerun" if isinstance(exc, ImportError) and "rerun" not in sys.modules else None
            raise RecordingError(_explain(self.path, type(exc).__name__, str(exc), stage)) from exc
        finally:
            self.stats.update(wait_s=time.perf_counter() - t0, child={"write": timings})
        return path

    def abort(self) -> None:
        self._args = None


class ChildRecording:
    """The recording written by a child process (see the module doc). Use through `start_recording`:
    ``hand_over(model, traces, poses[, baseline=..., metrics_to_follow=True])`` once the loop has
    finished, then (if promised) ``hand_over_metrics(metrics)`` once they are computed, ``finish()``
    (blocks until the file is complete and renamed, returns its path, raises `RecordingError`) or
    ``abort()``.

    `stats` records what the parent paid: ``start_s`` (Popen), ``hand_over_s`` (this thread's part of the
    hand-over: serialising the model and starting the sender), ``send_s`` (the sender thread's time until
    the child had read everything), ``wait_s`` (blocked in `finish`), and ``child`` (the child's own
    timings: its start-up and import of rerun, when it was ready and when the data arrived, relative to
    its start, and `write_recording`'s stages)."""

    mode = "child"

    def __init__(self, path: Path, *, scenario_name: str, seed: int, index: int | None = None,
                 tendon: str | None = "cylinder", command: list[str] | None = None, tremor: bool = False):
        self.path = Path(path).absolute()  # the child's and our idea of it stay the same, whatever cwd does
        self.meta = {"path": str(self.path), "scenario_name": scenario_name, "seed": int(seed),
                     "index": None if index is None else int(index), "tendon": tendon, "tremor": bool(tremor)}
        self.stats: dict[str, Any] = {"mode": self.mode}
        self._fallback_args = dict(scenario_name=scenario_name, seed=seed, index=index, tendon=tendon)
        self._handed: tuple | None = None
        self._metrics: dict[str, Any] | None = None
        self._sender: threading.Thread | None = None
        self._send_error: BaseException | None = None
        t0 = time.perf_counter()
        self._started = time.monotonic()  # the child's *_at stamps are made relative to this
        self._log = tempfile.TemporaryFile()  # the child's stdout/stderr; read only if it dies silently
        try:
            # its own session: where the kernel groups CPU time per session (Linux autogroup), the child
            # is not in our group, so on a busy machine it takes its CPU time beside ours, not out of it;
            # and a terminal's Ctrl-C reaches only us (we stop it: `abort`)
            self.proc = subprocess.Popen(command or [sys.executable, "-m", MODULE], stdin=subprocess.PIPE,
                                         stdout=subprocess.PIPE, stderr=self._log,
                                         env=dict(os.environ, **_CHILD_ENV), start_new_session=True)
        except BaseException:
            self._log.close()
            raise
        _widen_pipe(self.proc.stdin)
        try:
            _write_frame(self.proc.stdin, dict(self.meta, kind="start"))
        except OSError:
            pass  # the child died already: finish() tells why (or falls back)
        self.stats["start_s"] = time.perf_counter() - t0

    def hand_over(self, model, traces, poses, *, baseline=None, metrics_to_follow: bool = False) -> None:
        """Send the model, traces and poses (and the baseline run's tremor-motion columns) to the child,
        from a thread (returns at once). `metrics_to_follow`: the run's metrics will be sent by
        `hand_over_metrics`; the child logs the scene and signals meanwhile."""
        from orthosim.sims.output.recording import _as_poses, _columns
        from orthosim.sims.output.recording_answer import baseline_columns, has_tremor_motion

        t0 = time.perf_counter()
        self.stats["hand_over_at_s"] = time.monotonic() - self._started
        cols = _columns(traces)
        pose = _as_poses(poses)
        arrays = [("model.mjb", _model_bytes(model))]
        arrays += [(f"traces/{name}", a if a.dtype.kind in "biuf" else np.asarray(a, dtype=np.float64))
                   for name, a in cols.items()]  # raw buffers: numbers only (as the signals are)
        if baseline is not None and has_tremor_motion(_columns(baseline)):
            arrays += [(f"baseline/{name}", a) for name, a in baseline_columns(_columns(baseline)).items()]
        header: dict[str, Any] = {"kind": "data", "poses": pose is not None, "metrics": metrics_to_follow}
        if pose is not None:
            header["tendon"] = pose.tendon
            for field in ("times_s", "xpos", "xquat", "tendon_points", "tendon_npoints", "tendon_obj",
                          "tendon_force_n"):
                value = getattr(pose, field)
                if value is not None:
                    arrays.append((f"poses/{field}", np.asarray(value)))
        self._handed = ((model, traces, poses), {"baseline": baseline, "metrics_to_follow": metrics_to_follow})
        self._sender = threading.Thread(target=self._send, args=(header, arrays, not metrics_to_follow),
                                        name="recording-hand-over", daemon=True)
        self._sender.start()
        self.stats["hand_over_s"] = time.perf_counter() - t0

    def hand_over_metrics(self, metrics) -> None:
        """Send the run's metrics (for the summary) after the data, from a thread; and, for a run handed
        over with its baseline, the tremor spectrum, computed here (a few ms: this process has scipy
        loaded already, the child need not import it)."""
        from orthosim.sims.output.recording import _columns
        from orthosim.sims.output.recording_answer import has_tremor_motion, spectrum_plot

        metrics = _json_safe(metrics)
        self._metrics = metrics
        (_, traces, _), answer = self._handed
        header: dict[str, Any] = {"kind": "metrics", "metrics": metrics}
        arrays = []
        baseline = answer["baseline"]
        if (baseline is not None and metrics.get("lock_on_s") is not None
                and has_tremor_motion(_columns(traces)) and has_tremor_motion(_columns(baseline))):
            plot = spectrum_plot(traces, baseline, metrics)
            header["bands_hz"] = plot.bands_hz
            arrays = [("frequency_hz", plot.frequency_hz), ("psd_run_rad2_hz", plot.psd_run_rad2_hz),
                      ("psd_baseline_rad2_hz", plot.psd_baseline_rad2_hz)]
        data = self._sender

        def send() -> None:
            data.join()
            if self._send_error is None:
                self._send(header, arrays, True)

        self._sender = threading.Thread(target=send, name="recording-hand-over-metrics", daemon=True)
        self._sender.start()

    def _send(self, header, arrays, close: bool) -> None:
        t0 = time.perf_counter()
        try:
            _write_frame(self.proc.stdin, header, arrays)
            if close:
                self.proc.stdin.close()
        except BaseException as exc:  # noqa: BLE001 - reported by finish()
            self._send_error = exc
        self.stats["send_s"] = self.stats.get("send_s", 0.0) + time.perf_counter() - t0

    def _messages(self) -> list[dict[str, Any]]:
        """The child's status lines up to its last word ("done" or "error") or its end."""
        out = []
        for line in self.proc.stdout:
            try:
                out.append(json.loads(line))
            except ValueError:
                continue
            if out[-1].get("event") in ("done", "error"):
                break
        return out

    def finish(self) -> Path:
        if self._handed is None:
            raise RecordingError("nothing to record: hand_over was not called")
        t0 = time.perf_counter()
        self.stats["finish_at_s"] = time.monotonic() - self._started
        try:
            self._sender.join()
            events = {m.get("event"): m for m in self._messages()}
            if "done" in events:  # the partial file is complete (whatever the exit status after that)
                self._reap_later()  # its exit (unmapping the SDK) need not hold us up
                child = events["done"].get("timings", {})
                for key in [k for k in child if k.endswith("_at")]:  # monotonic clock: shared by processes
                    child[key + "_s"] = child.pop(key) - self._started
                self.stats["child"] = child
                for text in events["done"].get("warnings", []):
                    warnings.warn(text, stacklevel=3)
                from orthosim.sims.output.recording import commit_recording

                return commit_recording(self.path)
            code = self.proc.wait()
            self._remove_partial()
            if "error" in events:
                err = events["error"]
                raise RecordingError(_explain(self.path, err.get("type", "Error"), err.get("message", ""),
                                              err.get("stage")))
            if "hello" not in events:  # the child never ran our code: write the recording here instead
                reason = f"the writer process did not start (exit status {code}): {self._tail()}"
                fallback = InProcessRecording(self.path, reason=reason, **self._fallback_args)
                fallback.hand_over(*self._handed[0], **self._handed[1])
                if self._metrics is not None:
                    fallback.hand_over_metrics(self._metrics)
                path = fallback.finish()
                self.stats.update(mode="fallback", fallback_reason=reason, child=fallback.stats.get("child"))
                return path
            raise RecordingError(f"{self.path} was not written: the recording writer process stopped "
                                 f"unexpectedly (exit status {code})"
                                 + (f": {self._tail()}" if self._tail() else ""))
        except BaseException:
            self.abort()
            raise
        finally:
            self.stats["wait_s"] = time.perf_counter() - t0
            self._close()

    def abort(self) -> None:
        """Stop the child (if still running) and remove its partial file."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        if self._sender is not None:
            self._sender.join()
        self._remove_partial()
        self._close()

    def _remove_partial(self) -> None:
        from orthosim.sims.output.recording import partial_path

        try:
            os.unlink(partial_path(self.path))
        except FileNotFoundError:
            pass

    def _tail(self, limit: int = 400) -> str:
        try:
            self._log.seek(0)
            lines = [ln.strip() for ln in self._log.read().decode(errors="replace").splitlines() if ln.strip()]
        except (OSError, ValueError):
            return ""
        return lines[-1][-limit:] if lines else ""

    def _reap_later(self) -> None:
        def reap() -> None:
            self.proc.wait()
            self._log.close()

        threading.Thread(target=reap, name="recording-reaper", daemon=True).start()

    def _close(self) -> None:
        for f in (self.proc.stdin, self.proc.stdout):
            try:
                f.close()
            except (OSError, ValueError):
                pass
        if self.proc.returncode is not None:  # else the reaper closes the log
            try:
                self._log.close()
            except OSError:
                pass


def _widen_pipe(stream, size: int = 1 << 20) -> None:
    """Ask for a 1 MiB pipe buffer (Linux; the default is 64 KiB): the hand-over's megabytes then go in
    a few writes and reads instead of dozens, each of which costs the sending and the receiving thread a
    turn at their interpreter's lock. Best effort: the pipe works as it is otherwise."""
    try:
        import fcntl

        fcntl.fcntl(stream.fileno(), fcntl.F_SETPIPE_SZ, size)
    except (ImportError, AttributeError, OSError, ValueError):
        pass


def _explain(path: Path, kind: str, message: str, stage: str | None = None) -> str:
    """The one-line message of a recording that was not written."""
    if stage == "import rerun":
        return (f"{path} was not written: the Rerun SDK cannot be imported ({kind}: {message}); install it "
                f"(pip install rerun-sdk==0.41.0) or run with --no-rrd")
    return f"{path} was not written: {kind}: {message}" if message else f"{path} was not written: {kind}"


def start_recording(path: str | Path, *, scenario_name: str, seed: int, index: int | None = None,
                    tendon: str | None = "cylinder", tremor: bool = False) -> ChildRecording | InProcessRecording:
    """Start writing the recording `path` for a run that is starting now: a `ChildRecording`, or an
    `InProcessRecording` if no child process can be started here. `tremor`: the run has a wearer (the
    child then imports the tremor metrics' module, and scipy with it, while the run simulates)."""
    path = Path(path)
    try:
        return ChildRecording(path, scenario_name=scenario_name, seed=seed, index=index, tendon=tendon,
                              tremor=tremor)
    except (OSError, ValueError, subprocess.SubprocessError) as exc:
        return InProcessRecording(path, scenario_name=scenario_name, seed=seed, index=index, tendon=tendon,
                                  reason=f"cannot start the writer process: {exc}")


# ----------------------------------------------------------------------------------------------------
# Child side

_WARM_UP_XML = """
<mujoco model="warm-up">
  <asset><mesh name="tet" vertex="0 0 0  0.1 0 0  0 0.1 0  0 0 0.1"/></asset>
  <worldbody>
    <geom type="plane" size="1 1 0.1"/>
    <site name="a" pos="0 0 1"/>
    <body name="b" pos="0 0 1">
      <joint type="slide" axis="1 0 0"/>
      <geom type="capsule" size="0.02 0.1"/><geom type="sphere" size="0.03"/>
      <geom type="box" size="0.1 0.1 0.1"/><geom type="cylinder" size="0.02 0.05"/>
      <geom type="ellipsoid" size="0.01 0.02 0.03"/><geom type="mesh" mesh="tet"/>
      <site name="b" pos="0.1 0 0"/>
    </body>
  </worldbody>
  <tendon><spatial name="cylinder"><site site="a"/><site site="b"/></spatial></tendon>
</mujoco>
"""


def _warm_up(stop: threading.Event, tremor: bool = False) -> list[str]:
    """Pay the first-call costs of `write_recording` now, while the parent simulates, rather than after
    the hand-over (~50 ms): first the lazy import of pyarrow.compute (which the write needs anyway),
    and for a `tremor` run the tremor metrics' module (scipy.signal); then, unless `stop` is set by then
    (the data have arrived: writing them is better use of the time), one `write_recording` on a tiny
    model — every panel, every geom type, a tendon, the summary, a spectrum — into a temporary folder
    (Arrow conversions, blueprint, file sink). Returns the stages done."""
    import mujoco
    import pyarrow.compute  # noqa: F401

    from orthosim.sims.output import recording as R
    from orthosim.sims.output.recording_answer import SpectrumPlot

    done = ["pyarrow.compute"]
    if tremor:  # the write needs tremor_metrics.tremor_motion: scipy.signal is imported with it
        import orthosim.sims.output.tremor_metrics  # noqa: F401

        done.append("tremor_metrics")
    if stop.is_set():
        return done
    model = mujoco.MjModel.from_xml_string(_WARM_UP_XML)
    data = mujoco.MjData(model)
    sampler = R.PoseSampler(model, 1.0, 1.0, n_ticks=4)
    cols = {"time_s": np.arange(4) * 1e-3}
    for p in R.PANELS:
        for _, s in p.series:
            cols[s.column] = np.zeros(4)
    cols["other_column"] = np.zeros(4)
    for k in range(4):
        mujoco.mj_forward(model, data)
        sampler.record(k * 1e-3, data)
    with tempfile.TemporaryDirectory(prefix="orthosim-warm-up-") as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        f = np.arange(4.0)
        spectrum = SpectrumPlot(f, f + 1.0, f + 2.0, {"fundamental": (0.5, 1.5)})  # its own: no scipy here
        R.write_recording(Path(tmp) / R.RECORDING_FILENAME, model, cols, sampler, scenario_name="warm-up",
                          seed=0, baseline=cols if tremor else None,  # the tremor motion needs scipy.signal
                          metrics={"lock_on_s": 0.0, "passed": True, "checks": {}},
                          spectrum=spectrum)
    return done + ["tiny write"]


def _child_write(meta: dict[str, Any], arrays: dict[str, np.ndarray], header: dict[str, Any],
                 timings: dict[str, float], receiver: _Receiver | None = None) -> tuple[Path, list[str]]:
    from orthosim.sims.output import recording as R

    model = _model_from_bytes(arrays.pop("model.mjb"))
    traces = {k[len("traces/"):]: v for k, v in arrays.items() if k.startswith("traces/")}
    baseline = {k[len("baseline/"):]: v for k, v in arrays.items() if k.startswith("baseline/")} or None
    poses = None
    if header.get("poses"):
        fields = {k[len("poses/"):]: v for k, v in arrays.items() if k.startswith("poses/")}
        poses = R.Poses(tendon=header.get("tendon"), **fields)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        partial = R.write_recording(meta["path"], model, traces, poses, scenario_name=meta["scenario_name"],
                                    seed=meta["seed"], index=meta["index"], tendon=meta["tendon"],
                                    commit=False, timings=timings, baseline=baseline,
                                    metrics=None if receiver is None else receiver.metrics_result,
                                    spectrum=None if receiver is None else receiver.spectrum_result)
    return partial, [str(w.message) for w in caught]


class _Receiver(threading.Thread):
    """Reads the data frame as soon as the parent sends it (the pipe never makes the parent's sender
    wait for our imports), and tells whether it has arrived; then the metrics frame, if one is to
    follow."""

    def __init__(self, stdin):
        super().__init__(name="recording-receiver", daemon=True)
        self.stdin, self.frame, self.error, self.at = stdin, None, None, None
        self.metrics, self.spectrum, self.metrics_error = None, None, None
        self.arrived, self.metrics_arrived = threading.Event(), threading.Event()

    def run(self) -> None:
        try:
            self.frame = _read_frame(self.stdin)
        except BaseException as exc:  # noqa: BLE001 - re-raised by the main thread
            self.error = exc
        self.at = time.monotonic()
        self.arrived.set()
        try:
            if self.frame is not None and self.frame[0].get("metrics"):
                frame = _read_frame(self.stdin)
                if frame is None:
                    raise EOFError("the parent closed the pipe before sending the metrics")
                header, arrays = frame
                self.metrics = header["metrics"]
                if "frequency_hz" in arrays:
                    from orthosim.sims.output.recording_answer import SpectrumPlot

                    self.spectrum = SpectrumPlot(bands_hz={k: tuple(v) for k, v in header["bands_hz"].items()},
                                                 **arrays)
        except BaseException as exc:  # noqa: BLE001 - re-raised by the main thread
            self.metrics_error = exc
        self.metrics_arrived.set()

    def result(self):
        self.arrived.wait()
        if self.error is not None:
            raise self.error
        return self.frame

    def metrics_result(self) -> dict[str, Any]:
        self.metrics_arrived.wait()
        if self.metrics_error is not None:
            raise self.metrics_error
        return self.metrics

    def spectrum_result(self):
        self.metrics_result()
        return self.spectrum


def main() -> int:
    """The child: see the module doc. Exit status 0 (done, or the parent gave up), 1 (error: reported)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle: it stops us
    status = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)  # anything else printed goes to the log, never into the status channel
    sys.stdout = sys.stderr

    def say(event: str, **info) -> None:
        status.write(json.dumps(dict(info, event=event)) + "\n")

    stdin = sys.stdin.buffer
    say("hello", pid=os.getpid())
    stage = "start"
    try:
        start = _read_frame(stdin)
        if start is None:
            return 0
        meta = start[0]
        receiver = _Receiver(stdin)
        receiver.start()
        timings: dict[str, Any] = {"hello_at": time.monotonic()}
        t = time.perf_counter()
        stage = "import rerun"
        import rerun  # noqa: F401 - the SDK's fixed cost, paid while the parent simulates

        stage = "import"
        from orthosim.sims.output import recording  # noqa: F401 - and mujoco with it

        timings["import_s"] = time.perf_counter() - t
        t = time.perf_counter()  # (its tiny write only while the parent is still simulating)
        try:
            timings["warm_up"] = _warm_up(receiver.arrived, bool(meta.get("tremor")))
        except Exception as exc:  # noqa: BLE001 - only an optimisation: the real write will tell
            timings["warm_up_error"] = f"{type(exc).__name__}: {exc}"
        timings["warm_up_s"] = time.perf_counter() - t
        timings["ready_at"] = time.monotonic()
        say("ready")
        stage = "receive"
        data = receiver.result()
        if data is None:
            return 0
        header, arrays = data
        timings["data_at"] = receiver.at
        t = time.perf_counter()
        write: dict[str, float] = {}
        stage = "write"
        partial, caught = _child_write(meta, arrays, header, write, receiver if header.get("metrics") else None)
        timings["write_s"] = time.perf_counter() - t
        timings["write"] = write
        timings["done_at"] = time.monotonic()
        timings["cpu_s"] = sum(os.times()[:2])  # user + system, all threads, since the child started
        try:
            say("done", partial=str(partial), timings=timings, warnings=caught)
        except BrokenPipeError:  # the parent is gone: nobody will rename the file
            os.unlink(partial)
        return 0
    except BaseException as exc:  # noqa: BLE001 - reported to the parent, which raises it
        try:
            say("error", type=type(exc).__name__, message=str(exc), stage=stage)
        except OSError:  # the parent is gone: nobody else will remove a partial file
            if stage == "write":
                from orthosim.sims.output.recording import partial_path

                with contextlib.suppress(OSError):
                    os.unlink(partial_path(meta["path"]))
        return 1


if __name__ == "__main__":
    code = main()
    sys.stderr.flush()
    os._exit(code)  # no interpreter teardown (tens of ms of module and SDK clean-up): the file is closed
