"""The recorder's simulated log time (delta_bag.recorder.SimLogTimes): a message's log time is
the simulated time of the latest /clock published at or before it, whatever order the two were
taken in; checked against a brute-force search over every clock seen."""

from __future__ import annotations

import random

import pytest

from delta_bag.recorder import SimLogTimes


def brute_force(clocks: list[tuple[int, int]], published_ns: int, latest_ns: int) -> int:
    """The latest clock (by publication; the later-given one on a tie) at or before
    ``published_ns``; 0 when there is none; the latest given for an unknown time (<= 0)."""
    if published_ns <= 0:
        return latest_ns
    best: tuple[int, int] | None = None
    for order, (pub, sim) in enumerate(clocks):
        if pub <= published_ns and (best is None or (pub, order) >= best[:2]):
            best = (pub, order, sim)  # type: ignore[assignment]
    return best[2] if best is not None else 0  # type: ignore[misc]


def test_a_step_is_logged_at_its_clock_whatever_the_take_order() -> None:
    times = SimLogTimes()
    # the plant publishes /clock k, then the state k; the answers come before /clock k+1
    for k in range(5):
        times.clock(1_000 + 100 * k, k * 1_000_000)
    assert times.at(1_000 + 100 * 2 + 1) == 2_000_000  # state 2, published right after clock 2
    assert times.at(1_000 + 100 * 2 + 99) == 2_000_000  # an answer to it
    assert times.at(1_000 + 100 * 3) == 3_000_000  # at the same instant as clock 3: clock 3
    assert times.at(999) == 0  # before every clock
    assert times.at(0) == times.latest_ns == 4_000_000  # no source timestamp: the latest


def test_it_equals_a_brute_force_search_for_clocks_in_any_order() -> None:
    rng = random.Random(7)
    for _ in range(40):
        times, clocks = SimLogTimes(keep=10_000), []
        for _ in range(rng.randrange(1, 60)):
            pub = rng.randrange(1, 500)  # repeats and out-of-order publications included
            sim = rng.randrange(0, 10**9)
            times.clock(pub, sim)
            clocks.append((pub, sim))
            latest = sorted(enumerate(clocks), key=lambda c: (c[1][0], c[0]))[-1][1][1]
            assert times.latest_ns == latest
            for probe in (0, -3, *(rng.randrange(1, 520) for _ in range(10))):
                assert times.at(probe) == brute_force(clocks, probe, latest), (clocks, probe)


def test_old_clocks_are_forgotten_into_the_earliest_answer() -> None:
    times = SimLogTimes(keep=3)
    for k in range(1, 8):  # published at 10, 20, ... 70; forgets in blocks above 2 * keep
        times.clock(10 * k, k)
    assert times.at(75) == 7 and times.at(50) == 5  # 50, 60, 70 remembered
    assert times.at(45) == 4  # right: the last clock forgotten is the one at 40
    assert times.at(5) == 4  # before what it remembers: that one too (documented)
    with pytest.raises(ValueError, match="keep"):
        SimLogTimes(keep=0)
