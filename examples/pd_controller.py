#!/usr/bin/env python3
"""A joint controller for the Delta simulator, written from docs/controller_interface.md alone.

Plain rclpy and message packages; nothing of the simulator is imported. One process per joint:

    python3 examples/pd_controller.py --joint joint1 [--bandwidth 40] [--ros-args ...]

Control law (PD on the joint angle, plus the reference acceleration through the nominal input
gain b0; no gravity model), for the state of step k and the reference point of the same stamp:

    u_k = clip( (w^2 (r_k - y_k) + 2 w (rd_k - v_k) + rdd_k) / b0 , +-torque_limit_nm )

y_k: measured angle [rad], v_k: velocity [rad/s] (both from /joint_states), r, rd, rdd: the
reference [rad, rad/s, rad/s^2], w: the closed-loop bandwidth [rad/s] (critically damped on the
nominal double integrator 1/b0), b0 [rad/s^2 per N m] and the torque limit [N m] from the
parameter file the runner gives (``--b0`` / ``--torque-limit`` when started by hand).
Ends with exit 0 when the plant announces the end of the run (/plant/run_end) or on Ctrl-C.
"""

import argparse
import signal
import sys

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

# The contract's QoS: control topics reliable, keep-all, volatile; the end of the run latched.
CONTROL_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_ALL,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
# The newest state only: a controller that falls behind answers the latest state, not a queue
# of old ones (in lockstep there is one state in flight, so nothing is lost).
STATE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
RUN_END_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


def ns(stamp) -> int:
    """A builtin_interfaces Time or Duration in integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class PDController(Node):
    def __init__(self, joint: str, bandwidth: float, b0: float, limit: float) -> None:
        super().__init__("controller", namespace=f"/{joint}")  # /jointN/controller
        self.joint = self.declare_parameter("joint", joint).value
        self.b0 = self.declare_parameter("b0", b0).value
        self.limit = self.declare_parameter("torque_limit_nm", limit).value
        self.declare_parameter("control_period_s", 0.001)  # given; this law does not need it
        if not self.b0 > 0.0:
            raise ValueError("b0 unknown: give --b0 or a parameter file with b0 > 0")
        self.w = bandwidth
        self.states: dict[int, tuple[float, float]] = {}  # stamp ns -> (angle, velocity)
        self.references: dict[int, tuple[float, float, float]] = {}  # stamp ns -> r, rd, rdd
        self.last: tuple[int, JointState] | None = None  # the last stamp answered, and how
        self.ended = Future()
        self.pub = self.create_publisher(JointState, "effort_command", CONTROL_QOS)
        self.create_subscription(JointState, "/joint_states", self.on_state, STATE_QOS)
        self.create_subscription(
            JointTrajectory, "/joint_reference", self.on_reference, CONTROL_QOS
        )
        self.create_subscription(DiagnosticStatus, "/plant/run_end", self.on_run_end, RUN_END_QOS)

    def on_state(self, msg: JointState) -> None:
        if self.joint not in msg.name:
            return
        stamp = ns(msg.header.stamp)
        if self.last is not None and stamp <= self.last[0]:
            if stamp == self.last[0]:
                self.pub.publish(self.last[1])  # a repeated stamp gets the same command
            return
        i = list(msg.name).index(self.joint)
        self.states[stamp] = (msg.position[i], msg.velocity[i])
        self.answer(stamp)

    def on_reference(self, msg: JointTrajectory) -> None:
        if self.joint not in msg.joint_names:
            return
        i = list(msg.joint_names).index(self.joint)
        start = ns(msg.header.stamp)
        for point in msg.points:  # a window of steps: header stamp + time_from_start each
            stamp = start + ns(point.time_from_start)
            if self.last is None or stamp > self.last[0]:
                self.references[stamp] = (
                    point.positions[i],
                    point.velocities[i],
                    point.accelerations[i],
                )
                self.answer(stamp)

    def answer(self, stamp: int) -> None:
        if stamp not in self.states or stamp not in self.references:
            return  # lockstep: the step waits for the other half
        y, v = self.states.pop(stamp)
        r, rd, rdd = self.references.pop(stamp)
        u = (self.w**2 * (r - y) + 2.0 * self.w * (rd - v) + rdd) / self.b0
        u = max(-self.limit, min(self.limit, u))
        command = JointState(name=[self.joint], effort=[u])
        command.header.stamp = Time(sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000)
        self.pub.publish(command)
        self.last = (stamp, command)
        for old in [s for s in self.states if s < stamp]:  # steps a realtime plant skipped
            del self.states[old]
        for old in [s for s in self.references if s < stamp]:
            del self.references[old]

    def on_run_end(self, msg: DiagnosticStatus) -> None:
        self.get_logger().info(f"run ended: {msg.message}")
        if not self.ended.done():
            self.ended.set_result(msg)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--joint", required=True, help="joint1, joint2 or joint3")
    parser.add_argument("--bandwidth", type=float, default=40.0, help="w [rad/s]")
    parser.add_argument("--b0", type=float, default=0.0, help="[rad/s^2 per N m] (parameter b0)")
    parser.add_argument("--torque-limit", type=float, default=300.0, help="[N m]")
    args = parser.parse_args(remove_ros_args(sys.argv)[1:])
    rclpy.init(args=sys.argv)
    try:
        node = PDController(args.joint, args.bandwidth, args.b0, args.torque_limit)
    except ValueError as error:
        print(f"[pd_controller] refused: {error}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    except Exception:
        if rclpy.ok():
            raise
        return 0  # Ctrl-C while starting: rclpy closed the context under the constructor
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin_until_future_complete(node.ended)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise  # a real error; after Ctrl-C, a callback publishing into the closed context
    finally:
        # Leaving: a further SIGINT must not kill the process while the interpreter finalizes
        # (it puts SIGINT's default action back then; ros2 launch sends two on a Ctrl-C).
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
