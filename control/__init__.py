"""Force/stiffness control of the pneumatic cylinder (Taheri, Case & Richer, CDC 2012, eq. 16–33):
desired pressures, the backstepping sliding-mode controller, the spool observer, sensors and estimation,
and baselines. Every controller works on numpy arrays with a leading batch axis B (see `types`).

    controller = make_controller("backstepping", params, dt_s=5e-4, eta_1_pa_s=2e6)
    out = controller.step(measurement, reference)        # out.valve_command: (B, 2)

docs/control.md documents every equation as implemented.
"""

from __future__ import annotations

import dataclasses

from orthosim.actuator import PneumaticParams
from orthosim.control.backstepping import (
    BacksteppingController,
    BacksteppingOptions,
    area_error,
    sat,
    valve_command,
    virtual_area,
    virtual_area_rate,
)
from orthosim.control.baselines import PIOptions, PIPressureController, SMCOptions, ValveBlindSMC
from orthosim.control.desired import DesiredPressureMap, DesiredPressures, desired_pressures, force_stiffness
from orthosim.control.observer import SpoolObserver
from orthosim.control.sensors import SensorConfig, SensorSuite
from orthosim.control.types import ControlOutput, Controller, Measurement, Reference

_KINDS = {
    "backstepping": (BacksteppingController, BacksteppingOptions),
    "smc": (ValveBlindSMC, SMCOptions),
    "pi": (PIPressureController, PIOptions),
}

CONTROLLER_KINDS = tuple(_KINDS)


def controller_options(kind: str) -> type:
    """The frozen options dataclass of controller `kind` (field names, types and defaults are the valid
    `[controller]` keys of a scenario)."""
    try:
        return _KINDS[kind][1]
    except KeyError:
        raise ValueError(f"controller kind '{kind}': expected one of {', '.join(_KINDS)}") from None


def make_controller(kind: str, params: PneumaticParams, dt_s: float, batch_size: int = 1,
                    **options) -> Controller:
    """A controller of `kind` (backstepping | smc | pi) for the plant's nominal `params`, control period
    `dt_s`. Keyword options are fields of `controller_options(kind)`; an unknown key or a bad value
    raises ValueError naming it."""
    cls, opts_cls = _KINDS.get(kind, (None, None))
    if cls is None:
        controller_options(kind)  # raises
    known = {f.name for f in dataclasses.fields(opts_cls)}
    for key in options:
        if key not in known:
            raise ValueError(f"controller option '{key}' is not an option of '{kind}'; "
                             f"expected one of {', '.join(sorted(known))}")
    return cls(params, dt_s, opts_cls(**options), batch_size=batch_size)


__all__ = [
    "BacksteppingController", "BacksteppingOptions", "CONTROLLER_KINDS", "ControlOutput", "Controller",
    "DesiredPressureMap", "DesiredPressures", "Measurement", "PIOptions", "PIPressureController",
    "Reference", "SMCOptions", "SensorConfig", "SensorSuite", "SpoolObserver", "ValveBlindSMC",
    "area_error", "controller_options", "desired_pressures", "force_stiffness", "make_controller", "sat",
    "valve_command", "virtual_area", "virtual_area_rate",
]
