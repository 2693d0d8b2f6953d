"""The end of the plant's run: one verdict, announced once on /plant/run_end, then acknowledged.

The verdict is the first reason given (a completed run, a failure naming its culprit, an
interruption); a run that applied a non-finite command is invalid whatever else it was, unless
it had failed already. The announcement (``delta_ros.run_end``) carries the exit code, the
steps and simulated time reached, and in realtime the loop-timing summary, so that the bag
holds everything the analysis reports. docs/verdicts.md lists the verdicts.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.publisher import Publisher

from delta_protocol.exit_codes import EXIT_INVALID
from delta_protocol.names import RUN_END_TOPIC
from delta_ros import environment
from delta_ros.qos import LATCHED_QOS
from delta_ros.run_end import ANNOUNCED, RunEnd, build_run_end
from delta_sim.ros.command_diagnostics import CommandDiagnostics

ACK_WAIT_S = 2.0
"""How long the end waits for every reader to acknowledge the last messages [s]."""


class PlantRunEnd:
    """Announces the run's end once and waits until the readers have the last messages.

    Parameters
    ----------
    node
        The plant node.
    diagnostics
        The non-finite command counts (an invalid run's verdict).
    timing_summary
        Returns the realtime loop-timing summary (None in lockstep), once, at the end.
    """

    def __init__(
        self,
        node: Node,
        diagnostics: CommandDiagnostics,
        timing_summary: Callable[[], dict | None],
    ) -> None:
        self.node = node
        self.diagnostics = diagnostics
        self.timing_summary = timing_summary
        self.publisher = node.create_publisher(DiagnosticStatus, RUN_END_TOPIC, LATCHED_QOS)
        self.finished = False
        self.reason = ""  # the verdict's reason (docs/verdicts.md), once ended
        self.exit_code = 0

    def finish(
        self,
        code: int,
        reason: str,
        verdict: str,
        step: int,
        h: float,
        publishers: Sequence[Publisher],
        announce: bool = True,
    ) -> int:
        """End the run at ``step`` (period ``h`` s) with ``code``/``reason``/``verdict``,
        announce it (unless not ``announce``: a plant refused beside another graph), wait for
        ``publishers``' readers; returns the exit code."""
        if self.finished:
            return self.exit_code
        self.finished = True
        timing = self.timing_summary()
        if self.diagnostics.total:
            invalid = (
                f"run invalid: {self.diagnostics.total} non-finite effort command(s) applied as "
                f"0 N m ({self.diagnostics.summary()})"
            )
            self.node.get_logger().error(invalid)
            if not code:
                code, reason, verdict = EXIT_INVALID, "invalid", invalid
        if not announce:
            self.reason, self.exit_code = reason, code
            return code
        self.diagnostics.publish(step)
        self.announce(code, reason, verdict, step, h, timing)
        # Reliable delivery needs the writer alive until its readers have acknowledged:
        # without this wait a recorder could miss the last messages of the run.
        for publisher in (*publishers, self.diagnostics.publisher, self.publisher):
            if not publisher.wait_for_all_acked(Duration(seconds=ACK_WAIT_S)):
                self.node.get_logger().warning(
                    f"{publisher.topic_name}: not acknowledged by every reader within "
                    f"{ACK_WAIT_S:g} s of the end; a recorder may lack the run's last messages"
                )
        self.exit_code = code
        return code

    def interrupted(self, code: int, step: int, h: float, cause: str = "") -> None:
        """Stopped from outside before any other end (``cause``: what stopped it, e.g.
        SIGINT, SIGHUP, the runner gone): say so, once."""
        if self.finished:
            return
        self.finished = True
        verdict = (
            f"interrupted ({cause or 'SIGINT or SIGTERM'}) at t = {step * h:.3f} s, step {step}"
        )
        self.announce(code, "interrupted", verdict, step, h, self.timing_summary())
        self.publisher.wait_for_all_acked(Duration(seconds=1.0))

    def announce(
        self, code: int, reason: str, verdict: str, step: int, h: float, timing: dict | None
    ) -> None:
        """Publish the end of the run on /plant/run_end (delta_ros.run_end)."""
        self.reason = reason
        sim_t = step * h
        verdict = (verdict or f"run completed: t = {sim_t:.3f} s").removeprefix("[refused] ")
        end = RunEnd(reason, int(code), step, sim_t, verdict, timing)
        self.publisher.publish(build_run_end(end))
        self.node.get_logger().info(f"{ANNOUNCED}: {end.summary()}")


class RealtimeReport:
    """The realtime loop's statistics at the end of a run: computed, logged and written once.

    Parameters
    ----------
    timing, watchdog
        The plant's loop-timing statistics and command watchdog (delta_protocol).
    path
        Where to write the JSON report with its timeline ('' for nowhere).
    log
        Called with the one line that gives the summary.
    """

    def __init__(self, timing: Any, watchdog: Any, path: str, log: Callable[[str], Any]) -> None:
        self.timing, self.watchdog, self.path, self.log = timing, watchdog, path, log
        self.summary: dict | None = None

    def report(self, clock_start_s: float) -> dict:
        """The summary (NaN as None); the file also has the misses over time and when period 0
        started, ``clock_start_s`` (CLOCK_MONOTONIC, comparable with other processes')."""
        if self.summary is None:
            self.summary = json_safe(self.timing.summary() | self.watchdog.summary())
            self.log("realtime loop timing: " + json.dumps(self.summary))
            if self.path:
                timeline = self.timing.timeline() | {"clock_start_monotonic_s": clock_start_s}
                write_timing_report(self.path, self.summary, timeline)
        return self.summary


def json_safe(summary: dict) -> dict:
    """``summary`` with NaN as None (JSON has no NaN)."""
    return {
        key: (None if isinstance(value, float) and math.isnan(value) else value)
        for key, value in summary.items()
    }


def write_timing_report(path: str, summary: dict, timeline: dict) -> None:
    """Write the realtime loop statistics and their timeline to ``path`` (JSON)."""
    with open(path, "w") as stream:
        json.dump(summary | {"timeline": timeline}, stream, indent=2, allow_nan=False)


def finished_line(steps: int, h: float, wall_s: float, split: dict[str, float]) -> str:
    """The plant's last progress line: simulated and wall time, the cost per step by part."""
    parts = ", ".join(f"{name} {seconds / steps * 1e6:.0f} us" for name, seconds in split.items())
    link = environment.link_description()
    return (
        f"finished: t = {steps * h:.3f} s simulated in {wall_s:.2f} s wall (real-time factor "
        f"{steps * h / wall_s:.2f}); per step: {wall_s / steps * 1e6:.0f} us = {parts}"
        + (f"; link: {link}" if link else "")
    )
