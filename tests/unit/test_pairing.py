"""delta_protocol.pairing: a state and a reference per stamp, one update each, without DDS."""

from __future__ import annotations

import pytest

from delta_protocol.pairing import MAX_PENDING_STATES, StepPairing, Update

H = 0.001
NS = 1_000_000


def pairing() -> StepPairing:
    return StepPairing(H, NS)


def test_state_then_reference_releases_one_update_with_h() -> None:
    p = pairing()
    assert p.state(0, 0.5) is None
    assert p.waiting_for_reference(0)
    (update,) = p.reference(0, [(0, 1.0, 2.0, 3.0)])
    assert update == Update(0, 0, 0.5, 1.0, 2.0, 3.0, H, True)
    assert not p.waiting_for_reference(0)


def test_window_ahead_then_states_each_release_their_step() -> None:
    p = pairing()
    window = [(k * NS, 0.1 * k, 0.0, 0.0) for k in range(5)]
    assert p.reference(2 * NS, window) == []  # stamps 2..6 ms, no state yet
    assert p.reference_ahead_ns() == 6 * NS
    updates = [p.state(k * NS, float(k)) for k in range(2, 7)]
    assert [u.step for u in updates] == [2, 3, 4, 5, 6]
    assert [u.r for u in updates] == [pytest.approx(0.1 * i) for i in range(5)]
    assert [u.first for u in updates] == [True, False, False, False, False]
    assert all(u.dt == H for u in updates)  # h itself, not a product of ns (bit for bit)


def test_repeat_of_the_last_step_is_answered_again_and_older_states_dropped() -> None:
    p = pairing()
    p.reference(0, [(0, 0.0, 0.0, 0.0), (NS, 0.0, 0.0, 0.0)])
    assert isinstance(p.state(0, 0.0), Update)
    assert p.state(0, 0.0) is True  # step 0 re-sent: the same answer again
    assert isinstance(p.state(NS, 0.0), Update)
    assert p.state(0, 0.0) is False  # older than the last answered: nothing
    assert p.reference(0, [(0, 9.0, 0.0, 0.0)]) == []  # a point of a step already answered
    assert 0 not in p.references


def test_skipped_periods_give_the_stamp_difference_as_dt_and_leave_nothing_behind() -> None:
    p = pairing()
    p.reference(0, [(k * NS, 0.0, 0.0, 0.0) for k in range(10)])
    p.state(0, 0.0)
    p.state(2 * NS, 0.0)  # waits for nothing: its reference is buffered
    update = p.state(5 * NS, 0.0)  # a realtime plant published 5 after 2
    assert update.dt == pytest.approx(3 * H)
    assert not p.states  # nothing older than the step answered is kept


def test_unmatched_states_are_bounded_and_the_drop_named() -> None:
    p = pairing()
    for k in range(MAX_PENDING_STATES + 5):
        assert p.state(k * NS, 0.0) is None
    assert len(p.states) == MAX_PENDING_STATES
    assert min(p.states) == 5 * NS  # the oldest went
    assert p.dropped == "reference"
