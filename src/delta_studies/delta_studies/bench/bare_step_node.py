"""The processes of the bare step and of the plain ping-pong (``delta_studies.bench.bare_step``
starts them; ``python -m delta_studies.bench.bare_step_node ROLE ...`` is one of them).

Roles of the bare step (the graph's step and nothing else):

- ``plant``: builds the plant as the plant node does (``delta_sim.plant_setup.build_plant`` of
  the default parameters), publishes the three-joint sensor_msgs/JointState on /joint_states and
  rosgraph_msgs/Clock on /clock as CDR bytes (``delta_ros.wire``), on the graph's QoS
  (``delta_ros.qos``), takes the three one-joint answers on /jointN/effort_command and spends
  ``Plant.step`` on them. Lockstep: step k+1 goes out once the three answers stamped k are in.
  Realtime: after step 0 (answered by all three, as the graph's clock starts), the plant
  publishes state m at each absolute deadline t0 + m h, integrated at the deadline before, and
  then integrates period m with the newest answer of each joint, as the plant node does; a
  joint whose newest answer is not the one to state m-1 at deadline m is a deadline miss (the
  plant's rule, ``delta_protocol.timing``, judged from m = 2).
- ``controllers``: the three joints' LADRC cores (``delta_ladrc.factory.build_controller``, no
  node class) in one process, as the default graph composes them: three rclpy nodes
  /jointN/controller, each with its own raw /joint_states subscription, each decoding the state,
  updating its core (reference: hold the start pose) and answering with a one-joint JointState
  stamped as the state. A repeated stamp (step 0 re-sent) is answered again, unchanged.
- ``recorder`` (optional): takes every message of the five topics with raw subscriptions, as the
  project's recorder subscribes (keep-last 10000, reliable, /clock too: the recorder asks for
  what the publishers offer), and counts them.
  With ``plant --reader-thread`` the same reader runs as a thread of the plant's process
  instead (no recorder process).

Roles of the ping-pong (plain rclpy, nothing of the project's but the QoS): ``ping`` publishes
the same three-joint JointState bytes (serialized once by rclpy, the stamp patched in) on
/bare/ping, ``pong`` answers each with a one-joint JointState of the same stamp on /bare/pong;
ping k+1 goes out as soon as pong k is in.

Every process: rclpy nodes without parameter services, type-description service or rosout, one
rcl wait set made once and reused (the subscriptions' public handles, every message taken with
``take_message``), ``gc.freeze()`` after start-up, pinned to the CPUs given (``--cpus``) before
rclpy starts, and SCHED_FIFO with locked memory when ``--fifo`` gives a priority
(``delta_ros.realtime.apply_realtime``). No supervision, watchdog, diagnostics, auxiliary
topics or live parameters. A role prints ``bare_started`` when its measured part begins (the
plant: step 0 goes out; the ping: the first measured ping) and ``bare_result JSON`` at its end.
SIGINT or SIGTERM ends a role at its next wake (within 50 ms), with its result.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import signal
import struct
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

RESULT = "bare_result "
"""Prefix of the JSON line each role prints at its end."""
STARTED = "bare_started"
"""The line a role prints when its measured part begins."""
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"
PING_TOPIC = "/bare/ping"
PONG_TOPIC = "/bare/pong"
POLL_NS = 50_000_000
"""Longest wait, so that a stop is noticed [ns]."""
IDLE_S = 3.0
"""A role that has heard from its peers and then hears nothing this long ends [s]."""
CONNECT_S = 30.0
"""How long a role waits for its peers before giving up [s]."""
RESEND_S = 0.5
"""Step 0 (the handshake) is published again after this long without every answer [s]."""
SPIN_MARGIN_NS = 100_000
"""Realtime: stop sleeping this long before a deadline and poll, as the plant does [ns]."""
BLOCK_PERIODS = 100
"""Realtime: misses are also counted per block of this many periods, as the plant's timeline."""
RECORDER_DEPTH = 10000
"""The recorder's subscription depth (its ``queue_depth`` default) [messages]."""


class _Stop:
    """Set by SIGINT or SIGTERM; read by the loop at each wake."""

    def __init__(self) -> None:
        self.set = False
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._on_signal)

    def _on_signal(self, *_: Any) -> None:
        self.set = True


