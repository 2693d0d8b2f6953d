"""One rcl wait set over a recorder's subscriptions and its node's services.

``delta_bag.recorder_node`` takes every message itself instead of spinning an executor (no
callback per message); this is the wait it does between two drains. docs/recording.md, "The
loop", says why.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from typing import Any

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node

WAIT_TIMEOUT_NS = 100_000_000
"""How long one wait lasts at most [ns] (the stop flag and the graph are checked after it)."""

Handles = list[tuple[Any, Any, Any]]
"""(slot, subscription handle, message class) of each subscription waited on, in slot order."""


class SubscriptionWaits:
    """The wait set of ``node``'s services and of the slots' subscriptions (anything with a
    ``subscription`` and a ``msg_class``), made again when the subscriptions change."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self.services = list(node.services)
        self.handles: Handles = []  # what the last wait waited on
        self.wait_set: Any = None

    def wait(self, slots: Iterable[Any]) -> bool:
        """Wait ``WAIT_TIMEOUT_NS`` at most for a message or a request; False if there is no
        subscription to wait on yet (types still to come from the graph): then it slept as
        long. ``handles`` is what it waited on, for the drain."""
        current = [
            (s, s.subscription.handle, s.msg_class) for s in slots if s.subscription is not None
        ]
        if not current:
            self.handles = []
            time.sleep(WAIT_TIMEOUT_NS / 1e9)
            return False
        if (
            self.wait_set is None
            or len(current) != len(self.handles)
            or any(a[1] is not b[1] for a, b in zip(current, self.handles))
        ):
            self.handles = current
            context = self.node.context.handle
            self.wait_set = _rclpy.WaitSet(len(current), 0, 0, 0, len(self.services), 0, context)
        self.wait_set.clear_entities()
        for _slot, handle, _cls in self.handles:
            self.wait_set.add_subscription(handle)
        for service in self.services:
            self.wait_set.add_service(service.handle)
        self.wait_set.wait(WAIT_TIMEOUT_NS)
        return True
