"""QoS of the project's topics, chosen once here.

- CONTROL_QOS (/joint_states, /joint_reference, /jointN/effort_command, /jointN/eso_state,
  /plant/disturbance, /platform_pose, /platform_reference): reliable, keep-all, volatile.
  Reliable because a lost message would stall a lockstep step and leave a hole in the bag.
  Keep-all because reliability is only as good as the writer's history: a sample the transport
  drops is repaired from that history when the reader asks for it, so a keep-last writer can
  overwrite it first. scripts/bench_recorder measured it: keep-last 100 publishers lost 692 of
  48,079 messages at 12,000 msg/s, keep-all publishers none up to 46,000 msg/s. A keep-all
  writer only blocks when its whole history (Fast DDS default: 5000 samples) is unacknowledged.
- CLOCK_QOS (/clock): reliable, keep-all (it is recorded like the rest). rclpy's time source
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

CONTROL_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_ALL,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_ALL,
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
