"""The plant's topics off the critical path: /platform_pose, /plant/disturbance, /robot_markers
and /tf, published after the state of the steps they are due at."""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from delta_protocol.names import DISTURBANCE_TOPIC, PLATFORM_POSE_TOPIC, ROBOT_MARKERS_TOPIC
from delta_ros.qos import CONTROL_QOS, MARKER_QOS
from delta_ros.stamps import stamp_from_ns
from delta_sim.decimation import Decimation
from delta_sim.errors import DeltaSimError
from delta_sim.kinematics import DeltaKinematics
from delta_sim.ros.markers import robot_marker_array
from delta_sim.ros.robot_tf import RobotStatePublisher


def every_steps(rate_hz: float, h: float) -> int:
    """Decimation of a topic published at ``rate_hz`` in simulated time (0: off) [steps]."""
    return max(1, int(round(1.0 / (rate_hz * h)))) if rate_hz > 0 else 0


class AuxiliaryPublishers:
    """/platform_pose (FK of the measured joints) and /plant/disturbance (the injected torque)
    every ``aux_every`` steps, /robot_markers every ``marker_every``, /tf every ``tf_every``
    (0: off), each with the first published step at or after each multiple
    (``delta_sim.decimation``). A re-sent step publishes the first two again, not the
    pictures."""

    def __init__(
        self,
        node: Node,
        joints: tuple[str, ...],
        kinematics: DeltaKinematics,
        plant,
        aux_every: int,
        marker_every: int,
        robot_tf: RobotStatePublisher | None,
        tf_every: int,
    ) -> None:
        self.joints = joints
        self.kinematics = kinematics
        self.plant = plant  # its ``disturbance`` (replaced by a live change) gives torque(t)
        self.aux_every, self.marker_every = aux_every, marker_every
        self.robot_tf, self.tf_every = robot_tf, tf_every
        self.path: list[np.ndarray] = []
        self.pose_due, self.markers_due, self.tf_due = (
            Decimation(every) for every in (aux_every, marker_every, tf_every)
        )
        self.pub_pose = node.create_publisher(PointStamped, PLATFORM_POSE_TOPIC, CONTROL_QOS)
        self.pub_dist = node.create_publisher(JointState, DISTURBANCE_TOPIC, CONTROL_QOS)
        self.pub_markers = node.create_publisher(MarkerArray, ROBOT_MARKERS_TOPIC, MARKER_QOS)

    @property
    def publishers(self) -> list:
        """The recorded publishers (waited on for acknowledgement at the end)."""
        return [self.pub_pose, self.pub_dist, *(self.robot_tf.publishers if self.robot_tf else ())]

    def publish(self, k: int, t: float, measured: np.ndarray, stamp_ns: int, resend: bool) -> None:
        """What is due at step ``k`` (time ``t`` [s]) for the ``measured`` joint angles [rad]."""
        # a re-sent step 0 carries its pose and disturbance again (a recorder must hear them)
        pose_due = (resend and k % self.aux_every == 0) or (not resend and self.pose_due.due(k))
        markers_due = not resend and self.markers_due.due(k)
        tf_due = not resend and self.tf_due.due(k)
        if not (pose_due or markers_due or tf_due):
            return
        stamp = stamp_from_ns(stamp_ns)
        try:
            p = self.kinematics.forward(measured)
        except DeltaSimError:
            p = np.full(3, np.nan)
        if pose_due:
            pose = PointStamped()
            pose.header.stamp = stamp
            pose.header.frame_id = "base"
            pose.point.x, pose.point.y, pose.point.z = (float(v) for v in p)
            self.pub_pose.publish(pose)
            dist = JointState(name=list(self.joints))
            dist.header.stamp = stamp
            dist.effort = [float(v) for v in self.plant.disturbance.torque(t)]
            self.pub_dist.publish(dist)
        if markers_due and np.all(np.isfinite(p)):
            self.path.append(p)
            del self.path[:-400]
            self.pub_markers.publish(
                robot_marker_array(self.kinematics, measured, p, self.path, stamp)
            )
        if tf_due and np.all(np.isfinite(p)):
            self.robot_tf.publish(measured, p, stamp)
