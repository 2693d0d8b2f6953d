"""The lean loop keeps its entity lists and wait sets between wakes: it must still see every
change a node makes from its callbacks (as the nodes do during start-up): a subscription
created and a timer destroyed in one callback, a timer replaced by another (the same counts), a
polled set changed in place, a subscription destroyed while it had a message waiting in the
same wake; and a callback that shuts the context down is the last one run."""

from __future__ import annotations

import threading
import time

import pytest
import rclpy
from in_process import shut_down
from rclpy.context import Context
from rosgraph_msgs.msg import Clock

from delta_ros.lean_spin import spin_lean
from delta_ros.qos import CLOCK_QOS
from delta_ros.wire import encode_clock

pytestmark = [
    pytest.mark.ros,
    pytest.mark.filterwarnings("error::pytest.PytestUnhandledThreadExceptionWarning"),
]


def wait_for(condition, timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.01)
    return condition()


@pytest.fixture
def context(ros_env):
    context = Context()
    rclpy.init(context=context, domain_id=int(ros_env["ROS_DOMAIN_ID"]))
    yield context
    shut_down(context)


def spin_in_thread(nodes, stop) -> threading.Thread:
    loop = threading.Thread(target=spin_lean, args=(nodes, stop), daemon=True)
    loop.start()
    return loop


def test_entities_created_and_destroyed_by_callbacks_are_waited_on(context):
    stop = threading.Event()
    node = rclpy.create_node("lean_cache_a", context=context)
    other = rclpy.create_node("lean_cache_b", context=context)  # two nodes, as composed
    publisher = other.create_publisher(Clock, "/lean_cache", CLOCK_QOS)
    got: list[bytes] = []
    ticks = {"first": 0, "second": 0, "third": 0}
    state: dict = {}

    def first() -> None:  # like subscribe_when_matched: subscribe, destroy the timer
        ticks["first"] += 1
        state["subscription"] = node.create_subscription(
            Clock, "/lean_cache", got.append, CLOCK_QOS, raw=True
        )
        node.destroy_timer(state["first"])
        state["second"] = other.create_timer(0.01, second)

    def second() -> None:  # replaced by another timer: the same counts
        ticks["second"] += 1
        other.destroy_timer(state["second"])
        state["third"] = other.create_timer(0.01, third)

    def third() -> None:
        ticks["third"] += 1

    state["first"] = node.create_timer(0.01, first)
    loop = spin_in_thread([node, other], stop)
    try:
        assert wait_for(lambda: ticks["third"] >= 3), ticks
        assert ticks["first"] == 1 and ticks["second"] == 1
        assert wait_for(lambda: publisher.get_subscription_count() >= 1)
        publisher.publish(encode_clock(1))
        assert wait_for(lambda: len(got) == 1), "a subscription created by a callback is served"
        node.polled_subscriptions = set()
        node.polled_subscriptions.add(state["subscription"])  # in place, after a wake
        time.sleep(0.2)
        publisher.publish(encode_clock(2))
        time.sleep(0.3)
        assert got == [encode_clock(1)], "a subscription polled (set changed in place) is left"
        node.polled_subscriptions.clear()
        assert wait_for(lambda: len(got) == 2), "and served again once no longer polled"
        assert loop.is_alive()
    finally:
        stop.set()
        loop.join(5.0)
    assert not loop.is_alive()


def test_a_subscription_destroyed_in_the_same_wake_and_a_shutdown_end_the_dispatch(context):
    stop = threading.Event()
    node = rclpy.create_node("lean_cache_c", context=context)
    publisher = node.create_publisher(Clock, "/lean_cache_two", CLOCK_QOS)
    taken: list[str] = []
    subscriptions: dict = {}

    def on_first(_data: bytes) -> None:
        taken.append("first")
        node.destroy_subscription(subscriptions["second"])  # it has a message waiting too

    def on_second(_data: bytes) -> None:  # pragma: no cover - destroyed before its turn
        taken.append("second")

    def on_third(_data: bytes) -> None:
        taken.append("third")
        context.try_shutdown()  # the last callback run: the fourth is not

    def on_fourth(_data: bytes) -> None:  # pragma: no cover - after the shutdown
        taken.append("fourth")

    for name, callback in (
        ("first", on_first),
        ("second", on_second),
        ("third", on_third),
        ("fourth", on_fourth),
    ):
        subscriptions[name] = node.create_subscription(
            Clock, "/lean_cache_two", callback, CLOCK_QOS, raw=True
        )
    assert wait_for(lambda: publisher.get_subscription_count() >= 4)
    publisher.publish(encode_clock(1))
    time.sleep(0.3)  # every reader has the message before the loop's first wait
    loop = spin_in_thread(node, stop)
    loop.join(10.0)
    stop.set()
    assert not loop.is_alive(), "the loop ends with its context"
    assert taken == ["first", "third"]
