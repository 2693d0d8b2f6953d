"""Work that waits for a realtime period's idle time.

The realtime plant publishes its auxiliary topics (pose, disturbance, markers, TF) in the time
between a period's last answer and the next period's start. Run all at once, the pieces of a
step where several are due (every 20th step: pose, disturbance and TF; every 100th also the
markers) overran that idle time and started the next period late; one /tf sample alone took
about as long as the idle time. :class:`IdleQueue` runs its jobs oldest first in slices: a job
is a generator, and each ``yield`` ends a slice. A slice runs only while its expected cost
still ends before the time the queue is given, else it and everything behind it wait for the
next idle window; a job that has waited ``max_wait_ns`` runs one slice in the next window
whatever the time (and that window is then over), so the backlog stays bounded when there is
never room (the plant queues fewer than one slice per period), and
:meth:`IdleQueue.run_overdue` runs a slice of what waited longer still when no window comes.
The expected cost of a slice (a job's kind and the slice's index) is the longest it took
recently: the largest of its last duration and the previous expectation times ``decay``. Pure:
no ROS; the clock is injected.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Iterator

COST_DECAY = 0.9
"""How much of a slice's expected cost is kept at each later run of it [-]."""

Job = Iterator[None]
"""A generator: the work between two ``yield`` statements is one slice."""


class IdleQueue:
    """Jobs queued at a time of ``clock`` [ns] with their kind, run slice by slice by
    :meth:`run`."""

    def __init__(
        self,
        max_wait_ns: int,
        decay: float = COST_DECAY,
        clock: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        if max_wait_ns < 0 or not 0.0 <= decay <= 1.0:
            raise ValueError(f"max_wait_ns {max_wait_ns} must be >= 0, decay {decay} in [0, 1]")
        self.max_wait_ns = max_wait_ns
        self.decay = decay
        self.clock = clock
        self.jobs: deque[list] = deque()  # [queued at, kind, job, index of its next slice]
        self.expected_ns: dict[tuple[str, int], int] = {}

    def __len__(self) -> int:
        return len(self.jobs)

    def add(self, kind: str, job: Job) -> None:
        """Queue ``job`` behind the others."""
        self.jobs.append([self.clock(), kind, job, 0])

    def run(self, until_ns: float = math.inf) -> None:
        """Run queued slices, oldest job first, while each one's expected cost ends by
        ``until_ns`` [ns of ``clock``]; by default all of them. Stops at the first slice that
        does not fit, so the jobs keep their order, after running it if its job has waited
        ``max_wait_ns``."""
        self._run(until_ns, self.max_wait_ns)

    def run_overdue(self, waited_ns: int) -> None:
        """Run one slice of the job at the head of the queue if it has waited ``waited_ns``
        [ns] (a backstop for when no idle window comes at all)."""
        self._run(-math.inf, waited_ns)

    def _run(self, until_ns: float, max_wait_ns: int) -> None:
        jobs, clock, expected = self.jobs, self.clock, self.expected_ns
        while jobs:
            entry = jobs[0]
            queued_ns, kind, job, index = entry
            start_ns = clock()
            slice_expected_ns = expected.get((kind, index), 0)
            fits = start_ns + slice_expected_ns <= until_ns
            if not fits and start_ns - queued_ns < max_wait_ns:
                return
            try:
                next(job)
                entry[3] += 1
            except StopIteration:
                jobs.popleft()
            took_ns = clock() - start_ns
            expected[kind, index] = max(took_ns, int(slice_expected_ns * self.decay))
            if not fits:  # an overdue slice that did not fit ends the window
                return
