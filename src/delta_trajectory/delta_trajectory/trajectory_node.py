"""Trajectory node: the joint reference on simulated time, sent ahead in windows.

/joint_reference (trajectory_msgs/JointTrajectory) carries the reference of
``reference_window_steps`` consecutive steps in one message, as joint_trajectory_controller
receives a trajectory: header stamp t_j of the window's first step, and per step k a point with
positions, velocities, accelerations (q, qd, qdd of t_k) and time_from_start = t_k - t_j. The
controllers buffer the points and sample them by stamp (header + time_from_start), so a point
is the exact reference of its step, as with one message per step (``reference_window_steps``
1). References do not depend on the robot's state: windows go out ahead of the plant, off the
lockstep critical path (plant -> controllers -> plant). Which windows go out when is
``delta_trajectory.windows.WindowSchedule``: the first three before the node follows /clock
(and so before the plant starts); on each /clock tick t_k at least two windows beyond the one
holding step k, and one more per tick up to ``windows_ahead`` beyond it; once the run's last
window is out (and step 0 complete) the node drops its /clock subscription, and the plant's
/clock has one reader fewer. A repeated tick (the plant re-publishing an incomplete step 0)
sends the windows from step k on again, with their /platform_reference points (the
controllers ignore points they already hold; a recorder that had not heard them gets them
now). No point lies after ``duration_s``. With windows of more than one step the node does
not wake on every tick: its /clock subscription keeps the latest tick only, and a steady timer
looks at it every ``clock_poll_s`` (the subscription is not in the lean loop's wait set;
``delta_ros.lean_spin``).

The windows go out as CDR bytes (``delta_ros.wire.JointTrajectoryWire``: the bytes the typed
message would put on the wire, without building 100 Python points and converting them).

/platform_reference (geometry_msgs/PointStamped, the Cartesian reference point) goes out for
every ``aux_decimation``-th step, with the window that holds it. The feasibility check runs at
start; an infeasible trajectory is refused with the time, the point and the reason.

/trajectory/start_pose (sensor_msgs/JointState, latched: reliable, transient local, keep last 1)
carries the reference's start pose q(0), published once at start: the plant checks its own
start pose against it before step 0. When the plant announces the end of the run on
/plant/run_end the node exits 0 (unless ``stay_after_run``; delta_ros.run_end).
"""

from __future__ import annotations

from geometry_msgs.msg import PointStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from delta_protocol.names import CLOCK_TOPIC, REFERENCE_TOPIC
from delta_protocol.participants import Participants
from delta_ros.lean_spin import take_all
from delta_ros.node_defaults import load_node_defaults
from delta_ros.param_spec import ParamSpec
from delta_ros.params import declare_parameters
from delta_ros.participants import LISTENERS
from delta_ros.qos import CLOCK_LATEST_QOS, CLOCK_QOS, CONTROL_QOS, LATCHED_QOS
from delta_ros.realtime import REALTIME_PARAMETERS, apply_realtime
from delta_ros.run import node_options, run_node
from delta_ros.run_end import STAY_AFTER_RUN, follow_run_end
from delta_ros.stamps import stamp_from_ns
from delta_ros.wire import JointTrajectoryWire, WireError, decode_clock
from delta_sim.errors import DeltaSimError
from delta_sim.joints import JOINTS
from delta_trajectory.errors import TrajectoryError
from delta_trajectory.reference_setup import TRAJECTORY_PARAMETERS, build_reference
from delta_trajectory.windows import WindowSchedule

