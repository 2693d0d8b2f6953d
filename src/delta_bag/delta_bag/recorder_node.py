"""Recorder node: writes the project's topics to a rosbag2 bag (Jazzy layout, storage mcap).

``ros2 run delta_bag record --ros-args -p output:=DIR [-p topics:="['/a', '/b']"]``

:class:`RecorderNode` is an adapter. It makes one raw subscription per topic (CDR bytes straight
into :class:`delta_bag.BagWriter`), waits on one rcl wait set over them and its services (each
wake drains every subscription, /clock last, then answers the services; the next wait comes
``take_period_s`` later, so one wake takes a period's messages), feeds what it takes
to pure objects and publishes or closes as they decide: ``delta_bag.recorder`` (the slots and
their QoS, the log time, the run record: given, or built at close from the nodes'
announcements), ``delta_protocol.recorders.RecorderStatus`` (the messages received per topic,
on /recorder/status at start and at each topic's first message) and
``delta_protocol.recorders.RecordingEnd`` (after /plant/run_end, record until the other nodes
have left, ``run_end_grace_s`` at most, then close the bag and exit 0).

SIGINT or SIGTERM stop the loop after its current wake and close the bag completely; a SIGKILL
leaves it readable up to its last complete chunk (``ros2 run delta_bag reindex DIR``).
docs/recording.md gives the reasons for each rule.
"""

from __future__ import annotations

import contextlib
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterable
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from delta_bag import BagError, BagWriter
from delta_bag.recorder import (
    Announcements,
    RecorderOptions,
    SimLogTimes,
    Slot,
    bag_custom_data,
    clock_ns_from_cdr,
    closed_line,
    import_message_type,  # delta_bag.replay_node imports it (and CLOCK_TOPIC) from here
    qos_from_rclpy,
    record_line,
    recorder_slots,
    type_hash_of,
    write_failed_line,
)
from delta_bag.ros.wait_set import Handles, SubscriptionWaits
from delta_bag.run_record import AnnouncedGraph
from delta_protocol.names import (
    CLOCK_TOPIC,
    CONTROLLER_INTERFACE_PARAMETER,
    CONTROLLER_INTERFACE_VERSION,
    JOINTS,
    PARAMETERS_TOPIC,
    PLANT,
    RECORDER_STATUS_TOPIC,
    RUN_END_TOPIC,
    STATE_TOPIC,
    controller_fqn,
)
from delta_protocol.recorders import LATCHED_TOPICS, PROJECT_TOPICS, RecorderStatus, RecordingEnd
from delta_ros.lean_spin import serve_ready_services
from delta_ros.param_spec import ParamSpec
from delta_ros.params import declare_parameters
from delta_ros.realtime import MIDDLEWARE_THREADS, REALTIME_PARAMETERS, apply_realtime
from delta_ros.recording import RECORDER_STATUS_QOS, status_message
from delta_ros.run import (
    StopFlag,
    batch_middleware_threads,
    enable_stack_dumps,
    init_ros,
    node_help,
    node_options,
    stop_on_signals,
)
from delta_ros.run_end import STAY_AFTER_RUN, parse_run_end
from delta_ros.teardown import end_nodes

ANNOUNCED_GRAPH = AnnouncedGraph(
    plant=PLANT,
    controllers={joint: controller_fqn(joint) for joint in JOINTS},
    version_parameter=CONTROLLER_INTERFACE_PARAMETER,
    version=CONTROLLER_INTERFACE_VERSION,
)
"""The graph's names a record built from announcements looks for (delta_protocol.names)."""

