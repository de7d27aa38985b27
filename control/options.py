"""Validation of the frozen options dataclasses of controllers and estimators (scenario `[controller]`,
`[orthosis.estimator]` tables): type and range of each field, errors naming the field."""

from __future__ import annotations

import math

import numpy as np


def check_option_fields(prefix: str, opts: object, *, positive: tuple[str, ...] = (),
                        nonnegative: tuple[str, ...] = (),
                        integers: tuple[tuple[str, int, int], ...] = ()) -> None:
    """Check and normalise fields of a frozen dataclass in place: `positive` and `nonnegative` are
    finite numbers (stored as float) > 0 or >= 0; `integers` are (name, lo, hi) with lo ≤ value ≤ hi.
    A bad value raises ValueError "<prefix> option '<name>' = <value>: expected …"."""
    for name in positive + nonnegative:
        value = getattr(opts, name)
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise ValueError(f"{prefix} option '{name}' = {value!r}: expected a number")
        if not math.isfinite(value):
            raise ValueError(f"{prefix} option '{name}' = {value!r}: expected a finite number")
        if name in positive and not value > 0:
            raise ValueError(f"{prefix} option '{name}' = {value!r}: expected a value > 0")
        if name in nonnegative and not value >= 0:
            raise ValueError(f"{prefix} option '{name}' = {value!r}: expected a value >= 0")
        object.__setattr__(opts, name, float(value))
    for name, lo, hi in integers:
        value = getattr(opts, name)
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not lo <= value <= hi:
            raise ValueError(f"{prefix} option '{name}' = {value!r}: expected an integer {lo} … {hi}")
        object.__setattr__(opts, name, int(value))
