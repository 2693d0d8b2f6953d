"""A controller that misbehaves on purpose, for the tests of the rig's verdicts.

Plain rclpy, nothing of ours: node ``controller`` in the namespace given (``--ros-args -r
__ns:=/jointN``), it subscribes to /joint_states and /joint_reference (so the start-up
handshake completes) and answers every state on /jointN/effort_command with 0 N m, stamped
with the state's stamp plus ``--stamp-offset-ns`` (a wrong stamp when not 0), the first one
after ``--first-answer-delay-s`` (a slow first answer: a controller warming up).

    python3 misbehaving_controller.py --joint joint3 --stamp-offset-ns 1 --ros-args -r __ns:=/joint3
"""

from __future__ import annotations

import argparse
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

QOS = QoSProfile(
    history=HistoryPolicy.KEEP_ALL,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


class Misbehaving(Node):
    def __init__(self, joint: str, offset_ns: int, first_delay_s: float = 0.0) -> None:
        super().__init__("controller")
        self.joint, self.offset_ns, self.first_delay_s = joint, offset_ns, first_delay_s
        self.pub = self.create_publisher(JointState, "effort_command", QOS)
        self.create_subscription(JointState, "/joint_states", self.on_state, QOS)
        self.create_subscription(JointTrajectory, "/joint_reference", lambda _m: None, QOS)

    def on_state(self, state: JointState) -> None:
        if self.first_delay_s:
            time.sleep(self.first_delay_s)
            self.first_delay_s = 0.0
        ns = state.header.stamp.sec * 10**9 + state.header.stamp.nanosec + self.offset_ns
        out = JointState(name=[self.joint], effort=[0.0])
        out.header.stamp.sec, out.header.stamp.nanosec = divmod(ns, 10**9)
        self.pub.publish(out)


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--joint", required=True)
    parser.add_argument("--stamp-offset-ns", type=int, default=0)
    parser.add_argument("--first-answer-delay-s", type=float, default=0.0)
    args, ros_args = parser.parse_known_args(rclpy.utilities.remove_ros_args(sys.argv)[1:])
    rclpy.init(args=sys.argv)
    node = Misbehaving(args.joint, args.stamp_offset_ns, args.first_answer_delay_s)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
