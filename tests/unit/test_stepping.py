"""delta_sim.stepping: the realtime step source and the start gate, without DDS."""

from __future__ import annotations

import math

import pytest

from delta_protocol.exit_codes import EXIT_STALE_COMMAND, EXIT_WRONG_STAMP
from delta_protocol.participants import Participants
from delta_protocol.realtime import RealtimeSteps
from delta_protocol.start_gate import GraphView, StartGate, start_pose_mismatch
from delta_protocol.timing import LoopTimingStats
from delta_protocol.watchdog import CommandWatchdog

JOINTS = ("joint1", "joint2", "joint3")
H_NS = 1_000_000
MS = 1_000_000  # ns


def make_steps(timeout_periods: int = 100) -> RealtimeSteps:
    watchdog = CommandWatchdog(JOINTS, H_NS, timeout_periods, "stop")
    return RealtimeSteps(JOINTS, H_NS, watchdog, LoopTimingStats(1e-3))


def run_periods(steps: RealtimeSteps, first: int, last: int, answer, t0_ns: int = 0):
    """Publish states ``first..last`` (state k at t0 + k ms), each joint answering state k with
    ``answer(joint, k)`` -> (stamp ns, effort) or None, 0.3 ms later; the outcome of every
    period, or of the one that stops the run."""
    outcomes = []
    for k in range(first, last + 1):
        start = t0_ns + k * MS
        outcome = steps.period(k, start, 1e-3)
        outcomes.append(outcome)
        if outcome.stop:
            return outcomes
        steps.published(k)
        steps.watchdog.state_published(k, start)
        for joint in JOINTS:
            reply = answer(joint, k)
            if reply is not None:
                steps.arrive(joint, start + 300_000, reply[1], reply[0])
    return outcomes


def test_a_command_answering_a_published_state_is_applied_one_period_later():
    steps = make_steps()
    outcomes = run_periods(steps, 0, 20, lambda j, k: (k * H_NS, float(k)))
    assert all(not o.stop for o in outcomes)
    # period k applies the answer to state k - 1 (zero-order hold, one-sample delay)
    assert outcomes[10].tau == [9.0, 9.0, 9.0]
    assert outcomes[0].tau == [0.0, 0.0, 0.0]


@pytest.mark.parametrize(
    "bad_stamp",
    [
        lambda k: k * H_NS + 123_456,  # off the step grid
        lambda k: (k + 10_000) * H_NS,  # 10 s ahead of the plant
        lambda k: 1_798_000_000 * 10**9 + k,  # a wall-clock stamp
        lambda k: -H_NS,  # negative
    ],
)
def test_a_command_answering_no_published_state_is_never_applied_and_named(bad_stamp):
    steps = make_steps(timeout_periods=100)
    outcomes = run_periods(
        steps,
        0,
        400,
        lambda j, k: (bad_stamp(k), 99.0) if j == "joint3" and k >= 50 else (k * H_NS, 1.0),
    )
    last = outcomes[-1]
    assert last.stop and last.exit_code == EXIT_WRONG_STAMP and last.reason == "wrong_stamp"
    assert "joint3 answers no published state" in last.stop
    # never applied: joint3's torque stayed its last admitted answer, never 99
    assert all(o.tau[2] != 99.0 for o in outcomes if o.tau)
    # stopped once the last admitted answer (to state 49) left a state unanswered > 100 periods
    assert 150 <= len(outcomes) - 1 <= 152, len(outcomes)


def test_one_future_stamp_then_silence_cannot_blind_the_watchdog():
    steps = make_steps(timeout_periods=100)
    outcomes = run_periods(
        steps,
        0,
        1000,
        lambda j, k: (
            (k * H_NS, 1.0)
            if j != "joint3" or k < 20
            else ((k + 10_000) * H_NS, 5.0)
            if k == 20
            else None
        ),
    )
    last = outcomes[-1]
    assert last.stop and last.reason == "wrong_stamp" and "joint3" in last.stop
    assert len(outcomes) - 1 < 130


def test_silence_alone_is_a_stale_command():
    steps = make_steps(timeout_periods=100)
    outcomes = run_periods(
        steps, 0, 1000, lambda j, k: (k * H_NS, 1.0) if j != "joint2" or k < 30 else None
    )
    last = outcomes[-1]
    assert last.stop and last.exit_code == EXIT_STALE_COMMAND and last.reason == "stale_command"
    assert last.stop.startswith("realtime: stale command from joint2 at t = ")


def test_the_first_rejected_command_of_a_joint_is_named_once():
    steps = make_steps()
    steps.published(0)
    first = steps.arrive("joint1", 1, 0.0, 5 * H_NS)
    again = steps.arrive("joint1", 2, 0.0, 6 * H_NS)
    assert "joint1: command stamped 0.005000000 s answers no published state" in first
    assert again == ""
    assert steps.arrive("joint1", 3, 0.5, 0) == "" and steps.latest("joint1", 10) == (0.5, 0)


