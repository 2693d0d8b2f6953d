"""The lean loop in-process: a subscription a node marks as polled, even after the loop has
started (as the trajectory node does once its windows are out), is not waited on or dispatched
by the loop; ``take_all`` takes what waited on it. A loop left with nothing but services to
wait on keeps running (rcl refuses an empty wait set)."""

from __future__ import annotations

import threading
import time

import pytest
import rclpy
from in_process import shut_down
from rclpy.context import Context
from rosgraph_msgs.msg import Clock

from delta_ros.lean_spin import spin_lean, take_all
from delta_ros.qos import CLOCK_QOS
from delta_ros.wire import encode_clock

pytestmark = [
    pytest.mark.ros,
    pytest.mark.filterwarnings("error::pytest.PytestUnhandledThreadExceptionWarning"),
]


def test_a_subscription_polled_after_the_loop_started_is_left_to_take_all(ros_env):
    context = Context()
    rclpy.init(context=context, domain_id=int(ros_env["ROS_DOMAIN_ID"]))
    stop = threading.Event()
    loop = None
    try:
        node = rclpy.create_node("lean_spin_test", context=context)
        got: list[bytes] = []
        subscription = node.create_subscription(
            Clock, "/lean_spin_test", got.append, CLOCK_QOS, raw=True
        )
        publisher = node.create_publisher(Clock, "/lean_spin_test", CLOCK_QOS)
        loop = threading.Thread(target=spin_lean, args=(node, stop), daemon=True)
        loop.start()
        deadline = time.monotonic() + 10.0
        while publisher.get_subscription_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        publisher.publish(encode_clock(1))
        while not got and time.monotonic() < deadline:
            time.sleep(0.01)
        assert len(got) == 1, "the loop dispatches an ordinary subscription"
        node.polled_subscriptions = {subscription}  # after the loop started
        time.sleep(0.2)  # the loop is past the wait it was in
        for k in range(2, 7):
            publisher.publish(encode_clock(k))
        time.sleep(0.5)
        assert len(got) == 1, "a polled subscription is not dispatched by the loop"
        assert loop.is_alive(), "the loop runs on with only services to wait on"
        stop.set()
        loop.join(5.0)
        assert take_all(subscription) == 5
        assert got[1:] == [encode_clock(k) for k in range(2, 7)]
    finally:
        stop.set()
        if loop is not None:
            loop.join(5.0)
        shut_down(context)