RECORDER_PARAMETERS = (
    ParamSpec(
        "output",
        "",
        "bag directory to create (must not exist); empty: "
        "rosbag2_YYYY_MM_DD-HH_MM_SS in the working directory",
    ),
    ParamSpec(
        "topics",
        list(PROJECT_TOPICS),
        "topics to record (names after remapping); a name "
        "outside the project's table gets its type from the graph",
    ),
    ParamSpec("queue_depth", 10000, "subscription history depth per topic [messages]", 1, 1000000),
    ParamSpec(
        "storage_preset_profile",
        "none",
        "chunk compression, as ros2 bag record's --storage-preset-profile",
        choices=("none", "zstd_fast"),
    ),
    ParamSpec(
        "max_chunk_span_s",
        0.1,
        "log time at most in one chunk, so a crash loses less than this (0: bytes alone) [s]",
        0.0,
        3600.0,
    ),
    ParamSpec(
        "run_record",
        "",
        "the run record (JSON) for the bag; empty: built from the nodes' announcements",
    ),
    ParamSpec(
        "take_period_s",
        0.002,
        "after a take, wait this long before the next one (0: take each arrival) [s] (wall clock)",
        0.0,
        1.0,
    ),
    ParamSpec(
        "discovery_period_s",
        0.1,
        "period of the graph poll for publishers [s] (wall clock)",
        0.01,
        10.0,
    ),
    STAY_AFTER_RUN,
    ParamSpec(
        "run_end_grace_s",
        2.0,
        "after /plant/run_end, record until the others have left, at most this long after it "
        "and after the newest state [s]",
        0.0,
        3600.0,
    ),
    *REALTIME_PARAMETERS,
)


