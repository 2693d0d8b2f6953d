"""/robot_description, /tf_static and /tf of the plant, as robot_state_publisher offers them.

- /robot_description: std_msgs/msg/String, the URDF of delta_sim.description, once at start;
  reliable, transient local, keep last 1 (a late joiner, a recorder, RViz, gets it).
- /tf_static: tf2_msgs/msg/TFMessage with every fixed joint, once at start, stamped with the
  simulated time of the plant's first step (0); reliable, transient local, keep last 1 (tf2's
  static QoS).
- /tf: tf2_msgs/msg/TFMessage with every moving joint (the three active joints and the passive
  ones from the kinematics), stamped with the step's simulated time (the plant passes it to
  ``publish``); reliable, volatile, keep last 100 (tf2's dynamic QoS), every ``tf_decimation``
  steps.

Every stamp is simulated time, as on every other topic of the plant: never the wall clock.

The maths is in delta_sim.description; this module only builds the messages.
"""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import TransformStamped
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from delta_protocol.names import ROBOT_DESCRIPTION_TOPIC, TF_STATIC_TOPIC, TF_TOPIC
from delta_ros.qos import LATCHED_QOS
from delta_sim.description import DeltaDescription, quaternion_xyzw

TF_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


def transform_message(transforms: list, stamp: Time) -> TFMessage:
    """TFMessage of (joint, rotation (3, 3), translation (3,)) triples, parent -> child."""
    out = []
    for joint, rotation, translation in transforms:
        msg = TransformStamped()
        msg.header.stamp = stamp
        msg.header.frame_id = joint.parent
        msg.child_frame_id = joint.child
        msg.transform.translation.x, msg.transform.translation.y, msg.transform.translation.z = (
            float(v) for v in translation
        )
        q = quaternion_xyzw(rotation)
        r = msg.transform.rotation
        r.x, r.y, r.z, r.w = (float(v) for v in q)
        out.append(msg)
    return TFMessage(transforms=out)


class RobotStatePublisher:
    """The plant's description and TF publishers (``publish(theta, p, stamp)`` per sample)."""

    def __init__(
        self, node: Node, description: DeltaDescription, start_stamp: Time | None = None
    ) -> None:
        """``start_stamp``: the simulated time of the plant's first step, /tf_static's stamp
        (default 0, where every run starts)."""
        self.description = description
        self.pub_description = node.create_publisher(String, ROBOT_DESCRIPTION_TOPIC, LATCHED_QOS)
        self.pub_static = node.create_publisher(TFMessage, TF_STATIC_TOPIC, LATCHED_QOS)
        self.pub_tf = node.create_publisher(TFMessage, TF_TOPIC, TF_QOS)
        self.publishers = (self.pub_description, self.pub_static, self.pub_tf)
        self.pub_description.publish(String(data=description.urdf()))
        self.pub_static.publish(
            transform_message(
                description.static_transforms(), Time() if start_stamp is None else start_stamp
            )
        )

    def publish(self, theta: np.ndarray, p: np.ndarray, stamp: Time) -> None:
        """/tf for measured joint angles ``theta`` [rad] and platform position ``p`` [m], stamped
        ``stamp``: the simulated time of the step they were measured at."""
        self.pub_tf.publish(transform_message(self.description.transforms(theta, p), stamp))
