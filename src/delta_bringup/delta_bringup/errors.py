"""Exceptions of delta_bringup, and the families its command lines turn into one-line refusals.

:class:`ConfigError` means a scenario, an option or the workspace is not acceptable (an unknown
key, a value out of range, a missing file, package or executable, no free ROS_DOMAIN_ID); the
message names it. ``USER_ERRORS`` are the exceptions of every package below this one that mean
"this input is wrong", which the command lines print as one line with exit code 2.
"""

from __future__ import annotations

from delta_analysis.errors import AnalysisError
from delta_bag.errors import BagError
from delta_ros.param_spec import ParameterError
from delta_sim.errors import DeltaSimError
from delta_trajectory.errors import TrajectoryError

__all__ = ["BringupError", "ConfigError", "USER_ERRORS"]


class BringupError(Exception):
    """Base class of every error raised by delta_bringup."""


class ConfigError(BringupError, ValueError):
    """A scenario key, an option or a part of the workspace is missing or not acceptable."""


USER_ERRORS: tuple[type[BaseException], ...] = (
    ValueError,
    BringupError,
    DeltaSimError,
    TrajectoryError,
    BagError,
    AnalysisError,
    ParameterError,
)
"""What a command line of this package reports as one line (exit code 2), not as a traceback."""