class RecorderNode(Node):
    """Raw subscriptions to the recorded topics; :meth:`record` drains them into a BagWriter."""

    def __init__(self) -> None:
        super().__init__("recorder", **node_options())
        values = declare_parameters(self, RECORDER_PARAMETERS)
        o = self.options = RecorderOptions.from_parameters(values)
        self.abandoned = False  # a write failed: the file was closed as it was
        self.use_sim_time = sim = bool(self.get_parameter("use_sim_time").value)
        self.end = RecordingEnd(o.run_end_grace_s, o.stay_after_run, time.time_ns())
        me = self.get_fully_qualified_name()
        self.announcements = None if o.run_record else Announcements(me, ANNOUNCED_GRAPH)
        announced = [PARAMETERS_TOPIC] if self.announcements is not None else []
        self.followed = {RUN_END_TOPIC, *announced}  # the topics it reads (_follow)
        unrecorded = ([] if o.stay_after_run else [RUN_END_TOPIC]) + announced  # subscribed to
        self.slots = recorder_slots(
            o.topics, unrecorded, PROJECT_TOPICS, LATCHED_TOPICS, clock=CLOCK_TOPIC, sim_time=sim
        )
        self.status = RecorderStatus(s.name for s in self.slots.values() if s.recorded)
        custom_data = bag_custom_data(CONTROLLER_INTERFACE_VERSION, o.run_record)  # may refuse
        self.bag = BagWriter(
            o.output,
            compression=o.compression,
            custom_data=custom_data,
            max_chunk_span_ns=o.max_chunk_span_ns,
        )
        self.log_times = SimLogTimes()
        for slot in self.slots.values():
            if slot.type_name is not None:
                self._subscribe(slot)
        self.pub_status = self.create_publisher(
            DiagnosticStatus, RECORDER_STATUS_TOPIC, RECORDER_STATUS_QOS
        )
        self._tell()
        # a realtime run's bring-up asks for SCHED_FIFO above the trajectory node's: starved by
        # the run's FIFO threads, the recorder's shared-memory port filled (docs/recording.md)
        scheduling = apply_realtime(values["realtime_priority"], values["lock_memory"])
        self.get_logger().info(
            f"recording {len(self.status.received)} topics to {o.output} "
            f"(log time: {'/clock' if sim else 'wall clock'}); {scheduling}"
        )

    # -- the graph -------------------------------------------------------------------------
    def _subscribe(self, slot: Slot) -> None:
        """(Re)make the slot's subscription, with the QoS it requests."""
        assert slot.type_name is not None
        slot.msg_class = import_message_type(slot.type_name)
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=self.options.queue_depth,
            reliability=ReliabilityPolicy[slot.reliability.upper()],  # reliable, best_effort
            durability=DurabilityPolicy[slot.durability.upper()],  # transient_local, volatile
        )
        old = slot.subscription  # the callback is never called: record() takes the messages
        slot.subscription = self.create_subscription(
            slot.msg_class, slot.name, _never, qos, raw=True
        )
        if old is not None:
            self.destroy_subscription(old)

    def _discover(self) -> None:
        """Register topics whose publishers appeared; adapt QoS before the first message."""
        for slot in self.slots.values():
            infos = [] if slot.registered else self.get_publishers_info_by_topic(slot.name)
            if not infos:
                continue
            offers = [qos_from_rclpy(i.qos_profile) for i in infos]
            if slot.adapt(offers, infos[0].topic_type, self.status.heard(slot.name)):
                self._subscribe(slot)
            if slot.recorded:
                self._register(slot, infos)
            slot.registered = True

    def _register(self, slot: Slot, infos: list | None = None) -> None:
        """Add the topic to the bag with the offers of the publishers now on the graph."""
        infos = self.get_publishers_info_by_topic(slot.name) if infos is None else infos
        assert slot.type_name is not None
        offers = [qos_from_rclpy(i.qos_profile) for i in infos if i.topic_type == slot.type_name]
        self.bag.add_topic(slot.name, slot.type_name, offers, type_hash=type_hash_of(infos))
        slot.registered = True

    def _others_publish(self, topics: Iterable[str]) -> bool:
        """Whether a node besides this one publishes on one of ``topics``."""
        me = (self.get_name(), self.get_namespace())
        return any(
            (info.node_name, info.node_namespace) != me
            for topic in topics
            for info in self.get_publishers_info_by_topic(topic)
        )

    def _plant_on_graph(self) -> bool:
        """Whether a node besides this one publishes /plant/run_end (the plant lives)."""
        return self._others_publish([RUN_END_TOPIC])

    def _tell(self) -> None:
        """Publish the status, if one is due (``RecorderStatus.to_publish``)."""
        if (received := self.status.to_publish()) is not None:
            me = self.get_fully_qualified_name()
            self.pub_status.publish(status_message(me, str(self.options.output), received))

    # -- the loop --------------------------------------------------------------------------
    def record(self, stop: StopFlag) -> None:
        """Take and write messages until ``stop`` is set (checked after every wake) or the run
        is over (``RecordingEnd.over``); after a stop, on until the run's end if
        ``RecordingEnd.waits_after_stop``. Then what the middleware already holds is taken and
        written too: a message acknowledged to its publisher before the signal is in the bag."""
        handles = self._record_until(stop.is_set)
        if stop.is_set() and self.end.waits_after_stop(self._plant_on_graph):
            stopped, over = time.monotonic(), self.end.stop_wait_over
            handles = self._record_until(
                lambda: over(time.monotonic(), stopped, self._plant_on_graph)
            )
        self._drain(handles)

    def _record_until(self, done: Callable[[], bool]) -> Handles:
        """Take and write messages until ``done()`` or the run is over; the handles waited on."""
        next_discovery, next_take, waits = 0.0, 0.0, SubscriptionWaits(self)
        period = self.options.take_period_s
        while not done():
            now = time.monotonic()
            if now >= next_discovery:
                if any(not s.registered for s in self.slots.values()):
                    self._discover()
                next_discovery = now + self.options.discovery_period_s
                if self.end.over(now, lambda: self._others_publish(self.slots)):
                    break
            if now < next_take:  # let a period's messages gather: one wake takes them all
                time.sleep(next_take - now)
            if waits.wait(self.slots.values()):
                next_take = time.monotonic() + period
                self._drain(waits.handles)
                serve_ready_services(self, waits.wait_set, waits.services)
        return waits.handles

    def _drain(self, handles: Handles) -> None:
        """Take every message waiting on every subscription (in ``handles`` order, /clock last,
        so that no message taken was published after a /clock not yet taken) and write them in
        log-time order; then the status, if a topic had its first message."""
        sim, log_times, now_s = self.use_sim_time, self.log_times, time.monotonic()
        taken_all: list[tuple[str, bytes, int, int | None]] = []  # topic, data, published, log
        for slot, handle, msg_class in sorted(handles, key=lambda h: h[0].name == CLOCK_TOPIC):
            take, topic = handle.take_message, slot.name
            is_clock = topic == CLOCK_TOPIC
            follow = not is_clock and topic in self.followed
            state = topic == STATE_TOPIC
            while (taken := take(msg_class, True)) is not None:
                data, info = taken
                published = info.get("source_timestamp") or 0
                sim_ns = clock_ns_from_cdr(data) if is_clock and sim else None
                if sim_ns is not None:
                    log_times.clock(published, sim_ns)
                elif follow:
                    self._follow(topic, data, published)
                elif state:  # the header stamp leads the message as it leads a Clock
                    self.end.state(clock_ns_from_cdr(data), published, now_s)
                if not slot.recorded:
                    continue
                if not slot.registered:
                    self._register(slot)
                # wall clock: the middleware's receive time, however late the take; sim time: a
                # clock's own, another message's (None) once every /clock is in
                log = sim_ns if sim else info.get("received_timestamp") or time.time_ns()
                taken_all.append((topic, data, published, log))
        entries = sorted(  # by log time, a step's /clock first, then as taken
            (
                log_times.at(published) if log is None else log,
                topic != CLOCK_TOPIC,
                seq,
                topic,
                data,
                published,
            )
            for seq, (topic, data, published, log) in enumerate(taken_all)
        )
        for log, _, _, topic, data, published in entries:
            self.bag.write(topic, data, log, published or log)
        for topic, count in Counter(topic for topic, *_ in taken_all).items():
            self.status.count(topic, count)
        self._tell()

    def _follow(self, topic: str, data: bytes, published_ns: int) -> None:
        """A message on /plant/run_end (the first is followed) or /run/parameters (each node's
        latest is kept). A malformed one is recorded, not followed."""
        try:
            if topic == PARAMETERS_TOPIC:
                event_class = self.slots[topic].msg_class  # rcl_interfaces' ParameterEvent
                self.announcements.add(deserialize_message(data, event_class))
            elif not self.end.ended:
                end = parse_run_end(deserialize_message(data, DiagnosticStatus))
                self.get_logger().info(self.end.announced(end, time.monotonic(), published_ns))
        except Exception as error:
            self.get_logger().warning(f"ignored a malformed {topic}: {error}")

    # -- the end ---------------------------------------------------------------------------
    def write_failed(self, error: OSError) -> None:
        """A write to the bag failed: close its file as it is (no summary: that write would
        fail too) and say so in one line."""
        kept, self.abandoned = self.bag.durable_message_count, True
        with contextlib.suppress(OSError):
            self.bag.abandon()
        print(write_failed_line(self.options.output, error, kept), file=sys.stderr, flush=True)

    def close_bag(self) -> None:
        """Close the bag (complete file and metadata.yaml) and say what it holds."""
        if self.bag.closed or self.abandoned:
            return
        record = self.announcements.record() if self.announcements is not None else None
        if record is not None:  # known only now, before the final records are written
            self.bag.update_custom_data(record.custom_data())
            print(record_line(record), flush=True)
        print(closed_line(self.options.output, self.bag.close()), flush=True)


