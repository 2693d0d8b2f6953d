"""delta_protocol.lockstep.PendingStep and the realtime source's clock decisions, without DDS."""

from __future__ import annotations

from delta_protocol.exit_codes import EXIT_WRONG_STAMP
from delta_protocol.lockstep import RESEND, PendingStep
from delta_protocol.realtime import RealtimeSteps
from delta_protocol.run_end import Verdict
from delta_protocol.timing import LoopTimingStats
from delta_protocol.watchdog import CommandWatchdog

JOINTS = ("joint1", "joint2", "joint3")
NS = 1_000_000
H = 0.001


def supervise(step: PendingStep, k: int, waited: float, since: float, waiting=()) -> object:
    return step.supervise(k, waited, since, 5.0, 0.25, "lockstep timeout", lambda: list(waiting))


def test_a_step_completes_with_every_joint_and_takes_their_efforts_in_joint_order() -> None:
    step = PendingStep(JOINTS, NS, H)
    for joint, effort in (("joint3", 3.0), ("joint1", 1.0)):
        assert step.answer(joint, effort, 7 * NS, 7) == ("pending", "")
        assert not step.complete
    step.answer("joint2", 2.0, 7 * NS, 7)
    assert step.complete
    assert step.take() == [1.0, 2.0, 3.0]
    assert not step.complete and step.efforts == dict.fromkeys(JOINTS)


def test_repeats_pass_silently_and_wrong_stamps_are_named_then_counted() -> None:
    step = PendingStep(JOINTS, NS, H)
    assert step.answer("joint1", 0.0, 2 * NS, 3) == ("repeat", "")
    kind, first = step.answer("joint1", 0.0, 3 * NS + 123456, 3)
    assert kind == "wrong" and "0.003123456 s" in first and "expected 0.003000000 s" in first
    kind, later = step.answer("joint1", 0.0, 9 * NS, 3)  # ahead of the plant: wrong as well
    assert kind == "wrong" and later.startswith("joint1: 2 commands answering no pending step")
    assert step.efforts["joint1"] is None  # none of them was kept


def test_state_zero_is_re_sent_then_the_timeout_names_the_silent_and_the_wrong() -> None:
    step = PendingStep(JOINTS, NS, H)
    assert supervise(step, 0, 0.1, 0.1) is None
    assert supervise(step, 0, 0.3, 0.3) == RESEND
    assert supervise(step, 4, 0.3, 0.3) is None  # only state 0 is re-sent
    step.answer("joint1", 1.0, 4 * NS, 4)
    step.answer("joint2", 1.0, 4 * NS + 1, 4)  # joint2 answers off the grid
    verdict = supervise(step, 4, 5.5, 5.5)
    assert isinstance(verdict, Verdict)
    assert verdict.exit_code == EXIT_WRONG_STAMP and verdict.reason == "wrong_stamp"
    assert "joint2 (answering the wrong step" in verdict.message
    assert "joint3 (silent)" in verdict.message and "joint1" not in verdict.message
    assert "no effort for step 4 (t = 0.004 s) after 5.5 s" in verdict.message


def test_a_step_zero_held_for_a_recorder_times_out_naming_the_recorder() -> None:
    step = PendingStep(JOINTS, NS, H)
    step.held = True
    verdict = supervise(step, 0, 6.0, 0.1, waiting=["recorder /recorder (no status yet)"])
    assert verdict == Verdict(
        "lockstep timeout: every joint answered step 0, but after 6.0 s still waiting for: "
        "recorder /recorder (no status yet)",
        1,
        "step_timeout",
    )


def realtime() -> RealtimeSteps:
    watchdog = CommandWatchdog(JOINTS, NS, 20, "stop")
    return RealtimeSteps(JOINTS, NS, watchdog, LoopTimingStats(H))


def test_periods_due_follow_the_elapsed_time_and_stop_at_the_run_length() -> None:
    steps = realtime()
    assert steps.periods_due(0, None) == 0
    assert steps.periods_due(3 * NS - 1, None) == 2
    assert steps.periods_due(3 * NS, None) == 3
    assert steps.periods_due(10 * NS, 7) == 7


def test_a_joint_is_silent_from_the_start_or_from_its_newest_admitted_command() -> None:
    steps = realtime()
    steps.published(0)
    steps.arrive("joint1", int(100.2e9), 0.0, 0)  # arrived at 100.2 s (monotonic)
    steps.arrive("joint2", int(100.9e9), 0.0, 0)
    assert steps.silent(101.0, 100.0, 0.5) == ["joint1", "joint3"]
    assert steps.silent(100.4, 100.0, 0.5) == []
