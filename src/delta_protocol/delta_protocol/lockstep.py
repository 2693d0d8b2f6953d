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
``step_timeout``. Pure: no rclpy.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field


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


def format_stamp(stamp_ns: int | None) -> str:
    """A stamp as seconds with nanoseconds shown (a stamp off by 1 ns must be visible)."""
    if stamp_ns is None:
        return "none"
    sec, nsec = divmod(stamp_ns, 10**9)
    return f"{sec}.{nsec:09d} s"
