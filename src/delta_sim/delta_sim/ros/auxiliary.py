"""The plant's topics off the critical path: /platform_pose, /plant/disturbance, /robot_markers
and /tf, published after the state of the steps they are due at.

Each goes out as CDR bytes (``delta_ros.wire``), and only to a topic that has a subscription:
the count of each publisher's matched subscriptions is asked again at most once every
``LISTENERS_REFRESH_S`` of wall time, so a subscriber that joins during the run is served from
then on (a recorder, which subscribes to every topic before step 0, gets every message). Step
0 and a re-sent state go out whoever listens."""

from __future__ import annotations

import math
import time

import numpy as np
from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from rclpy.publisher import Publisher
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from delta_protocol.names import DISTURBANCE_TOPIC, PLATFORM_POSE_TOPIC, ROBOT_MARKERS_TOPIC
from delta_ros.qos import CONTROL_QOS, MARKER_QOS
from delta_ros.wire import CdrTemplate, JointStateWire
from delta_sim.decimation import Decimation
from delta_sim.errors import DeltaSimError
from delta_sim.idle_work import IdleQueue, Job
from delta_sim.kinematics import DeltaKinematics
from delta_sim.ros.markers import RobotMarkersWire, Trace
from delta_sim.ros.robot_tf import RobotStatePublisher

LISTENERS_REFRESH_S = 1.0
"""How long a publisher's count of matched subscriptions is trusted [s of wall time]."""
TRACE_POINTS = 400
"""Platform positions kept for the markers' traced path [-]."""


def every_steps(rate_hz: float, h: float) -> int:
    """Decimation of a topic published at ``rate_hz`` in simulated time (0: off) [steps]."""
    return max(1, int(round(1.0 / (rate_hz * h)))) if rate_hz > 0 else 0


class Listeners:
    """Whether ``publisher`` has a matched subscription, counted again at most once every
    ``refresh_s`` [s] of ``time.monotonic``."""

    def __init__(self, publisher: Publisher, refresh_s: float = LISTENERS_REFRESH_S) -> None:
        self.publisher = publisher
        self.refresh_s = refresh_s
        self.count = 0
        self.counted_at = -math.inf

    def any(self, now: float) -> bool:
        if now - self.counted_at >= self.refresh_s:
            self.count = self.publisher.get_subscription_count()
            self.counted_at = now
        return self.count > 0


def point_stamped_wire(frame_id: str) -> CdrTemplate:
    """geometry_msgs/PointStamped in ``frame_id``: ``encode((sec, nanosec), (x, y, z))``."""
    sample = PointStamped()
    sample.header.frame_id = frame_id
    return CdrTemplate(sample, [("header", "stamp"), ("point",)])


