"""/robot_description, /tf_static and /tf of the plant, as robot_state_publisher offers them.

- /robot_description: std_msgs/msg/String, the URDF of delta_sim.description, once at start;
  reliable, transient local, keep last 1 (a late joiner, a recorder, RViz, gets it).
- /tf_static: tf2_msgs/msg/TFMessage with every fixed joint, once at start, stamped with the
  simulated time of the plant's first step (0); reliable, transient local, keep last 1 (tf2's
  static QoS).
- /tf: tf2_msgs/msg/TFMessage with every moving joint (the three active joints and the passive
  ones from the kinematics), stamped with the step's simulated time (the plant passes it to
  ``sample``); reliable, volatile, keep last 100 (tf2's dynamic QoS), every ``tf_decimation``
  steps. Published as CDR bytes (``delta_ros.wire.CdrTemplate``): the frame names are
  serialized once, each sample packs its stamps, translations and rotations.

Every stamp is simulated time, as on every other topic of the plant: never the wall clock.

The maths is in delta_sim.description; this module only builds the messages.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import TransformStamped
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from delta_protocol.names import ROBOT_DESCRIPTION_TOPIC, TF_STATIC_TOPIC, TF_TOPIC
from delta_ros.qos import LATCHED_QOS
from delta_ros.wire import CdrTemplate
from delta_sim.description import DeltaDescription, axis_rotation, quaternion_xyzw, rpy_matrix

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


class MovingTransforms:
    """``description.transforms(theta, p)``, the same arrays to the bit, with each moving
    joint's constant part (the rotation of its URDF rpy, its axis and origin) computed once
    instead of at every sample."""

    def __init__(self, description: DeltaDescription) -> None:
        self.description = description
        self._joints = [
            (joint, rpy_matrix(joint.rpy), np.asarray(joint.axis, dtype=float), joint.xyz)
            for joint in description.moving
        ]

    def __call__(self, theta: np.ndarray, p: np.ndarray | None = None) -> list:
        """(joint, rotation (3, 3), translation (3,)) of every moving joint (the /tf set)."""
        q = self.description.joint_positions(theta, p)
        # as DeltaDescription.joint_transform: rpy_matrix(rpy) @ axis_rotation(axis, q)
        return [
            (joint, rpy @ axis_rotation(axis, q[joint.name]), np.asarray(xyz, dtype=float))
            for joint, rpy, axis, xyz in self._joints
        ]


class TransformWire:
    """The bytes of ``transform_message(transforms, stamp)`` (the same message once
    deserialized), without building it: one ``CdrTemplate`` per set of (parent, child)
    frames."""

    def __init__(self) -> None:
        self._frames: tuple = ()
        self._template: CdrTemplate | None = None

    def encode(self, transforms: list, stamp_ns: int) -> bytes:
        """Serialized TFMessage of (joint, rotation (3, 3), translation (3,)) triples, every
        transform stamped ``stamp_ns`` [ns]."""
        frames = tuple((joint.parent, joint.child) for joint, _, _ in transforms)
        if self._template is None or frames != self._frames:
            holes = []
            for i in range(len(transforms)):
                holes += [("transforms", i, "header", "stamp"), ("transforms", i, "transform")]
            self._template = CdrTemplate(transform_message(transforms, Time()), holes)
            self._frames = frames
        stamp = divmod(int(stamp_ns), 1_000_000_000)
        values: list = []
        for _, rotation, translation in transforms:
            values.append(stamp)
            values.append(
                [float(v) for v in translation] + [float(v) for v in quaternion_xyzw(rotation)]
            )
        return self._template.encode(*values)


class RobotStatePublisher:
    """The plant's description and TF publishers (``sample(theta, p, stamp_ns)`` per /tf
    sample)."""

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
        self.wire = TransformWire()
        self.transforms = MovingTransforms(description)
        self.pub_description.publish(String(data=description.urdf()))
        self.pub_static.publish(
            transform_message(
                description.static_transforms(), Time() if start_stamp is None else start_stamp
            )
        )

    def sample(self, theta: np.ndarray, p: np.ndarray, stamp_ns: int) -> Iterator[None]:
        """/tf for measured joint angles ``theta`` [rad] and platform position ``p`` [m], stamped
        ``stamp_ns`` [ns] (the simulated time of the step they were measured at), as a
        generator of three slices, a ``yield`` after each of the first two: the transforms,
        their bytes, the publication (``delta_sim.idle_work``; run it out to publish at once)."""
        transforms = self.transforms(theta, p)
        yield
        data = self.wire.encode(transforms, stamp_ns)
        yield
        self.pub_tf.publish(data)
