"""A node parameter's schema (name, default, description with unit, range or choices).

Pure data, no rclpy: the cores publish their parameter tables in this form, the ROS adapters
declare them with descriptors (delta_ros.params), and the composition layer
(delta_bringup.compose) writes parameter files from the same names, so a node and the offline
closed loop are configured identically.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any


class ParameterError(ValueError):
    """A node parameter is missing, unknown, of the wrong type or out of range."""


@dataclass(frozen=True)
class ParamSpec:
    """One parameter. ``low``/``high`` bound numbers (inclusive); ``choices`` bound strings.

    ``tunable``: the running node accepts a new value (``ros2 param set``) and applies it at a
    step boundary (delta_ros.live_params); otherwise the parameter is read-only once the node
    runs, and its descriptor says so.
    """

    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] | None = None
    tunable: bool = False

    def check(self, value: Any, error: type[Exception] = ParameterError) -> Any:
        """Return ``value`` if acceptable, else raise ``error`` naming the parameter."""
        if self.choices is not None and value not in self.choices:
            raise error(
                f"parameter '{self.name}' must be one of {list(self.choices)}, got {value!r}"
            )
        if (
            self.low is not None
            and isinstance(value, (int, float))
            and not isinstance(value, bool)
            and not self.low <= value <= self.high
        ):
            raise error(f"parameter '{self.name}' = {value} out of range [{self.low}, {self.high}]")
        return value


def resolve(
    specs: Iterable[ParamSpec],
    values: Mapping[str, Any] | None = None,
    error: type[Exception] = ParameterError,
    what: str = "parameter",
) -> dict[str, Any]:
    """Defaults of ``specs`` overridden by ``values``; unknown names and bad values refused.

    ``error`` is the exception raised (the caller's own configuration error, a ValueError), and
    ``what`` names the kind of parameter in the message about unknown names.
    """
    specs = tuple(specs)
    names = {spec.name for spec in specs}
    values = dict(values or {})
    unknown = sorted(set(values) - names)
    if unknown:
        raise error(f"unknown {what}(s) {unknown}; known: {sorted(names)}")
    out = {}
    for spec in specs:
        value = values.get(spec.name, spec.default)
        if (
            isinstance(spec.default, float)
            and isinstance(value, int)
            and not isinstance(value, bool)
        ):
            value = float(value)
        out[spec.name] = spec.check(value, error)
    return out
