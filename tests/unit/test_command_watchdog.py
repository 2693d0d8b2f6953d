"""The realtime command watchdog and the lockstep answer classifier (pure, no ROS)."""

from __future__ import annotations

import pytest

from delta_protocol.lockstep import StepAnswers
from delta_protocol.watchdog import CommandWatchdog

H = 1_000_000  # 1 ms [ns]
JOINTS = ("joint1", "joint2", "joint3")


def run_periods(dog, periods, answered_for, start=0):
    """Publish a state every period and judge each joint; ``answered_for(joint, k)`` gives the
    step its newest command answers at period k. Returns the judgements by period."""
    out = []
    for k in range(start, start + periods):
        dog.state_published(k, k * H)
        out.append({j: dog.judge(j, answered_for(j, k), 1.5, (k + 1) * H) for j in JOINTS})
    return out


def test_a_punctual_controller_is_never_stale():
    dog = CommandWatchdog(JOINTS, H, timeout_periods=5)
    judged = run_periods(dog, 1000, lambda j, k: k)
    assert not any(v.stale for period in judged for v in period.values())
    summary = dog.summary()
    assert summary["joint1_stale_periods"] == 0 and summary["joint1_stale_episodes"] == 0
    assert summary["joint1_longest_unanswered_s"] == 0.0


def test_a_stalled_joint_is_named_once_with_its_age_and_stops_the_run():
    dog = CommandWatchdog(JOINTS, H, timeout_periods=5)
    # joint2 answers step 9 and then nothing: the state of step 10 (published at 10 ms) waits
    judged = run_periods(dog, 30, lambda j, k: min(k, 9) if j == "joint2" else k)
    stale = [k for k, period in enumerate(judged) if period["joint2"].stale]
    # period k starts at (k + 1) ms; state 10 went out at 10 ms: stale once (k + 1) - 10 > 5
    assert stale[0] == 15
    first = judged[15]["joint2"]
    assert (
        first.stop
        and "joint2" in first.event
        and "0.006000 s (6.000 periods > command_timeout_periods 5)" in first.event
    ), first.event
    assert "t = 0.009 s" in first.event  # the state its newest command answers
    assert all(not judged[k]["joint2"].event for k in stale[1:]), "named once"
    assert not any(p["joint1"].stale or p["joint3"].stale for p in judged)


@pytest.mark.parametrize("action,applied", [("hold", 1.5), ("zero", 0.0)])
def test_hold_and_zero_apply_their_torque_and_name_the_recovery(action, applied):
    dog = CommandWatchdog(JOINTS, H, timeout_periods=3, action=action)

    def answered(j, k):
        return k if j != "joint1" or k < 10 or k >= 20 else 9

    judged = run_periods(dog, 30, answered)
    stale = [k for k, p in enumerate(judged) if p["joint1"].stale]
    assert stale == list(range(13, 20))
    assert all(judged[k]["joint1"].effort == applied for k in stale)
    assert all(not judged[k]["joint1"].stop for k in stale)
    assert judged[20]["joint1"].event.startswith("joint1: fresh again")
    assert dog.summary()["joint1_stale_periods"] == 7
    assert dog.summary()["joint1_stale_episodes"] == 1


def test_a_plant_that_fell_behind_does_not_make_a_controller_stale():
    """States not published (the plant skipped periods) cannot be answered: no blame."""
    dog = CommandWatchdog(JOINTS, H, timeout_periods=5)
    dog.state_published(0, 0)
    assert not dog.judge("joint1", 0, 1.0, 1 * H).stale
    # the plant stalls 50 ms, then publishes state 50; the controller answered state 0
    dog.state_published(50, 50 * H)
    judged = dog.judge("joint1", 0, 1.0, 51 * H)
    assert not judged.stale and judged.unanswered_ns == H


def test_ages_are_exact_over_a_stall_far_longer_than_any_window():
    """A 3 s stall at 1 kHz: the command's state is still known, so its age is 3 s (the plant
    used to forget publication times after 1000 periods and report at most 1 s)."""
    dog = CommandWatchdog(JOINTS, H, timeout_periods=10_000, action="hold")
    run_periods(dog, 4000, lambda j, k: min(k, 500))
    assert dog.sent_ns(500) == 500 * H
    assert dog.summary()["joint1_longest_unanswered_s"] == pytest.approx(4000 * H * 1e-9 - 0.501)
    # once answered, old publication times are dropped (the log stays bounded)
    run_periods(dog, 2000, lambda j, k: k, start=4000)
    assert dog.sent_ns(500) is None
    assert len(dog._steps) < 300


def test_bad_configuration_is_refused_naming_the_parameter():
    with pytest.raises(ValueError, match="stale_command_action"):
        CommandWatchdog(JOINTS, H, 5, action="ignore")
    with pytest.raises(ValueError, match="command_timeout_periods"):
        CommandWatchdog(JOINTS, H, 0)


def test_lockstep_classifier_names_a_wrong_stamp_with_both_stamps():
    answers = StepAnswers(JOINTS, H)
    assert answers.classify("joint3", 7 * H, 7) == ("pending", "")
    assert answers.classify("joint3", 0, 7) == ("repeat", "")  # re-sent step 0 answered again
    kind, message = answers.classify("joint3", 7 * H + 1, 7)
    assert kind == "wrong"
    assert "0.007000001 s" in message and "expected 0.007000000 s" in message, message
    assert answers.classify("joint3", 8 * H, 7)[0] == "wrong", "a stamp ahead answers no step"
    reason, text = answers.timeout(["joint1", "joint3"], 7)
    assert reason == "wrong_stamp"
    assert "joint1 (silent)" in text
    assert "joint3 (answering the wrong step: 3 command(s), the last stamped 0.008000000 s" in text


def test_lockstep_timeout_of_silent_joints_is_a_step_timeout():
    answers = StepAnswers(JOINTS, H)
    answers.classify("joint2", 5 * H + 3, 5)  # wrong, but for an earlier step
    reason, text = answers.timeout(["joint2"], 6)
    assert (reason, text) == ("step_timeout", "joint2 (silent)")
