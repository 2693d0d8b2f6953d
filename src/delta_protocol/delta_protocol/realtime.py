"""Realtime stepping: which command each period applies, and whether it may be applied.

Period k (wall time [k h, (k+1) h) from the clock's start) is integrated with, per joint, the
newest command that had *arrived* by the period's start: a zero-order hold with the one-sample
delay real hardware has. A command is admitted only if it answers a state the plant published:
its stamp lies on the step grid and names a step no later than the newest published one. Any
other command (off the grid, ahead of the plant, a wall-clock stamp) is never applied; it is
named once per joint, and when the watchdog (``delta_protocol.watchdog``) then finds the
joint's last admitted command stale, the verdict is ``wrong_stamp`` (the joint answered, but
not a published state) instead of ``stale_command``. Pure: no rclpy, no clock of its own.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field

from delta_protocol.exit_codes import EXIT_STALE_COMMAND, EXIT_WRONG_STAMP
from delta_protocol.lockstep import format_stamp
from delta_protocol.timing import LoopTimingStats
from delta_protocol.watchdog import CommandWatchdog


@dataclass
class Rejected:
    """Commands of one joint that answered no published state."""

    total: int = 0  # over the run [-]
    since_admitted: int = 0  # since the joint's last admitted command [-]
    last_stamp_ns: int | None = None
    newest_published: int = -1  # the newest published step when the last one came


@dataclass(frozen=True)
class PeriodOutcome:
    """What one period applies, or why the run stops before it."""

    tau: list[float]  # N m, per joint
    events: list[tuple[bool, str]] = field(default_factory=list)  # (is an error, log line)
    stop: str = ""  # the verdict's message when the run must stop before this period
    exit_code: int = 0
    reason: str = ""


class RealtimeSteps:
    """The realtime step source (module docstring).

    Parameters
    ----------
    joints : sequence of str
        Joint names, in the plant's order.
    period_ns : int
        Control period h [ns], > 0.
    watchdog : CommandWatchdog
        Judges each joint's newest admitted command at each period's start.
    timing : LoopTimingStats
        Collects command ages and deadline misses.
    history : int
        Admitted commands kept per joint [-].
    """

    def __init__(
        self,
        joints: Sequence[str],
        period_ns: int,
        watchdog: CommandWatchdog,
        timing: LoopTimingStats,
        history: int = 256,
    ) -> None:
        self.joints = tuple(joints)
        self.period_ns = period_ns
        self.watchdog = watchdog
        self.timing = timing
        self.newest_published = -1
        # per joint: admitted (arrival wall ns, effort, stamp ns), oldest first
        self.arrivals: dict[str, deque] = {j: deque(maxlen=history) for j in self.joints}
        self.rejected = {j: Rejected() for j in self.joints}

    def published(self, step: int) -> None:
        """The state of ``step`` went out (a re-send too)."""
        self.newest_published = max(self.newest_published, step)

    def answered(self, step: int) -> bool:
        """Whether every joint's newest admitted command answers ``step`` or a later state."""
        stamp_ns = step * self.period_ns
        return all(a and a[-1][2] >= stamp_ns for a in self.arrivals.values())

    def arrive(self, joint: str, arrival_ns: int, effort: float, stamp_ns: int) -> str:
        """A command of ``joint`` arrived at ``arrival_ns`` [ns]; returns a line naming it when
        it answers no published state (the first of the joint), else ''."""
        step, off_grid = divmod(stamp_ns, self.period_ns)
        if stamp_ns >= 0 and not off_grid and step <= self.newest_published:
            self.arrivals[joint].append((arrival_ns, effort, stamp_ns))
            self.rejected[joint].since_admitted = 0
            return ""
        record = self.rejected[joint]
        record.total += 1
        record.since_admitted += 1
        record.last_stamp_ns = stamp_ns
        record.newest_published = self.newest_published
        if record.total > 1:
            return ""
        newest = self.newest_published
        return (
            f"{joint}: command stamped {format_stamp(stamp_ns)} answers no published state "
            f"(the newest is step {newest}, {format_stamp(newest * self.period_ns)}); "
            "never applied"
        )

    def latest(self, joint: str, start_ns: int) -> tuple[float, int]:
        """(effort, stamp ns) of ``joint``'s newest command arrived by ``start_ns``; (0, -1)
        when none has."""
        for arrival_ns, value, stamp in reversed(self.arrivals[joint]):
            if arrival_ns <= start_ns:
                return value, stamp
        return 0.0, -1

    def periods_due(self, elapsed_ns: int, last_steps: int | None) -> int:
        """The last period due ``elapsed_ns`` after the clock's start (at most ``last_steps``,
        the run's length, when it has one)."""
        due = elapsed_ns // self.period_ns
        return due if last_steps is None else min(due, last_steps)

    def silent(self, now_s: float, start_s: float, timeout_s: float) -> list[str]:
        """The joints whose newest admitted command arrived more than ``timeout_s`` before
        ``now_s`` (or none since the clock's start ``start_s``): the run ends naming them."""
        return [
            j
            for j in self.joints
            if now_s - (self.arrivals[j][-1][0] * 1e-9 if self.arrivals[j] else start_s) > timeout_s
        ]

    def period(self, k: int, start_ns: int, h: float) -> PeriodOutcome:
        """Judge and pick every joint's command for period ``k`` starting at ``start_ns`` [ns]
        (``h`` the period [s], for the messages)."""
        wanted_ns = (k - 1) * self.period_ns  # the answer to the previous state
        tau, events = [], []
        for joint in self.joints:
            effort, stamp_ns = self.latest(joint, start_ns)
            step = stamp_ns // self.period_ns if stamp_ns >= 0 else -1
            judged = self.watchdog.judge(joint, step, effort, start_ns)
            if judged.event:
                events.append((judged.stale, f"t = {k * h:.3f} s: {judged.event}"))
            if judged.stop:
                return self._stop(joint, k, h, judged.unanswered_ns, events)
            tau.append(judged.effort)
            sent = self.watchdog.sent_ns(step) if stamp_ns >= 0 else None
            # Periods 0 and 1 apply the answers to state 0, the start's handshake, which arrived
            # before the clock started: not judged. A later period that still applies one is a
            # miss, but its age is not a realtime answer's (the plant waited for it).
            if k > 1:
                self.timing.add_command(
                    joint,
                    fresh=stamp_ns == wanted_ns,
                    age_s=(start_ns - sent) * 1e-9 if sent and stamp_ns > 0 else math.nan,
                )
        return PeriodOutcome(tau, events)

    def _stop(
        self, joint: str, k: int, h: float, unanswered_ns: int, events: list
    ) -> PeriodOutcome:
        record = self.rejected[joint]
        limit = f"command_timeout_periods {self.watchdog.timeout_periods} x {h * 1e3:g} ms"
        if record.since_admitted:
            newest = record.newest_published
            message = (
                f"realtime: {joint} answers no published state: {record.since_admitted} "
                f"command(s) since its last admitted one, the last stamped "
                f"{format_stamp(record.last_stamp_ns)} (newest published step {newest}, "
                f"{format_stamp(newest * self.period_ns)}); its last admitted command "
                f"is {unanswered_ns * 1e-9:.3f} s old at t = {k * h:.3f} s (> {limit}); "
                "stopping the run"
            )
            return PeriodOutcome([], events, message, EXIT_WRONG_STAMP, "wrong_stamp")
        message = (
            f"realtime: stale command from {joint} at t = {k * h:.3f} s "
            f"(age {unanswered_ns * 1e-9:.3f} s > {limit}); stopping the "
            "run before a stale command is applied"
        )
        return PeriodOutcome([], events, message, EXIT_STALE_COMMAND, "stale_command")
