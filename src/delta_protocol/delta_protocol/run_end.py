"""The end-of-run announcement's protocol, without ROS: its reasons and content.

``delta_ros.run_end`` (the adapter) turns a ``RunEnd`` into the
``diagnostic_msgs/msg/DiagnosticStatus`` on /plant/run_end and back, and follows it in a node;
this module holds what a process that does not touch ROS needs (the bring-up reads the plant's
log for ``ANNOUNCED``; analysis reads the recorded message's values).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

RUN_END_TYPE = "diagnostic_msgs/msg/DiagnosticStatus"
RUN_END_NAME = "plant"
REASONS = (
    "completed",
    "step_timeout",
    "stale_command",
    "wrong_stamp",
    "intruder",
    "participant_left",
    "invalid",
    "interrupted",
    "failed",
)
"""Why a run ended: only ``completed`` is a successful run (level OK)."""

LINGER_S = 0.2
"""Wall time a follower keeps serving after the announcement before it leaves [s]: what the
plant published just before it (the final state) is still answered and recorded."""

INTERRUPTED_LINGER_S = 5.0
"""The same after an ``interrupted`` run [s]: whoever interrupted the plant (a terminal's Ctrl-C
reaches every process of its group; the bring-up and ``ros2 launch`` stop the nodes one at a
time) is usually stopping the others too; they give it that long to do so in its own order
before they leave by themselves. A SIGTERM that reached a node in its last moments of exiting
would end it with -15 instead of 0 (delta_ros.run restores SIGTERM's default action for its
teardown), and peers tearing down their DDS participants all at once have deadlocked Fast DDS
(delta_bringup.processes.NodeProcesses.stop_all)."""

ANNOUNCED = "announced on /plant/run_end"
"""Words of the plant's log line when it publishes the announcement (the bring-up reads it)."""


class Verdict(NamedTuple):
    """Why a run must end now: the one-line ``message``, the plant's ``exit_code`` and the
    ``reason`` (one of ``REASONS``) it is announced with."""

    message: str
    exit_code: int = 1
    reason: str = "failed"


@dataclass(frozen=True)
class RunEnd:
    """The content of one announcement."""

    reason: str  # one of REASONS
    exit_code: int  # the plant's process exit code
    steps: int  # control steps completed, >= 0
    sim_time_s: float  # s, simulated time reached
    message: str  # the one-line verdict
    timing: dict[str, Any] | None = None  # realtime: the loop-timing summary

    def __post_init__(self) -> None:
        if self.reason not in REASONS:
            raise ValueError(f"run end: reason {self.reason!r} is not one of {list(REASONS)}")
        if self.steps < 0 or not math.isfinite(self.sim_time_s):
            raise ValueError(f"run end: steps {self.steps}, sim_time_s {self.sim_time_s}")

    @property
    def completed(self) -> bool:
        return self.reason == "completed"

    def summary(self) -> str:
        """One line for a log: the verdict, reason, exit code and how far the run got."""
        return (
            f"{self.message} (reason {self.reason}, plant exit code {self.exit_code}, "
            f"{self.steps} steps, t = {self.sim_time_s:.3f} s)"
        )
