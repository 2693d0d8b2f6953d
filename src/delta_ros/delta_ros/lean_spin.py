"""A lean spin loop for the nodes on the 1 kHz critical path, in place of rclpy's executor.

``spin_lean(nodes, stop, deadline=None)`` runs the subscription, timer and service callbacks
of one node, or of several sharing a context (the composed controllers), in the calling
thread until ``stop.is_set()`` or the context shuts down. On each wake it drains every ready
subscription (in arrival order per subscription), then runs the ready timers, then, at most
every ``SERVICE_POLL_S``, answers service requests for at most ``SERVICE_BUDGET_S`` per look
and at most ``SERVICE_SHARE`` of a busy loop's time; requests beyond that stay queued in the
middleware for the next look.

With a ``Deadline`` the loop sleeps until ``spin_margin_ns`` before ``due_ns()``, then polls,
and calls ``on_due()`` at the deadline, after taking what arrived up to then. A subscription
in the node's ``polled_subscriptions`` (a set) is left out of the wait set: the node takes its
messages when it wants them (``take_all``).

``add_services``, ``serve_ready_services``, ``serve_within`` and ``serve_one`` serve services
from a wait set of the caller's (the recorder's own loop). Clients, guard conditions and
waitables (QoS event callbacks) are not served.

Why the loop exists, its order of work and its service budget: docs/performance.md, "The lean
spin loop".
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any, Protocol

from rclpy.exceptions import InvalidHandle
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.service import Service

POLL_S = 0.05  # wake at least this often to notice a stop [s]
SERVICE_POLL_S = 0.005  # while busy, look at the services at most this often [s]
SERVICE_BUDGET_S = 0.0005  # answer requests for at most this long per look (>= 1 request) [s]
SERVICE_SHARE = 0.2  # at most this fraction of a busy loop's time goes to requests [-]


class Stop(Protocol):
    def is_set(self) -> bool: ...


class Deadline(Protocol):
    spin_margin_ns: int
    """How long before the deadline the loop stops sleeping and polls [ns]."""

    def due_ns(self) -> int | None:
        """The next deadline, ``time.monotonic_ns()`` time, or None (none now)."""

    def on_due(self) -> None:
        """Called at (not before) the deadline."""


def spin_lean(nodes: Node | Sequence[Node], stop: Stop, deadline: Deadline | None = None) -> None:
    """Run the subscription, timer and service callbacks of ``nodes`` (one node, or several
    sharing a context and this thread: the composed controllers), and ``deadline`` on time,
    until ``stop`` or their context shuts down."""
    nodes = [nodes] if isinstance(nodes, Node) else list(nodes)
    context = nodes[0].context
    full = lean = None  # wait sets with and without the services
    shape = None
    next_service_check = 0.0
    turn = 0  # the service the next look starts with
    while context.ok() and not stop.is_set():
        # read on every pass: a node may choose what it polls after the loop started
        subscriptions = [
            s
            for node in nodes
            for s in node.subscriptions
            if s not in getattr(node, "polled_subscriptions", ())
        ]
        timers = [t for node in nodes for t in node.timers]
        services = [(node, service) for node in nodes for service in node.services]
        if shape != (len(subscriptions), len(timers), len(services)):
            shape = (len(subscriptions), len(timers), len(services))
            full = _rclpy.WaitSet(shape[0], 0, shape[1], 0, shape[2], 0, context.handle)
            lean = _rclpy.WaitSet(shape[0], 0, shape[1], 0, 0, 0, context.handle)
        now = time.monotonic()
        # an rcl wait set must hold something: with every subscription polled and no timer, the
        # services are waited on at every pass
        with_services = bool(services) and (
            now >= next_service_check or not (subscriptions or timers)
        )
        wait_set = full if with_services else lean
        timeout_s = POLL_S if with_services else min(POLL_S, next_service_check - now)
        due = deadline.due_ns() if deadline is not None else None
        if due is not None:
            # sleep until the margin before the deadline, then poll
            timeout_s = min(timeout_s, (due - deadline.spin_margin_ns - time.monotonic_ns()) * 1e-9)
        if not (subscriptions or timers or with_services):
            time.sleep(max(0.0, timeout_s))  # nothing at all to wait on
            if due is not None and time.monotonic_ns() >= due:
                deadline.on_due()
            continue
        wait_set.clear_entities()
        try:
            for subscription in subscriptions:
                wait_set.add_subscription(subscription.handle)
            for timer in timers:
                wait_set.add_timer(timer.handle)
            if with_services:
                add_services(wait_set, [service for _, service in services])
            wait_set.wait(max(0, int(timeout_s * 1e9)))
        except InvalidHandle:
            return
        if not context.ok():
            return
        ready_timers = wait_set.get_ready_entities("timer")
        ready_subscriptions = wait_set.get_ready_entities("subscription")
        _dispatch(context, subscriptions, timers, ready_subscriptions, ready_timers)
        if due is not None and context.ok() and time.monotonic_ns() >= due:
            deadline.on_due()
        if with_services and context.ok():
            t0 = time.monotonic()
            turn = serve_within(wait_set, services, SERVICE_BUDGET_S, turn)
            now = time.monotonic()
            rest = (now - t0) * (1.0 - SERVICE_SHARE) / SERVICE_SHARE
            next_service_check = now + max(SERVICE_POLL_S, rest)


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


def take_all(subscription: Any) -> int:
    """Take every message waiting on ``subscription`` and call its callback with each; returns
    how many (0 when an executor already took them)."""
    handle, msg_type, raw = subscription.handle, subscription.msg_type, subscription.raw
    taken_count = 0
    try:
        while (taken := handle.take_message(msg_type, raw)) is not None:
            subscription.callback(taken[0])
            taken_count += 1
    except InvalidHandle:
        pass
    return taken_count


def add_services(wait_set: Any, services: Sequence[Service]) -> None:
    """Add ``services`` to ``wait_set`` (made with room for them; see ``serve_ready_services``)."""
    for service in services:
        wait_set.add_service(service.handle)


def serve_ready_services(node: Node, wait_set: Any, services: Sequence[Service]) -> int:
    """Answer every request waiting on the services ``wait_set`` found ready; returns how many."""
    ready = wait_set.get_ready_entities("service")
    if not ready:
        return 0
    served = 0
    for service in services:
        if service.handle.pointer in ready:
            while serve_one(node, service):
                served += 1
    return served


def serve_within(
    wait_set: Any, services: Sequence[tuple[Node, Service]], budget_s: float, first: int = 0
) -> int:
    """Answer requests waiting on the services ``wait_set`` found ready, one at a time, the
    services in turn from index ``first``, until ``budget_s`` [s] has been spent (at least one
    request is answered); the rest wait in the middleware for the next look.

    Returns the index of the service to start from next time."""
    ready = wait_set.get_ready_entities("service")
    if not ready or not services:
        return first
    n = len(services)
    pending = [i for i, (_, service) in enumerate(services) if service.handle.pointer in ready]
    deadline = time.monotonic() + budget_s
    i = first % n
    while pending:
        index = min(pending, key=lambda j: (j - i) % n)  # the next ready one, round robin
        owner, service = services[index]
        if not serve_one(owner, service):
            pending.remove(index)
            continue
        i = (index + 1) % n
        if time.monotonic() >= deadline:
            break
    return i


def serve_one(node: Node, service: Service) -> bool:
    """Take one request of ``service`` and answer it; False when none was waiting."""
    try:
        with service.handle:
            taken = service.handle.service_take_request(service.srv_type.Request)
    except InvalidHandle:
        return False
    if taken is None:
        return False
    request, header = taken
    if request is None or header is None:
        return False
    try:
        response = service.callback(request, service.srv_type.Response())
        service.send_response(response, header)
    except InvalidHandle:
        return False
    except Exception as error:  # a bad request must not stop the control loop
        node.get_logger().error(
            f"service {service.srv_name}: request dropped: {error!r}", throttle_duration_sec=1.0
        )
    return True
