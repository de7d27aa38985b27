"""Worker processes for independent simulations: results in input order (`orthosim check`, `orthosim
montecarlo`), and the process pool behind `orthosim tune`'s local executor."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any


def _worker_init(warm_up: Callable[..., Any] | None = None, warm_args: tuple = ()) -> None:
    """Workers leave Ctrl-C to the parent (which terminates them): no tracebacks from every worker."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if warm_up is not None:
        warm_up(*warm_args)


def run_ordered(fn: Callable[[Any], Any], items: Sequence[Any], results: list, jobs: int, *,
                report: Callable[[int], None], crash: Callable[[int, BaseException], Any]) -> None:
    """Fill `results[i] = fn(items[i])` for every i, here (jobs == 1) or in `jobs` spawned processes.

    `report(i)` is called as each result arrives; a worker that dies (killed by the OS, …) gives
    `results[i] = crash(i, exc)`. `results` is filled in place, so a caller that catches
    KeyboardInterrupt (or any exception, re-raised after the workers are terminated) still sees what
    finished."""
    if jobs <= 1:
        for i, item in enumerate(items):
            results[i] = fn(item)
            report(i)
        return
    from concurrent.futures import FIRST_COMPLETED, wait

    pool = process_pool(jobs)
    try:
        futures = {pool.submit(fn, item): i for i, item in enumerate(items)}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in sorted(done, key=lambda f: futures[f]):
                i = futures[f]
                try:
                    results[i] = f.result()
                except Exception as exc:  # noqa: BLE001 — a worker died
                    results[i] = crash(i, exc)
                report(i)
    except BaseException:
        terminate(pool)
        raise
    pool.shutdown(wait=True)


def process_pool(workers: int, warm_up: Callable[..., Any] | None = None, warm_args: tuple = ()):
    """A `concurrent.futures.ProcessPoolExecutor` of `workers` spawned processes (`spawn`, not `fork`:
    no fork of a process holding MuJoCo or thread pools) that leave Ctrl-C to the parent; each runs
    `warm_up(*warm_args)` (a top-level function) once when it starts, before any task."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    return ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_worker_init, initargs=(warm_up, warm_args))


def terminate(pool) -> None:
    """Stop a process pool now: its workers are killed, pending work is cancelled."""
    for p in list((getattr(pool, "_processes", None) or {}).values()):
        p.terminate()
    pool.shutdown(wait=False, cancel_futures=True)
