"""µs per controller step (and per sensor measure) for B = 1 and B = 256, and the cost of numba's
first call (compile) versus a later process (machine code loaded from numba's cache).

    python benchmarks/controller_step.py            # per-step timings, best of 5
    python benchmarks/controller_step.py --first    # also: cold compile vs cached first call
"""

import os
import subprocess
import sys
import tempfile
import timeit

import numpy as np

from orthosim.actuator import PneumaticParams
from orthosim.control import SensorConfig, SensorSuite, make_controller
from orthosim.control.types import Measurement, Reference

P = PneumaticParams()
DT = 5e-4
#: (label, kind, options); "bs predict 1": the backstepping with its delay predictor one tick ahead
CONTROLLERS = (("backstepping", "backstepping", {}), ("bs predict 1", "backstepping", {"predict_ticks": 1}),
               ("smc", "smc", {}), ("pi", "pi", {}))

FIRST_CALL = """
import time
t0 = time.perf_counter()
import numpy as np
from orthosim.actuator import PneumaticParams
from orthosim.control import SensorConfig, SensorSuite, make_controller
from orthosim.control.types import Measurement, Reference
t1 = time.perf_counter()
P = PneumaticParams()
m = Measurement(0.0, np.full((1, 2), 2.5e5), np.zeros(1), np.zeros(1), np.zeros(1))
r = Reference(*(np.full(1, v) for v in (4.0, 200.0, -3000.0, 1100.0, 500.0, -1000.0)))
for kind in ("backstepping", "smc", "pi"):
    make_controller(kind, P, 5e-4).step(m, r)
SensorSuite(SensorConfig(), 5e-4, 1).measure(0.0, m.pressure_pa, m.position_m)
t2 = time.perf_counter()
print(f"{t1 - t0:.2f} {t2 - t1:.2f}")
"""


def first_call() -> None:
    """Fresh processes with an empty numba cache (compile), then the same cache again (load)."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for label in ("cold (compile)", "warm (cache) ", "warm (cache) "):
            out = subprocess.run([sys.executable, "-c", FIRST_CALL], env=env, capture_output=True,
                                 text=True, check=True).stdout.split()
            print(f"first call, {label}: imports {out[0]} s, params + 3 controllers + sensors "
                  f"first step {out[1]} s")


def per_step() -> None:
    for b in (1, 256):
        rng = np.random.default_rng(0)
        meas = Measurement(0.0, rng.uniform(2e5, 4e5, (b, 2)), np.zeros(b), np.zeros(b), np.zeros(b))
        ref = Reference(*(np.full(b, v) for v in (4.0, 200.0, -3000.0, 1100.0, 500.0, -1000.0)))
        n = 3000 if b == 1 else 500
        for label, kind, opts in CONTROLLERS:
            c = make_controller(kind, P, DT, batch_size=b, **opts)
            c.step(meas, ref)
            best = min(timeit.repeat(lambda: c.step(meas, ref), number=n, repeat=5)) / n
            print(f"{label:13s} B={b:4d}: {best * 1e6:8.1f} µs/step  ({best * 1e6 / b:7.2f} µs per cylinder)")
        s = SensorSuite(SensorConfig(), DT, b, seed=0)
        p, x = meas.pressure_pa, meas.position_m
        best = min(timeit.repeat(lambda: s.measure(0.0, p, x), number=n, repeat=5)) / n
        print(f"{'sensors':13s} B={b:4d}: {best * 1e6:8.1f} µs/step")


if __name__ == "__main__":
    per_step()
    if "--first" in sys.argv[1:]:
        first_call()
