"""The recorder's bag side, without ROS: what it subscribes to, how, and what it writes.

``delta_bag.recorder_node`` (the ROS adapter) subscribes, waits and takes messages; this module
holds the rest:

- :class:`Slot` and :func:`recorder_slots`: one subscribed topic each, with the QoS it requests
  (rosbag2's adaptation to the publishers' offers, :meth:`Slot.adapt`);
- :func:`qos_from_rclpy`, :func:`type_hash_of`: the graph's publisher information in bag form;
- :func:`clock_ns_from_cdr` and :class:`SimLogTimes`: the simulated log time, read from a
  /clock message's CDR bytes and given to each message by when it was published;
- :func:`bag_custom_data` and :class:`Announcements`: the run record, given or built at close
  from the nodes' announced parameters;
- :class:`RecorderOptions` (its parameters, read) and the lines the recorder prints.

It imports nothing of ours but delta_bag: the graph's names are passed in. docs/recording.md
gives the rules.
"""

from __future__ import annotations

import bisect
import errno
import importlib
import struct
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from delta_bag import msgdefs
from delta_bag.errors import BagError, BagFormatError
from delta_bag.metadata import BagMetadata
from delta_bag.qos import INFINITE_NS, QosProfile, adapt_request_to_offers
from delta_bag.run_record import (
    VERSION_KEY,
    AnnouncedGraph,
    RunRecord,
    announced_parameters,
    record_from_announcements,
)

_TIME_LE = struct.Struct("<iI")
_TIME_BE = struct.Struct(">iI")


def default_output_name(now: datetime | None = None) -> str:
    """rosbag2's default bag name, ``rosbag2_YYYY_MM_DD-HH_MM_SS``."""
    return (now or datetime.now()).strftime("rosbag2_%Y_%m_%d-%H_%M_%S")


def recorded_topics(topics: Iterable[Any]) -> list[str]:
    """The ``topics`` parameter as a list without repeats; refused unless absolute names."""
    names = list(dict.fromkeys(str(t) for t in topics))
    bad = [t for t in names if not t.startswith("/")]
    if bad or not names:
        raise BagError(f"parameter 'topics' must list absolute topic names, got {names!r}")
    return names


@dataclass(frozen=True)
class RecorderOptions:
    """The recorder's parameters (``delta_bag.recorder_node.RECORDER_PARAMETERS``), read."""

    topics: list[str]  # the recorded topics, absolute, without repeats
    output: str  # the bag directory
    queue_depth: int
    discovery_period_s: float
    take_period_s: float  # at most one take of what arrived per this much wall time
    compression: str  # the writer's: "none" or "zstd"
    max_chunk_span_ns: int | None
    run_record: str  # JSON, or empty: built from the announcements
    stay_after_run: bool
    run_end_grace_s: float

    @staticmethod
    def from_parameters(values: Mapping[str, Any], now: datetime | None = None) -> RecorderOptions:
        """The options of the declared parameters' ``values``; refuses bad ``topics``."""
        span_s = float(values["max_chunk_span_s"])
        return RecorderOptions(
            topics=recorded_topics(values["topics"]),
            output=str(values["output"]) or default_output_name(now),
            queue_depth=int(values["queue_depth"]),
            discovery_period_s=float(values["discovery_period_s"]),
            take_period_s=float(values["take_period_s"]),
            compression="zstd" if values["storage_preset_profile"] == "zstd_fast" else "none",
            max_chunk_span_ns=round(span_s * 1e9) if span_s > 0.0 else None,
            run_record=str(values["run_record"]),
            stay_after_run=bool(values["stay_after_run"]),
            run_end_grace_s=float(values["run_end_grace_s"]),
        )


@dataclass
class Slot:
    """One subscribed topic: the QoS its subscription requests and its state in the bag."""

    name: str
    type_name: str | None
    recorded: bool = True  # False: followed only (/clock for sim time, the run's end), not written
    msg_class: Any = None  # the adapter's: the message class
    subscription: Any = None  # the adapter's: the subscription
    reliability: str = "reliable"
    durability: str = "volatile"
    registered: bool = False  # in the bag (or, not recorded, its publishers seen)

    def adapt(self, offers: list[QosProfile], topic_type: str, heard: bool) -> bool:
        """Publishers offering ``offers`` appeared (``topic_type``: the first one's type).
        Takes the type if the slot had none, and rosbag2's request for the offers unless a
        message was already ``heard``; True if the subscription must be made again."""
        wanted = adapt_request_to_offers(offers)
        if self.type_name is None:
            self.type_name = topic_type
        elif heard or wanted == (self.reliability, self.durability):
            return False
        self.reliability, self.durability = wanted
        return True


def recorder_slots(
    recorded: list[str],
    followed: Iterable[str],
    types: Mapping[str, str],
    latched: frozenset[str],
    *,
    clock: str,
    sim_time: bool,
) -> dict[str, Slot]:
    """The slots of a recorder: ``recorded``, then the ``followed`` topics it does not record,
    then the ``clock`` topic under ``sim_time``; ``clock`` is moved first (taken first in every
    wake, for the log times) and best-effort. ``types``: the known topics' types, the clock's
    among them (others come from the graph); ``latched``: the topics whose subscriptions start
    transient local."""

    def slot(name: str, recorded: bool = True) -> Slot:
        durability = "transient_local" if name in latched else "volatile"
        return Slot(name, types.get(name), recorded=recorded, durability=durability)

    slots = {name: slot(name) for name in recorded}
    for name in followed:
        if name not in slots:
            slots[name] = slot(name, recorded=False)
    if sim_time and clock not in slots:
        slots[clock] = Slot(clock, types[clock], recorded=False)
    if clock in slots:
        slots = {clock: slots.pop(clock), **slots}
        if slots[clock].type_name is None:
            slots[clock].type_name = types[clock]
        slots[clock].reliability = "best_effort"
    return slots


