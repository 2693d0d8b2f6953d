"""The trajectory node, started alone as ``ros2 run`` starts it, against a test participant that
plays the three controllers (/joint_reference readers) and the plant (/clock ticks): the first
three windows before it follows /clock, one window more per tick, every window once and in
order, and once the run's last window is out the node drops its /clock subscription (the
plant's /clock loses that reader; delta_trajectory.windows)."""

from __future__ import annotations

import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import JointTrajectory

from delta_protocol.names import CLOCK_TOPIC, REFERENCE_TOPIC
from delta_ros.qos import CLOCK_QOS, CONTROL_QOS
from delta_ros.wire import decode_joint_trajectory, encode_clock

pytestmark = pytest.mark.ros

PERIOD_NS = 1_000_000


def spin_until(node: Node, executor, done, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not done():
        assert time.monotonic() < deadline, what
        executor.spin_once(timeout_sec=0.02)


@pytest.mark.parametrize(
    "window, duration_s",
    [
        (100, 1.0),  # the default windows, the /clock tick polled: windows 0 ... 10
        (1, 0.2),  # a message per step, every tick taken: windows 0 ... 200
    ],
)
def test_the_windows_go_out_ahead_and_the_clock_is_dropped_when_all_are_out(
    nodes, ros_env, window, duration_s
):
    trajectory = nodes.start(
        "trajectory",
        "delta_trajectory",
        "trajectory",
        ros_args=[
            *("-p", f"duration_s:={duration_s}", "-p", "clock_poll_s:=0.005"),
            *("-p", f"reference_window_steps:={window}"),
        ],
    )
    context = Context()
    rclpy.init(context=context, domain_id=int(ros_env["ROS_DOMAIN_ID"]))
    try:
        node = Node("follow_probe", context=context)
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)
        windows: list[list[int]] = [[], [], []]  # first step of each window, per reader
        for got in windows:
            node.create_subscription(
                JointTrajectory,
                REFERENCE_TOPIC,
                lambda data, got=got: got.append(decode_joint_trajectory(data).start_ns),
                CONTROL_QOS,
                raw=True,
            )
        clock = node.create_publisher(Clock, CLOCK_TOPIC, CLOCK_QOS)
        spin_until(
            node,
            executor,
            lambda: clock.get_subscription_count() >= 1,
            60.0,
            "the trajectory node never subscribed to /clock",
        )
        spin_until(node, executor, lambda: all(len(g) >= 3 for g in windows), 10.0, "3 windows")
        time.sleep(0.2)
        executor.spin_once(timeout_sec=0.05)
        assert [len(g) for g in windows] == [3, 3, 3]  # only the first three before a tick
        last_window = round(duration_s * 1000) // window
        for k in range(last_window):
            clock.publish(encode_clock(k * PERIOD_NS))
            # one window more than before (the node looks every 5 ms, or at each tick)
            spin_until(node, executor, lambda k=k: len(windows[0]) >= 4 + k, 10.0, f"tick {k}")
            if len(windows[0]) == last_window + 1:
                break
        want = [j * window * PERIOD_NS for j in range(last_window + 1)]
        spin_until(node, executor, lambda: all(len(g) == len(want) for g in windows), 10.0, "all")
        assert windows == [want, want, want]  # each window once, in order
        spin_until(
            node,
            executor,
            lambda: clock.get_subscription_count() == 0,
            10.0,
            "the node kept its /clock subscription after the last window",
        )
        assert trajectory.returncode is None  # still running, waiting for the run's end
        spin_until(
            node,
            executor,
            lambda: "no longer following /clock" in trajectory.log_path.read_text(),
            5.0,
            "the node did not say it stopped following /clock",
        )
    finally:
        rclpy.try_shutdown(context=context)
