"""delta_protocol.participants: whom each publisher waits for, from the one value ``listeners``."""

from __future__ import annotations

import pytest

from delta_protocol.participants import Participants, shortfall


@pytest.mark.parametrize("listeners", [0, 1, 3])
def test_each_publisher_waits_for_the_graph_s_own_readers_and_the_listeners(listeners) -> None:
    who = Participants(listeners=listeners)
    assert who.controllers == 3
    assert who.state_readers() == 3 + listeners  # the controllers
    assert who.effort_readers() == 1 + listeners  # the plant
    assert who.clock_readers() == 1 + listeners  # the trajectory node
    assert who.aux_readers() == listeners
    alone = Participants(("a",), listeners, trajectory_on_clock=False)
    assert (alone.state_readers(), alone.clock_readers()) == (1 + listeners, listeners)


def test_listeners_cannot_be_negative() -> None:
    with pytest.raises(ValueError, match="listeners = -1"):
        Participants(listeners=-1)


def test_shortfall_counts_the_discovered_readers_nobody_counted() -> None:
    assert shortfall("/t", 2, 2) == ""
    assert shortfall("/t", 1, 2) == "/t subscribers (1 of 2 matched)"
    assert shortfall("/t", 2, 2, discovered=3) == "/t subscribers (2 of 3 matched)"
    assert shortfall("/t", 3, 2, discovered=3) == ""
