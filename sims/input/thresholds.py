"""Thresholds on metrics: the one syntax of a scenario's `[checks]` and a check suite's `[case.thresholds]`.

    force_rms_error_pct = "<= 2"                 # a string "OP NUMBER"
    force_phase_lag_deg = [">= -3", "<= 3"]      # a list: every bound must hold

OP is one of `<=`, `<`, `>=`, `>` (`≤`, `≥` accepted). A bare number is an error (the operator would be
a guess), and so is a `<metric>_max = X` / `<metric>_min = X` key: its message shows the threshold string.
A missing, null or non-finite measurement fails its threshold.
"""

from __future__ import annotations

import math
import numbers
import operator
import re
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from typing import Any

from orthosim.sims.input.toml_table import ScenarioError

#: Threshold operators (ASCII; ≤ and ≥ are accepted as spellings of <= and >=).
OPERATORS = {"<=": operator.le, "<": operator.lt, ">=": operator.ge, ">": operator.gt}
_OPPOSITE = {"<=": ">", "<": ">=", ">=": "<", ">": "<="}
_UNICODE_OPS = {"≤": "<=", "≥": ">="}
_THRESHOLD_RE = re.compile(r"^\s*(<=|>=|<|>|≤|≥)\s*(\S+)\s*$")
_BOUND_SUFFIX_OPS = {"_max": "<=", "_min": ">="}


@dataclass(frozen=True)
class Threshold:
    """`metric op value`, e.g. force_rms_error_pct <= 2. `source`: "suite" or "scenario" ([checks])."""

    metric: str
    op: str
    value: float
    text: str  # the number as written, e.g. "2" (for messages: no float noise)
    source: str = "suite"

    @property
    def spec(self) -> str:
        return f"{self.op} {self.text}"

    def holds(self, measured: Any) -> bool:
        """False for a missing, null or non-finite measurement."""
        if isinstance(measured, bool) or not isinstance(measured, numbers.Real):
            return False
        return math.isfinite(measured) and bool(OPERATORS[self.op](measured, self.value))

    def message(self, measured: Any) -> str:
        """`measured 2.31 > 2 (threshold <= 2)` on failure, `measured 0.33 (threshold <= 2)` on success."""
        if measured is None:
            return f"measured n/a ({self.metric} is null in metrics.json) (threshold {self.spec})"
        if self.holds(measured):
            return f"measured {fmt_value(measured)} (threshold {self.spec})"
        if isinstance(measured, float) and not math.isfinite(measured):
            return f"measured {measured} (not finite) (threshold {self.spec})"
        return f"measured {fmt_value(measured)} {_OPPOSITE[self.op]} {self.text} (threshold {self.spec})"


def parse(key: str, metric: str, raw: Any, source: str = "suite") -> list[Threshold]:
    """`raw`, the value of the TOML key `key` (dotted, for errors) bounding `metric`: a string
    "OP NUMBER" or a non-empty list of them. Raises `ScenarioError` naming the key."""
    refuse_bound_in_key(key, raw)
    items = raw if isinstance(raw, list) else [raw]
    if not items:
        raise ScenarioError(key, raw, 'a threshold string such as "<= 2" or a non-empty list of them')
    out = []
    for i, item in enumerate(items):
        k = f"{key}[{i}]" if isinstance(raw, list) else key
        if not isinstance(item, str):
            raise _not_a_string(k, item)
        m = _THRESHOLD_RE.match(item)
        if not m:
            raise ScenarioError(k, item, f'"OP NUMBER" with OP one of {", ".join(OPERATORS)} '
                                f'(e.g. "<= 2", ">= -3")')
        op, number = _UNICODE_OPS.get(m.group(1), m.group(1)), m.group(2)
        try:
            value = float(number)
        except ValueError:
            value = math.nan
        if not math.isfinite(value):
            raise ScenarioError(k, item, f"a finite number after '{op}'")
        out.append(Threshold(metric, op, value, number, source))
    return out


def refuse_bound_in_key(key: str, raw: Any, metrics: Collection[str] | None = None) -> None:
    """A number under the dotted `key` `<metric>_max` / `<metric>_min` is refused with the threshold string
    it means (if `metrics` is given, only for a metric among them)."""
    number = isinstance(raw, (int, float)) and not isinstance(raw, bool)
    for suffix, op in _BOUND_SUFFIX_OPS.items():
        metric = key.removesuffix(suffix).rsplit(".", 1)[-1]
        if number and key.endswith(suffix) and metric and (metrics is None or metric in metrics):
            fixed = f'{key.removesuffix(suffix)} = "{op} {raw!r}"'
            raise ScenarioError(key, message=f"{key} = {raw!r}: a bound is a threshold string under the "
                                f"metric's own name: write {fixed} (OP one of {', '.join(OPERATORS)}; several "
                                f'bounds: a list, e.g. [">= -3", "<= 3"])')


def _not_a_string(key: str, item: Any) -> ScenarioError:
    number = isinstance(item, (int, float)) and not isinstance(item, bool)
    example = f'"<= {item!r}"' if number else '"<= 2"'
    return ScenarioError(key, item, f'a string "OP NUMBER" with OP one of {", ".join(OPERATORS)}, e.g. {example}')


def names(thresholds: Sequence[Threshold]) -> list[str]:
    """Each threshold's name: its metric, or `<metric>[<op> <value>]` for a metric with several."""
    counts: dict[str, int] = {}
    for t in thresholds:
        counts[t.metric] = counts.get(t.metric, 0) + 1
    return [t.metric + (f"[{t.spec}]" if counts[t.metric] > 1 else "") for t in thresholds]


def as_toml(thresholds: Sequence[Threshold]) -> dict[str, str | list[str]]:
    """The thresholds as written in a file: {metric: "OP NUMBER" or a list of them}."""
    out: dict[str, list[str]] = {}
    for t in thresholds:
        out.setdefault(t.metric, []).append(t.spec)
    return {m: specs[0] if len(specs) == 1 else specs for m, specs in out.items()}


def fmt_value(v: Any) -> str:
    """A measured value for tables and messages: 4 significant digits, `n/a` for None."""
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        return f"{v:.4g}"
    return str(v)
