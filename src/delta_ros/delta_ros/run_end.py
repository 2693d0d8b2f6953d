"""The end-of-run announcement: one message on /plant/run_end when a run ends, for any reason.

Protocol (fixed for every participant, ours and a user's):

- The plant publishes exactly one ``diagnostic_msgs/msg/DiagnosticStatus`` on ``/plant/run_end``
  (QoS ``LATCHED_QOS``: reliable, transient local, keep last 1, so a node that subscribes after
  it went out still gets it while the plant lives), then exits.
- ``level`` is OK (0) for a completed run, ERROR (2) otherwise; ``name`` is "plant";
  ``message`` the one-line verdict; ``values`` the KeyValue pairs ``exit_code`` (the plant's
  process exit code), ``reason`` (one of ``REASONS``), ``steps`` (control steps completed) and
  ``sim_time_s`` (simulated time reached, steps x h), plus ``timing`` in realtime runs (the JSON
  loop-timing summary the plant logs).
- Every node of ours that follows the run (trajectory, controllers, recorder) ends with exit 0
  when it receives it, unless its parameter ``stay_after_run`` is true (``follow_run_end``).

``build_run_end`` and ``parse_run_end`` are the two directions of the message, and
``RunEndFollower`` the few lines a node adds to leave when the run ends.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from delta_ros.param_spec import ParamSpec
from delta_ros.qos import LATCHED_QOS

RUN_END_TOPIC = "/plant/run_end"
RUN_END_TYPE = "diagnostic_msgs/msg/DiagnosticStatus"
RUN_END_NAME = "plant"
REASONS = (
    "completed",
    "step_timeout",
    "stale_command",
    "wrong_stamp",
    "intruder",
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

STAY_AFTER_RUN = ParamSpec(
    "stay_after_run",
    False,
    "keep running after the plant announces the end of the run on /plant/run_end "
    "(false: exit 0 then)",
)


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


def build_run_end(end: RunEnd) -> DiagnosticStatus:
    """The /plant/run_end message of ``end``."""
    values = [
        KeyValue(key="exit_code", value=str(int(end.exit_code))),
        KeyValue(key="reason", value=end.reason),
        KeyValue(key="steps", value=str(int(end.steps))),
        KeyValue(key="sim_time_s", value=repr(float(end.sim_time_s))),
    ]
    if end.timing is not None:
        values.append(KeyValue(key="timing", value=json.dumps(end.timing, allow_nan=False)))
    return DiagnosticStatus(
        level=DiagnosticStatus.OK if end.completed else DiagnosticStatus.ERROR,
        name=RUN_END_NAME,
        message=" ".join(end.message.split()),
        hardware_id="",
        values=values,
    )


def parse_run_end(msg: DiagnosticStatus) -> RunEnd:
    """The announcement in ``msg`` (a DiagnosticStatus from /plant/run_end).

    Raises
    ------
    ValueError
        Not the plant's announcement, a key missing or a value unreadable, naming it.
    """
    if msg.name != RUN_END_NAME:
        raise ValueError(f"run end: name {msg.name!r}, expected {RUN_END_NAME!r}")
    values = {kv.key: kv.value for kv in msg.values}
    missing = [k for k in ("exit_code", "reason", "steps", "sim_time_s") if k not in values]
    if missing:
        raise ValueError(f"run end: key(s) {missing} missing")
    try:
        exit_code, steps = int(values["exit_code"]), int(values["steps"])
        sim_time_s = float(values["sim_time_s"])
        timing = json.loads(values["timing"]) if "timing" in values else None
    except ValueError as error:
        raise ValueError(f"run end: unreadable value ({error})") from None
    end = RunEnd(values["reason"], exit_code, steps, sim_time_s, msg.message, timing)
    level = _level(DiagnosticStatus.OK if end.completed else DiagnosticStatus.ERROR)
    if _level(msg.level) != level:
        raise ValueError(f"run end: level {msg.level!r} with reason {end.reason!r}")
    return end


def _level(value: bytes | int) -> int:
    """A DiagnosticStatus level as a number: rclpy holds it as one byte, a bag reader may
    hold it as an integer."""
    return value[0] if isinstance(value, (bytes, bytearray)) else int(value)


class RunEndFollower:
    """Subscribes ``node`` to /plant/run_end; on the announcement it logs it and, unless
    ``stay``, shuts the node's context down ``linger_s`` later (``INTERRUPTED_LINGER_S`` more
    after an interrupted run; its ``main`` then returns the node's exit code, 0). ``on_end`` is
    called with the announcement first. ``ended`` holds the announcement once received."""

    def __init__(
        self,
        node: Node,
        stay: bool,
        linger_s: float = LINGER_S,
        on_end: Callable[[RunEnd], None] | None = None,
    ) -> None:
        self.node = node
        self.stay = stay
        self.linger_s = linger_s
        self.on_end = on_end
        self.ended: RunEnd | None = None
        self._timer = None
        self.subscription = node.create_subscription(
            DiagnosticStatus, RUN_END_TOPIC, self.receive, LATCHED_QOS
        )

    def receive(self, msg: DiagnosticStatus) -> None:
        if self.ended is not None:
            return
        try:
            end = parse_run_end(msg)
        except ValueError as error:
            self.node.get_logger().warning(f"ignored a malformed {RUN_END_TOPIC}: {error}")
            return
        self.ended = end
        if self.on_end is not None:
            self.on_end(end)
        if self.stay:
            self.node.get_logger().info(
                f"the run ended: {end.summary()}; staying (stay_after_run is true)"
            )
            return
        linger_s = self.linger_s
        if end.reason == "interrupted":
            linger_s += INTERRUPTED_LINGER_S
        self.node.get_logger().info(f"the run ended: {end.summary()}; exiting in {linger_s:.1f} s")
        self._timer = self.node.create_timer(
            linger_s, self._leave, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )

    def _leave(self) -> None:
        self.node.destroy_timer(self._timer)
        self.node.context.try_shutdown()


def follow_run_end(node: Node, stay: bool, **kwargs: Any) -> RunEndFollower:
    """``RunEndFollower(node, stay, ...)``: the one line a node adds (see the module docstring)."""
    return RunEndFollower(node, stay, **kwargs)
