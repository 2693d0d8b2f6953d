"""Reading rosbag2 MCAP bags (ours or a real ``ros2 bag record``'s) into numpy arrays, with
every byte checked first.

A bag is a directory (metadata.yaml + storage files in ``relative_file_paths`` order) or a bare
storage file: ``.mcap``, or ``.mcap.zstd`` (rosbag2's file compression); see
:mod:`delta_bag.storage` for what is read and what is refused as unsupported. Messages are CDR;
they are decoded from the bag's own ``ros2msg`` schemas by ``mcap_ros2`` (foxglove's
mcap-ros2-support, pure Python), so no ROS installation is needed and any type with a schema
decodes.

Integrity, by default: :func:`open_bag` (which :func:`read_bag` and :func:`iter_messages` use)
scans every record of every file (:mod:`delta_bag.integrity`: chunk CRCs, record lengths, chunk
contents against their message indexes, counts against each file's Statistics) and compares
the messages found with metadata.yaml (per topic, per file, in total). A bag with anything
damaged, cut or missing is refused with :class:`~delta_bag.errors.BagIntegrityError`, whose
one-line message names the chunk (number, byte offset), its log-time range and its message
count, or the counts promised and found. With ``salvage=True`` every intact chunk is read, the
damaged ones are skipped, and ``BagContents.integrity`` says exactly what was skipped (a torn
file of a killed recorder is read up to its last complete chunk this way; ``reindex`` repairs
it for good). Messages are held in memory once read.

``read_bag`` returns, per topic, a :class:`TopicData`: ``log_time_ns`` and ``publish_time_ns``
(N,) int64 plus fields by type:

- sensor_msgs/msg/JointState: ``stamp_ns``, ``stamp_s`` (N,), ``name`` (names of the first
  message), ``names`` (per message), ``position``, ``velocity``, ``effort`` (N, k) with
  k = the longest array (shorter rows padded with NaN), ``frame_id``;
- trajectory_msgs/msg/JointTrajectory: per message (its first point) ``stamp_ns``,
  ``stamp_s``, ``joint_names``, ``positions``, ``velocities``, ``accelerations``, ``effort``
  (N, k), ``time_from_start_s`` (N,); and per point of every message (P points, a window of
  points per message or one): ``point_stamp_ns`` (P,) = header stamp + time_from_start,
  ``point_message`` (P,) the index of its message, ``point_positions``, ``point_velocities``,
  ``point_accelerations`` (P, k);
- geometry_msgs/msg/PointStamped: ``stamp_ns``, ``stamp_s``, ``point`` (N, 3), ``frame_id``;
- rosgraph_msgs/msg/Clock: ``clock_ns``, ``clock_s`` (N,);
- any other type: ``stamp_ns``/``stamp_s`` when it has a header, and ``messages`` (the decoded
  objects); visualization_msgs/msg/MarkerArray also gets ``marker_count`` (N,).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.records import Channel, Schema

from delta_bag.errors import BagError, BagFormatError, BagIntegrityError
from delta_bag.integrity import BagIntegrity, FileScan, assess, scan_file
from delta_bag.metadata import (
    UNSET_START_NS,
    BagMetadata,
    FileInformation,
    TopicInformation,
    TopicMetadata,
    parse_metadata_yaml,
    read_metadata,
)
from delta_bag.qos import parse_qos_profiles
from delta_bag.storage import (
    BagLayout,
    StorageFile,
    load_storage_file,
    ordered_storage_files,
    resolve_bag,
)

__all__ = [
    "RawMessage",
    "TopicData",
    "BagContents",
    "ScannedBag",
    "scan_bag",
    "rebuild_metadata",
    "last_rosbag2_metadata",
    "open_bag",
    "iter_messages",
    "read_bag",
    "bag_mcap_files",
    "ordered_mcap_files",
]


# --------------------------------------------------------------------------------------
# Bag level
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RawMessage:
    """One message as stored: topic, CDR bytes, log and publish time [ns]."""

    topic: str
    data: bytes
    log_time_ns: int
    publish_time_ns: int


_Stored = tuple[int, int, str, memoryview]  # log time, publish time, topic, CDR bytes


@dataclass(frozen=True)
class BagContents:
    """What a bag holds: its metadata, per topic its schema, and its verified messages."""

    path: Path  # the bag directory, or the bare storage file
    mcap_files: tuple[Path, ...]
    metadata: BagMetadata  # from metadata.yaml, else rebuilt from the storage files
    schemas: Mapping[str, Schema]  # topic -> schema
    complete: bool  # every file has its footer (no truncation)
    integrity: BagIntegrity | None = None  # what the scan found (ok: nothing wrong)
    stored: tuple[tuple[_Stored, ...], ...] = field(default=(), repr=False, compare=False)

    @property
    def topics(self) -> list[TopicMetadata]:
        return [t.topic_metadata for t in self.metadata.topics_with_message_count]

    def topic_types(self) -> dict[str, str]:
        return {t.name: t.type for t in self.topics}

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[RawMessage]:
        """The readable messages in log-time order within each file (files in order)."""
        wanted = None if topics is None else set(topics)
        for file_messages in self.stored:
            for log_ns, publish_ns, topic, data in file_messages:
                if wanted is None or topic in wanted:
                    yield RawMessage(topic, bytes(data), log_ns, publish_ns)


def ordered_mcap_files(directory: Path) -> list[Path]:
    """The storage files (``*.mcap``, ``*.mcap.zstd``) of a directory in rosbag2's split order
    (NAME_0, NAME_1, ...)."""
    return ordered_storage_files(directory)


def bag_mcap_files(path: str | Path) -> tuple[Path | None, list[Path]]:
    """(bag directory or None, storage files in order) of a bag directory or a bare file."""
    layout = resolve_bag(path)
    return layout.bag_dir, [f.path for f in layout.files]


def _topic_metadata(channel: Channel, schema: Schema | None) -> TopicMetadata:
    qos = channel.metadata.get("offered_qos_profiles", "")
    return TopicMetadata(
        name=channel.topic,
        type=schema.name if schema else "unknown/msg/Unknown",
        serialization_format=channel.message_encoding,
        offered_qos_profiles=tuple(parse_qos_profiles(qos)),
        type_description_hash=channel.metadata.get("topic_type_hash", ""),
    )


@dataclass(frozen=True)
class ScannedBag:
    """Every storage file of a bag, scanned (see :func:`scan_bag`)."""

    path: Path
    bag_dir: Path | None
    metadata_yaml: BagMetadata | None  # the bag's metadata.yaml, if it has one
    files: tuple[Path, ...]
    compressions: tuple[str, ...]  # file compression per file ("" or "zstd")
    scans: tuple[FileScan, ...]
    integrity: BagIntegrity


def scan_bag(path: str | Path, files: Sequence[Path] | None = None) -> ScannedBag:
    """Scan every storage file of the bag at ``path`` (or the given ``files`` of a directory,
    ignoring its metadata.yaml's file list, as reindex does) and assess its integrity."""
    path = Path(path)
    if files is None:
        layout = resolve_bag(path)
    else:  # the files given; metadata.yaml, if readable, only for the comparison
        storage = tuple(
            StorageFile(Path(f), "zstd" if Path(f).name.endswith(".zstd") else "") for f in files
        )
        try:
            metadata = read_metadata(path)
        except BagFormatError:
            metadata = None
        layout = BagLayout(path, path, metadata, storage)
    storage = layout.files
    scans = []
    problems = []
    for item in storage:
        data, problem = load_storage_file(item)
        scan = scan_file(data, item.name)
        if problem is not None:
            problems.append(problem)
            scan.cut_stream = problem
        scans.append(scan)
    compressions = tuple(
        f.compression or ("zstd" if f.name.endswith(".zstd") else "") for f in storage
    )
    integrity = assess(str(path), layout.metadata, scans, compressions, problems)
    return ScannedBag(
        path=path,
        bag_dir=layout.bag_dir,
        metadata_yaml=layout.metadata,
        files=tuple(f.path for f in storage),
        compressions=compressions,
        scans=tuple(scans),
        integrity=integrity,
    )


def last_rosbag2_metadata(scans: Sequence[FileScan]) -> BagMetadata | None:
    """The metadata of the last readable ``rosbag2`` record of the files (None: none)."""
    for scan in reversed(scans):
        for text in reversed(scan.rosbag2_records):
            if not text:
                continue
            try:
                return parse_metadata_yaml(text)
            except BagFormatError:
                continue
    return None


def rebuild_metadata(
    scans: Sequence[FileScan],
    compressions: Sequence[str] = (),
    with_unreadable: Sequence[bool] | None = None,
) -> BagMetadata:
    """metadata.yaml (version 9) as the storage files tell it, as ``ros2 bag reindex`` does.

    Topics from the Channel records (type from the Schema, QoS and type hash from the channel
    metadata) in channel-id order (registration order), counts and times from the readable
    messages and, for the files flagged in ``with_unreadable``, also from the messages the
    skipped chunks' indexes count (what a complete file's summary records); custom_data and
    ros_distro from the last ``rosbag2`` record.
    """
    flags = list(with_unreadable) if with_unreadable is not None else [False] * len(scans)
    topics: dict[str, TopicMetadata] = {}
    counts: Counter[str] = Counter()
    file_infos = []
    first_all, last_all, total = UNSET_START_NS, 0, 0
    for i, scan in enumerate(scans):
        for channel_id in sorted(scan.channels):
            channel = scan.channels[channel_id]
            if channel.topic not in topics:
                topics[channel.topic] = _topic_metadata(
                    channel, scan.schemas.get(channel.schema_id)
                )
        per_topic = scan.found_per_topic()
        times = [m[0] for m in scan.messages]
        if flags[i]:
            for region in scan.lost:
                per_topic.update({t: n for t, n in region.per_topic.items() if t in topics})
                if region.messages and not region.bounded and region.start_ns is not None:
                    times += [region.start_ns, region.end_ns]
        counts.update(per_topic)
        n = sum(per_topic.values())
        first = min(times, default=UNSET_START_NS)
        last = max(times, default=0)
        name = scan.name.removesuffix(".zstd")
        file_infos.append(
            FileInformation(
                path=name,
                starting_time_ns=first if n else UNSET_START_NS,
                duration_ns=last - first if n else 0,
                message_count=n,
            )
        )
        if n:
            first_all, last_all = min(first_all, first), max(last_all, last)
        total += n
    previous = last_rosbag2_metadata(scans)
    compressed = any(compressions)
    return BagMetadata(
        starting_time_ns=first_all,
        duration_ns=last_all - first_all if total else 0,
        message_count=total,
        topics_with_message_count=tuple(
            TopicInformation(meta, counts[name]) for name, meta in topics.items()
        ),
        relative_file_paths=tuple(s.name for s in scans),
        files=tuple(file_infos),
        compression_format="zstd" if compressed else "",
        compression_mode="FILE" if compressed else "",
        custom_data=dict(previous.custom_data) if previous is not None else {},
        ros_distro=(previous.ros_distro if previous is not None else "") or "jazzy",
    )


def open_bag(path: str | Path, *, salvage: bool = False) -> BagContents:
    """Metadata, schemas and verified messages of a bag (directory or storage file).

    Parameters
    ----------
    path : str or Path
        A bag directory, a bare ``.mcap`` or ``.mcap.zstd`` file.
    salvage : bool
        Read every intact chunk of a damaged or short bag instead of refusing it; what was
        skipped is in ``integrity`` (see :class:`delta_bag.integrity.BagIntegrity`).

    Raises
    ------
    BagIntegrityError
        The bag is damaged, cut or short of what metadata.yaml promises (not with salvage).
    BagUnsupportedError
        It is stored in a form this reader does not read.
    BagFormatError
        It is not a bag at all.

    When metadata.yaml is missing (a killed recorder), the metadata is rebuilt from the
    storage files' readable records, as ``reindex`` would.
    """
    scanned = scan_bag(path)
    integrity = scanned.integrity
    if not integrity.ok and not salvage:
        hint = "--salvage (salvage=True) reads every intact chunk"
        if any(scan.torn for scan in scanned.scans):
            hint += f"; 'ros2 run delta_bag reindex {path}' repairs a killed recorder's bag"
        raise BagIntegrityError(f"{integrity.summary()}; {hint}", integrity)
    metadata = scanned.metadata_yaml or rebuild_metadata(scanned.scans, scanned.compressions)
    schemas: dict[str, Schema] = {}
    stored = []
    for scan in scanned.scans:
        for channel_id in sorted(scan.channels):
            channel = scan.channels[channel_id]
            schema = scan.schemas.get(channel.schema_id)
            if schema is not None:
                schemas.setdefault(channel.topic, schema)
        messages = sorted(scan.messages, key=lambda m: m[0])  # stable: file order on ties
        stored.append(
            tuple((log, pub, scan.topic_of(channel), data) for log, pub, channel, data in messages)
        )
    return BagContents(
        path=Path(path),
        mcap_files=scanned.files,
        metadata=metadata,
        schemas=schemas,
        complete=all(scan.footer_ok for scan in scanned.scans),
        integrity=integrity,
        stored=tuple(stored),
    )


def _contents(bag: str | Path | BagContents, salvage: bool) -> BagContents:
    return bag if isinstance(bag, BagContents) else open_bag(bag, salvage=salvage)


def iter_messages(
    path: str | Path | BagContents,
    topics: Iterable[str] | None = None,
    *,
    salvage: bool = False,
) -> Iterator[RawMessage]:
    """Raw messages of a bag in log-time order (within each file; files in order), after the
    integrity check of :func:`open_bag` (``path`` may be its result)."""
    yield from _contents(path, salvage).messages(topics)


# --------------------------------------------------------------------------------------
# Decoding into arrays
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TopicData:
    """The messages of one topic as arrays (see the module docstring for the fields)."""

    name: str
    type: str
    log_time_ns: np.ndarray  # (N,) int64, receive time
    publish_time_ns: np.ndarray  # (N,) int64
    fields: Mapping[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.log_time_ns.shape[0])

    def __getitem__(self, key: str) -> Any:
        if key == "log_time_ns":
            return self.log_time_ns
        if key == "publish_time_ns":
            return self.publish_time_ns
        try:
            return self.fields[key]
        except KeyError:
            raise KeyError(
                f"{self.name} ({self.type}) has no field {key!r}; fields: {sorted(self.keys())}"
            ) from None

    def __contains__(self, key: object) -> bool:
        return key in ("log_time_ns", "publish_time_ns") or key in self.fields

    def keys(self) -> list[str]:
        return ["log_time_ns", "publish_time_ns", *self.fields]


def _rows(rows: Sequence[Sequence[float]]) -> np.ndarray:
    """(N, k) float64 of ragged rows, k = longest row, missing entries NaN."""
    width = max((len(r) for r in rows), default=0)
    out = np.full((len(rows), width), np.nan)
    for i, row in enumerate(rows):
        if len(row):
            out[i, : len(row)] = row
    return out


def _stamps(msgs: Sequence[Any], attr: str = "header") -> dict[str, np.ndarray]:
    stamps = [getattr(m, attr).stamp if attr == "header" else getattr(m, attr) for m in msgs]
    ns = np.array([s.sec * 1_000_000_000 + s.nanosec for s in stamps], dtype=np.int64)
    return {"stamp_ns": ns, "stamp_s": ns / 1e9}


def _joint_state(msgs: Sequence[Any]) -> dict[str, Any]:
    names = [list(m.name) for m in msgs]
    return {
        **_stamps(msgs),
        "frame_id": msgs[0].header.frame_id if msgs else "",
        "name": names[0] if names else [],
        "names": names,
        "position": _rows([m.position for m in msgs]),
        "velocity": _rows([m.velocity for m in msgs]),
        "effort": _rows([m.effort for m in msgs]),
    }


def _joint_trajectory(msgs: Sequence[Any]) -> dict[str, Any]:
    first = [m.points[0] if len(m.points) else None for m in msgs]

    def column(name: str) -> np.ndarray:
        return _rows([getattr(p, name) if p is not None else [] for p in first])

    stamps = _stamps(msgs)
    every = [(i, p) for i, m in enumerate(msgs) for p in m.points]
    point_ns = np.array(
        [
            stamps["stamp_ns"][i]
            + p.time_from_start.sec * 1_000_000_000
            + p.time_from_start.nanosec
            for i, p in every
        ],
        dtype=np.int64,
    )
    return {
        **stamps,
        "point_stamp_ns": point_ns,
        "point_message": np.array([i for i, _ in every], dtype=np.int64),
        "point_positions": _rows([p.positions for _, p in every]),
        "point_velocities": _rows([p.velocities for _, p in every]),
        "point_accelerations": _rows([p.accelerations for _, p in every]),
        "joint_names": list(msgs[0].joint_names) if msgs else [],
        "positions": column("positions"),
        "velocities": column("velocities"),
        "accelerations": column("accelerations"),
        "effort": column("effort"),
        "time_from_start_s": np.array(
            [
                p.time_from_start.sec + p.time_from_start.nanosec * 1e-9
                if p is not None
                else np.nan
                for p in first
            ],
            dtype=float,
        ),
    }


def _point_stamped(msgs: Sequence[Any]) -> dict[str, Any]:
    point = np.array([[m.point.x, m.point.y, m.point.z] for m in msgs], dtype=float)
    return {
        **_stamps(msgs),
        "point": point.reshape(len(msgs), 3),
        "frame_id": msgs[0].header.frame_id if msgs else "",
    }


def _clock(msgs: Sequence[Any]) -> dict[str, Any]:
    ns = np.array([m.clock.sec * 1_000_000_000 + m.clock.nanosec for m in msgs], dtype=np.int64)
    return {"clock_ns": ns, "clock_s": ns / 1e9}


def _marker_array(msgs: Sequence[Any]) -> dict[str, Any]:
    return {
        "marker_count": np.array([len(m.markers) for m in msgs], dtype=np.int64),
        "messages": list(msgs),
    }


def _generic(msgs: Sequence[Any]) -> dict[str, Any]:
    out: dict[str, Any] = {"messages": list(msgs)}
    if msgs and hasattr(msgs[0], "header") and hasattr(msgs[0].header, "stamp"):
        out.update(_stamps(msgs))
    return out


EXTRACTORS: dict[str, Callable[[Sequence[Any]], dict[str, Any]]] = {
    "sensor_msgs/msg/JointState": _joint_state,
    "trajectory_msgs/msg/JointTrajectory": _joint_trajectory,
    "geometry_msgs/msg/PointStamped": _point_stamped,
    "rosgraph_msgs/msg/Clock": _clock,
    "visualization_msgs/msg/MarkerArray": _marker_array,
}


def read_bag(
    path: str | Path | BagContents,
    topics: Iterable[str] | None = None,
    *,
    salvage: bool = False,
) -> dict[str, TopicData]:
    """Decode a bag into per-topic arrays, after the integrity check of :func:`open_bag`.

    Parameters
    ----------
    path : str, Path or BagContents
        A bag directory, a bare ``.mcap``/``.mcap.zstd`` file, or what :func:`open_bag`
        returned for one.
    topics : iterable of str, optional
        Topics to read (all when None). A topic not in the bag raises KeyError naming it.
    salvage : bool
        Read a damaged or short bag's intact chunks instead of refusing it
        (:class:`~delta_bag.errors.BagIntegrityError`); a killed recorder's file is then read
        up to its last complete chunk.

    Returns
    -------
    dict of str to TopicData
        By topic name, in the bag's topic order; every topic asked for (or in the bag) is
        present, with N = 0 arrays if it holds no message.
    """
    from mcap_ros2.decoder import DecoderFactory

    contents = _contents(path, salvage)
    types = contents.topic_types()
    wanted = None if topics is None else list(topics)
    if wanted is not None:
        unknown = [t for t in wanted if t not in types]
        if unknown:
            raise KeyError(
                f"topic(s) {unknown} not in bag {contents.path}; topics: {sorted(types)}"
            )
    selected = list(types) if wanted is None else wanted
    factory = DecoderFactory()
    decoders: dict[str, Callable[[bytes], Any]] = {}
    decoded: dict[str, list[Any]] = {t: [] for t in selected}
    log_times: dict[str, list[int]] = {t: [] for t in selected}
    pub_times: dict[str, list[int]] = {t: [] for t in selected}
    for message in contents.messages(selected):
        decoder = decoders.get(message.topic)
        if decoder is None:
            schema = contents.schemas.get(message.topic)
            decoder = factory.decoder_for("cdr", schema) if schema is not None else None
            if decoder is None:
                raise BagError(f"cannot decode {message.topic}: no ros2msg schema in the bag")
            decoders[message.topic] = decoder
        decoded[message.topic].append(decoder(message.data))
        log_times[message.topic].append(message.log_time_ns)
        pub_times[message.topic].append(message.publish_time_ns)
    result: dict[str, TopicData] = {}
    for topic in selected:
        msgs = decoded[topic]
        extractor = EXTRACTORS.get(types[topic], _generic)
        result[topic] = TopicData(
            name=topic,
            type=types[topic],
            log_time_ns=np.array(log_times[topic], dtype=np.int64),
            publish_time_ns=np.array(pub_times[topic], dtype=np.int64),
            fields=extractor(msgs),
        )
    return result
