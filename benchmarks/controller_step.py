"""µs per controller step (and per sensor measure) for B = 1 and B = 256.

    PYTHONPATH=<orthosim namespace> python benchmarks/controller_step.py
"""

import timeit

import numpy as np

from orthosim.actuator import PneumaticParams
from orthosim.control import SensorConfig, SensorSuite, make_controller
from orthosim.control.types import Measurement, Reference

P = PneumaticParams()
DT = 5e-4

for b in (1, 256):
    rng = np.random.default_rng(0)
    meas = Measurement(0.0, rng.uniform(2e5, 4e5, (b, 2)), np.zeros(b), np.zeros(b), np.zeros(b))
    ref = Reference(*(np.full(b, v) for v in (4.0, 200.0, -3000.0, 1100.0, 500.0, -1000.0)))
    n = 3000 if b == 1 else 500
    for kind in ("backstepping", "smc", "pi"):
        c = make_controller(kind, P, DT, batch_size=b)
        c.step(meas, ref)
        best = min(timeit.repeat(lambda: c.step(meas, ref), number=n, repeat=5)) / n
        print(f"{kind:13s} B={b:4d}: {best * 1e6:8.1f} µs/step  ({best * 1e6 / b:7.2f} µs per cylinder)")
    s = SensorSuite(SensorConfig(), DT, b, seed=0)
    p, x = meas.pressure_pa, meas.position_m
    best = min(timeit.repeat(lambda: s.measure(0.0, p, x), number=n, repeat=5)) / n
    print(f"{'sensors':13s} B={b:4d}: {best * 1e6:8.1f} µs/step")
