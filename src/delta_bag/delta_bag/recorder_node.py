"""Recorder node: writes the project's topics to a rosbag2 bag (Jazzy layout, storage mcap).

``ros2 run delta_bag record --ros-args -p output:=DIR [-p topics:="['/a', '/b']"]``

Per topic a raw (serialized) subscription whose CDR bytes go straight into the bag
(:class:`delta_bag.BagWriter`). Its QoS is requested as ``ros2 bag record`` requests it
(keep_last ``queue_depth``, reliable, volatile; /clock best-effort; ``LATCHED_TOPICS``
transient local) and adapted to the publishers' offers before the topic's first message. A
topic enters the bag with its first publisher or message, with their offered QoS and the type
hash the graph reports. Log time = receive time on the node's clock (simulated time under
``use_sim_time``), publish time = the DDS source timestamp, as rosbag2 Jazzy stores them.

Status (delta_ros.recording): on /recorder/status (latched), per recorded topic the messages
received, at start and at each topic's first message; the plant holds step 0 until every
recorder on the graph has heard each topic that carries it.

The loop: one rcl wait set over every subscription and the node's services; each wake drains
every subscription until empty, /clock first, then answers the services.

The run record (delta_bag.run_record): a ``run_record`` given as parameter goes into the bag's
custom_data at once. Without one, the recorder keeps the parameters the nodes announce on
/run/parameters (delta_ros.params; followed even when ``topics`` leaves it out) and, when it
closes the bag, writes the record built from them (source ``announced``), provided a node
other than itself announced.

Shutdown: SIGINT or SIGTERM stop the loop after its current wake, and the bag is closed
completely. A SIGKILL leaves it readable up to its last complete chunk (``max_chunk_span_s``
bounds the log time lost; ``ros2 run delta_bag reindex DIR`` repairs it). After the plant's
/plant/run_end (recorded, and followed even when ``topics`` leaves it out) it records until no
other node publishes on the recorded topics, or ``run_end_grace_s`` at most, then closes the
bag and exits 0, unless ``stay_after_run``. docs/recording.md gives the reasons for each rule.
"""

from __future__ import annotations

import contextlib
import errno
import importlib
import struct
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from delta_bag import BagError, BagWriter, QosProfile, msgdefs
from delta_bag.errors import BagFormatError
from delta_bag.qos import INFINITE_NS, adapt_request_to_offers
from delta_bag.run_record import (
    VERSION_KEY,
    AnnouncedGraph,
    RunRecord,
    announced_parameters,
    record_from_announcements,
)
from delta_protocol.names import (
    CLOCK_TOPIC,
    CONTROLLER_INTERFACE_PARAMETER,
    CONTROLLER_INTERFACE_VERSION,
    DISTURBANCE_TOPIC,
    JOINTS,
    PLANT,
    PLATFORM_POSE_TOPIC,
    PLATFORM_REFERENCE_TOPIC,
    RECORDER_STATUS_TOPIC,
    REFERENCE_TOPIC,
    STATE_TOPIC,
    controller_fqn,
    effort_topic,
    eso_topic,
)
from delta_ros.lean_spin import add_services, serve_ready_services
from delta_ros.param_spec import ParamSpec
from delta_ros.params import PARAMETERS_TOPIC, PARAMETERS_TYPE, declare_parameters
from delta_ros.recording import RECORDER_STATUS_QOS, status_message
from delta_ros.run import (
    StopFlag,
    enable_stack_dumps,
    init_ros,
    node_help,
    node_options,
    stop_on_signals,
)
from delta_ros.run_end import (
    RUN_END_TOPIC,
    RUN_END_TYPE,
    STAY_AFTER_RUN,
    RunEnd,
    parse_run_end,
)

PROJECT_TOPICS: dict[str, str] = {
    CLOCK_TOPIC: "rosgraph_msgs/msg/Clock",
    STATE_TOPIC: "sensor_msgs/msg/JointState",
    REFERENCE_TOPIC: "trajectory_msgs/msg/JointTrajectory",
    PLATFORM_REFERENCE_TOPIC: "geometry_msgs/msg/PointStamped",
    **{effort_topic(j): "sensor_msgs/msg/JointState" for j in JOINTS},
    **{eso_topic(j): "sensor_msgs/msg/JointState" for j in JOINTS},
    DISTURBANCE_TOPIC: "sensor_msgs/msg/JointState",
    PLATFORM_POSE_TOPIC: "geometry_msgs/msg/PointStamped",
    "/robot_markers": "visualization_msgs/msg/MarkerArray",
    "/robot_description": "std_msgs/msg/String",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/parameter_events": "rcl_interfaces/msg/ParameterEvent",
    "/parameter_applied": "rcl_interfaces/msg/ParameterEvent",
    RUN_END_TOPIC: RUN_END_TYPE,
    PARAMETERS_TOPIC: PARAMETERS_TYPE,
}
"""Every topic of docs/model.md's topic table and its type (what the recorder records by
default), with the plant's verdict on the commands (/diagnostics) and the parameter changes:
accepted (/parameter_events) and applied, stamped with the step they took effect at
(/parameter_applied, delta_ros.live_params), the plant's end-of-run announcement
(/plant/run_end, delta_ros.run_end) and the nodes' parameters (/run/parameters,
delta_ros.params)."""

