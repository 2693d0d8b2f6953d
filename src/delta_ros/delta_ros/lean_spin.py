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

The loop keeps its lists of the nodes' entities and its wait sets from wake to wake, and reads
them again only when a node has created or destroyed a subscription, timer or service or
changed its ``polled_subscriptions`` (``_Entities``; a node's start-up does so from its
callbacks); it reads ``Context.ok()`` once per wake, and after each callback only a flag the
context's shutdown sets.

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
    shut = _Shutdown()
    context.on_shutdown(shut.set)  # held weakly: gone with ``shut``
    entities = _Entities(nodes, context)
    next_service_check = 0.0
    turn = 0  # the service the next look starts with
    while not stop.is_set() and context.ok():
        if entities.changed():
            entities.rebuild()
        subscriptions, timers, services = entities.subscriptions, entities.timers, entities.services
        now = time.monotonic()
        # an rcl wait set must hold something: with every subscription polled and no timer, the
        # services are waited on at every pass
        with_services = bool(services) and (
            now >= next_service_check or not (subscriptions or timers)
        )
        wait_set = entities.full if with_services else entities.lean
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
        # rcl_wait leaves only the ready entities in the wait set: it is filled again each time
        wait_set.clear_entities()
        add_subscription, add_timer = wait_set.add_subscription, wait_set.add_timer
        try:
            for _, handle, _ in subscriptions:
                add_subscription(handle)
            for _, handle, _ in timers:
                add_timer(handle)
            if with_services:
                for _, service in services:
                    wait_set.add_service(service.handle)
            wait_set.wait(max(0, int(timeout_s * 1e9)))
        except InvalidHandle:
            return
        if shut.done:
            return
        if subscriptions:
            ready = wait_set.get_ready_entities("subscription")
            if ready and _take_ready(entities, ready, shut):
                return
        if timers:
            ready = wait_set.get_ready_entities("timer")
            if ready and _run_ready(entities, ready, shut):
                return
        if due is not None and time.monotonic_ns() >= due:
            deadline.on_due()
            if shut.done:
                return
        if with_services:
            t0 = time.monotonic()
            turn = serve_within(wait_set, services, SERVICE_BUDGET_S, turn)
            now = time.monotonic()
            rest = (now - t0) * (1.0 - SERVICE_SHARE) / SERVICE_SHARE
            next_service_check = now + max(SERVICE_POLL_S, rest)


class _Shutdown:
    """Set by the context's shutdown (``Context.on_shutdown``): the loop reads a boolean after
    each callback instead of ``Context.ok()``, which takes a lock."""

    __slots__ = ("done", "__weakref__")

    def __init__(self) -> None:
        self.done = False

    def set(self) -> None:
        self.done = True


_UNSET = object()  # a node without ``polled_subscriptions``


class _Entities:
    """What ``spin_lean`` waits on: the nodes' subscriptions (less the polled ones) as
    ``(pointer, handle, subscription)``, timers as ``(pointer, handle, timer)``, services as
    ``(node, service)``, and the two wait sets (with and without the services) sized for them.

    Rebuilt when ``changed()``: a node created or destroyed a subscription, a timer or a
    service, or changed its ``polled_subscriptions`` (start-up does all of these, from
    callbacks). The test compares rclpy's own lists of each node, which ``create_*`` and
    ``destroy_*`` change in place, and the polled sets with copies of them: one comparison in C
    of a few identities per wake. An rclpy without those lists makes ``changed()`` always true
    (the entities are read again on each wake, through the public properties)."""

    def __init__(self, nodes: list[Node], context: Any) -> None:
        self.nodes = nodes
        self.context = context
        lists = [getattr(node, name, None) for node in nodes for name in _LISTS]
        self.live = lists if all(type(x) is list for x in lists) else None
        self.seen: list = []
        self.polled_seen: list = []
        self.shape: tuple[int, int, int] | None = None
        self.subscriptions: list = []
        self.timers: list = []
        self.services: list = []
        self.full = self.lean = None
        self.rebuild()

    def changed(self) -> bool:
        """Whether the entities differ from the last ``rebuild``."""
        if self.moved():
            return True
        return [getattr(n, "polled_subscriptions", _UNSET) for n in self.nodes] != self.polled_seen

    def moved(self) -> bool:
        """Whether a subscription, timer or service was created or destroyed since the last
        ``rebuild`` (by a callback of this wake: see ``holds``)."""
        return self.live is None or self.live != self.seen

    def holds(self, entity: Any) -> bool:
        """Whether a node still holds the subscription or timer ``entity`` (not destroyed)."""
        return any(entity is e for node in self.nodes for e in (*node.subscriptions, *node.timers))

    def rebuild(self) -> None:
        nodes = self.nodes
        if self.live is not None:
            self.seen = [list(x) for x in self.live]
        polled = [getattr(n, "polled_subscriptions", _UNSET) for n in nodes]
        self.polled_seen = [p if p is _UNSET else frozenset(p) for p in polled]
        self.subscriptions = [
            (s.handle.pointer, s.handle, s)
            for node, skip in zip(nodes, polled)
            for s in node.subscriptions
            if skip is _UNSET or s not in skip
        ]
        self.timers = [(t.handle.pointer, t.handle, t) for node in nodes for t in node.timers]
        self.services = [(node, service) for node in nodes for service in node.services]
        shape = (len(self.subscriptions), len(self.timers), len(self.services))
        if shape != self.shape:
            self.shape = shape
            handle = self.context.handle
            self.full = _rclpy.WaitSet(shape[0], 0, shape[1], 0, shape[2], 0, handle)
            self.lean = _rclpy.WaitSet(shape[0], 0, shape[1], 0, 0, 0, handle)


_LISTS = ("_subscriptions", "_timers", "_services")  # rclpy.node.Node's own


def _take_ready(entities: _Entities, ready: Any, shut: _Shutdown) -> bool:
    """Drain every ready subscription, in order; True once the context has shut down."""
    for pointer, handle, subscription in entities.subscriptions:
        if pointer in ready:
            if entities.moved() and not entities.holds(subscription):
                continue  # destroyed by a callback of this wake
            msg_type, raw = subscription.msg_type, subscription.raw
            while (taken := handle.take_message(msg_type, raw)) is not None:
                subscription.callback(taken[0])
                if shut.done:
                    return True
    return False


def _run_ready(entities: _Entities, ready: Any, shut: _Shutdown) -> bool:
    """Run every ready timer, in order; True once the context has shut down."""
    for pointer, handle, timer in entities.timers:
        if pointer in ready:
            if entities.moved() and not entities.holds(timer):
                continue  # destroyed by a callback of this wake
            if not handle.is_timer_ready():
                continue
            handle.call_timer()
            timer.callback()
            if shut.done:
                return True
    return False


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
