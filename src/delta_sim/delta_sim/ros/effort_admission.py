"""Admission of the effort commands: a command is taken only from a publisher admission knows.

The effort topics' publishers are identified by gid (``delta_ros.admission.PublisherGuard``).
A command is taken while the topic's publisher count equals the count admission has judged; a
new publisher is judged at once, before its command can be applied: an intruder (or an
impersonator of the controller's name) is named, and a command that comes while a publisher
is still unnamed is held until admission has settled, then replayed.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

from rclpy.node import Node
from rclpy.subscription import Subscription

from delta_ros.admission import PublisherGuard
from delta_ros.interface import controller_fqn


class EffortAdmission:
    """Which effort commands may be taken.

    Parameters
    ----------
    node
        The plant node.
    effort_topics
        Joint -> its effort topic.
    admitted
        Nodes (fully qualified) admitted on every effort topic besides /jointN/controller.
    """

    def __init__(
        self, node: Node, effort_topics: Mapping[str, str], admitted: Sequence[str]
    ) -> None:
        self.effort_topics = effort_topics
        self.guard = PublisherGuard(
            node, {topic: {controller_fqn(j), *admitted} for j, topic in effort_topics.items()}
        )
        self.subscriptions: Mapping[str, Subscription] = {}
        self.held: list[tuple[str, bytes]] = []  # commands waiting for admission to settle

    def admits(self, joint: str, data: bytes, check: Callable[[], bool]) -> bool:
        """Whether ``data`` (a command of ``joint``) may be taken now. ``check`` runs the full
        admission (``supervise``) and returns whether the run goes on."""
        topic = self.effort_topics[joint]
        if self.subscriptions[joint].get_publisher_count() == self.guard.counts.get(topic):
            return True
        if not check():
            return False
        if topic in self.guard.unsettled():
            self.held.append((joint, data))
            return False
        return True

    def intruders(self) -> list[str]:
        """The foreign publishers on the effort topics, one phrase each ([] if none)."""
        return self.guard.check()

    def release(self) -> list[tuple[str, bytes]]:
        """The held commands, once every publisher is identified ([] until then)."""
        if not self.held or self.guard.unsettled():
            return []
        held, self.held = self.held, []
        return held
