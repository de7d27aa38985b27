"""Ctrl-C for `orthosim` run as a program: a KeyboardInterrupt where the command can handle it.

Python raises KeyboardInterrupt in whatever Python code runs when SIGINT arrives. Three places go wrong:
an extension module's initialisation (pybind11's in mujoco and scipy turns it into `ImportError:
initialization failed`, which a library that falls back on ImportError swallows, leaving half-registered
types that fail the next import); source text run by exec() or eval() (dataclasses and namedtuple make
their methods so: CPython then remembers the interrupt as unhandled even when it is caught, and
`python -m` ends killed by SIGINT whatever the exit status); and a call from C into Python (a ctypes
callback such as llvmlite's object cache, a `__del__`: Python prints the exception as "ignored" and
runs on).

`install()` puts in a SIGINT handler that raises KeyboardInterrupt as Python's own does, except in the
first two places, where it delivers the interrupt again `RETRY_S` later, until it lands elsewhere (tens
of ms at most), and an unraisable-exception hook that delivers again an interrupt that a call from C
swallowed. Once the command has returned, the caller sets `ending` (an assignment: no call, where a
pending interrupt would be raised first) and calls `end()`: SIGINT then ends the process at once, as
for a program that handles none (the shell's status 130), so it cannot interrupt Python's shutdown
(atexit callbacks) with a traceback. Only the interpreter's own start-up (before orthosim's first line
runs) is outside its reach.
"""

from __future__ import annotations

import _imp
import _thread
import signal
import sys
import threading

RETRY_S = 0.01
ending = False  # the command has returned: an interrupt has nothing left to stop
_EXTENSION_INIT = (_imp.create_dynamic, _imp.exec_dynamic)  # what importlib calls to load a C extension


def _not_here(frame) -> bool:
    """The interrupt must not be raised in this frame: it runs exec'd or eval'd source text, or an
    extension module initialises in it or in one of its callers (importlib calls `_imp.create_dynamic`
    / `exec_dynamic` through `_call_with_frames_removed(f, ...)`)."""
    if frame is not None and frame.f_code.co_filename == "<string>" and frame.f_code.co_name == "<module>":
        return True
    while frame is not None:
        if frame.f_code.co_name == "_call_with_frames_removed":
            f = frame.f_locals.get("f")
            if f is _EXTENSION_INIT[0] or f is _EXTENSION_INIT[1]:
                return True
        frame = frame.f_back
    return False


def _deliver_later() -> None:
    timer = threading.Timer(RETRY_S, _thread.interrupt_main)  # as if SIGINT arrived again
    timer.daemon = True
    timer.start()


def _on_sigint(signum, frame) -> None:
    if ending:
        return
    if _not_here(frame):
        _deliver_later()
        return
    raise KeyboardInterrupt


def install() -> None:
    """The SIGINT handler and the unraisable-exception hook above, for the rest of the process (call
    from the main thread)."""
    previous = sys.unraisablehook

    def hook(unraisable) -> None:
        if isinstance(unraisable.exc_value, KeyboardInterrupt):
            _deliver_later()
        else:
            previous(unraisable)

    sys.unraisablehook = hook
    signal.signal(signal.SIGINT, _on_sigint)


def end() -> None:
    """SIGINT's default action (the process ends, killed by SIGINT) for the rest of the process."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
