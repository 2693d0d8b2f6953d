"""Who may publish on a node's input topics: graph introspection against an expected set.

Each control topic of the graph has exactly one legitimate publisher: /jointN/effort_command the
controller /jointN/controller, /joint_states the plant, /joint_reference the trajectory node.
A node checks the publishers it is matched with (``Node.get_publishers_info_by_topic``, rcl's
graph cache) at start and again whenever the count changes, and names any other publisher: a
node of another name, or a second participant using an expected name (two publishers where one
is expected). This catches a stray or second graph on the same ROS_DOMAIN_ID and a test tool
left publishing; it cannot stop a participant that lies about its name. Authenticated
participants need DDS security (SROS2 enclaves), which the wheels' Fast DDS is built without.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Collection

from rclpy.node import Node


def fully_qualified(namespace: str, name: str) -> str:
    """``/ns/name`` from an endpoint's node namespace and name (``/name`` at the root)."""
    return f"{namespace.rstrip('/')}/{name}"


def parse_admitted(text: str) -> set[str]:
    """The node names of a comma-separated parameter value (empty entries ignored)."""
    return {item.strip() for item in text.split(",") if item.strip()}


UNKNOWN_NAME = "_NODE_NAME_UNKNOWN_"
"""What rcl reports for an endpoint whose participant's node names have not arrived yet."""

UNNAMED_GRACE_S = 10.0
"""How long an endpoint may stay without a node name before it counts as foreign [s]. The
endpoint is discovered before the ROS node information of its participant (rmw's
ros_discovery_info, a topic of its own), so a fresh, legitimate publisher is unnamed for a
while; a bare DDS writer, which has no ROS node, stays unnamed. 0.5 s was too short: with two
graphs and a Dask worker on a loaded 2-core machine (load 5-16), a run's own controllers stayed
unnamed longer and the run was refused. A named intruder is still found at once."""


def unexpected_publishers(
    node: Node, topic: str, expected: Collection[str]
) -> tuple[list[str], list[str]]:
    """(foreign, unnamed) publishers on ``topic``, as ``'/name (gid 01.0f...)'`` strings.

    ``expected`` holds fully qualified node names that may publish, one publisher each; a
    further publisher under an expected name is foreign too (the second one found). Publishers
    whose node name is not known yet are returned apart, by gid, for the caller to look again.
    """
    seen: Counter[str] = Counter()
    foreign, unnamed = [], []
    for info in node.get_publishers_info_by_topic(topic):
        gid = ".".join(f"{b:02x}" for b in bytes(info.endpoint_gid)[:12])
        if info.node_name == UNKNOWN_NAME:
            unnamed.append(f"an unnamed DDS participant (gid {gid}...)")
            continue
        name = fully_qualified(info.node_namespace, info.node_name)
        seen[name] += 1
        if name not in expected or seen[name] > 1:
            foreign.append(f"{name} (gid {gid}...)")
    return foreign, unnamed


class PublisherGuard:
    """Checks ``topics`` -> admitted publishers whenever a topic's publisher count changes.

    ``check()`` is cheap when nothing changed (one count per topic); it returns the intruders
    found as ``'topic: publisher'`` strings. A publisher still without a node name is looked at
    again on every call, and counts as foreign once it stayed unnamed for ``UNNAMED_GRACE_S``.
    """

    def __init__(self, node: Node, admitted: dict[str, set[str]]) -> None:
        self.node = node
        self.admitted = admitted
        self.counts: dict[str, int] = {}
        self.unnamed_since: dict[str, float] = {}

    def check(self) -> list[str]:
        found = []
        now = time.monotonic()
        for topic, names in self.admitted.items():
            count = self.node.count_publishers(topic)
            if count == self.counts.get(topic):
                continue
            foreign, unnamed = unexpected_publishers(self.node, topic, names)
            found += [f"{topic}: {who}" for who in foreign]
            if unnamed:
                since = self.unnamed_since.setdefault(topic, now)
                if now - since >= UNNAMED_GRACE_S:
                    found += [f"{topic}: {who}" for who in unnamed]
                continue  # not settled: look again next time
            self.unnamed_since.pop(topic, None)
            self.counts[topic] = count
        return found

    def unsettled(self) -> list[str]:
        """Topics whose publishers are not all identified yet (a node waits before starting)."""
        return [
            topic
            for topic in self.admitted
            if topic in self.unnamed_since
            or self.node.count_publishers(topic) != self.counts.get(topic)
        ]
