"""Lockstep: which pending step a command answers, and who to name when a step times out.

The plant waits at step k for one command per joint stamped exactly t_k = k h. Every command
that arrives is classified:
  pending  stamp = t_k: the answer the plant waits for;
  repeat   a stamp on the step grid before t_k: the second answer to a re-sent state (step 0 is
           re-sent while its endpoints match), ignored without a word;
  wrong    anything else (off the grid, or ahead of t_k): it answers no step. Named at once with
           the stamp it carried and the one expected (the first of each joint, then counted).
When step k times out, each joint still missing is named either *silent* (nothing from it since
step k was published) or *answering the wrong step* (the last stamp it carried since then and
how many), and the verdict is ``wrong_stamp`` if any missing joint was answering, else
``step_timeout``. :class:`PendingStep` holds the answers of the step the plant waits on and
decides, from the wall times it is given, when step 0 is re-sent and when a step times out.
Pure: no rclpy, no clock of its own.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from delta_protocol.exit_codes import EXIT_WRONG_STAMP
from delta_protocol.run_end import Verdict


@dataclass
class JointAnswers:
    since_step: int = -1  # the step the counts below are for
    answers: int = 0  # commands received while that step was pending, not answering it
    last_stamp_ns: int | None = None
    wrong_total: int = 0  # wrong stamps over the run [-]


@dataclass
class StepAnswers:
    """Classifies lockstep commands per joint (module docstring).

    Parameters
    ----------
    joints : sequence of str
        Joint names.
    period_ns : int
        Control period h [ns], > 0.
    """

    joints: Sequence[str]
    period_ns: int
    by_joint: dict[str, JointAnswers] = field(init=False)

    def __post_init__(self) -> None:
        self.by_joint = {j: JointAnswers() for j in self.joints}

    def classify(self, joint: str, stamp_ns: int, step: int) -> tuple[str, str]:
        """Classify ``joint``'s command stamped ``stamp_ns`` while ``step`` is pending.

        Returns ``(kind, message)``: kind pending | repeat | wrong; message is a one-line
        naming for the log ('' when there is nothing to say now)."""
        expected_ns = step * self.period_ns
        if stamp_ns == expected_ns:
            return "pending", ""
        record = self.by_joint[joint]
        if record.since_step != step:
            record.since_step, record.answers = step, 0
        record.answers += 1
        record.last_stamp_ns = stamp_ns
        on_grid = stamp_ns >= 0 and stamp_ns % self.period_ns == 0
        if on_grid and stamp_ns < expected_ns:
            return "repeat", ""
        record.wrong_total += 1
        message = ""
        if record.wrong_total == 1:
            message = (
                f"{joint}: command stamped {format_stamp(stamp_ns)} answers no pending step "
                f"(expected {format_stamp(expected_ns)}, step {step}); ignored"
            )
        return "wrong", message

    def timeout(self, missing: Sequence[str], step: int) -> tuple[str, str]:
        """``(reason, text)`` for step ``step`` timing out with ``missing`` joints: reason
        ``wrong_stamp`` when one of them was answering, else ``step_timeout``; text names each
        joint silent or answering the wrong step."""
        expected_ns = step * self.period_ns
        parts = []
        answering = False
        for joint in missing:
            record = self.by_joint[joint]
            if record.since_step == step and record.answers:
                answering = True
                parts.append(
                    f"{joint} (answering the wrong step: {record.answers} command(s), the last "
                    f"stamped {format_stamp(record.last_stamp_ns)}, expected "
                    f"{format_stamp(expected_ns)})"
                )
            else:
                parts.append(f"{joint} (silent)")
        return ("wrong_stamp" if answering else "step_timeout"), ", ".join(parts)


RESEND = "resend"
""":meth:`PendingStep.supervise`'s decision to publish state 0 again."""


class PendingStep:
    """The step the plant waits on: one answer per joint (module docstring).

    Parameters
    ----------
    joints : sequence of str
        Joint names, in the plant's order (the order of :meth:`take`).
    period_ns : int
        Control period h [ns], > 0.
    period_s : float
        The same in seconds, for messages.
    """

    def __init__(self, joints: Sequence[str], period_ns: int, period_s: float) -> None:
        self.joints = tuple(joints)
        self.period_s = period_s
        self.answers = StepAnswers(self.joints, period_ns)
        self.efforts: dict[str, float | None] = dict.fromkeys(self.joints)
        self.held = False  # every joint answered step 0, a recorder has not heard it all yet

    def answer(self, joint: str, effort: float, stamp_ns: int, step: int) -> tuple[str, str]:
        """``joint``'s command stamped ``stamp_ns`` while ``step`` is pending: kept if it
        answers it. Returns ``(kind, message)`` as :meth:`StepAnswers.classify`, except that a
        wrong stamp always gets a message (the first in full, the later ones counted: log those
        throttled)."""
        kind, message = self.answers.classify(joint, stamp_ns, step)
        if kind == "pending":
            self.efforts[joint] = effort
        elif kind == "wrong" and not message:
            message = (
                f"{joint}: {self.answers.by_joint[joint].wrong_total} commands answering no "
                f"pending step so far (the last stamped {stamp_ns} ns, expected "
                f"{step * self.answers.period_ns} ns)"
            )
        return kind, message

    @property
    def complete(self) -> bool:
        """Whether every joint has answered the pending step."""
        return all(v is not None for v in self.efforts.values())

    def take(self) -> list[float]:
        """The pending step's efforts in joint order [N m]; the next step starts empty."""
        tau = [self.efforts[j] for j in self.joints]
        self.clear()
        return tau  # type: ignore[return-value]

    def clear(self) -> None:
        """Forget the answers held (realtime: the clock starts; lockstep: the step is taken)."""
        self.efforts = dict.fromkeys(self.joints)

    def supervise(
        self,
        step: int,
        waited_s: float,
        since_published_s: float,
        timeout_s: float,
        resend_after_s: float,
        source: str,
        recorders_waiting: Callable[[], list[str]],
    ) -> Verdict | str | None:
        """What the plant does about the pending ``step``, ``waited_s`` after its first
        publication and ``since_published_s`` after the last: a :class:`Verdict` once
        ``timeout_s`` has passed (naming who did not answer, or which recorder did not hear
        step 0), :data:`RESEND` for state 0 after ``resend_after_s``, else None. ``source``
        names the step source in the verdict."""
        if waited_s > timeout_s and self.held:
            return Verdict(
                f"{source}: every joint answered step 0, but after {waited_s:.1f} s still "
                f"waiting for: {', '.join(recorders_waiting())}",
                1,
                "step_timeout",
            )
        if waited_s > timeout_s:
            missing = [j for j, v in self.efforts.items() if v is None]
            reason, named = self.answers.timeout(missing, step)
            return Verdict(
                f"{source}: no effort for step {step} (t = {step * self.period_s:.3f} s) "
                f"after {waited_s:.1f} s from: {named}",
                EXIT_WRONG_STAMP if reason == "wrong_stamp" else 1,
                reason,
            )
        if step == 0 and since_published_s > resend_after_s:
            return RESEND
        return None


def format_stamp(stamp_ns: int | None) -> str:
    """A stamp as seconds with nanoseconds shown (a stamp off by 1 ns must be visible)."""
    if stamp_ns is None:
        return "none"
    sec, nsec = divmod(stamp_ns, 10**9)
    return f"{sec}.{nsec:09d} s"
