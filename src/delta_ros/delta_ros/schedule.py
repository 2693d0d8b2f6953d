"""Scheduled parameter changes: which tunable parameter takes which value at which step.

Pure data, no rclpy. A scenario's ``parameter_changes`` (time_s, node, parameter, value) become,
per node, a schedule ``{step: {parameter: value}}`` with step k the first control step at or
after time_s (t_k = k h >= time_s, to 1e-9 h). The bring-up hands each node its own schedule as
the read-only parameter ``parameter_schedule`` (JSON text, below); the node applies it at the
boundary of step k, as the offline closed loop does (delta_bringup.compose.run_offline). The
steps are computed once, by the composition layer, so that the graph and the offline loop
cannot round a time differently.

``parameter_schedule`` text: a JSON list of ``{"step": k, "parameter": NAME, "value": V}``, e.g.
``[{"step": 2500, "parameter": "observer_bandwidth_rad_s", "value": 400.0}]``; "" is none.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from delta_ros.param_spec import ParameterError, ParamSpec, brief_repr

__all__ = [
    "SCHEDULE_SPEC",
    "Schedule",
    "coerce_value",
    "format_schedule",
    "parse_schedule",
    "step_at",
]

Schedule = dict[int, dict[str, Any]]
"""{step: {parameter name: value}}, steps >= 0."""

SCHEDULE_SPEC = ParamSpec(
    "parameter_schedule",
    "",
    "changes this node applies itself at given control steps, JSON list of "
    "{step, parameter, value}; empty: none",
)

_MAX_ENTRIES = 10_000
_MAX_TEXT = 1_000_000
_MAX_STEP = 10**12


def step_at(time_s: float, period_s: float) -> int:
    """The first step k >= 0 with k h >= ``time_s`` (to 1e-9 h): where a change at ``time_s``
    takes effect."""
    if isinstance(time_s, bool) or not isinstance(time_s, (int, float)):
        raise ParameterError(f"time_s must be a number of seconds, got {brief_repr(time_s)}")
    if not (math.isfinite(time_s) and time_s >= 0.0):
        raise ParameterError(f"time_s must be finite and >= 0 s, got {brief_repr(time_s)}")
    if not (math.isfinite(period_s) and period_s > 0.0):
        raise ParameterError(f"the control period must be > 0 s, got {brief_repr(period_s)}")
    return max(0, math.ceil(time_s / period_s - 1e-9))


def coerce_value(spec: ParamSpec, value: Any, where: str = "") -> Any:
    """``value`` typed as ``spec`` declares it (an integer where a double is declared becomes a
    float, a list of numbers for a list of doubles becomes floats) and checked against its
    range or choices.

    Raises
    ------
    ParameterError
        Wrong type or out of range, naming ``where`` and the parameter.
    """
    default = spec.default
    prefix = f"{where}: " if where else ""

    def bad(kind: str) -> ParameterError:
        return ParameterError(
            f"{prefix}parameter '{spec.name}' must be {kind}, got {brief_repr(value)} "
            f"({type(value).__name__})"
        )

    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise bad("true or false")
    elif isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad("an integer")
    elif isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad("a number")
        value = float(value)
        if not math.isfinite(value):
            raise bad("a finite number")
    elif isinstance(default, str):
        if not isinstance(value, str):
            raise bad("a string")
    elif isinstance(default, (list, tuple)):
        if not isinstance(value, (list, tuple)) or len(value) != len(default):
            raise bad(f"a list of {len(default)} numbers")
        if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value):
            raise bad(f"a list of {len(default)} numbers")
        value = [float(v) for v in value]
        if not all(math.isfinite(v) for v in value):
            raise bad(f"a list of {len(default)} finite numbers")
    try:
        return spec.check(value)
    except ParameterError as error:
        raise ParameterError(f"{prefix}{error}") from None


def _tunable(specs: Iterable[ParamSpec]) -> dict[str, ParamSpec]:
    return {spec.name: spec for spec in specs if spec.tunable}


def parse_schedule(text: str, specs: Sequence[ParamSpec]) -> Schedule:
    """The schedule of a ``parameter_schedule`` text (module docstring) for a node whose
    parameters are ``specs``; only tunable ones may be scheduled.

    Raises
    ------
    ParameterError
        Not JSON, not a list of {step, parameter, value}, a negative or non-integer step, a
        parameter that is unknown or read-only, a value of the wrong type or out of range.
    """
    if not isinstance(text, str):
        raise ParameterError(
            f"parameter 'parameter_schedule' must be a string, got {brief_repr(text)}"
        )
    if not text.strip():
        return {}
    if len(text) > _MAX_TEXT:
        raise ParameterError(f"parameter 'parameter_schedule' is too long ({len(text)} characters)")
    try:
        entries = json.loads(text)
    except (ValueError, RecursionError) as error:
        raise ParameterError(f"parameter 'parameter_schedule' is not JSON: {error}") from None
    if not isinstance(entries, list) or len(entries) > _MAX_ENTRIES:
        raise ParameterError(
            "parameter 'parameter_schedule' must be a JSON list of at most "
            f"{_MAX_ENTRIES} entries {{step, parameter, value}}"
        )
    tunable = _tunable(specs)
    schedule: Schedule = {}
    for i, entry in enumerate(entries):
        where = f"parameter_schedule[{i}]"
        if not isinstance(entry, dict) or set(entry) != {"step", "parameter", "value"}:
            raise ParameterError(
                f"{where}: expected {{step, parameter, value}}, got {brief_repr(entry)}"
            )
        step, name = entry["step"], entry["parameter"]
        if isinstance(step, bool) or not isinstance(step, int) or not 0 <= step <= _MAX_STEP:
            raise ParameterError(f"{where}: step must be an integer >= 0, got {brief_repr(step)}")
        spec = tunable.get(name) if isinstance(name, str) else None
        if spec is None:
            raise ParameterError(
                f"{where}: {brief_repr(name)} is not a tunable parameter of this node; tunable: "
                f"{sorted(tunable)}"
            )
        schedule.setdefault(step, {})[name] = coerce_value(spec, entry["value"], where)
    return dict(sorted(schedule.items()))


def format_schedule(schedule: Mapping[int, Mapping[str, Any]]) -> str:
    """The ``parameter_schedule`` text of ``schedule`` ("" when it is empty)."""
    entries = [
        {"step": int(step), "parameter": name, "value": value}
        for step in sorted(schedule)
        for name, value in schedule[step].items()
    ]
    return json.dumps(entries) if entries else ""