def qos_from_rclpy(profile: Any) -> QosProfile:
    """The bag form of an rclpy QoS profile (as the graph reports a publisher's offer): its
    policies' enum names and its durations' ``nanoseconds``."""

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


def type_hash_of(infos: Iterable[Any]) -> str | None:
    """The first well-formed type hash (``RIHS01_`` and 64 hex digits) the graph reports for
    a topic's publishers (``topic_type_hash`` of each), or None."""
    for info in infos:
        text = str(getattr(info, "topic_type_hash", ""))
        if text.startswith("RIHS01_") and len(text) == 7 + 64:
            return text
    return None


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


class SimLogTimes:
    """The log time of a message in a ``use_sim_time`` recording: the simulated time of the
    latest /clock published at or before it (both by their DDS source timestamps, the
    publishers' wall clock), so it does not depend on when the recorder takes either.

    ``keep`` clocks are remembered; a message published before all of them gets the time of the
    last one forgotten (0 before any /clock)."""

    def __init__(self, keep: int = 4096) -> None:
        if keep < 1:
            raise ValueError(f"keep must be >= 1, got {keep}")
        self.keep = keep
        self._published: list[int] = []  # source timestamps [ns], ascending
        self._sim: list[int] = []  # the simulated time each carried [ns]
        self._before_ns = 0  # the simulated time of the last clock forgotten
        self.latest_ns = 0  # the simulated time of the latest /clock published

    def clock(self, published_ns: int, sim_ns: int) -> None:
        """A /clock carrying ``sim_ns``, published at ``published_ns``."""
        i = bisect.bisect_right(self._published, published_ns)
        self._published.insert(i, published_ns)
        self._sim.insert(i, sim_ns)
        if len(self._published) > 2 * self.keep:  # forget in blocks: O(1) per clock on average
            cut = len(self._published) - self.keep
            self._before_ns = self._sim[cut - 1]
            del self._published[:cut], self._sim[:cut]
        self.latest_ns = self._sim[-1]

    def at(self, published_ns: int) -> int:
        """The log time [ns] of a message published at ``published_ns`` (0: unknown, then the
        latest /clock's time)."""
        if published_ns <= 0:
            return self.latest_ns
        i = bisect.bisect_right(self._published, published_ns)
        return self._sim[i - 1] if i else self._before_ns


def bag_custom_data(version: int, run_record: str) -> dict[str, str]:
    """The bag's custom_data at start: the controller interface ``version`` and, if given, the
    ``run_record`` (JSON). Raises ValueError for a malformed record (before the bag exists)."""
    custom_data = {VERSION_KEY: str(version)}
    if run_record:
        try:
            custom_data.update(RunRecord.from_json(run_record).custom_data())
        except BagFormatError as error:
            raise ValueError(f"parameter 'run_record': {error}") from None
    return custom_data


class Announcements:
    """The parameters the nodes announced (decoded rcl_interfaces/ParameterEvent messages),
    the latest per node, and the run record built from them at close.

    Parameters
    ----------
    me
        The recorder's own node name (fully qualified): its announcement alone makes no record.
    graph
        The graph's names the record looks for.
    """

    def __init__(self, me: str, graph: AnnouncedGraph) -> None:
        self.me = me
        self.graph = graph
        self.by_node: dict[str, dict[str, Any]] = {}

    def add(self, message: Any) -> None:
        """One announcement: it replaces the node's earlier one."""
        self.by_node.update(announced_parameters([message]))

    def record(self) -> RunRecord | None:
        """The run record (source ``announced``), or None if no node but the recorder
        announced."""
        if not set(self.by_node) - {self.me}:
            return None
        return record_from_announcements(self.by_node, self.graph)


def record_line(record: RunRecord) -> str:
    """The line the recorder prints when it writes a record built from announcements."""
    return (
        f"[recorder] run record built from the announcements of "
        f"{', '.join(sorted(record.parameters))}: {record.controller_label}, {record.mode}"
    )


def closed_line(output: Any, metadata: BagMetadata) -> str:
    """The line the recorder prints when it closed the bag: what it holds."""
    counts = ", ".join(
        f"{t.topic_metadata.name}: {t.message_count}" for t in metadata.topics_with_message_count
    )
    return f"[recorder] closed bag {output}: {metadata.message_count} messages ({counts})"


def write_failed_line(output: Any, error: OSError, kept: int) -> str:
    """The one line a failed write gets: where, what is kept, how to salvage."""
    what = "disk full" if error.errno == errno.ENOSPC else f"write failed ({error.strerror})"
    return (
        f"[recorder] {what} writing {output}: recording stopped; the bag keeps the {kept} "
        f"message(s) already in its file; salvage it with 'ros2 run delta_bag reindex {output}' "
        f"(or read it with 'analyze --salvage') once there is space"
    )
