"""Trajectory node: clocks the joint reference on simulated time and publishes it.

On each /clock tick t_k (published by the plant) this node publishes, stamped t_k,
  /joint_reference     trajectory_msgs/JointTrajectory with one point (q, qd, qdd of t_k), and
  /platform_reference  geometry_msgs/PointStamped (the Cartesian reference point at t_k),
unless it already has, and then publishes step k + 1 ahead of time: references do not depend on
the robot's state, so sending them one step early takes them off the lockstep critical path
(plant -> controllers -> plant). Each stamp is published once; a repeated tick (the plant
re-publishing an incomplete step) repeats the message of that stamp. The feasibility check runs
at start; an infeasible trajectory is refused with the time, the point and the reason.
"""

from __future__ import annotations

from builtin_interfaces.msg import Duration
from geometry_msgs.msg import PointStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from delta_ros.param_spec import ParamSpec
from delta_ros.params import declare_parameters
from delta_ros.qos import CLOCK_QOS, CONTROL_QOS
from delta_ros.run import node_options, run_node
from delta_ros.stamps import ns_from_stamp, stamp_from_ns
from delta_sim.errors import DeltaSimError
from delta_sim.plant_setup import JOINTS
from delta_trajectory.errors import TrajectoryError
from delta_trajectory.reference_setup import TRAJECTORY_PARAMETERS, build_reference

NODE_PARAMETERS = (
    ParamSpec(
        "expected_subscribers",
        3,
        "/joint_reference subscribers to match before "
        "following /clock (the three controllers, plus a recorder) [-]",
        0,
        100,
    ),
    ParamSpec(
        "platform_subscribers",
        0,
        "/platform_reference subscribers (a recorder) to match before following /clock [-]",
        0,
        100,
    ),
    ParamSpec(
        "duration_s",
        0.0,
        "publish no step after this simulated time (the plant's run "
        "length, so every topic has one message per step); 0: no end [s]",
        0.0,
        1e6,
    ),
)


class TrajectoryNode(Node):
    """Thin adapter over delta_trajectory.reference_setup."""

    def __init__(self) -> None:
        super().__init__("trajectory", **node_options())
        values = declare_parameters(self, TRAJECTORY_PARAMETERS + NODE_PARAMETERS)
        setup = build_reference(values)
        self.reference = setup.reference
        self.period_ns = int(round(values["control_period_s"] * 1e9))
        self.h = values["control_period_s"]
        self.next_k = 0  # first step not yet published
        self.last_tick: int | None = None  # step of the last /clock tick seen
        self.last_step = (
            int(round(values["duration_s"] / self.h)) if values["duration_s"] > 0 else None
        )
        self.sent: dict[int, tuple[JointTrajectory, PointStamped]] = {}
        self.pub_joint = self.create_publisher(JointTrajectory, "/joint_reference", CONTROL_QOS)
        self.pub_point = self.create_publisher(PointStamped, "/platform_reference", CONTROL_QOS)
        # Subscribe to /clock (which starts the plant) only once every reference subscriber
        # has matched, so that no controller can miss the reference of step 0.
        self.expected_subscribers = values["expected_subscribers"]
        self.platform_subscribers = values["platform_subscribers"]
        self.match_timer = self.create_timer(
            0.02, self.subscribe_when_matched, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        if setup.report is not None:
            self.get_logger().info("feasible: " + setup.report.summary().replace("\n", "; "))
        self.get_logger().info(
            f"trajectory '{values['trajectory']}' ready "
            f"(start pose {setup.reference.start_joint_rad.round(4).tolist()} rad)"
        )

    def subscribe_when_matched(self) -> None:
        if (
            self.pub_joint.get_subscription_count() < self.expected_subscribers
            or self.pub_point.get_subscription_count() < self.platform_subscribers
        ):
            return
        self.destroy_timer(self.match_timer)
        self.create_subscription(ClockMsg, "/clock", self.on_clock, CLOCK_QOS)
        self.get_logger().info(
            f"/joint_reference matched {self.expected_subscribers} subscriber(s); following /clock"
        )

    def on_clock(self, msg: ClockMsg) -> None:
        k = int(round(ns_from_stamp(msg.clock) / self.period_ns))
        if self.last_tick is not None and k <= self.last_tick:
            repeat = self.sent.get(k)  # the plant re-published an incomplete step
            if repeat is not None:
                self.pub_joint.publish(repeat[0])
                self.pub_point.publish(repeat[1])
            return
        self.last_tick = k
        last = k + 1 if self.last_step is None else min(k + 1, self.last_step)
        for step in range(max(k, self.next_k), last + 1):
            self.publish_step(step)
        self.next_k = max(self.next_k, k + 2)
        for old in [s for s in self.sent if s < k - 1]:
            del self.sent[old]

    def publish_step(self, k: int) -> None:
        t = k * self.h
        stamp = stamp_from_ns(k * self.period_ns)
        p, _, _, q, qd, qdd = self.reference.sample_full(t)
        joint = JointTrajectory(joint_names=list(JOINTS))
        joint.header.stamp = stamp
        joint.points = [
            JointTrajectoryPoint(
                positions=q.tolist(),
                velocities=qd.tolist(),
                accelerations=qdd.tolist(),
                time_from_start=Duration(),
            )
        ]
        point = PointStamped()
        point.header.stamp = stamp
        point.header.frame_id = "base"
        point.point.x, point.point.y, point.point.z = (float(v) for v in p)
        self.pub_joint.publish(joint)
        self.pub_point.publish(point)
        self.sent[k] = (joint, point)


def main(args: list[str] | None = None) -> int:
    return run_node(
        TrajectoryNode, args, config_errors=(ValueError, DeltaSimError, TrajectoryError)
    )


if __name__ == "__main__":
    raise SystemExit(main())
