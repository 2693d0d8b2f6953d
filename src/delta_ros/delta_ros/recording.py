"""What a recorder has heard, told to the plant: the recorder-status protocol of step 0.

A volatile reader gets a reliable writer's messages only from the moment the *writer* has
matched it, and a writer that has not discovered a recorder yet cannot count it: a recorder
started before the rest lost the first 1.1-1.3 s of efforts, in one by-hand bring-up of seven,
and a graph run on a loaded machine lost every effort of its 0.5 s. Neither the plant nor the
controllers can see another node's matches, but the recorder can see what it has received.

So each of the project's recorders publishes on ``RECORDER_STATUS_TOPIC`` (latched) one
diagnostic_msgs/DiagnosticStatus: ``name`` its fully qualified node name, ``message`` the bag,
and one KeyValue per recorded topic, the number of messages it has received there (``"0"`` or
more); again whenever a topic gets its first message. Before step 0 is complete the plant waits
for a status from every publisher of that topic on the graph, and then until each of them has
received a message on every topic of ``STEP_ZERO_TOPICS`` that it records and that has a
publisher. Until then state 0 is re-sent every ``resend_after_s``, and whoever answered it sends
the same messages again (a controller its command and its observer state, the trajectory node
its windows and platform points, the plant its auxiliary topics): the first of them a recorder
receives proves that the writer has matched it, so nothing after it is lost.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from delta_ros.interface import (
    CLOCK_TOPIC,
    DISTURBANCE_TOPIC,
    JOINTS,
    PLATFORM_POSE_TOPIC,
    PLATFORM_REFERENCE_TOPIC,
    RECORDER_STATUS_TOPIC,
    REFERENCE_TOPIC,
    STATE_TOPIC,
    effort_topic,
    eso_topic,
)
from delta_ros.qos import LATCHED_QOS

RECORDER_STATUS_QOS = LATCHED_QOS
"""The recorder's writer: its latest status, for a plant that subscribes later."""

RECORDER_STATUS_READER_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=16,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
"""The plant's reader: keep-last applies to the topic, not per writer, so several recorders'
latest statuses must all fit."""

STEP_ZERO_TOPICS = (
    CLOCK_TOPIC,
    STATE_TOPIC,
    DISTURBANCE_TOPIC,
    PLATFORM_POSE_TOPIC,
    REFERENCE_TOPIC,
    PLATFORM_REFERENCE_TOPIC,
    *(effort_topic(j) for j in JOINTS),
    *(eso_topic(j) for j in JOINTS),
)
"""The topics that carry a message of step 0 (and of every step, or every ``aux_decimation``-th
one), and that are published again when state 0 is."""


def status_message(node_name: str, bag: str, received: Mapping[str, int]) -> DiagnosticStatus:
    """The status of recorder ``node_name``: per recorded topic, the messages received."""
    return DiagnosticStatus(
        level=DiagnosticStatus.OK,
        name=node_name,
        message=f"recording to {bag}",
        values=[KeyValue(key=topic, value=str(count)) for topic, count in received.items()],
    )


def parse_status(msg: DiagnosticStatus) -> tuple[str, dict[str, int]]:
    """(recorder node name, {topic: messages received}) of a status; unreadable counts are 0."""
    received = {}
    for item in msg.values:
        try:
            received[item.key] = int(item.value)
        except ValueError:
            received[item.key] = 0
    return msg.name, received


def recorders_waiting(
    recorders: list[str],
    statuses: Mapping[str, Mapping[str, int]],
    has_publisher: Callable[[str], bool],
) -> list[str]:
    """What the ``recorders`` on the graph have not heard yet, one string per recorder.

    ``statuses``: the latest status of each recorder that sent one; ``has_publisher(topic)``:
    whether the topic has a publisher on the graph. A recorder waits for a status, then for a
    first message on each topic of ``STEP_ZERO_TOPICS`` it records that has a publisher.
    """
    waiting = []
    for name in recorders:
        status = statuses.get(name)
        if status is None:
            waiting.append(f"recorder {name} (no status on {RECORDER_STATUS_TOPIC} yet)")
            continue
        silent = [
            topic
            for topic in STEP_ZERO_TOPICS
            if status.get(topic, 1) == 0 and has_publisher(topic)
        ]
        if silent:
            waiting.append(f"recorder {name} (nothing received yet on {', '.join(silent)})")
    return waiting
