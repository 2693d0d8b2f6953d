"""The idle-time queue: jobs (generators) run oldest first, slice by slice, while each slice's
expected cost (the longest it took recently) ends by the time given; a job that waited
max_wait_ns runs whatever the time."""

from __future__ import annotations

import pytest

from delta_sim.idle_work import IdleQueue


class Clock:
    """A monotonic clock [ns] that the slices advance by their cost."""

    def __init__(self) -> None:
        self.now = 1_000

    def __call__(self) -> int:
        return self.now


def _job(clock, ran, name, *costs_ns):
    """A job of one slice per cost, logging ``name`` and the slice's index as it runs."""
    for i, cost_ns in enumerate(costs_ns):
        if i:
            yield
        ran.append(f"{name}.{i}")
        clock.now += cost_ns


def test_slices_run_in_order_while_their_expected_cost_fits_and_wait_for_the_next_window():
    clock, ran = Clock(), []
    queue = IdleQueue(max_wait_ns=10_000, decay=0.5, clock=clock)
    queue.add("tf", _job(clock, ran, "tf0", 300, 100))
    queue.run(until_ns=clock.now + 400)  # a slice never seen is expected to cost nothing
    assert ran == ["tf0.0", "tf0.1"] and len(queue) == 0
    assert queue.expected_ns == {("tf", 0): 300, ("tf", 1): 100}
    queue.add("pose", _job(clock, ran, "pose1", 100))
    queue.add("tf", _job(clock, ran, "tf1", 300, 100))
    queue.add("pose", _job(clock, ran, "pose2", 100))
    queue.run(until_ns=clock.now + 399)  # pose1 (100), then tf1.0 would end at 400 > 399
    assert ran[2:] == ["pose1.0"] and len(queue) == 2
    queue.run(until_ns=clock.now + 350)  # tf1.0 (expected 300) fits, tf1.1 then does not
    assert ran[3:] == ["tf1.0"] and len(queue) == 2
    queue.run(until_ns=clock.now + 200)  # the rest of tf1, then pose2, in order
    assert ran[4:] == ["tf1.1", "pose2.0"] and len(queue) == 0
    # the expectation: the larger of the last cost and the decayed previous one
    assert queue.expected_ns == {("tf", 0): 300, ("tf", 1): 100, ("pose", 0): 100}


def test_a_spike_is_expected_again_until_it_decays():
    clock, ran = Clock(), []
    queue = IdleQueue(max_wait_ns=10**9, decay=0.5, clock=clock)
    for cost, expected in ((2_000, 2_000), (100, 1_000), (100, 500), (100, 250), (100, 125)):
        queue.add("tf", _job(clock, ran, "tf", cost))
        queue.run()
        assert queue.expected_ns["tf", 0] == expected


def test_a_job_that_waited_max_wait_runs_a_slice_per_window_whatever_the_time():
    clock, ran = Clock(), []
    queue = IdleQueue(max_wait_ns=5_000, clock=clock)
    queue.add("tf", _job(clock, ran, "tf0", 1_000, 1_000))
    queue.run()
    queue.add("tf", _job(clock, ran, "tf1", 1_000, 1_000))
    clock.now += 4_000
    queue.add("pose", _job(clock, ran, "pose1", 10))
    clock.now += 999
    queue.run_overdue(5_000)
    queue.run(until_ns=clock.now + 999)
    assert ran == ["tf0.0", "tf0.1"]  # tf1 waited 4999 ns and does not fit
    clock.now += 1
    queue.run(until_ns=clock.now)  # tf1 has waited 5000 ns: one slice, and the window is over
    assert ran[2:] == ["tf1.0"] and len(queue) == 2
    queue.run(until_ns=clock.now + 10**6)  # a window with room: the rest, in order
    assert ran[3:] == ["tf1.1", "pose1.0"] and len(queue) == 0
    queue.add("tf", _job(clock, ran, "tf2", 1_000, 1_000))
    clock.now += 10_000
    queue.run_overdue(10_001)  # the backstop waits longer
    assert len(ran) == 5
    clock.now += 1
    queue.run_overdue(10_001)
    queue.run_overdue(10_001)
    assert ran[5:] == ["tf2.0", "tf2.1"] and len(queue) == 0  # a slice per call


def test_run_without_a_limit_empties_the_queue_and_run_overdue_leaves_fresh_jobs():
    clock, ran = Clock(), []
    queue = IdleQueue(max_wait_ns=1_000, clock=clock)
    for i in range(3):
        queue.add("x", _job(clock, ran, i, 700, 700))
    clock.now += 1_000
    queue.run_overdue(1_001)  # waited 1000 ns: run() would force them, this backstop does not
    assert ran == []
    queue.run()
    assert ran == ["0.0", "0.1", "1.0", "1.1", "2.0", "2.1"] and len(queue) == 0


def test_bad_settings_are_refused():
    with pytest.raises(ValueError):
        IdleQueue(max_wait_ns=-1)
    with pytest.raises(ValueError):
        IdleQueue(max_wait_ns=0, decay=1.5)
