"""The compiled plugin registers through the `mujoco.plugins` entry point, in a fresh process, in
either import order, at most once, and refuses to load against another MuJoCo version."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import run_python
from rigs import pneumatic_mjcf

GOOD = pneumatic_mjcf()


def _check(proc: subprocess.CompletedProcess[str]) -> str:
    assert proc.returncode == 0, f"stdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
    return proc.stdout


def test_import_mujoco_then_compile():
    out = _check(run_python(f"""
import mujoco
m = mujoco.MjModel.from_xml_string({GOOD!r})
d = mujoco.MjData(m)
mujoco.mj_step(m, d)
print("na", m.na, "nu", m.nu)
"""))
    assert "na 6 nu 2" in out


def test_import_orthosim_first_then_compile():
    out = _check(run_python(f"""
import sys
import orthosim.actuator
assert "mujoco" not in sys.modules, "orthosim.actuator must not import mujoco"
import mujoco
from orthosim.actuator import _registration as reg
assert reg.is_registered(), reg.load_error()
m = mujoco.MjModel.from_xml_string({GOOD!r})
print("ok", m.nu)
"""))
    assert "ok 2" in out


def test_load_is_idempotent():
    out = _check(run_python(f"""
import mujoco
from orthosim.actuator import _registration as reg
path = reg.library_path()
for _ in range(3):
    reg.load()
mujoco.mj_loadAllPluginLibraries  # noqa: B018 (exists)
m = mujoco.MjModel.from_xml_string({GOOD!r})
print("registered", reg.is_registered(), path is not None)
"""))
    assert "registered True True" in out


def test_registration_module_is_a_leaf():
    """The entry-point target must not import mujoco at module level (it runs inside `import mujoco`)."""
    _check(run_python("""
import sys
import orthosim.actuator._registration as reg
assert "mujoco" not in sys.modules
assert reg.library_path() is not None
assert not reg.is_registered()
"""))


def test_library_beside_build_info():
    from orthosim.actuator import _registration as reg

    lib = reg.library_path()
    assert lib is not None and Path(lib).is_file()
    assert (Path(lib).parent / reg.BUILD_INFO_NAME).is_file()
    import mujoco

    assert reg.built_against() == mujoco.mj_versionString()


def test_version_mismatch_refuses_to_load():
    out = _check(run_python(f"""
import warnings
import orthosim.actuator._registration as reg
real = reg._read_build_info
reg._read_build_info = lambda lib: dict(real(lib), mujoco_version="3.9.9")
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    import mujoco
messages = [str(w.message) for w in caught]
assert not reg.is_registered()
assert any("built against MuJoCo 3.9.9" in s and mujoco.mj_versionString() in s
           and "einstall orthosim" in s for s in messages), messages
try:
    mujoco.MjModel.from_xml_string({GOOD!r})
except ValueError as err:
    print("refused:", err)
else:
    raise SystemExit("compiled a model although the plugin should not be loaded")
"""))
    assert "refused:" in out


def test_check_version_message():
    from orthosim.actuator import _registration as reg

    reg.check_version("4.0.1", "4.0.1")
    with pytest.raises(reg.PluginVersionMismatch, match=r"built against MuJoCo 4\.0\.1 .*MuJoCo 4\.1\.0"):
        reg.check_version("4.0.1", "4.1.0")


def test_steps_and_fills_to_supply():
    """Smoke test: supply open on chamber a with the piston blocked reaches supply pressure."""
    import mujoco
    import numpy as np

    m = mujoco.MjModel.from_xml_string(pneumatic_mjcf(blocked=True))
    d = mujoco.MjData(m)
    d.ctrl[:] = [1.0, -1.0]
    mujoco.mj_step(m, d, nstep=5000)
    assert d.act[0] == pytest.approx(6.0e5 - 101325, rel=1e-6)
    assert d.act[1] == pytest.approx(1.0, abs=1e-9)
    assert d.act[2] > 0
    assert d.act[3] == pytest.approx(0.0, abs=1e-6)
    area_a = np.pi * 9.3e-3**2 / 4
    assert d.actuator_force[0] == pytest.approx(d.act[0] * area_a, rel=1e-12)


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "orthosim.sims.cli", *args],
                          capture_output=True, text=True, timeout=120, check=False)


def test_cli_version():
    proc = _cli("--version")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "orthosim 0.1.0"


def test_cli_info_says_registered():
    proc = _cli("info")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "orthosim.pneumatic: registered" in proc.stdout
    assert "mujoco 4.0.1" in proc.stdout
    assert "liborthosim_pneumatic" in proc.stdout


def test_cli_bad_usage_exits_2_without_traceback():
    proc = _cli("no-such-command")
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr


@pytest.mark.skipif(shutil.which("orthosim") is None and not (Path(sys.executable).parent / "orthosim").exists(),
                    reason="console script not installed")
def test_console_script():
    script = Path(sys.executable).parent / "orthosim"
    exe = str(script) if script.exists() else shutil.which("orthosim")
    proc = subprocess.run([exe, "info"], capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "orthosim.pneumatic: registered" in proc.stdout
