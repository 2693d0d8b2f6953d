"""A node parameter's schema (name, default, description with unit, range or choices).

Pure data, no rclpy: the cores publish their parameter tables in this form, the ROS adapters
declare them with descriptors (delta_ros.params), and the composition layer
(delta_bringup.compose) writes parameter files from the same names, so a node and the offline
closed loop are configured identically.
"""

from __future__ import annotations

import math
import reprlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

# Hostile values (a YAML alias bomb, a 1000-deep list, a huge integer) must neither hang the
# repr in a message nor make the message unreadable: reprlib stops at every level, container
# and scalar (so the cost is bounded), and the result is cut.
_BRIEF = reprlib.Repr()
_BRIEF.maxlevel = 3
_BRIEF.maxlist = _BRIEF.maxtuple = _BRIEF.maxdict = _BRIEF.maxset = _BRIEF.maxfrozenset = 4
_BRIEF.maxstring = _BRIEF.maxlong = _BRIEF.maxother = 40
BRIEF_REPR_CHARS = 100


def brief_repr(value: Any) -> str:
    """``repr(value)``, at most ``BRIEF_REPR_CHARS`` characters, for one-line messages."""
    text = _BRIEF.repr(value)
    return text if len(text) <= BRIEF_REPR_CHARS else text[: BRIEF_REPR_CHARS - 3] + "..."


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
        """Return ``value`` if acceptable, else raise ``error`` naming the parameter.

        The value must have the type of the default, as the node's declaration requires: an
        integer is accepted for a double (and returned as one), a bool is never a number.
        """
        if self.choices is not None and (not isinstance(value, str) or value not in self.choices):
            raise error(
                f"parameter '{self.name}' must be one of {list(self.choices)}, "
                f"got {brief_repr(value)}"
            )
        value = self._typed(value, error)
        if (
            self.low is not None
            and _is_real(value)
            and not self.low <= value <= (math.inf if self.high is None else self.high)
        ):
            raise error(
                f"parameter '{self.name}' = {brief_repr(value)} out of range "
                f"[{self.low}, {self.high}]"
            )
        return value

    def _typed(self, value: Any, error: type[Exception]) -> Any:
        """``value`` as the type of the default (see :meth:`check`), else ``error``."""
        default = self.default
        numbers = isinstance(default, (list, tuple)) and all(_is_real(v) for v in default)
        if isinstance(default, bool):
            ok, kind = isinstance(value, bool), "true or false"
        elif isinstance(default, int):
            ok, kind = isinstance(value, int) and not isinstance(value, bool), "an integer"
        elif isinstance(default, float):
            ok, kind = _is_real(value), "a real number"
        elif isinstance(default, str):
            ok, kind = isinstance(value, str), "text"
        elif isinstance(default, (list, tuple)):
            # a Sequence: a list from YAML or rclpy, an array.array from a parameter message
            ok = isinstance(value, Sequence) and not isinstance(value, (str, bytes))
            ok = ok and (not numbers or all(_is_real(v) for v in value))
            kind = "a list of real numbers" if numbers else "a list"
        else:
            return value
        if not ok:
            rng = "" if self.low is None else f" in [{self.low}, {self.high}]"
            raise error(f"parameter '{self.name}' must be {kind}{rng}, got {brief_repr(value)}")
        try:
            if isinstance(default, float):
                return float(value)
            if isinstance(default, (list, tuple)):
                return [float(v) for v in value] if numbers else list(value)
        except OverflowError:  # an integer beyond any double
            raise error(
                f"parameter '{self.name}' = {brief_repr(value)} is beyond any double"
            ) from None
        return value


def _is_real(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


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
    if values is not None and not isinstance(values, Mapping):
        raise error(f"{what}s must be a mapping of names to values, got {type(values).__name__}")
    values = dict(values or {})
    unknown = sorted((name for name in values if name not in names), key=repr)
    if unknown:
        shown = ", ".join(brief_repr(name) for name in unknown[:5])
        more = f" and {len(unknown) - 5} more" if len(unknown) > 5 else ""
        raise error(f"unknown {what}(s) [{shown}]{more}; known: {sorted(names)}")
    return {spec.name: spec.check(values.get(spec.name, spec.default), error) for spec in specs}
