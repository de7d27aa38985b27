"""The pneumatic actuator: parameter types and the Python reference of the plugin's equations.

The C plugin `orthosim.pneumatic` (built from `actuator/src/pneumatic.c`) registers itself with MuJoCo
through the `mujoco.plugins` entry point; this package must therefore stay importable without importing
mujoco at module level. See docs/pneumatic.md for the model.
"""

from orthosim.actuator.model import (
    act_dot,
    actuator_forces,
    chamber_volume_rates,
    chamber_volumes,
    clip_command,
    clipped_position,
    flow_function,
    flow_function_partials,
    force,
    pressure_rate,
    spool_rate,
    stiffness,
    unsigned_valve_area,
    valve_area,
    valve_area_derivative,
    valve_mass_flow,
)
from orthosim.actuator.params import (
    CONFIG_KEYS,
    PLUGIN_NAME,
    Cylinder,
    Gas,
    PneumaticParams,
    Supply,
    Thermo,
    Valve,
)

__all__ = [
    "CONFIG_KEYS", "PLUGIN_NAME", "Cylinder", "Gas", "PneumaticParams", "Supply", "Thermo", "Valve",
    "act_dot", "actuator_forces", "chamber_volume_rates", "chamber_volumes", "clip_command",
    "clipped_position", "flow_function", "flow_function_partials", "force", "pressure_rate",
    "spool_rate", "stiffness", "unsigned_valve_area", "valve_area", "valve_area_derivative",
    "valve_mass_flow",
]
