"""/joint_reference as bytes: the trajectory node's windows (``JointTrajectoryWire``) are, byte
for byte, what the typed JointTrajectory the node built before put on the wire; every subscriber
and the bag receive the same data as before.

In one process: the node (default parameters) publishes its first, a middle and a short last
window; a publisher of typed messages publishes the messages the node used to build for the
same steps (the former ``publish_window``, kept below); a raw reader takes both streams."""

from __future__ import annotations

import time

import pytest
import rclpy
from in_process import shut_down
from rclpy.serialization import deserialize_message
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from delta_protocol.names import REFERENCE_TOPIC
from delta_ros.qos import CONTROL_QOS
from delta_ros.stamps import duration_from_ns, stamp_from_ns
from delta_ros.wire import decode_joint_trajectory
from delta_sim.joints import JOINTS

pytestmark = pytest.mark.ros

TYPED_TOPIC = "/reference_wire_test/typed"


def typed_window(node, first: int, last: int) -> JointTrajectory:
    """The message the node built for steps ``first`` ... ``last`` before it sent bytes."""
    joint = JointTrajectory(joint_names=list(JOINTS))
    joint.header.stamp = stamp_from_ns(first * node.period_ns)
    points = []
    for k in range(first, last + 1):
        _, _, _, q, qd, qdd = node.reference.sample_full(k * node.h)
        points.append(
            JointTrajectoryPoint(
                positions=q.tolist(),
                velocities=qd.tolist(),
                accelerations=qdd.tolist(),
                time_from_start=duration_from_ns((k - first) * node.period_ns),
            )
        )
    joint.points = points
    return joint


def test_the_windows_are_the_typed_messages_bytes(ros_env):
    from delta_trajectory.trajectory_node import TrajectoryNode

    rclpy.init(args=[], domain_id=int(ros_env["ROS_DOMAIN_ID"]))
    try:
        node = TrajectoryNode()
        probe = rclpy.create_node("reference_wire_probe")
        ours: list[bytes] = []
        theirs: list[bytes] = []
        probe.create_subscription(
            JointTrajectory, REFERENCE_TOPIC, ours.append, CONTROL_QOS, raw=True
        )
        probe.create_subscription(
            JointTrajectory, TYPED_TOPIC, theirs.append, CONTROL_QOS, raw=True
        )
        typed = probe.create_publisher(JointTrajectory, TYPED_TOPIC, CONTROL_QOS)
        deadline = time.monotonic() + 10.0
        while (
            node.pub_joint.get_subscription_count() < 1 or typed.get_subscription_count() < 1
        ) and time.monotonic() < deadline:
            rclpy.spin_once(probe, timeout_sec=0.05)
        window = node.window
        windows = [(0, window - 1), (7 * window, 8 * window - 1), (9 * window, 9 * window + 36)]
        sent = []
        for first, last in windows:
            data, _ = node.publish_window(first, last)
            message = typed_window(node, first, last)
            typed.publish(message)
            sent.append((data, message))
        while (len(ours) < len(windows) or len(theirs) < len(windows)) and (
            time.monotonic() < deadline
        ):
            rclpy.spin_once(probe, timeout_sec=0.05)
        assert len(ours) == len(theirs) == len(windows)
        for (data, message), got, want in zip(sent, ours, theirs):
            assert got == data
            assert got == want, "the bytes differ from the typed message's on the wire"
            assert deserialize_message(got, JointTrajectory) == message
            decoded = decode_joint_trajectory(got)
            assert decoded.joint_names == tuple(JOINTS)
            assert len(decoded.offsets_ns) == len(message.points)
        assert len(sent[0][1].points) == window and len(sent[2][1].points) == 37
    finally:
        shut_down()