class _WaitLoop:
    """One rcl wait set for ``subscriptions``, made once and reused; ``drain`` takes every
    waiting message of each, in order, and calls its callback with the bytes."""

    def __init__(self, context: Any, subscriptions: Sequence[tuple[Any, Callable]]) -> None:
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

        self.entries = [(s.handle, s.msg_type, callback) for s, callback in subscriptions]
        self.wait_set = _rclpy.WaitSet(len(self.entries), 0, 0, 0, 0, 0, context.handle)

    def wait(self, timeout_ns: int) -> None:
        wait_set = self.wait_set
        wait_set.clear_entities()
        for handle, _type, _callback in self.entries:
            wait_set.add_subscription(handle)
        wait_set.wait(max(0, int(timeout_ns)))

    def drain(self) -> int:
        taken_count = 0
        for handle, msg_type, callback in self.entries:
            while (taken := handle.take_message(msg_type, True)) is not None:
                callback(taken[0])
                taken_count += 1
        return taken_count


def _clock_type() -> type:
    """rosgraph_msgs/msg/Clock's class, imported by its name as the project's tools import a
    topic's type (``delta_ros.graph_cli.message_class``)."""
    from delta_ros.graph_cli import message_class

    return message_class(CLOCK_TYPE)


def _ignore(_message: Any) -> None:  # pragma: no cover - never called: the loop takes them
    pass


def _node(name: str, namespace: str | None = None) -> Any:
    """A node with nothing but what the step needs (no services, no rosout)."""
    from rclpy.node import Node

    from delta_ros.run import node_options

    return Node(name, namespace=namespace, enable_rosout=False, **node_options(services=False))


def _start_rclpy(args: argparse.Namespace) -> None:
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    if args.cpus:
        os.sched_setaffinity(0, {int(c) for c in args.cpus.split(",")})
    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)


def _settle(args: argparse.Namespace) -> str:
    """After start-up: SCHED_FIFO and locked memory if asked (every thread exists now), the
    middleware's event threads under SCHED_BATCH unless ``--no-batch`` (as the graph's, through
    the same function), then the start-up objects frozen out of the collector's reach."""
    from delta_ros.realtime import apply_realtime, batch_middleware

    scheduling = apply_realtime(args.fifo, True) if args.fifo else "normal scheduling"
    if args.batch:
        batch_middleware()
    gc.collect()
    gc.freeze()
    return scheduling


def _wait_until(condition: Callable[[], bool], stop: _Stop, what: str) -> None:
    deadline = time.monotonic() + CONNECT_S
    while not condition():
        if stop.set:
            raise SystemExit(f"bare step: stopped while waiting for {what}")
        if time.monotonic() > deadline:
            raise SystemExit(f"bare step: {what} not there after {CONNECT_S:g} s")
        time.sleep(0.01)


def _finish(publishers: Sequence[Any], result: dict, nodes: Sequence[Any]) -> int:
    """Let every reader acknowledge what was published (a writer gone before its readers
    acknowledged takes the messages with it), print the result, leave."""
    import rclpy
    from rclpy.duration import Duration

    for publisher in publishers:
        publisher.wait_for_all_acked(Duration(seconds=5.0))
    print(RESULT + json.dumps(result), flush=True)
    for node in nodes:
        node.destroy_node()
    rclpy.try_shutdown()
    return 0


def _percentile(values: list[float], q: float) -> float | None:
    if not values:
        return None
    ordered = sorted(values)
    position = q * (len(ordered) - 1)
    low = math.floor(position)
    high = min(low + 1, len(ordered) - 1)
    return ordered[low] + (ordered[high] - ordered[low]) * (position - low)


# --- the plant ---------------------------------------------------------------------------------