def _never(_message: Any) -> None:  # pragma: no cover - never called, see RecorderNode.record
    raise AssertionError("the recorder takes messages itself")


def main(args: list[str] | None = None) -> int:
    """``ros2 run delta_bag record``: record until SIGINT/SIGTERM or the end of the run
    (/plant/run_end), then close the bag."""
    summary = (
        "Records the graph's topics (or those given) to a rosbag2 MCAP bag until SIGINT or the "
        "end of the run (/plant/run_end)."
    )
    if (help_code := node_help(args, RECORDER_PARAMETERS, summary)) is not None:
        return help_code
    enable_stack_dumps()
    node = None
    code = 0
    with stop_on_signals(restore=False) as stop:
        init_ros(args)
        try:
            try:
                node = RecorderNode()
            except (ValueError, BagError, OSError) as error:
                print(f"[refused] {error}", file=sys.stderr, flush=True)
                return 2
            # every middleware thread and its own under SCHED_BATCH: woken (the receive thread by
            # every sample), they wait for a free CPU instead of preempting the step's threads
            batch_middleware_threads(MIDDLEWARE_THREADS, calling_thread=True)
            node.record(stop)
        except OSError as error:  # a full disk, most likely: one line, and a bag that salvages
            node.write_failed(error)
            code = 1
        except Exception as error:
            print(f"[recorder] stopped by {error!r}", file=sys.stderr, flush=True)
            code = 1
        finally:
            try:
                if node is not None:
                    node.close_bag()
            finally:
                end_nodes([node], code)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
