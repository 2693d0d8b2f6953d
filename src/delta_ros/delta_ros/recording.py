"""The recorder-status message of step 0 (``delta_protocol.recorders``) as ROS carries it.

Each recorder publishes on ``RECORDER_STATUS_TOPIC`` (latched) one
diagnostic_msgs/DiagnosticStatus: ``name`` its fully qualified node name, ``message`` the bag,
and one KeyValue per recorded topic, the number of messages it has received there (``"0"`` or
more); again whenever a topic gets its first message.
"""

from __future__ import annotations

from collections.abc import Mapping

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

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
