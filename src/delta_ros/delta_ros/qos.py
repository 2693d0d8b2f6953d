"""QoS of the project's topics, chosen once here.

- CONTROL_QOS (/joint_states, /joint_reference, /jointN/effort_command, /jointN/eso_state,
  /plant/disturbance, /platform_pose, /platform_reference): reliable, volatile, keep-last
  ``WRITER_HISTORY_DEPTH`` (5000). Reliable, so that a lost message is repaired from the writer's
  history. Keep-last, so that a reader that stops acknowledging (someone's suspended
  ``ros2 topic echo``) costs only its own messages: the writer overwrites its oldest sample
  instead of blocking, and a publish never fails. Deep, so that any reader less than 5000
  messages behind loses nothing (a keep-all writer gave the same 5000 samples of slack, and then
  blocked and failed). docs/reliability.md has the measurements.
- CLOCK_QOS (/clock): as CONTROL_QOS (it is recorded like the rest). rclpy's time source
  subscribes best-effort depth 1, which matches a reliable publisher; our own nodes subscribe
  reliable so that no tick is skipped.
- CLOCK_LATEST_QOS (/clock, for a node that wants the latest tick only: the trajectory node
  sending reference windows ahead): reliable, keep-last 1.
- MARKER_QOS (/robot_markers): reliable, keep-last 1: viewers only want the newest picture.
- LATCHED_QOS (/plant/run_end, /trajectory/start_pose): reliable, transient local, keep-last 1:
  one message that a node subscribing later still gets, while its publisher lives.
"""

from typing import Any

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

WRITER_HISTORY_DEPTH = 5000
"""Messages a control-topic writer keeps for readers that have not acknowledged them [-]."""

CONTROL_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=WRITER_HISTORY_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=WRITER_HISTORY_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
CLOCK_LATEST_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
MARKER_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


def volatile_readers(node: Any, topic: str) -> int:
    """How many subscriptions on ``topic`` the graph (as ``node`` sees it) holds that a
    volatile writer can match (a transient-local reader cannot). A writer whose matched count
    has reached this has matched every reader already on the graph: what a publisher waits for
    before its first message, so that a recorder started earlier, which nobody counts, misses
    nothing while its endpoints are still being matched."""
    return sum(
        1
        for info in node.get_subscriptions_info_by_topic(topic)
        if info.qos_profile.durability != DurabilityPolicy.TRANSIENT_LOCAL
    )
