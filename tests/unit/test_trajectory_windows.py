"""delta_trajectory.windows.WindowSchedule: which reference windows go out on which /clock tick,
checked against the rules written out directly (a window is covered, the horizon grows by one
per tick, nothing past the run) over many tick sequences, and the default run worked by hand."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from delta_protocol.pairing import MAX_PENDING_REFERENCES, StepPairing
from delta_trajectory.windows import LEAD, WindowSchedule


def test_the_default_run_sends_everything_within_its_first_ticks_and_then_stops():
    # 5 s at 1 kHz, windows of 100 steps: windows 0 ... 50 (the last holds step 5000 alone)
    schedule = WindowSchedule(window=100, ahead=100, last_step=5000)
    assert schedule.at_start() == [0, 1, 2]
    sent = [0, 1, 2]
    for k in range(48):
        resend, new = schedule.tick(k)
        assert resend is None
        assert new == [3 + k], k  # one window more per tick
        sent += new
        assert not schedule.done or k >= 1
    assert sent == list(range(51))
    assert schedule.steps(0) == (0, 99) and schedule.steps(49) == (4900, 4999)
    assert schedule.steps(50) == (5000, 5000)  # the last window holds the last step alone
    assert schedule.done  # step 47's tick: everything out, step 0 long complete
    assert schedule.tick(48) == (None, [])


def test_a_repeated_tick_asks_for_its_window_again_and_sends_nothing_new():
    schedule = WindowSchedule(window=100, ahead=100, last_step=5000)
    schedule.at_start()
    assert schedule.tick(0) == (None, [3])
    assert schedule.tick(0) == (0, [])  # the plant re-published state 0
    assert schedule.tick(1) == (None, [4])


def test_step_zero_must_be_complete_before_the_clock_is_dropped():
    # a run whose windows are all out before step 0: done only at a tick of step 1
    schedule = WindowSchedule(window=100, ahead=100, last_step=150)
    assert schedule.at_start() == [0, 1]
    assert not schedule.done
    assert schedule.tick(0) == (None, [])
    assert not schedule.done  # state 0 may still be re-sent
    assert schedule.tick(1) == (None, [])
    assert schedule.done


def test_a_run_without_end_is_followed_for_ever():
    schedule = WindowSchedule(window=10, ahead=3, last_step=None)
    schedule.at_start()
    for k in range(0, 10_000, 7):
        schedule.tick(k)
        assert not schedule.done
    assert schedule.next_window == 9_996 // 10 + 3 + 1


@given(
    window=st.integers(1, 50),
    ahead=st.integers(1, 8),
    last_step=st.one_of(st.none(), st.integers(0, 2_000)),
    gaps=st.lists(st.integers(0, 120), min_size=1, max_size=60),
)
def test_the_rules_hold_for_any_ticks(window, ahead, last_step, gaps):
    schedule = WindowSchedule(window=window, ahead=ahead, last_step=last_step)
    last_window = None if last_step is None else last_step // window

    def capped(j: int) -> int:
        return j if last_window is None else min(j, last_window)

    sent = schedule.at_start()
    assert sent == list(range(capped(min(ahead, LEAD)) + 1))
    step = 0
    for gap in gaps:
        step += gap  # a tick of the same step again when the gap is 0 (after the first)
        before = list(sent)
        resend, new = schedule.tick(step)
        w = step // window
        if resend is not None:
            assert new == [] and resend == w
            continue
        sent += new
        # in order, each once, nothing past the run
        assert sent == list(range(len(sent)))
        assert last_window is None or sent[-1] <= last_window
        # the plant's window and LEAD beyond it are out (as far as the run goes)
        assert sent[-1] >= capped(w + min(ahead, LEAD))
        # never more than ahead beyond the plant's window, one window past what must go out
        must_end = capped(w + min(ahead, LEAD))
        assert sent[-1] <= capped(w + ahead)
        assert sent[-1] <= max(must_end, before[-1] + 1)
    # done exactly when the last window is out and a tick of step >= 1 was seen
    expect_done = last_window is not None and sent[-1] == last_window and step >= 1
    assert schedule.done == expect_done


def test_a_look_ahead_the_controllers_would_drop_is_refused():
    window = 1000
    most = MAX_PENDING_REFERENCES // window - 1  # (most + 1) windows fill the buffer exactly
    WindowSchedule(window=window, ahead=most, last_step=None)
    with pytest.raises(ValueError, match="more than a controller buffers"):
        WindowSchedule(window=window, ahead=most + 1, last_step=None)
    # the bound is the controllers' own: that many points ahead are all kept, one more is not
    pairing = StepPairing(period_s=0.001, period_ns=1_000_000)
    points = [(i * 1_000_000, 0.0, 0.0, 0.0) for i in range((most + 1) * window)]
    pairing.reference(0, points)
    assert len(pairing.references) == (most + 1) * window and not pairing.dropped
    pairing.reference(len(points) * 1_000_000, [(0, 0.0, 0.0, 0.0)])
    assert pairing.dropped == "state"  # the oldest point went
