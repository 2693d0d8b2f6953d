"""Exceptions of delta_sim.

Every error the Delta model raises derives from :class:`DeltaSimError`. The three concrete
errors also derive from :class:`ValueError`, because each of them means "this input value is
not acceptable": a configuration value (:class:`ConfigError`), a Cartesian point the robot
cannot reach (:class:`UnreachableError`) or a joint configuration at or too close to a
kinematic singularity (:class:`SingularityError`). Messages always name the offending key,
chain or measure.
"""

from __future__ import annotations

__all__ = ["DeltaSimError", "ConfigError", "UnreachableError", "SingularityError"]


class DeltaSimError(Exception):
    """Base class of every error raised by delta_sim."""


class ConfigError(DeltaSimError, ValueError):
    """A parameter is missing, unknown, of the wrong type or outside its accepted range."""


class UnreachableError(DeltaSimError, ValueError):
    """A platform position (or joint configuration) has no kinematic solution."""


class SingularityError(DeltaSimError, ValueError):
    """A joint configuration is singular or closer to a singularity than allowed."""
