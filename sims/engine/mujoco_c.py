"""libmujoco's C functions, callable from numba-compiled (nopython) code.

The functions are declared by their C names (`numba.types.ExternalFunction`) and resolved when the
compiled code is linked, in the `libmujoco.so` of the installed `mujoco` package (the library the
`mujoco` module itself runs on: one MuJoCo, one plugin registry). Declared by name rather than as
ctypes pointers, the calling kernels stay cacheable (numba's `cache=True` refuses code that embeds a
function's address). Pointers travel as integers: `MjModel._address`, `MjData._address`, an array's
`.ctypes.data` (`intp`, the same register as a pointer in the C calling convention).

    mj_step(m, d), mj_step1(m, d), mj_step2(m, d), mj_fwdPosition(m, d), mj_fwdVelocity(m, d)
    mj_getState(m, d, out, STATE_TIME): data.time into out[0]

and `replay`, physics alone under given commands (benchmarks/closed_loop.py).
"""

from __future__ import annotations

from pathlib import Path

import mujoco
from llvmlite import binding as _llvm
from numba import types

from orthosim.actuator.kernels import jit


#: The names of MuJoCo's shared library in the wheel (Linux, macOS, Windows).
LIBRARY_PATTERNS = ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll")


def library_path() -> Path:
    """The MuJoCo shared library inside the installed `mujoco` package (ImportError if there is none)."""
    folder = Path(mujoco.__file__).parent
    for pattern in LIBRARY_PATTERNS:
        found = sorted(folder.glob(pattern))
        if found:
            return found[0]
    raise ImportError(f"no MuJoCo shared library ({', '.join(LIBRARY_PATTERNS)}) in {folder}")


_llvm.load_library_permanently(str(library_path()))

_MODEL_DATA = types.void(types.intp, types.intp)
mj_step = types.ExternalFunction("mj_step", _MODEL_DATA)
mj_step1 = types.ExternalFunction("mj_step1", _MODEL_DATA)
mj_step2 = types.ExternalFunction("mj_step2", _MODEL_DATA)
mj_fwdPosition = types.ExternalFunction("mj_fwdPosition", _MODEL_DATA)
mj_fwdVelocity = types.ExternalFunction("mj_fwdVelocity", _MODEL_DATA)
mj_getState = types.ExternalFunction("mj_getState", types.void(types.intp, types.intp, types.intp, types.int32))
#: mj_getState's signature bit of the simulation time (mjtState.mjSTATE_TIME)
STATE_TIME = int(mujoco.mjtState.mjSTATE_TIME)


@jit
def replay(model, data, ctrl, actuators, commands, nstep):
    """Per row k of commands (T, len(actuators)): ctrl[actuators] = commands[k], then N mj_step calls."""
    for k in range(commands.shape[0]):
        for j in range(actuators.shape[0]):
            ctrl[actuators[j]] = commands[k, j]
        for _ in range(nstep):
            mj_step(model, data)
