"""QoS of the project's topics, chosen once here.

- CONTROL_QOS (/joint_states, /joint_reference, /jointN/effort_command, /jointN/eso_state,
  /plant/disturbance, /platform_pose, /platform_reference): reliable, keep-last 100, volatile.
  Reliable because in lockstep a lost message would stall the step (the plant re-publishes after
  a while, but loss must not be the normal case); depth 100 because at most a few messages per
  topic are in flight in lockstep and a slow reader in realtime should lose old data, not block.
- CLOCK_QOS (/clock): reliable, keep-last 10. rclpy's time source subscribes best-effort depth 1,
  which matches a reliable publisher; our own nodes subscribe reliable so no tick is skipped.
- MARKER_QOS (/robot_markers): reliable, keep-last 1: viewers only want the newest picture.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

CONTROL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
MARKER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