class AuxiliaryPublishers:
    """/platform_pose (FK of the measured joints) and /plant/disturbance (the injected torque)
    every ``aux_every`` steps, /robot_markers every ``marker_every``, /tf every ``tf_every``
    (0: off), each with the first published step at or after each multiple
    (``delta_sim.decimation``; the schedule is kept whether a topic is listened to or not). A
    re-sent step publishes the first two again, not the pictures. Held pieces (``hold``,
    ``flush``) wait at most ``max_wait_ns`` [ns] for idle time."""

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
        max_wait_ns: int = 0,
    ) -> None:
        self.joints = joints
        self.kinematics = kinematics
        self.plant = plant  # its ``disturbance`` (replaced by a live change) gives torque(t)
        self.aux_every, self.marker_every = aux_every, marker_every
        self.robot_tf, self.tf_every = robot_tf, tf_every
        self.path = Trace(TRACE_POINTS)
        self.queue = IdleQueue(max_wait_ns)  # realtime: ``hold``'s pieces until ``flush``
        self.pose_due, self.markers_due, self.tf_due = (
            Decimation(every) for every in (aux_every, marker_every, tf_every)
        )
        self.pub_pose = node.create_publisher(PointStamped, PLATFORM_POSE_TOPIC, CONTROL_QOS)
        self.pub_dist = node.create_publisher(JointState, DISTURBANCE_TOPIC, CONTROL_QOS)
        self.pub_markers = node.create_publisher(MarkerArray, ROBOT_MARKERS_TOPIC, MARKER_QOS)
        self.pose_wire = point_stamped_wire("base")
        self.dist_wire = JointStateWire(joints)
        self.markers_wire = RobotMarkersWire(kinematics)
        self.listeners = {
            name: Listeners(publisher)
            for name, publisher in (
                ("pose", self.pub_pose),
                ("disturbance", self.pub_dist),
                ("markers", self.pub_markers),
                ("tf", robot_tf.pub_tf if robot_tf else None),
            )
            if publisher is not None
        }

    def hold(self, k: int, t: float, measured: np.ndarray, stamp_ns: int, resend: bool) -> None:
        """Queue what ``publish`` would send for ``flush`` (realtime: the auxiliaries go out in
        the idle time after a period's answers, not between its state and them); a slice of a
        piece that has waited twice ``max_wait_ns`` (no answer came meanwhile) goes out first."""
        self.queue.run_overdue(2 * self.queue.max_wait_ns)
        for kind, job in self.jobs(k, t, measured, stamp_ns, resend):
            self.queue.add(kind, job)

    @property
    def waiting(self) -> bool:
        """Whether ``hold`` queued pieces that have not gone out yet."""
        return len(self.queue) > 0

    def flush(self, until_ns: float = math.inf) -> float:
        """Publish the queued pieces, oldest first, each while its expected cost ends by
        ``until_ns`` [monotonic ns] (by default all); the seconds it took."""
        t0 = time.perf_counter()
        self.queue.run(until_ns)
        return time.perf_counter() - t0

    @property
    def publishers(self) -> list:
        """The recorded publishers (waited on for acknowledgement at the end)."""
        return [self.pub_pose, self.pub_dist, *(self.robot_tf.publishers if self.robot_tf else ())]

    def publish(self, k: int, t: float, measured: np.ndarray, stamp_ns: int, resend: bool) -> None:
        """What is due at step ``k`` (time ``t`` [s]) for the ``measured`` joint angles [rad]."""
        for _, job in self.jobs(k, t, measured, stamp_ns, resend):
            for _ in job:  # every slice at once
                pass

    def jobs(self, k: int, t: float, measured: np.ndarray, stamp_ns: int, resend: bool) -> list:
        """The pieces due at step ``k`` as ``(kind, job)`` in publication order: ``pose`` (the
        pose and the disturbance), ``markers``, ``tf``, each job a generator of slices
        (delta_sim.idle_work); the decimation advances now."""
        # a re-sent step 0 carries its pose and disturbance again (a recorder must hear them)
        pose_due = (resend and k % self.aux_every == 0) or (not resend and self.pose_due.due(k))
        markers_due = not resend and self.markers_due.due(k)
        tf_due = not resend and self.tf_due.due(k)
        if not (pose_due or markers_due or tf_due):
            return []
        dist_due = pose_due
        if k > 0 and not resend:  # step 0 and a re-sent state go out whoever listens
            now = time.monotonic()
            listeners = self.listeners
            pose_due = pose_due and listeners["pose"].any(now)
            dist_due = dist_due and listeners["disturbance"].any(now)
            markers_due = markers_due and listeners["markers"].any(now)
            tf_due = tf_due and "tf" in listeners and listeners["tf"].any(now)
        found: list[np.ndarray] = []  # the forward kinematics, once, by the first piece needing it
        # step k's disturbance: a live change may replace the plant's before a held piece goes out
        disturbance = self.plant.disturbance

        def position() -> np.ndarray | None:
            if not found:
                try:
                    found.append(self.kinematics.forward(measured))
                except DeltaSimError:
                    found.append(np.full(3, np.nan))
            p = found[0]
            finite = math.isfinite(p[0]) and math.isfinite(p[1]) and math.isfinite(p[2])
            return p if finite else None

        def pose() -> Job:
            if pose_due:
                position()  # a pose that forward kinematics cannot give goes out as NaN
                stamp = divmod(int(stamp_ns), 1_000_000_000)
                self.pub_pose.publish(self.pose_wire.encode(stamp, [float(v) for v in found[0]]))
                yield
            if dist_due:
                effort = [float(v) for v in disturbance.torque(t)]
                self.pub_dist.publish(self.dist_wire.encode(stamp_ns, (), (), effort))

        def markers() -> Job:
            p = position()
            if p is not None:
                self.path.append(p)
                data = self.markers_wire.encode(measured, p, self.path.points, stamp_ns)
                yield
                self.pub_markers.publish(data)

        def tf() -> Job:
            p = position()
            if p is not None:
                yield from self.robot_tf.sample(measured, p, stamp_ns)

        due = (("pose", pose, pose_due or dist_due), ("markers", markers, markers_due))
        return [(kind, job()) for kind, job, is_due in (*due, ("tf", tf, tf_due)) if is_due]