def test_ages_are_measured_from_the_state_s_publication():
    steps = make_steps()
    run_periods(steps, 0, 50, lambda j, k: (k * H_NS, 1.0))
    summary = steps.timing.summary()
    assert math.isclose(summary["command_age_p50_us"], 1000.0, rel_tol=1e-9)


def view(**changes) -> GraphView:
    ready = dict(
        effort_publishers={j: 1 for j in JOINTS},
        unsettled=[],
        state_matched=4,
        state_discovered=4,
        effort_listeners={f"/{j}/effort_command": 1 for j in JOINTS},
        aux_matched={"/platform_pose": 1, "/plant/disturbance": 1, "/clock": 2},
        clock_reliable=2,
        trajectory_on_clock=True,
        start_pose=[0.1, 0.2, 0.3],
    )
    return GraphView(**(ready | changes))


GATE = StartGate(
    JOINTS,
    {j: f"/{j}/effort_command" for j in JOINTS},
    Participants(tuple(JOINTS), listeners=1),
)


def test_the_gate_opens_when_everyone_is_connected():
    assert GATE.missing(view()) == []


@pytest.mark.parametrize(
    ("changes", "phrase"),
    [
        ({"effort_publishers": {"joint1": 1, "joint2": 0, "joint3": 1}}, "joint2 (no matched"),
        ({"unsettled": ["/joint1/effort_command"]}, "publishers not yet identified"),
        ({"state_matched": 3, "state_discovered": 3}, "/joint_states subscribers (3 of 4 matched)"),
        ({"state_discovered": 5}, "(4 of 5 discovered matched)"),
        (
            {"effort_listeners": {"/joint1/effort_command": 0, "/joint2/effort_command": 1}}
            | {"effort_listeners": {f"/{j}/effort_command": int(j != "joint1") for j in JOINTS}},
            "/joint1/effort_command subscribers besides the plant (0 of 1",
        ),
        (
            {"aux_matched": {"/platform_pose": 1, "/plant/disturbance": 1, "/clock": 1}},
            "/clock subscribers (1 of 2 matched)",
        ),
        ({"clock_reliable": 1}, "/clock reliable subscribers (1 of 2 discovered)"),
        ({"trajectory_on_clock": False}, "trajectory (no matched /clock subscription yet)"),
        ({"start_pose": None}, "the trajectory's start pose"),
    ],
)
def test_the_gate_names_who_is_missing(changes, phrase):
    missing = GATE.missing(view(**changes))
    assert len(missing) == 1 and phrase in missing[0], missing


def test_the_start_pose_must_match_the_reference():
    assert start_pose_mismatch(JOINTS, [0.1, 0.2, 0.3], [0.1, 0.2, 0.3], 1e-6) is None
    assert start_pose_mismatch(JOINTS, [0.1, 0.2, 0.3], None, 1e-6) is None
    text = start_pose_mismatch(JOINTS, [0.1, 0.2, 0.3], [0.1, 0.25, 0.3], 1e-6)
    assert "joint2 is 0.05 rad off" in text and "initial_positions_rad" in text


def test_a_decimated_topic_keeps_its_rate_when_realtime_skips_steps():
    """Realtime publishes only the last of the periods integrated at once: a topic decimated by
    10 goes out at the first published step at or after each multiple of 10, not only on
    published multiples (which a plant that fell behind steps over)."""
    from delta_sim.decimation import Decimation

    lockstep = Decimation(10)
    assert [k for k in range(35) if lockstep.due(k)] == [0, 10, 20, 30]
    published = [0, 1, 3, 7, 9, 12, 13, 19, 22, 30, 31, 38, 41, 59, 61]
    realtime = Decimation(10)
    due = [k for k in published if realtime.due(k)]
    assert due == [0, 12, 22, 30, 41, 59, 61]
    # the old rule (k % 10 == 0) would have sent only 0 and 30 of these
    assert [k for k in published if k % 10 == 0] == [0, 30]
    assert not any(Decimation(0).due(k) for k in range(20))


def test_answered_once_every_joint_has_answered_the_state_or_a_later_one():
    """``answered(k)``, when the realtime plant publishes a period's auxiliaries: only once each
    joint's newest admitted command answers state k (or later); a wrong stamp counts for none."""
    steps = make_steps()
    steps.published(0)
    steps.published(1)
    assert not steps.answered(1)  # nothing yet
    steps.arrive(JOINTS[0], 10, 1.0, 1 * H_NS)
    steps.arrive(JOINTS[1], 11, 1.0, 1 * H_NS)
    assert not steps.answered(1)  # one joint missing
    steps.arrive(JOINTS[2], 12, 1.0, 0)  # answers the older state
    assert steps.answered(0) and not steps.answered(1)
    steps.arrive(JOINTS[2], 13, 1.0, 1 * H_NS + 1)  # off the grid: not admitted
    assert not steps.answered(1)
    steps.arrive(JOINTS[2], 14, 1.0, 1 * H_NS)
    assert steps.answered(1) and steps.answered(0) and not steps.answered(2)
