"""Which published steps carry a decimated topic: the first at or after each multiple of its
decimation.

Lockstep publishes every step, so a topic decimated by n goes out at k = 0, n, 2n, ... A
realtime plant that falls behind publishes only the last of the periods it integrates at once
(k = 0, 1, 3, 7, 12, ...): a topic is then due at the first published step at or after each
multiple of n, so that its rate in simulated time stays 1 / (n h) instead of dropping with
every multiple the plant stepped over.
"""

from __future__ import annotations


class Decimation:
    """Whether a topic published every ``every`` steps (0: never) is due at a published step."""

    def __init__(self, every: int) -> None:
        self.every = every
        self.last = -1  # the last published step it went out at (-1: none yet)

    def due(self, k: int) -> bool:
        """Whether the topic goes out with step ``k`` (steps given in increasing order, from
        0); remembers that it did."""
        if not self.every or k // self.every <= self.last // self.every:
            return False
        self.last = k
        return True
