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

import contextlib
import json
import time
import weakref
from collections.abc import Callable
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node

from delta_protocol.names import RUN_END_TOPIC
from delta_protocol.run_end import (  # noqa: F401 - the protocol, re-exported
    ANNOUNCED,
    INTERRUPTED_LINGER_S,
    LINGER_S,
    REASONS,
    RUN_END_NAME,
    RUN_END_TYPE,
    RunEnd,
)
from delta_ros.param_spec import ParamSpec
from delta_ros.qos import LATCHED_QOS

STAY_AFTER_RUN = ParamSpec(
    "stay_after_run",
    False,
    "keep running after the plant announces the end of the run on /plant/run_end "
    "(false: exit 0 then)",
)
"""Declared by every node that follows the run (trajectory, controllers, recorder)."""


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


ACK_TIMEOUT_S = 5.0
"""How long a leaving follower waits, at most, for its readers to acknowledge what it published
[s] (the recorder may lag the graph by a fraction of a second under load)."""

_FOLLOWERS: weakref.WeakSet = weakref.WeakSet()  # the followers of this process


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
        _FOLLOWERS.add(self)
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
        # Reliable delivery needs the writer alive until its readers have acknowledged: a
        # recorder that lags the graph still takes the last efforts. Every node of this process
        # (the composed controllers share one context, which this shuts down), bounded.
        deadline = time.monotonic() + ACK_TIMEOUT_S
        for follower in list(_FOLLOWERS):
            for publisher in list(follower.node.publishers):
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                acked = True
                with contextlib.suppress(Exception):  # a publisher destroyed meanwhile
                    acked = publisher.wait_for_all_acked(Duration(seconds=left))
                if not acked:
                    follower.node.get_logger().warning(
                        f"{publisher.topic_name}: not acknowledged by every reader within "
                        f"{ACK_TIMEOUT_S:g} s of the end; a recorder may lack the last messages"
                    )
        self.node.context.try_shutdown()


def follow_run_end(node: Node, stay: bool, **kwargs: Any) -> RunEndFollower:
    """``RunEndFollower(node, stay, ...)``: the one line a node adds (see the module docstring)."""
    return RunEndFollower(node, stay, **kwargs)
