"""Realtime command watchdog: a per-joint timeout on commands, as a controller manager has.

Protocol. The plant tells the watchdog every state it hands to DDS (``state_published(step,
wall_ns)``) and, at the start of every period it integrates, asks it to judge each joint's
newest command (``judge(joint, answered_step, start_ns)``, ``answered_step`` being the step
whose state that command answers, -1 before the first command). A joint is *waiting* since the
first state published after the one its newest command answers:

    unanswered_ns = start_ns - wall_ns(first published step > answered_step)   (0 if none)

and its command is *stale* when ``unanswered_ns > command_timeout_periods * period_ns``. Measured
from publication, not from the step number, so a plant that fell behind (and published no state
for the periods it skipped) never makes a controller look stale: only a controller that leaves a
published state unanswered does.

On the transition to stale the joint is named (joint, simulated time, age) once, and the
configured action applies while it stays stale:
  stop (default)  the run ends with verdict ``stale_command`` before that period is integrated;
  hold            the newest command keeps being applied (zero-order hold, the old behaviour);
  zero            0 N m is applied until a fresh command arrives.
Recovery (hold, zero) is named too. Counts over the whole run, however long a stall lasts:
stale periods per joint, stale episodes, the longest unanswered time.

The published-state log keeps every state some joint has not answered yet (and nothing older),
so the command age of ``delta_protocol.timing`` is exact for any stall length: a command
answering a state published 3 s ago is 3 s old. Pure: no rclpy, no clock of its own.
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence
from dataclasses import dataclass, field

STALE_ACTIONS = ("stop", "hold", "zero")


@dataclass
class JointWatch:
    """One joint's watchdog counters."""

    stale: bool = False
    stale_since_ns: int = 0
    stale_periods: int = 0  # periods integrated (or refused) with a stale command [-]
    episodes: int = 0  # transitions to stale [-]
    longest_unanswered_ns: int = 0  # the longest time a published state went unanswered [ns]


@dataclass(frozen=True)
class Judgement:
    """The watchdog's word on one joint's command for one period.

    ``effort`` is what to apply (the command, or 0 under ``zero``); ``stop`` asks the plant to
    end the run; ``event`` is a one-line message to log (a transition), or ''."""

    effort: float
    stale: bool
    stop: bool
    event: str = ""
    unanswered_ns: int = 0


@dataclass
class CommandWatchdog:
    """Per-joint stale-command timeout of the realtime plant (module docstring).

    Parameters
    ----------
    joints : sequence of str
        Joint names.
    period_ns : int
        Control period h [ns], > 0.
    timeout_periods : int
        ``command_timeout_periods``: a state unanswered for longer than this many periods makes
        the joint's command stale [-], >= 1.
    action : str
        ``stale_command_action``: stop | hold | zero.
    """

    joints: Sequence[str]
    period_ns: int
    timeout_periods: int
    action: str = "stop"
    watches: dict[str, JointWatch] = field(init=False)
    _steps: list[int] = field(init=False, default_factory=list)
    _walls: list[int] = field(init=False, default_factory=list)
    _answered: dict[str, int] = field(init=False)

    def __post_init__(self) -> None:
        if self.action not in STALE_ACTIONS:
            raise ValueError(
                f"stale_command_action: {self.action!r} is not one of {', '.join(STALE_ACTIONS)}"
            )
        if self.period_ns <= 0:
            raise ValueError(f"period_ns: {self.period_ns} must be > 0")
        if self.timeout_periods < 1:
            raise ValueError(f"command_timeout_periods: {self.timeout_periods} must be >= 1")
        self.watches = {j: JointWatch() for j in self.joints}
        self._answered = {j: -1 for j in self.joints}

    @property
    def timeout_ns(self) -> int:
        return self.timeout_periods * self.period_ns

    # ----------------------------------------------------------------- the published-state log
    def state_published(self, step: int, wall_ns: int) -> None:
        """The state of ``step`` was handed to DDS at ``wall_ns`` (monotonic) [ns]."""
        if self._steps and step <= self._steps[-1]:
            return  # a re-send keeps its first publication time
        self._steps.append(step)
        self._walls.append(wall_ns)

    def sent_ns(self, step: int) -> int | None:
        """When the state of ``step`` was handed to DDS, if still kept (every state some joint
        has not answered yet, and the newest answered one of each joint, are kept)."""
        i = bisect.bisect_left(self._steps, step)
        if i < len(self._steps) and self._steps[i] == step:
            return self._walls[i]
        return None

    def _prune(self) -> None:
        oldest = min(self._answered.values())
        i = bisect.bisect_left(self._steps, oldest)
        if i > 256:  # amortised: slicing costs O(n)
            del self._steps[:i]
            del self._walls[:i]

    def unanswered_ns(self, answered_step: int, now_ns: int) -> int:
        """How long the first state published after ``answered_step`` has waited at
        ``now_ns`` [ns] (0 when every published state is answered)."""
        i = bisect.bisect_right(self._steps, answered_step)
        if i >= len(self._steps):
            return 0
        return max(0, now_ns - self._walls[i])

    # ----------------------------------------------------------------- judging
    def judge(self, joint: str, answered_step: int, effort: float, start_ns: int) -> Judgement:
        """Judge ``joint``'s newest command, ``effort`` [N m] answering ``answered_step`` (-1:
        none yet), for the period that starts at ``start_ns`` (monotonic) [ns]."""
        if answered_step > self._answered[joint]:
            self._answered[joint] = answered_step
            self._prune()
        watch = self.watches[joint]
        waited = self.unanswered_ns(answered_step, start_ns)
        watch.longest_unanswered_ns = max(watch.longest_unanswered_ns, waited)
        stale = waited > self.timeout_ns
        event = ""
        if stale and not watch.stale:
            watch.stale, watch.stale_since_ns = True, start_ns
            watch.episodes += 1
            answered = (
                f"the newest answers the state of t = {answered_step * self.period_ns * 1e-9:.3f} s"
                if answered_step >= 0
                else "no command yet"
            )
            event = (
                f"{joint}: stale command: {answered}, a published state unanswered for "
                f"{waited * 1e-9:.6f} s ({waited / self.period_ns:.3f} periods > "
                f"command_timeout_periods {self.timeout_periods}); "
                f"stale_command_action={self.action}"
            )
        elif not stale and watch.stale:
            watch.stale = False
            event = (
                f"{joint}: fresh again after {(start_ns - watch.stale_since_ns) * 1e-9:.3f} s stale"
            )
        if stale:
            watch.stale_periods += 1
        applied = 0.0 if stale and self.action == "zero" else effort
        return Judgement(
            effort=applied,
            stale=stale,
            stop=stale and self.action == "stop",
            event=event,
            unanswered_ns=waited,
        )

    def summary(self) -> dict[str, float | int]:
        """Counts for the timing report: per joint stale periods, episodes, longest wait [s]."""
        out: dict[str, float | int] = {
            "command_timeout_periods": self.timeout_periods,
        }
        for joint, watch in self.watches.items():
            out[f"{joint}_stale_periods"] = watch.stale_periods
            out[f"{joint}_stale_episodes"] = watch.episodes
            out[f"{joint}_longest_unanswered_s"] = watch.longest_unanswered_ns * 1e-9
        return out
