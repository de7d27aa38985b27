"""Wall and CPU time of `orthosim run SCENARIO --no-rrd` on a cold numba cache, the warm run beside it,
and the cold run's compile time per kernel.

A cold run compiles every kernel the run calls (numba, `cache=True`); the warm run repeats the command on
the cache the cold one wrote. Each repeat gets a fresh NUMBA_CACHE_DIR in a temporary folder (never the
cache beside the sources, which other runs share); the times are the best of `--repeats` (the minimum is
the estimate least disturbed by other load on a shared machine), CPU = user + sys of the child process.
`--kernels` adds one more cold run that reports, per top-level kernel, the seconds of its compile
(nested kernels included: numba's `numba:compile` events).

    python benchmarks/cold_run.py [SCENARIO] [--repeats N] [--kernels]

Measured 2026-12-18, tremor-severe (its baseline included), editable install, this 2-core machine
shared with another process: cold 24.0 s wall, 24.7 s CPU; warm 6.5 s wall, 7.1 s CPU. The cold run's
kernels compile in 16.5 s: backstepping_step 5.1 (its callees are inlined in numba's IR:
actuator/kernels.py, "Reference counts"), _command 3.0, _wflc_track 1.8, _observe 1.2, _suppress_step
1.2, _front_sample 0.8, _desired_loop 0.7, eleven more 0.1–0.4 s each (numba's one-time start-up and
its first complex kernel inside these).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

#: Runs the command in a child Python and prints the top-level compile seconds per kernel as JSON.
_KERNEL_TIMES = """
import json, sys, time
from numba.core import event
times, depth = {}, [0]
class Listener(event.Listener):
    def on_start(self, ev):
        if depth[0] == 0:
            self.t0 = time.perf_counter()
        depth[0] += 1
    def on_end(self, ev):
        depth[0] -= 1
        if depth[0] == 0:
            name = ev.data["dispatcher"].py_func.__qualname__.split(".")[-1]
            times.setdefault(name, []).append(time.perf_counter() - self.t0)
event.register("numba:compile", Listener())
from orthosim.sims import cli
cli.main(sys.argv[1:])
print("KERNELS " + json.dumps(times))
"""


def _run(args: list[str], cache: str, code: str | None = None) -> tuple[float, float, str]:
    """(wall s, user + sys CPU s, stdout) of one child `orthosim ARGS` on the numba cache folder `cache`."""
    env = {**os.environ, "NUMBA_CACHE_DIR": cache}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    cmd = [sys.executable, "-c", code, *args] if code else [sys.executable, "-m", "orthosim.sims.cli", *args]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True).stdout
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="tremor-severe")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--kernels", action="store_true", help="also the compile time per kernel")
    opts = parser.parse_args()
    cold, warm = [], []
    with tempfile.TemporaryDirectory(prefix="orthosim-cold-") as tmp:
        command = ["run", opts.scenario, "--no-rrd", "--out", os.path.join(tmp, "out")]
        for i in range(opts.repeats):
            cache = os.path.join(tmp, f"cache{i}")
            cold.append(_run(command, cache)[:2])
            warm.append(_run(command, cache)[:2])
        if opts.kernels:
            *_, out = _run(command, os.path.join(tmp, "cache-kernels"), _KERNEL_TIMES)
            times = json.loads(out.rsplit("KERNELS ", 1)[1])
    print(f"orthosim run {opts.scenario} --no-rrd, best of {opts.repeats} (wall s, user + sys s)")
    for name, runs in (("cold", cold), ("warm", warm)):
        print(f"{name}: {min(w for w, _ in runs):6.2f} wall {min(c for _, c in runs):6.2f} CPU   "
              f"(all: {', '.join(f'{w:.2f}' for w, _ in runs)})")
    if opts.kernels:
        rows = sorted(((sum(t), name, len(t)) for name, t in times.items()), reverse=True)
        print(f"compile, cold run: {sum(r[0] for r in rows):.2f} s over {len(rows)} kernels")
        for total, name, n in rows:
            print(f"  {total:6.2f} s  {name}" + (f" ({n} signatures)" if n > 1 else ""))


if __name__ == "__main__":
    main()
