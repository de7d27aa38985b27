"""Loading the compiled plugin `orthosim.pneumatic` into MuJoCo.

`load` is the target of the `mujoco.plugins` entry point (pyproject.toml). MuJoCo calls it while
`import mujoco` is still running, so this module is a leaf: it imports nothing of orthosim and imports
mujoco only inside functions (by then `sys.modules["mujoco"]` exists and its functions are bound).
Loading happens at most once per process.

Before loading, the MuJoCo version the library was compiled against (recorded by CMake in
`pneumatic_build.json` beside the library) is compared with the running MuJoCo. On a mismatch the
library is NOT loaded -- its view of mjModel/mjData would be wrong -- and `load` raises
`PluginVersionMismatch`, which MuJoCo reports as a RuntimeWarning during `import mujoco`.
"""

from __future__ import annotations

import json
import os
import sys

PLUGIN_NAME = "orthosim.pneumatic"
LIBRARY_NAMES = ("liborthosim_pneumatic.so", "liborthosim_pneumatic.dylib", "orthosim_pneumatic.dll")
BUILD_INFO_NAME = "pneumatic_build.json"

_loaded_path: str | None = None
_load_error: str | None = None


class PluginVersionMismatch(RuntimeError):
    """The plugin was compiled against a different MuJoCo version than the one running."""


def _package_dirs() -> list[str]:
    """Folders of the orthosim.actuator package (in an editable install: repo and site-packages)."""
    module = sys.modules.get("orthosim.actuator")
    paths = list(getattr(module, "__path__", []) or [])
    if not paths:
        import importlib.util

        try:
            spec = importlib.util.find_spec("orthosim.actuator")
        except (ImportError, ValueError):
            spec = None
        if spec is not None and spec.submodule_search_locations is not None:
            paths = list(spec.submodule_search_locations)
    here = os.path.dirname(os.path.abspath(__file__))
    if here not in paths:
        paths.append(here)
    return paths


def library_path() -> str | None:
    """Absolute path of the compiled plugin library, or None when it is not installed."""
    for folder in _package_dirs():
        for name in LIBRARY_NAMES:
            candidate = os.path.join(folder, name)
            if os.path.isfile(candidate):
                return os.path.abspath(candidate)
    return None


def _read_build_info(library: str) -> dict:
    path = os.path.join(os.path.dirname(library), BUILD_INFO_NAME)
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except (OSError, ValueError) as err:
        raise PluginVersionMismatch(
            f"{PLUGIN_NAME}: cannot read {path} ({err}), so the MuJoCo version the plugin was built "
            "against is unknown; the plugin was not loaded. Reinstall orthosim "
            "(`pip install --force-reinstall orthosim`, or `pip install -e .` in a checkout)."
        ) from None


def built_against() -> str | None:
    """MuJoCo version the installed library was compiled against, or None when not installed."""
    library = library_path()
    if library is None:
        return None
    try:
        return str(_read_build_info(library).get("mujoco_version"))
    except PluginVersionMismatch:
        return None


def check_version(built: str, running: str) -> None:
    """Raise PluginVersionMismatch unless the built-against and running versions are the same."""
    if built != running:
        raise PluginVersionMismatch(
            f"{PLUGIN_NAME} was built against MuJoCo {built} but MuJoCo {running} is running; the "
            "plugin was not loaded (struct layouts change between MuJoCo releases). Reinstall "
            "orthosim in this environment so it is rebuilt and its pinned MuJoCo is installed: "
            "`pip install --force-reinstall orthosim` (or `pip install -e .` in a checkout)."
        )


def load() -> None:
    """Register `orthosim.pneumatic` with MuJoCo; idempotent. Entry-point target.

    Raises FileNotFoundError when the library is not installed and PluginVersionMismatch when it
    was built against another MuJoCo version (in both cases nothing is loaded).
    """
    global _loaded_path, _load_error
    if _loaded_path is not None:
        return
    library = library_path()
    if library is None:
        _load_error = (
            f"{PLUGIN_NAME}: compiled library ({LIBRARY_NAMES[0]}) not found in "
            f"{os.pathsep.join(_package_dirs())}; install orthosim with pip so it is built"
        )
        raise FileNotFoundError(_load_error)
    import mujoco  # noqa: PLC0415  (deferred: this runs during `import mujoco`)

    try:
        info = _read_build_info(library)
        check_version(str(info.get("mujoco_version")), mujoco.mj_versionString())
    except PluginVersionMismatch as err:
        _load_error = str(err)
        raise
    mujoco.mj_loadPluginLibrary(library)
    _loaded_path = library
    _load_error = None


def is_registered() -> bool:
    """Whether this process has loaded the plugin library into MuJoCo."""
    return _loaded_path is not None


def load_error() -> str | None:
    """Why the last `load` did not register the plugin (None if it did or was never tried)."""
    return _load_error


def probe() -> tuple[bool, str]:
    """Compile a minimal model that uses the plugin: (True, "") if it works, else (False, reason).

    Imports mujoco (which runs the entry point).
    """
    import mujoco  # noqa: PLC0415

    try:
        mujoco.MjModel.from_xml_string(PROBE_MJCF)
    except ValueError as err:
        reason = str(err).strip()
        if _load_error:
            reason = f"{_load_error} ({reason})"
        return False, reason
    return True, ""


#: The smallest model using the plugin: a slider on a 50.8 mm stroke tendon between two sites.
PROBE_MJCF = """
<mujoco model="orthosim_pneumatic_probe">
  <extension>
    <plugin plugin="orthosim.pneumatic">
      <instance name="cylinder"/>
    </plugin>
  </extension>
  <worldbody>
    <site name="anchor" pos="0 0 0"/>
    <body name="piston" pos="0.1 0 0">
      <joint name="slide" type="slide" axis="1 0 0"/>
      <geom type="sphere" size="0.01" mass="0.1"/>
      <site name="rod_end"/>
    </body>
  </worldbody>
  <tendon>
    <spatial name="cylinder" limited="true" range="0.0746 0.1254">
      <site site="anchor"/>
      <site site="rod_end"/>
    </spatial>
  </tendon>
  <actuator>
    <plugin name="chamber_a" instance="cylinder" tendon="cylinder" actdim="3" ctrlrange="-1 1"/>
    <plugin name="chamber_b" instance="cylinder" tendon="cylinder" actdim="3" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
"""
