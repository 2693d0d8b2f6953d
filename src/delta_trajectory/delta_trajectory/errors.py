"""Exceptions of delta_trajectory.

Every error the trajectory package raises derives from :class:`TrajectoryError`.
:class:`TrajectoryConfigError` means a trajectory parameter (in Python or in
config/trajectories.yaml) is missing, unknown, of the wrong type or outside its accepted range;
the message names it and the accepted range. :class:`InfeasibleTrajectoryError` means a
reference, sampled before a run, asks the robot for something it cannot do; it carries the
sample time, the Cartesian point, the joint angles and the reason.

Both derive from :class:`ValueError`: they mean "this input value is not acceptable".
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["TrajectoryError", "TrajectoryConfigError", "InfeasibleTrajectoryError", "REASONS"]

#: The reasons :class:`InfeasibleTrajectoryError` may carry.
REASONS: tuple[str, ...] = (
    "unreachable",
    "joint-limit",
    "near-singular",
    "over-torque",
    "over-speed",
    "over-acceleration",
)


class TrajectoryError(Exception):
    """Base class of every error raised by delta_trajectory."""


class TrajectoryConfigError(TrajectoryError, ValueError):
    """A trajectory parameter is missing, unknown, of the wrong type or out of range."""


class InfeasibleTrajectoryError(TrajectoryError, ValueError):
    """A sample of a reference trajectory is not feasible for the robot.

    Parameters
    ----------
    reason : str
        One of :data:`REASONS`.
    time_s : float
        Time of the first failing sample [s].
    point_m : sequence of 3 floats
        Cartesian reference point at that time [m].
    detail : str
        What exceeded what (value, limit, joint).
    joint_rad : sequence of 3 floats, optional
        Joint reference at that time [rad], when it exists.
    """

    def __init__(
        self,
        reason: str,
        time_s: float,
        point_m: Sequence[float],
        detail: str,
        joint_rad: Sequence[float] | None = None,
    ) -> None:
        if reason not in REASONS:
            raise ValueError(f"unknown infeasibility reason {reason!r} (accepted: {REASONS})")
        self.reason = reason
        self.time_s = float(time_s)
        self.point_m = tuple(float(v) for v in point_m)
        self.joint_rad = None if joint_rad is None else tuple(float(v) for v in joint_rad)
        self.detail = detail
        point = ", ".join(f"{v:+.4f}" for v in self.point_m)
        msg = (
            f"infeasible trajectory ({reason}) at t = {self.time_s:.4f} s, "
            f"p = ({point}) m: {detail}"
        )
        if self.joint_rad is not None:
            msg += " [q = (" + ", ".join(f"{v:+.4f}" for v in self.joint_rad) + ") rad]"
        super().__init__(msg)
