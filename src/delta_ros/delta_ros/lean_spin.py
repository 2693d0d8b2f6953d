"""A lean spin loop for one node on the 1 kHz critical path.

rclpy's SingleThreadedExecutor rebuilds its wait set from every entity of the node (parameter
services included) and wraps each callback in a Task and a coroutine on every iteration; on
this machine that costs on the order of 100-300 us per callback, more than the DDS round trip
itself. ``spin_lean`` waits on the node's subscriptions and timers only, with one reusable wait
set, and drains every ready subscription before waiting again. Subscriptions are served before
timers, so a timer (the realtime plant's period) always acts on the newest data. Callbacks run
in this thread, in arrival order per subscription, exactly as with the single-threaded executor.

What it does not serve: services (nodes that use it are created without parameter services;
their parameters are read-only and fixed at start), clients, waitables (QoS event callbacks).
It returns when ``stop`` is set (SIGINT or SIGTERM, see ``delta_ros.run.stop_on_signals``) or
the node's context is shut down (``context.try_shutdown()`` from a callback).
"""

from __future__ import annotations

from typing import Protocol

from rclpy.exceptions import InvalidHandle
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node

POLL_S = 0.05  # wake at least this often to notice a stop [s]


class Stop(Protocol):
    def is_set(self) -> bool: ...


def spin_lean(node: Node, stop: Stop) -> None:
    """Run ``node``'s subscription and timer callbacks until ``stop`` or its context shuts down."""
    context = node.context
    wait_set = None
    shape = None
    while context.ok() and not stop.is_set():
        subscriptions = list(node.subscriptions)
        timers = list(node.timers)
        if shape != (len(subscriptions), len(timers)):
            shape = (len(subscriptions), len(timers))
            wait_set = _rclpy.WaitSet(shape[0], 0, shape[1], 0, 0, 0, context.handle)
        wait_set.clear_entities()
        try:
            for subscription in subscriptions:
                wait_set.add_subscription(subscription.handle)
            for timer in timers:
                wait_set.add_timer(timer.handle)
            wait_set.wait(int(POLL_S * 1e9))
        except InvalidHandle:
            return
        if not context.ok():
            return
        ready_timers = wait_set.get_ready_entities("timer")
        ready_subscriptions = wait_set.get_ready_entities("subscription")
        _dispatch(context, subscriptions, timers, ready_subscriptions, ready_timers)


def _dispatch(context, subscriptions, timers, ready_subscriptions, ready_timers) -> None:
    """Drain every ready subscription, then run every ready timer."""
    for subscription in subscriptions:
        if subscription.handle.pointer in ready_subscriptions:
            handle, msg_type, raw = subscription.handle, subscription.msg_type, subscription.raw
            while (taken := handle.take_message(msg_type, raw)) is not None:
                subscription.callback(taken[0])
                if not context.ok():
                    return
    for timer in timers:
        if timer.handle.pointer in ready_timers and timer.handle.is_timer_ready():
            timer.handle.call_timer()
            timer.callback()
            if not context.ok():
                return
