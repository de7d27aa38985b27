"""The compiled (numba) implementation reproduces the golden outputs recorded from the numpy one.

tests/data/make_golden.py recorded, before the numba kernels replaced the numpy code, seeded input
sequences and their outputs: the model functions (eq. 1–15), eq. 17, the three controllers over 200
ticks at B = 3 (commands, desired pressures, clip flags, integrators, backstepping diagnostics) and the
sensors. Tolerance: 1e-13 relative for the model functions, 1e-10 for the rest, each with an absolute
floor of the same relative size times the array's largest magnitude (values that cancel to ~0, e.g.
e1 = P − Pd, carry the rounding of their terms, not of themselves). Boolean outputs must match exactly.
"""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from orthosim import actuator as pn
from orthosim.control import make_controller
from orthosim.control.types import Measurement, Reference

sys.path.insert(0, str(Path(__file__).resolve().parent / "data"))
import make_golden as golden  # noqa: E402

DATA = Path(__file__).resolve().parent / "data"


def _load(name):
    with np.load(DATA / f"golden_{name}.npz") as f:
        return {k: f[k] for k in f.files}


def _inputs(d):
    return {k[3:]: v for k, v in d.items() if k.startswith("in_")}


def _close(got, want, rtol, name):
    got, want = np.asarray(got), np.asarray(want)
    assert got.shape == want.shape, name
    if want.dtype == bool:
        assert np.array_equal(got, want), f"{name}: {np.argwhere(got != want)[:5]}"
        return
    finite = np.isfinite(want)
    assert np.array_equal(np.isfinite(got), finite), name
    scale = np.abs(want[finite]).max() if finite.any() else 0.0
    np.testing.assert_allclose(got[finite], want[finite], rtol=rtol, atol=rtol * scale, err_msg=name)


@pytest.mark.parametrize("which", ["default", "alt"])
def test_model_functions_match_golden(which):
    d = _load("model")
    got = golden.run_model(_inputs(d), golden.P if which == "default" else golden.P_ALT)
    for k, v in got.items():
        _close(v, d[f"{which}_{k}"], 1e-13, k)


@pytest.mark.parametrize("which", ["default", "alt"])
def test_desired_pressures_match_golden(which):
    d = _load("desired")
    got = golden.run_desired(_inputs(d), *((golden.P,) if which == "default" else (golden.P_ALT, 5e3)))
    for k, v in got.items():
        _close(v, d[f"{which}_{k}"], 1e-10, k)


CASES = {
    "backstepping": ("backstepping", golden.P, {}),
    "smc": ("smc", golden.P, {}),
    "pi": ("pi", golden.P, {}),
    "backstepping_alt": ("backstepping", golden.P_ALT, dict(alpha_in=1.4, alpha_volume=1.2,
                                                            pressure_margin_pa=3e3, mu_floor_fraction=0.2)),
    "backstepping_nolambda": ("backstepping", golden.P, dict(lambda_1_s=0.0)),
    "smc_alt": ("smc", golden.P_ALT, dict(lambda_1_s=0.0, alpha_out=1.3)),
    "pi_alt": ("pi", golden.P_ALT, dict(pressure_margin_pa=1e4, kp_per_pa=2e-5)),
}


@pytest.mark.parametrize("case", list(CASES))
def test_controllers_match_golden(case):
    d = _load("controllers")
    kind, params, opts = CASES[case]
    got = golden.run_controller(kind, _inputs(d), params, **opts)
    want = {k[len(case) + 1:]: v for k, v in d.items() if k.startswith(case + "_")
            and not k[len(case) + 1:].startswith(("alt_", "nolambda_"))}
    assert set(got) == set(want)
    for k, v in got.items():
        _close(v, want[k], 1e-10, f"{case}.{k}")


@pytest.mark.parametrize("config", list(golden.SENSOR_CONFIGS))
def test_sensors_match_golden(config):
    d = _load("sensors")
    got = golden.run_sensors(config, _inputs(d))
    for k, v in got.items():
        _close(v, d[f"{config}_{k}"], 1e-10, k)


def test_step_returns_fresh_arrays_and_keeps_the_protocol():
    """Outputs must not alias across ticks (callers keep them, e.g. tests/python_plant.py)."""
    for kind in ("backstepping", "smc", "pi"):
        c = make_controller(kind, pn.PneumaticParams(), 5e-4, batch_size=2)
        m = Measurement(0.0, np.full((2, 2), 2.5e5), np.zeros(2), np.zeros(2), np.zeros(2))
        r = Reference(*(np.full(2, v) for v in (1.0, 0.0, 0.0, 1100.0, 0.0, 0.0)))
        a, b = c.step(m, r), c.step(m, r)
        assert a.valve_command is not b.valve_command and a.pressure_desired_pa is not b.pressure_desired_pa
        assert a.valve_command.shape == (2, 2) and a.clipped.shape == (2,) and a.clipped.dtype == bool


def test_step_broadcasts_scalar_references_and_rejects_a_wrong_batch():
    c = make_controller("backstepping", pn.PneumaticParams(), 5e-4, batch_size=2)
    m = Measurement(0.0, np.full((2, 2), 2.5e5), np.zeros(2), np.zeros(2), np.zeros(2))
    full = c.step(m, Reference(*(np.full(2, v) for v in (1.0, 0.0, 0.0, 1100.0, 0.0, 0.0))))
    c.reset(2)
    scalar = c.step(m, Reference(1.0, 0.0, 0.0, 1100.0, 0.0, 0.0))
    np.testing.assert_array_equal(full.valve_command, scalar.valve_command)
    with pytest.raises(ValueError, match="batch"):
        c.step(Measurement(0.0, np.full((3, 2), 2.5e5), np.zeros(3), np.zeros(3), np.zeros(3)),
               Reference(1.0, 0.0, 0.0, 1100.0, 0.0, 0.0))


def test_importing_the_actuator_or_mujoco_does_not_import_numba():
    code = ("import sys, mujoco, orthosim.actuator; "
            "assert 'numba' not in sys.modules, 'numba imported'; "
            "orthosim.actuator.PneumaticParams; print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and "ok" in out.stdout, out.stderr


def test_controller_kernels_are_keyed_on_the_sources_they_inline():
    """numba's cache only watches the defining file; the kernels close over a digest of every file
    they inline so that an edit to any of them recompiles (docs/control.md §Speed)."""
    from orthosim.actuator import kernels
    from orthosim.control import backstepping, baselines, desired, line, observer, predictor

    step = kernels.sources_digest(kernels, desired, line, observer, predictor, backstepping)
    want = {
        backstepping._STEP_KERNELS[0]: [step, False],
        backstepping._STEP_KERNELS[1]: [step, True],
        baselines._smc_kernel: [kernels.sources_digest(kernels, desired, backstepping, baselines)],
        baselines._pi_kernel: [kernels.sources_digest(kernels, desired, backstepping, baselines)],
    }
    for kernel, cells_wanted in want.items():
        cells = [c.cell_contents for c in kernel.py_func.__closure__]
        assert cells == cells_wanted