class _BarePlant:
    """The plant role's state and its step (module docstring)."""

    def __init__(self, args: argparse.Namespace, stop: _Stop) -> None:
        import numpy as np
        from sensor_msgs.msg import JointState

        from delta_protocol.names import CLOCK_TOPIC, JOINTS, STATE_TOPIC, effort_topic
        from delta_ros.qos import CLOCK_QOS, CONTROL_QOS
        from delta_ros.wire import JointStateWire, encode_clock
        from delta_sim.plant_setup import build_plant

        setup = build_plant({})  # the plant node's defaults
        self.plant = setup.plant
        self.x = setup.x0.copy()
        self.plant.step(0.0, self.x.copy(), np.zeros(3))  # compile (or load) the kernel now
        self.h = self.plant.control_period_s
        self.period_ns = int(round(self.h * 1e9))
        self.limit = self.plant.torque_limit_nm
        self.steps = args.steps
        self.realtime = args.mode == "realtime"
        self.stop = stop
        self.encode_clock = encode_clock
        n = self.n = len(JOINTS)
        self.efforts = [0.0] * n  # the newest answer of each joint (lockstep: of step k)
        self.stamps = [-1] * n  # its stamp [ns]
        self.taken_ns = [0] * n  # when it was taken [ns, monotonic]
        self.applied = [0.0] * n  # the saturated torque of the last period [N m]
        self.pending_ns = 0  # the stamp of the newest published state [ns]
        self.got = 0  # answers to it
        self.answers = self.repeats = self.unexpected = 0
        self.sent_ns = [0] * (self.steps + 1)  # when state k was handed to DDS [ns]
        self.split = {"wait": 0.0, "integrate": 0.0, "publish": 0.0}  # summed [s]
        self.t_published = 0.0  # perf_counter after the last publication [s]

        _start_rclpy(args)
        self.reader = _ReaderThread(args.steps, stop) if args.reader_thread else None
        self.node = node = _node("plant")
        self.pub_state = node.create_publisher(JointState, STATE_TOPIC, CONTROL_QOS)
        self.pub_clock = node.create_publisher(_clock_type(), CLOCK_TOPIC, CLOCK_QOS)
        self.state_wire = JointStateWire(JOINTS)
        self.effort_subscriptions = [
            node.create_subscription(JointState, effort_topic(j), _ignore, CONTROL_QOS, raw=True)
            for j in JOINTS
        ]
        wires = [JointStateWire([j], expect=[(0, 0, 1)]) for j in JOINTS]
        takers = [self._taker(i, wire) for i, wire in enumerate(wires)]
        self.loop = _WaitLoop(node.context, list(zip(self.effort_subscriptions, takers)))
        recorded = args.record or args.reader_thread  # its own process, or a thread here
        readers = n + int(recorded)  # /joint_states: the three controllers, the recorder
        _wait_until(
            lambda: (
                self.pub_state.get_subscription_count() >= readers
                and (not recorded or self.pub_clock.get_subscription_count() >= 1)
                and all(s.get_publisher_count() >= 1 for s in self.effort_subscriptions)
            ),
            stop,
            f"{readers} /joint_states readers and the three answer writers",
        )
        self.scheduling = _settle(args)
        time.sleep(0.3)  # discovery's last matches (the floor probe waits as long)

    def _taker(self, i: int, wire: Any) -> Callable[[bytes], None]:
        """Joint i's answers: lockstep keeps the one to the pending step, realtime the newest."""

        def take(data: bytes) -> None:
            msg = wire.decode(data)
            stamp = msg.stamp_ns
            self.answers += 1
            if stamp > self.stamps[i] and (self.realtime or stamp == self.pending_ns):
                self.stamps[i], self.efforts[i] = stamp, msg.effort[0]
                self.taken_ns[i] = time.monotonic_ns()
                self.got += stamp == self.pending_ns
            elif 0 <= stamp <= self.pending_ns and stamp % self.period_ns == 0:
                self.repeats += 1  # an answer to a published state again (step 0 re-sent)
            else:
                self.unexpected += 1  # an answer to no published state

        return take

    def publish(self, k: int) -> None:
        stamp = k * self.period_ns
        x = self.x
        data = self.state_wire.encode(stamp, x[:3].tolist(), x[3:].tolist(), self.applied)
        self.pending_ns, self.got = stamp, 0
        t0 = time.perf_counter()
        self.pub_clock.publish(self.encode_clock(stamp))  # the step's time first, as the plant
        self.sent_ns[k] = time.monotonic_ns()
        self.pub_state.publish(data)
        self.t_published = time.perf_counter()
        self.split["publish"] += self.t_published - t0

    def integrate(self, k: int) -> None:
        """Period k under the newest answers (held, saturated)."""
        limit, efforts, applied = self.limit, self.efforts, self.applied
        for i in range(self.n):
            u = efforts[i]
            applied[i] = min(max(u, -limit), limit) if math.isfinite(u) else 0.0
        self.x = self.plant.step(k * self.h, self.x, efforts)

    def handshake(self) -> None:
        """Step 0, re-sent until every joint has answered it (not measured)."""
        print(STARTED, flush=True)
        self.publish(0)
        t_first = t_sent = time.monotonic()
        while self.got < self.n:
            self.loop.wait(POLL_NS)
            self.loop.drain()
            now = time.monotonic()
            if self.stop.set or now - t_first > CONNECT_S:
                raise SystemExit(f"bare plant: step 0 answered by {self.got} of {self.n} joints")
            if self.got < self.n and now - t_sent > RESEND_S:
                t_sent = now
                self.publish(0)

    def lockstep(self) -> int:
        """Steps 0..steps-1: once the three answers of step k are in, integrate it and publish
        step k+1; returns the steps integrated."""
        perf = time.perf_counter
        loop, split, n = self.loop, self.split, self.n
        k = 0
        while True:
            if self.got >= n:
                t0 = perf()
                split["wait"] += t0 - self.t_published
                self.integrate(k)
                split["integrate"] += perf() - t0
                k += 1
                if k >= self.steps:
                    return k
                self.publish(k)
                continue
            loop.wait(POLL_NS)
            loop.drain()
            if self.stop.set:
                return k

    def run_realtime(self, result: dict) -> int:
        """Periods 1..steps on absolute deadlines t0 + m h, as the plant runs them: at deadline
        m publish state m, integrated at the deadline before, then judge each joint's newest
        answer (on time: the one to state m-1, taken by then) and integrate period m with it,
        held until deadline m+1; period 0 is integrated at t0 under the handshake's answers.
        Returns the periods judged."""
        loop, n, period_ns, steps = self.loop, self.n, self.period_ns, self.steps
        t0 = time.monotonic_ns()
        self.integrate(0)
        m = 1
        misses = commands = 0
        ages_us: list[float] = []
        late_us: list[float] = []
        blocks = [0] * (steps // BLOCK_PERIODS + 1)  # misses per block of periods
        while m <= steps and not self.stop.set:
            due = t0 + m * period_ns
            now = time.monotonic_ns()
            if now < due:
                loop.wait(max(0, min(POLL_NS, due - SPIN_MARGIN_NS - now)))
                loop.drain()
                continue
            last = min(steps, (now - t0) // period_ns)  # every period due now (late: several)
            for p in range(m, last + 1):
                if p == last and p < steps:
                    self.publish(p)  # the newest state first; those fallen behind on never
                start = t0 + p * period_ns
                if p >= 2:  # periods 0 and 1 apply the handshake's answers (as the plant does)
                    wanted = (p - 1) * period_ns
                    for i in range(n):
                        commands += 1
                        if self.stamps[i] == wanted and self.taken_ns[i] <= start:
                            ages_us.append((start - self.sent_ns[p - 1]) * 1e-3)
                        else:
                            misses += 1
                            blocks[p // BLOCK_PERIODS] += 1
                late_us.append((now - start) * 1e-3)
                if p < steps:
                    self.integrate(p)
            m = last + 1
        result.update(
            periods=len(late_us),
            commands=commands,
            deadline_miss_rate=misses / commands if commands else None,
            command_age_p50_us=_percentile(ages_us, 0.5),
            command_age_p99_us=_percentile(ages_us, 0.99),
            period_late_p50_us=_percentile(late_us, 0.5),
            period_late_p99_us=_percentile(late_us, 0.99),
            block_periods=BLOCK_PERIODS,
            misses_per_block=blocks,
        )
        return m - 1


def _plant(args: argparse.Namespace, stop: _Stop) -> int:
    bare = _BarePlant(args, stop)
    bare.handshake()
    for key in bare.split:
        bare.split[key] = 0.0
    bare.t_published = time.perf_counter()
    result: dict[str, Any] = {"scheduling": bare.scheduling, "period_ns": bare.period_ns}
    cpu0, wall0 = time.process_time(), time.monotonic()
    steps = bare.run_realtime(result) if bare.realtime else bare.lockstep()
    result.update(
        steps=steps,
        wall_s=time.monotonic() - wall0,
        cpu_s=time.process_time() - cpu0,
        split_s=bare.split,
        answers=bare.answers,
        repeats=bare.repeats,
        unexpected=bare.unexpected,
        finite=all(math.isfinite(v) for v in bare.x),
    )
    nodes = [bare.node]
    if bare.reader is not None:
        result["recorder"] = bare.reader.join()
        nodes.append(bare.reader.reader.node)
    return _finish([bare.pub_state, bare.pub_clock], result, nodes)


class _ReaderThread:
    """The recorder-like reader as a thread of the plant's process (``--reader-thread``):
    in-process, its subscriptions take the plant's own topics without a shared-memory
    hand-off, and the answers from the one delivery that also serves the plant."""

    def __init__(self, steps: int, stop: _Stop) -> None:
        self.reader = _Reader()
        self.report: dict[str, Any] = {}
        self.thread = threading.Thread(
            target=lambda: self.report.update(self.reader.run(steps, stop, time.thread_time)),
            name="bare_reader",
            daemon=True,
        )
        self.thread.start()

    def join(self) -> dict[str, Any]:
        """Its report, once it has taken every message (within ``IDLE_S`` and a margin); the
        role fails, as a recorder process would, if it has not ended by then."""
        self.thread.join(IDLE_S + 5.0)
        if self.thread.is_alive() or not self.report:
            raise SystemExit("bare step: the plant's reader thread did not finish")
        return dict(self.report)


# --- the controllers ---------------------------------------------------------------------------


def _controllers(args: argparse.Namespace, stop: _Stop) -> int:
    from sensor_msgs.msg import JointState

    from delta_ladrc.factory import build_controller
    from delta_protocol.names import CONTROLLER_NAME, JOINTS, STATE_TOPIC
    from delta_ros.qos import CONTROL_QOS
    from delta_ros.wire import JointStateWire

    values = json.loads(args.controllers)
    cores = [build_controller(values[j]) for j in JOINTS]
    h = float(values[JOINTS[0]]["control_period_s"])
    period_ns = int(round(h * 1e9))
    last_stamp = (args.steps - 1) * period_ns
    _start_rclpy(args)
    nodes = [_node(CONTROLLER_NAME, namespace=f"/{j}") for j in JOINTS]
    publishers = [
        node.create_publisher(JointState, "effort_command", CONTROL_QOS) for node in nodes
    ]
    _wait_until(  # answers must reach the plant (and the recorder) before the state comes
        lambda: all(p.get_subscription_count() >= 1 + int(args.record) for p in publishers),
        stop,
        "the effort_command readers",
    )
    state_wire = JointStateWire(JOINTS, expect=[(3, 3, 3)])
    effort_wires = [JointStateWire([j]) for j in JOINTS]
    n = len(JOINTS)
    answered = [0] * n
    gaps = [0] * n
    repeats = [0] * n
    last = [-1] * n
    first = [-1] * n
    bytes_out = [b""] * n
    heard = [0.0]

    def on_state(i: int) -> Callable[[bytes], None]:
        core, publisher, wire = cores[i], publishers[i], effort_wires[i]

        def take(data: bytes) -> None:
            stamp = state_wire.decode(data)
            y = stamp.position[i]
            stamp_ns = stamp.stamp_ns
            previous = last[i]
            if stamp_ns <= previous:
                if stamp_ns == previous:
                    publisher.publish(bytes_out[i])  # a re-sent step: the same answer
                    repeats[i] += 1
                return
            if previous < 0:
                core.reset(y)
                first[i] = stamp_ns
                dt = h
            else:
                elapsed = stamp_ns - previous
                dt = h if elapsed == period_ns else elapsed * 1e-9
                gaps[i] += elapsed != period_ns
            u = core.update(y, 0.0, 0.0, 0.0, dt)  # hold the start pose
            bytes_out[i] = wire.encode(stamp_ns, effort=(u,))
            publisher.publish(bytes_out[i])
            last[i] = stamp_ns
            answered[i] += 1

        return take

    subscriptions = [
        node.create_subscription(JointState, STATE_TOPIC, _ignore, CONTROL_QOS, raw=True)
        for node in nodes
    ]
    loop = _WaitLoop(nodes[0].context, [(s, on_state(i)) for i, s in enumerate(subscriptions)])
    scheduling = _settle(args)
    cpu0 = None
    while not stop.set and min(last) < last_stamp:
        loop.wait(POLL_NS)
        if loop.drain():
            heard[0] = time.monotonic()
            if cpu0 is None:
                cpu0 = time.process_time()
        elif heard[0] and time.monotonic() - heard[0] > IDLE_S:
            break  # the plant has gone (a realtime plant may skip the last states)
    result = {
        "scheduling": scheduling,
        "answered": answered,
        "first_stamp_ns": first,
        "last_stamp_ns": last,
        "gaps": gaps,
        "repeats": repeats,
        "cpu_s": time.process_time() - (cpu0 or time.process_time()),
    }
    return _finish(publishers, result, nodes)


# --- the recorder ------------------------------------------------------------------------------


class _Reader:
    """The recorder-like reader (module docstring): a node of its own taking every message of
    the five topics with raw subscriptions and counting them, in the context rclpy was started
    with; ``run`` takes them until every state and answer of ``steps`` steps is in (or ``stop``,
    or ``IDLE_S`` without a message once some came) and returns its report."""

    def __init__(self) -> None:
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState

        from delta_protocol.names import CLOCK_TOPIC, JOINTS, STATE_TOPIC, effort_topic

        self.node = node = _node("recorder")

        reliable = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=RECORDER_DEPTH,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.VOLATILE,
        )
        # /clock reliable as well: the recorder asks for what the publishers offer (as rosbag2)
        topics = [(CLOCK_TOPIC, _clock_type(), reliable)]
        topics += [(STATE_TOPIC, JointState, reliable)]
        topics += [(effort_topic(j), JointState, reliable) for j in JOINTS]
        self.received = {name: 0 for name, _, _ in topics}
        self.size = 0
        self.wanted = [STATE_TOPIC, *(effort_topic(j) for j in JOINTS)]
        self.loop = _WaitLoop(
            node.context,
            [
                (
                    node.create_subscription(cls, name, _ignore, profile, raw=True),
                    self._counter(name),
                )
                for name, cls, profile in topics
            ],
        )

    def _counter(self, name: str) -> Callable[[bytes], None]:
        def take(data: bytes) -> None:
            self.received[name] += 1
            self.size += len(data)

        return take

    def run(self, steps: int, stop: _Stop, cpu: Callable[[], float]) -> dict[str, Any]:
        """Take until done; ``cpu`` is the clock its CPU is measured with (its process's, or
        its thread's when it shares the plant's process)."""
        received, wanted = self.received, self.wanted
        heard = 0.0
        cpu0 = None
        while not stop.set and min(received[t] for t in wanted) < steps:
            self.loop.wait(POLL_NS)
            if self.loop.drain():
                heard = time.monotonic()
                if cpu0 is None:
                    cpu0 = cpu()
            elif heard and time.monotonic() - heard > IDLE_S:
                break
        self.loop.drain()
        return {"received": received, "bytes": self.size, "cpu_s": cpu() - (cpu0 or cpu())}


def _recorder(args: argparse.Namespace, stop: _Stop) -> int:
    _start_rclpy(args)
    reader = _Reader()
    _settle(args)
    if args.batch:  # as the project's recorder: it takes in the gaps
        from delta_ros.realtime import MIDDLEWARE_THREADS, batch_calling_thread, batch_middleware

        batch_middleware(MIDDLEWARE_THREADS)
        batch_calling_thread()
    return _finish([], reader.run(args.steps, stop, time.process_time), [reader.node])


# --- the plain ping-pong -----------------------------------------------------------------------


def _pingpong(args: argparse.Namespace, stop: _Stop) -> int:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from delta_ros.qos import CONTROL_QOS

    ping = args.role == "ping"
    _start_rclpy(args)
    node = _node(f"bare_{args.role}")
    publisher = node.create_publisher(JointState, PING_TOPIC if ping else PONG_TOPIC, CONTROL_QOS)
    values = [0.1, 0.2, 0.3]
    template = (
        JointState(
            name=["joint1", "joint2", "joint3"], position=values, velocity=values, effort=values
        )
        if ping
        else JointState(name=["joint1"], effort=[0.0])
    )
    out = bytearray(serialize_message(template))
    stamp = struct.Struct("<iI")  # header.stamp, right after the 4-byte encapsulation
    total = args.warmup + args.count
    rtt_us: list[float] = []
    state = {"k": 0, "sent": 0, "cpu0": 0.0, "cpu1": 0.0, "done": False}

    def send(k: int) -> None:
        stamp.pack_into(out, 4, *divmod(k, 1_000_000_000))
        if k == args.warmup:
            state["cpu0"] = time.process_time()
            if ping:
                print(STARTED, flush=True)
        state["k"], state["sent"] = k, time.monotonic_ns()
        publisher.publish(bytes(out))

    def on_ping(data: bytes) -> None:  # pong
        sec, nanosec = stamp.unpack_from(data, 4)
        k = sec * 1_000_000_000 + nanosec
        send(k)
        if k == total - 1:
            state["cpu1"], state["done"] = time.process_time(), True

    def on_pong(data: bytes) -> None:  # ping
        now = time.monotonic_ns()
        sec, nanosec = stamp.unpack_from(data, 4)
        k = sec * 1_000_000_000 + nanosec
        if k != state["k"]:
            return
        if k >= args.warmup:
            rtt_us.append((now - state["sent"]) * 1e-3)
        if k == total - 1:
            state["cpu1"], state["done"] = time.process_time(), True
        else:
            send(k + 1)

    other = PONG_TOPIC if ping else PING_TOPIC
    if not ping:  # answer only once the answers reach the ping
        _wait_until(lambda: publisher.get_subscription_count() >= 1, stop, "the ping's reader")
    subscription = node.create_subscription(JointState, other, _ignore, CONTROL_QOS, raw=True)
    loop = _WaitLoop(node.context, [(subscription, on_pong if ping else on_ping)])
    _wait_until(
        lambda: publisher.get_subscription_count() >= 1 and subscription.get_publisher_count() >= 1,
        stop,
        "the other side",
    )
    _settle(args)
    if ping:
        time.sleep(0.3)
        send(0)
    while not state["done"] and not stop.set:
        loop.wait(POLL_NS)
        loop.drain()
    result = {"rtt_us": rtt_us, "cpu_s": state["cpu1"] - state["cpu0"], "count": len(rtt_us)}
    return _finish([publisher], result, [node])


ROLES = {
    "plant": _plant,
    "controllers": _controllers,
    "recorder": _recorder,
    "ping": _pingpong,
    "pong": _pingpong,
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m delta_studies.bench.bare_step_node",
        description="One process of the bare step or of the ping-pong "
        "(delta_studies.bench.bare_step starts them).",
    )
    parser.add_argument("role", choices=sorted(ROLES))
    parser.add_argument("--steps", type=int, default=5000, help="steps (realtime: periods)")
    parser.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    parser.add_argument("--record", action="store_true", help="a recorder takes every message")
    parser.add_argument(
        "--reader-thread",
        action="store_true",
        help="plant: the recorder-like reader as a thread of the plant's process",
    )
    parser.add_argument("--fifo", type=int, default=0, help="SCHED_FIFO priority (0: normal)")
    parser.add_argument(
        "--no-batch",
        dest="batch",
        action="store_false",
        help="leave the middleware's event threads (and the recorder's) under SCHED_OTHER",
    )
    parser.add_argument("--cpus", default="", help="comma-separated CPUs to pin to")
    parser.add_argument("--controllers", default="{}", help="controllers: JSON, joint -> values")
    parser.add_argument("--count", type=int, default=3000, help="ping-pong: measured round trips")
    parser.add_argument("--warmup", type=int, default=200, help="ping-pong: round trips first")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    return ROLES[args.role](args, _Stop())


if __name__ == "__main__":
    sys.exit(main())