LATCHED_TOPICS = frozenset({RUN_END_TOPIC, PARAMETERS_TOPIC, "/robot_description", "/tf_static"})
"""Project topics published with delta_ros.qos.LATCHED_QOS (transient local): their
subscriptions start transient local."""

ANNOUNCED_GRAPH = AnnouncedGraph(
    plant=PLANT,
    controllers={joint: controller_fqn(joint) for joint in JOINTS},
    version_parameter=CONTROLLER_INTERFACE_PARAMETER,
    version=CONTROLLER_INTERFACE_VERSION,
)
"""The graph's names a record built from announcements looks for (delta_protocol.names)."""

CLOCK_TYPE = "rosgraph_msgs/msg/Clock"
WAIT_TIMEOUT_NS = 100_000_000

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
        "after /plant/run_end, record until the others have left, this long at most [s]",
        0.0,
        3600.0,
    ),
)

_TIME_LE = struct.Struct("<iI")
_TIME_BE = struct.Struct(">iI")


def default_output_name(now: datetime | None = None) -> str:
    """rosbag2's default bag name, ``rosbag2_YYYY_MM_DD-HH_MM_SS``."""
    return (now or datetime.now()).strftime("rosbag2_%Y_%m_%d-%H_%M_%S")


def qos_from_rclpy(profile: QoSProfile) -> QosProfile:
    """The bag form of an rclpy QoS profile (as the graph reports a publisher's offer)."""

    def ns(duration: Any) -> int:
        return max(0, min(int(duration.nanoseconds), INFINITE_NS))

    return QosProfile(
        history=profile.history.name.lower(),
        depth=int(profile.depth),
        reliability=profile.reliability.name.lower(),
        durability=profile.durability.name.lower(),
        deadline_ns=ns(profile.deadline),
        lifespan_ns=ns(profile.lifespan),
        liveliness=profile.liveliness.name.lower(),
        liveliness_lease_duration_ns=ns(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def import_message_type(type_name: str) -> type:
    """The Python class of ``pkg/msg/Type``."""
    package, namespace, name = msgdefs.split_type_name(type_name)
    try:
        return getattr(importlib.import_module(f"{package}.{namespace}"), name)
    except (ImportError, AttributeError):
        raise BagError(
            f"message type {type_name} is not installed (no Python module "
            f"{package}.{namespace}.{name})"
        ) from None


def clock_ns_from_cdr(data: bytes) -> int | None:
    """Nanoseconds of a CDR-serialized rosgraph_msgs/Clock (sec, nanosec after the 4-byte
    encapsulation header), or None if the buffer is too short or the time negative."""
    if len(data) < 12:
        return None
    sec, nsec = (_TIME_LE if data[1] & 1 else _TIME_BE).unpack_from(data, 4)
    return sec * 1_000_000_000 + nsec if sec >= 0 else None


@dataclass
class _Slot:
    """One subscribed topic: its subscription and its state in the bag."""

    name: str
    type_name: str | None
    recorded: bool = True  # False: only /clock for sim time, not written
    msg_class: Any = None
    subscription: Any = None
    reliability: str = "reliable"
    durability: str = "volatile"
    registered: bool = False
    received: int = 0


def _project_slot(name: str, recorded: bool = True) -> _Slot:
    """The slot of topic ``name``: the type and durability the project gives it, if any."""
    durability = "transient_local" if name in LATCHED_TOPICS else "volatile"
    return _Slot(name, PROJECT_TOPICS.get(name), recorded=recorded, durability=durability)


class RecorderNode(Node):
    """Raw subscriptions to the recorded topics; :meth:`record` drains them into a BagWriter."""

    def __init__(self) -> None:
        super().__init__("recorder", **node_options())
        values = declare_parameters(self, RECORDER_PARAMETERS)
        topics = list(dict.fromkeys(str(t) for t in values["topics"]))
        bad = [t for t in topics if not t.startswith("/")]
        if bad or not topics:
            raise BagError(f"parameter 'topics' must list absolute topic names, got {topics!r}")
        self.output = values["output"] or default_output_name()
        self.abandoned = False  # a write failed: the file was closed as it was
        self.queue_depth = int(values["queue_depth"])
        self.discovery_period_s = float(values["discovery_period_s"])
        self.use_sim_time = bool(self.get_parameter("use_sim_time").value)
        compression = "zstd" if values["storage_preset_profile"] == "zstd_fast" else "none"
        self.slots: dict[str, _Slot] = {name: _project_slot(name) for name in topics}
        self.stay_after_run = bool(values["stay_after_run"])
        self.run_end_grace_s = float(values["run_end_grace_s"])
        self.run_end: RunEnd | None = None
        self.run_end_wall = 0.0
        if not self.stay_after_run and RUN_END_TOPIC not in self.slots:
            self.slots[RUN_END_TOPIC] = _project_slot(RUN_END_TOPIC, recorded=False)
        self.record_given = bool(values["run_record"])
        self.announced: dict[str, dict[str, Any]] = {}  # node -> its announced parameters
        if not self.record_given and PARAMETERS_TOPIC not in self.slots:
            self.slots[PARAMETERS_TOPIC] = _project_slot(PARAMETERS_TOPIC, recorded=False)
        if self.use_sim_time and CLOCK_TOPIC not in self.slots:
            self.slots[CLOCK_TOPIC] = _Slot(CLOCK_TOPIC, CLOCK_TYPE, recorded=False)
        if CLOCK_TOPIC in self.slots:  # taken first in every cycle (sim-time log times)
            self.slots = {CLOCK_TOPIC: self.slots.pop(CLOCK_TOPIC), **self.slots}
            if self.slots[CLOCK_TOPIC].type_name is None:
                self.slots[CLOCK_TOPIC].type_name = CLOCK_TYPE
            self.slots[CLOCK_TOPIC].reliability = "best_effort"
        span_s = float(values["max_chunk_span_s"])
        custom_data = {VERSION_KEY: str(CONTROLLER_INTERFACE_VERSION)}
        if values["run_record"]:
            try:  # checked before the bag exists: a malformed record refuses the start
                custom_data.update(RunRecord.from_json(values["run_record"]).custom_data())
            except BagFormatError as error:
                raise ValueError(f"parameter 'run_record': {error}") from None
        self.bag = BagWriter(
            self.output,
            compression=compression,
            custom_data=custom_data,
            max_chunk_span_ns=round(span_s * 1e9) if span_s > 0.0 else None,
        )
        self.sim_now_ns = 0
        for slot in self.slots.values():
            if slot.type_name is not None:
                self._subscribe(slot)
        self.pub_status = self.create_publisher(
            DiagnosticStatus, RECORDER_STATUS_TOPIC, RECORDER_STATUS_QOS
        )
        self.heard_all: list | None = None  # the handles once each had a message
        self.publish_status()
        self.get_logger().info(
            f"recording {sum(s.recorded for s in self.slots.values())} topics to {self.output} "
            f"(log time: {'/clock' if self.use_sim_time else 'wall clock'})"
        )

    # -- subscriptions ---------------------------------------------------------------------
    def _subscribe(self, slot: _Slot) -> None:
        assert slot.type_name is not None
        slot.msg_class = import_message_type(slot.type_name)
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=self.queue_depth,
            reliability=ReliabilityPolicy.RELIABLE
            if slot.reliability == "reliable"
            else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL
            if slot.durability == "transient_local"
            else DurabilityPolicy.VOLATILE,
        )
        old = slot.subscription
        # The callback is never called: record() takes the messages itself.
        slot.subscription = self.create_subscription(
            slot.msg_class, slot.name, _never, qos, raw=True
        )
        if old is not None:
            self.destroy_subscription(old)

    def _discover(self) -> None:
        """Register topics whose publishers appeared; adapt QoS before the first message."""
        for slot in self.slots.values():
            if slot.registered:
                continue
            infos = self.get_publishers_info_by_topic(slot.name)
            if not infos:
                continue
            offers = [qos_from_rclpy(i.qos_profile) for i in infos]
            wanted = adapt_request_to_offers(offers)
            if slot.type_name is None:
                slot.type_name = infos[0].topic_type
                slot.reliability, slot.durability = wanted
                self._subscribe(slot)
            elif slot.received == 0 and wanted != (slot.reliability, slot.durability):
                slot.reliability, slot.durability = wanted
                self._subscribe(slot)
            if slot.recorded:
                self._register(slot, infos)
            else:
                slot.registered = True

    def _register(self, slot: _Slot, infos: list | None = None) -> None:
        """Add the topic to the bag with the offers of the publishers now on the graph."""
        if infos is None:
            infos = self.get_publishers_info_by_topic(slot.name)
        assert slot.type_name is not None
        offers = [qos_from_rclpy(i.qos_profile) for i in infos if i.topic_type == slot.type_name]
        type_hash = None
        for info in infos:
            text = str(getattr(info, "topic_type_hash", ""))
            if text.startswith("RIHS01_") and len(text) == 7 + 64:
                type_hash = text
                break
        self.bag.add_topic(slot.name, slot.type_name, offers, type_hash=type_hash)
        slot.registered = True

    def publish_status(self) -> None:
        """What this recorder has received so far, per recorded topic (delta_ros.recording)."""
        received = {s.name: s.received for s in self.slots.values() if s.recorded}
        self.pub_status.publish(
            status_message(self.get_fully_qualified_name(), str(self.output), received)
        )

    # -- the loop --------------------------------------------------------------------------
    def record(self, stop: StopFlag) -> None:
        """Take and write messages until ``stop`` is set (checked after every wake), or the run
        is over (``_run_over``).

        A stop that comes while the plant is still on the graph without having announced the
        end (a terminal's Ctrl-C reaches every process of ``ros2 launch`` at once) records on
        until its announcement, ``run_end_grace_s`` at most, so that the bag says how the run
        ended. After that, what the middleware already holds is taken and written too, so a
        message acknowledged to its publisher before the signal is in the bag.
        """
        handles = self._record_until(stop.is_set)
        if stop.is_set() and self.run_end is None and self._plant_on_graph():
            deadline = time.monotonic() + self.run_end_grace_s
            handles = self._record_until(
                lambda: (
                    self.run_end is not None
                    or time.monotonic() > deadline
                    or not self._plant_on_graph()
                )
            )
        self._drain(handles)

    def _plant_on_graph(self) -> bool:
        """Whether a node besides this one publishes /plant/run_end (the plant lives)."""
        me = (self.get_name(), self.get_namespace())
        return any(
            (info.node_name, info.node_namespace) != me
            for info in self.get_publishers_info_by_topic(RUN_END_TOPIC)
        )

    def _record_until(self, done: Callable[[], bool]) -> list[tuple[_Slot, Any, Any]]:
        """Take and write messages until ``done()`` or the run is over; the handles waited on."""
        context = self.context
        next_discovery = 0.0
        wait_set = None
        handles: list[tuple[_Slot, Any, Any]] = []
        services = list(self.services)
        while not done():
            now = time.monotonic()
            if now >= next_discovery:
                if any(not s.registered for s in self.slots.values()):
                    self._discover()
                next_discovery = now + self.discovery_period_s
                if self.run_end is not None and not self.stay_after_run and self._run_over(now):
                    break
            current = [
                (s, s.subscription.handle, s.msg_class)
                for s in self.slots.values()
                if s.subscription is not None
            ]
            if not current:  # nothing to wait on yet (types from the graph)
                handles = []
                time.sleep(WAIT_TIMEOUT_NS / 1e9)
                continue
            if (
                wait_set is None
                or len(current) != len(handles)
                or any(a[1] is not b[1] for a, b in zip(current, handles))
            ):
                handles = current
                wait_set = _rclpy.WaitSet(len(handles), 0, 0, 0, len(services), 0, context.handle)
            wait_set.clear_entities()
            for _slot, handle, _cls in handles:
                wait_set.add_subscription(handle)
            add_services(wait_set, services)
            wait_set.wait(WAIT_TIMEOUT_NS)
            self._drain(handles)
            serve_ready_services(self, wait_set, services)
        return handles

    def _drain(self, handles: list[tuple[_Slot, Any, Any]]) -> None:
        """Take every message waiting on every subscription (in ``handles`` order) and write it."""
        write = self.bag.write
        wall_ns = time.time_ns
        sim = self.use_sim_time
        silent = (
            [slot for slot, _handle, _cls in handles if slot.recorded and not slot.received]
            if self.heard_all is not handles
            else []
        )
        for slot, handle, msg_class in handles:
            take = handle.take_message
            topic = slot.name
            is_clock = topic == CLOCK_TOPIC
            while True:
                taken = take(msg_class, True)
                if taken is None:
                    break
                data, info = taken
                if is_clock and sim:
                    clock = clock_ns_from_cdr(data)
                    if clock is not None:
                        self.sim_now_ns = clock
                elif topic == RUN_END_TOPIC and self.run_end is None:
                    self._on_run_end(data)
                elif topic == PARAMETERS_TOPIC and not self.record_given:
                    self._on_announcement(data)
                if not slot.recorded:
                    continue
                if not slot.registered:
                    self._register(slot)
                log_ns = self.sim_now_ns if sim else wall_ns()
                publish_ns = info.get("source_timestamp") or log_ns
                write(topic, data, log_ns, publish_ns)
                slot.received += 1
        if any(slot.received for slot in silent):  # a topic's first message: tell the plant
            self.publish_status()
        if not silent:
            self.heard_all = handles  # every topic has had a message: nothing more to tell

    def _on_run_end(self, data: bytes) -> None:
        """The plant announced the end of the run: say so, and start the grace period."""
        try:
            self.run_end = parse_run_end(deserialize_message(data, DiagnosticStatus))
        except Exception as error:  # a malformed announcement is recorded, not followed
            self.get_logger().warning(f"ignored a malformed {RUN_END_TOPIC}: {error}")
            return
        self.run_end_wall = time.monotonic()
        self.get_logger().info(
            f"the run ended: {self.run_end.summary()}; "
            + (
                "recording on (stay_after_run is true)"
                if self.stay_after_run
                else "closing the bag once the other nodes have left"
            )
        )

    def _on_announcement(self, data: bytes) -> None:
        """A node announced its parameters (delta_ros.params): keep its latest announcement."""
        try:
            event_class = self.slots[PARAMETERS_TOPIC].msg_class  # rcl_interfaces' ParameterEvent
            self.announced.update(announced_parameters([deserialize_message(data, event_class)]))
        except Exception as error:  # a malformed announcement is recorded, not followed
            self.get_logger().warning(f"ignored a malformed {PARAMETERS_TOPIC}: {error}")

    def announced_record(self) -> RunRecord | None:
        """The run record built from the announcements heard (source ``announced``), or None:
        a record was given, or no node but this one announced."""
        others = set(self.announced) - {self.get_fully_qualified_name()}
        if self.record_given or not others:
            return None
        return record_from_announcements(self.announced, ANNOUNCED_GRAPH)

    def _run_over(self, now: float) -> bool:
        """After the announcement: True once no other node publishes on a recorded topic, or
        ``run_end_grace_s`` after it."""
        if now - self.run_end_wall >= self.run_end_grace_s:
            return True
        me = (self.get_name(), self.get_namespace())
        for slot in self.slots.values():
            for info in self.get_publishers_info_by_topic(slot.name):
                if (info.node_name, info.node_namespace) != me:
                    return False
        return True

    def write_failed(self, error: OSError) -> None:
        """A write to the bag failed: close its file as it is (no summary: that write would
        fail too) and say so in one line."""
        kept = self.bag.durable_message_count
        self.abandoned = True
        with contextlib.suppress(OSError):
            self.bag.abandon()
        print(_write_failed_line(self.output, error, kept), file=sys.stderr, flush=True)

    def close_bag(self) -> None:
        """Close the bag (complete file and metadata.yaml) and say what it holds."""
        if self.bag.closed or self.abandoned:
            return
        record = self.announced_record()
        if record is not None:
            # known only now, before the final rosbag2 record and metadata.yaml are written
            self.bag.update_custom_data(record.custom_data())
            print(
                f"[recorder] run record built from the announcements of "
                f"{', '.join(sorted(record.parameters))}: {record.controller_label}, "
                f"{record.mode}",
                flush=True,
            )
        metadata = self.bag.close()
        counts = ", ".join(
            f"{t.topic_metadata.name}: {t.message_count}"
            for t in metadata.topics_with_message_count
        )
        print(
            f"[recorder] closed bag {self.output}: {metadata.message_count} messages ({counts})",
            flush=True,
        )


def _write_failed_line(output: Any, error: OSError, kept: int) -> str:
    """The one line a failed write gets: where, what is kept, how to salvage."""
    what = "disk full" if error.errno == errno.ENOSPC else f"write failed ({error.strerror})"
    return (
        f"[recorder] {what} writing {output}: recording stopped; the bag keeps the {kept} "
        f"message(s) already in its file; salvage it with 'ros2 run delta_bag reindex {output}' "
        f"(or read it with 'analyze --salvage') once there is space"
    )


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
            node.record(stop)
        except OSError as error:  # a full disk, most likely: one line, and a bag that salvages
            node.write_failed(error)
            code = 1
        except Exception as error:
            print(f"[recorder] stopped by {error!r}", file=sys.stderr, flush=True)
            code = 1
        finally:
            if node is not None:
                try:
                    node.close_bag()
                finally:
                    node.destroy_node()
            rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    raise SystemExit(main())