NODE_PARAMETERS = (
    LISTENERS,
    ParamSpec(
        "reference_window_steps",
        100,
        "steps of reference per /joint_reference message, sent ahead [-]",
        1,
        1000000,
    ),
    ParamSpec(
        "windows_ahead",
        100,
        "windows sent beyond the one holding the plant's step at most, one more per tick [-]",
        1,
        1000,
    ),
    ParamSpec(
        "clock_poll_s",
        0.01,
        "windows of several steps: read the latest /clock tick this often (wall time) [s]",
        0.0001,
        1.0,
    ),
    ParamSpec(
        "aux_decimation",
        10,
        "publish /platform_reference every this many steps [-]",
        1,
        1000000,
    ),
    ParamSpec(
        "duration_s",
        0.0,
        "publish no step after this simulated time (the plant's run length); 0: no end [s]",
        0.0,
        1e6,
    ),
    STAY_AFTER_RUN,
    *REALTIME_PARAMETERS,
)
START_POSE_TOPIC = "/trajectory/start_pose"


class TrajectoryNode(Node):
    """Thin adapter over delta_trajectory.reference_setup."""

    def __init__(self) -> None:
        super().__init__("trajectory", **node_options())
        values = declare_parameters(
            self,
            TRAJECTORY_PARAMETERS + NODE_PARAMETERS,
            load_node_defaults("delta_trajectory", __file__, self.get_fully_qualified_name()),
        )
        setup = build_reference(values)
        self.reference = setup.reference
        self.period_ns = int(round(values["control_period_s"] * 1e9))
        self.h = values["control_period_s"]
        self.window = values["reference_window_steps"]
        self.clock_poll_s = values["clock_poll_s"]
        self.polled_subscriptions: set = set()  # see delta_ros.lean_spin
        self.aux_every = values["aux_decimation"]
        last_step = int(round(values["duration_s"] / self.h)) if values["duration_s"] > 0 else None
        self.schedule = WindowSchedule(self.window, values["windows_ahead"], last_step)
        self.clock_subscription = self.clock_timer = None  # while the node follows /clock
        self.stop_timer = None  # drops them, once
        # windows by index, from the current one: (joint message's bytes, its platform points)
        self.sent: dict[int, tuple[bytes, list[PointStamped]]] = {}
        self.joint_wire = JointTrajectoryWire(JOINTS)
        self.pub_joint = self.create_publisher(JointTrajectory, REFERENCE_TOPIC, CONTROL_QOS)
        self.pub_point = self.create_publisher(PointStamped, "/platform_reference", CONTROL_QOS)
        self.pub_start = self.create_publisher(JointState, START_POSE_TOPIC, LATCHED_QOS)
        self.pub_start.publish(
            JointState(
                name=list(JOINTS),
                position=[float(v) for v in self.reference.start_joint_rad],
                velocity=[0.0] * len(JOINTS),
            )
        )
        self.run_end = follow_run_end(self, values["stay_after_run"])
        # Subscribe to /clock (which starts the plant) only once every reference subscriber
        # has matched, so that no controller can miss the reference of step 0.
        self.participants = Participants(tuple(JOINTS), values["listeners"])
        self.match_timer = self.create_timer(
            0.02, self.subscribe_when_matched, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        if setup.report is not None:
            self.get_logger().info("feasible: " + setup.report.summary().replace("\n", "; "))
        self.get_logger().info(
            f"trajectory '{values['trajectory']}' ready "
            f"(start pose {setup.reference.start_joint_rad.round(4).tolist()} rad); "
            + apply_realtime(values["realtime_priority"], values["lock_memory"])
        )

    def subscribe_when_matched(self) -> None:
        who = self.participants
        if (
            self.pub_joint.get_subscription_count() < who.state_readers()
            or self.pub_point.get_subscription_count() < who.aux_readers()
        ):
            return
        self.destroy_timer(self.match_timer)
        self.publish_windows(self.schedule.at_start())
        if self.window == 1:  # a message per step: follow every tick
            self.clock_subscription = self.create_subscription(
                ClockMsg, CLOCK_TOPIC, self.on_clock, CLOCK_QOS, raw=True
            )
        else:  # windows ahead: the latest tick, looked at every clock_poll_s
            clock = self.clock_subscription = self.create_subscription(
                ClockMsg, CLOCK_TOPIC, self.on_clock, CLOCK_LATEST_QOS, raw=True
            )
            self.polled_subscriptions = {clock}
            self.clock_timer = self.create_timer(
                self.clock_poll_s,
                lambda: take_all(clock),
                clock=Clock(clock_type=ClockType.STEADY_TIME),
            )
        self.get_logger().info(
            f"/joint_reference matched the controllers and {who.listeners} listener(s); "
            f"windows of {self.window} step(s) sent ahead; following /clock"
        )

    def on_clock(self, data: bytes) -> None:
        try:
            k = int(round(decode_clock(data) / self.period_ns))
        except WireError as error:
            self.get_logger().error(f"unreadable /clock message ({error})", throttle_duration_sec=1)
            return
        resend_from, new = self.schedule.tick(k)
        if resend_from is not None:
            # the plant re-published an incomplete step: send what covers it again
            for j in sorted(self.sent):
                if j >= resend_from:
                    joint, points = self.sent[j]
                    self.pub_joint.publish(joint)
                    for point in points:
                        self.pub_point.publish(point)
            return
        self.publish_windows(new)
        window = k // self.window
        for old in [j for j in self.sent if j < window]:
            del self.sent[old]
        if self.schedule.done and self.stop_timer is None:
            # not from within the subscription's own take: a timer's callback drops it
            self.stop_timer = self.create_timer(
                0.001, self.stop_following_clock, clock=Clock(clock_type=ClockType.STEADY_TIME)
            )

    def stop_following_clock(self) -> None:
        """Every window of the run is out and step 0 complete: drop the /clock subscription
        (and its timer), so that the plant's /clock has one reader fewer for the rest of the
        run (delta_trajectory.windows)."""
        last = self.schedule.last_step
        self.get_logger().info(
            f"every window of the run is out (to t = {last * self.h:.3f} s); "
            "no longer following /clock"
        )
        for timer in (self.stop_timer, self.clock_timer):
            if timer is not None:
                self.destroy_timer(timer)
        self.polled_subscriptions = set()
        self.destroy_subscription(self.clock_subscription)
        self.clock_subscription = self.clock_timer = None
        self.sent.clear()  # no tick can ask for a window again

    def publish_windows(self, windows: list[int]) -> None:
        """Publish ``windows`` (indices, in order)."""
        for j in windows:
            self.sent[j] = self.publish_window(*self.schedule.steps(j))

    def publish_window(self, first: int, last: int) -> tuple[bytes, list[PointStamped]]:
        """The points of steps ``first`` ... ``last`` in one message (its CDR bytes), and their
        platform references at the decimation; returns the messages (a repeated tick sends them
        again)."""
        offsets, positions, velocities, accelerations = [], [], [], []
        platform = []
        for k in range(first, last + 1):
            p, _, _, q, qd, qdd = self.reference.sample_full(k * self.h)
            offsets.append((k - first) * self.period_ns)
            positions.append(q.tolist())
            velocities.append(qd.tolist())
            accelerations.append(qdd.tolist())
            if k % self.aux_every == 0:
                point = PointStamped()
                point.header.stamp = stamp_from_ns(k * self.period_ns)
                point.header.frame_id = "base"
                point.point.x, point.point.y, point.point.z = (float(v) for v in p)
                self.pub_point.publish(point)
                platform.append(point)
        joint = self.joint_wire.encode(
            first * self.period_ns, offsets, positions, velocities, accelerations
        )
        self.pub_joint.publish(joint)
        return joint, platform


def main(args: list[str] | None = None) -> int:
    return run_node(
        TrajectoryNode,
        args,
        config_errors=(ValueError, DeltaSimError, TrajectoryError),
        parameters=TRAJECTORY_PARAMETERS + NODE_PARAMETERS,
    )


if __name__ == "__main__":
    raise SystemExit(main())
