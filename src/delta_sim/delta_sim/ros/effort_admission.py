"""Admission of the effort commands: a command is taken only from a publisher admission knows.

The effort topics' publishers are identified by gid (``delta_ros.admission.PublisherGuard``).
A command is taken while the topic's publisher count equals the count admission has judged; a
new publisher is judged at once, before its command can be applied: an intruder (or an
impersonator of the controller's name) is named, and a command that comes while a publisher
is still unnamed is held until admission has settled, then replayed.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Mapping, Sequence

from rclpy.node import Node
from rclpy.subscription import Subscription

from delta_protocol.exit_codes import EXIT_INTRUDER, EXIT_PARTICIPANT_LEFT
from delta_protocol.names import controller_fqn
from delta_ros.admission import PublisherGuard, unexpected_publishers

NAME_WAIT_S = 3.0
"""How long the end of a realtime run waits for a stranger's node name, to name it [s]."""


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
        self.seen: set[str] = set()  # joints whose effort topic has had a publisher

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

    def intrusion(self) -> tuple[str, int, str] | None:
        """The verdict (message, exit code, reason) on foreign publishers, or None."""
        intruders = self.intruders()
        if not intruders:
            return None
        return (
            f"foreign publisher(s) on the control topics: {'; '.join(intruders)} "
            f"(ROS_DOMAIN_ID {os.environ.get('ROS_DOMAIN_ID', '0')}); stopping the run",
            EXIT_INTRUDER,
            "intruder",
        )

    def unidentified(self) -> tuple[str, int, str] | None:
        """The verdict (message, exit code, reason) when a realtime command went stale while
        its topic had a publisher not yet identified (its commands, and the controller's, held
        meanwhile: a stranger on a control topic stopped the run), or None."""
        topics = self.guard.unsettled()
        if not topics:
            return None
        # the run ends either way; a moment more lets the stranger's node name arrive
        deadline = time.monotonic() + NAME_WAIT_S
        while True:
            found = {
                topic: unexpected_publishers(self.guard.node, topic, self.guard.admitted[topic])
                for topic in topics
            }
            if time.monotonic() >= deadline or not any(u for _, u in found.values()):
                break
            time.sleep(0.05)
        who = [
            f"{topic}: {', '.join(foreign + unnamed) or 'a publisher not yet named'}"
            for topic, (foreign, unnamed) in found.items()
        ]
        return (
            f"foreign publisher(s) on the control topics: {'; '.join(who)} (ROS_DOMAIN_ID "
            f"{os.environ.get('ROS_DOMAIN_ID', '0')}); realtime: their commands, and the "
            "controllers', were held while they were identified until one went stale; stopping "
            "the run",
            EXIT_INTRUDER,
            "intruder",
        )

    def departure(self, step: int, h: float) -> tuple[str, int, str] | None:
        """The verdict (message, exit code, reason) on controllers that left the graph at
        ``step`` (period ``h`` s), or None."""
        gone = self.departed()
        if not gone:
            return None
        return (
            f"{', '.join(gone)}: controller left the graph during the run at t = "
            f"{step * h:.3f} s, step {step} (no publisher on "
            f"{', '.join(self.effort_topics[j] for j in gone)})",
            EXIT_PARTICIPANT_LEFT,
            "participant_left",
        )

    def departed(self) -> list[str]:
        """Joints whose effort topic had a publisher and now has none (their controller left
        the graph)."""
        counts = {j: self.subscriptions[j].get_publisher_count() for j in self.effort_topics}
        self.seen |= {j for j, n in counts.items() if n > 0}
        return [j for j in self.effort_topics if j in self.seen and counts[j] == 0]

    def intruders(self) -> list[str]:
        """The foreign publishers on the effort topics, one phrase each ([] if none)."""
        return self.guard.check()

    def release(self) -> list[tuple[str, bytes]]:
        """The held commands, once every publisher is identified ([] until then)."""
        if not self.held or self.guard.unsettled():
            return []
        held, self.held = self.held, []
        return held
