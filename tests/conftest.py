"""Shared test helpers. Plugin-related: `pneumatic_mjcf` builds a small model using orthosim.pneumatic."""

from __future__ import annotations

import math
import subprocess
import sys
from collections.abc import Mapping, Sequence

import pytest

#: Stroke of the helper model's cylinder (m), equal to the plugin default.
STROKE_M = 50.8e-3
#: Tendon length at qpos = 0 (m): the piston starts at mid-stroke.
MID_LENGTH_M = 0.1


def pneumatic_mjcf(
    config: Mapping[str, object] | None = None,
    *,
    tendon_range: tuple[float, float] | None = None,
    limited: bool = True,
    actdim: Sequence[int] = (3, 3),
    gear: Sequence[float] = (1, 1),
    second_tendon: bool = False,
    n_actuators: int = 2,
    blocked: bool = False,
    **overrides: object,
) -> str:
    """MJCF of a slider on a spatial tendon between two sites, driven by one orthosim.pneumatic
    instance ("cylinder") through actuators "chamber_a" and "chamber_b".

    `config` and `overrides` (keyword form, e.g. ``bore="1e-2"``) are the plugin's config keys; values
    are written verbatim. The tendon range defaults to the stroke (the `stroke` key if given, else the
    plugin default) centred on the initial length. The keyword-only arguments break the model on
    purpose: `second_tendon` puts chamber b on another tendon, `n_actuators` < 2 drops chamber b,
    `actdim`/`gear` are per chamber, `blocked` removes the slide joint (piston held).
    """
    keys = dict(config or {})
    keys.update(overrides)
    stroke = float(keys["stroke"]) if _is_stroke(keys.get("stroke")) else STROKE_M
    lo, hi = tendon_range or (MID_LENGTH_M - stroke / 2, MID_LENGTH_M + stroke / 2)
    cfg = "\n".join(f'        <config key="{k}" value="{v}"/>' for k, v in keys.items())
    joint = "" if blocked else '<joint name="slide" type="slide" axis="1 0 0" damping="1"/>'
    tendons = ["cylinder", "other" if second_tendon else "cylinder"]
    actuators = "\n".join(
        f'    <plugin name="chamber_{c}" instance="cylinder" tendon="{tendons[i]}" actdim="{actdim[i]}"'
        f' gear="{gear[i]}" ctrlrange="-1 1"/>'
        for i, c in enumerate("ab"[:n_actuators])
    )
    return f"""
<mujoco model="pneumatic_test">
  <option timestep="1e-4"/>
  <extension>
    <plugin plugin="orthosim.pneumatic">
      <instance name="cylinder">
{cfg}
      </instance>
    </plugin>
  </extension>
  <worldbody>
    <site name="anchor" pos="0 0 0"/>
    <body name="piston" pos="{MID_LENGTH_M} 0 0">
      {joint}
      <geom type="sphere" size="0.01" mass="0.1"/>
      <site name="rod_end"/>
    </body>
  </worldbody>
  <tendon>
    <spatial name="cylinder" limited="{str(limited).lower()}" range="{lo!r} {hi!r}">
      <site site="anchor"/>
      <site site="rod_end"/>
    </spatial>
    <spatial name="other" limited="true" range="{lo!r} {hi!r}">
      <site site="anchor"/>
      <site site="rod_end"/>
    </spatial>
  </tendon>
  <actuator>
{actuators}
  </actuator>
</mujoco>
"""


def _is_stroke(value: object) -> bool:
    """Whether `value` is a usable stroke for the tendon range (a finite number > 0)."""
    try:
        stroke = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return False
    return math.isfinite(stroke) and stroke > 0


def run_python(code: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    """Run `code` in a fresh interpreter (this one's), returning the completed process."""
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout, check=False
    )


@pytest.fixture
def mjcf():
    """The `pneumatic_mjcf` helper as a fixture."""
    return pneumatic_mjcf
