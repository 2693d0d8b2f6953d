"""Reading rosbag2 MCAP bags (ours or a real ``ros2 bag record``'s) into numpy arrays.

A bag is a directory (metadata.yaml + ``NAME_<i>.mcap`` files, read in ``relative_file_paths``
order) or a bare ``.mcap`` file. Messages are CDR; they are decoded from the bag's own
``ros2msg`` schemas by ``mcap_ros2`` (foxglove's mcap-ros2-support, pure Python), so no ROS
installation is needed and any type with a schema decodes.

Files whose writer was killed have no summary and may end in a torn record. :class:`McapScan`
reads such a file record by record and keeps only complete records (a chunk either is whole
and its CRC checks, or is dropped together with everything after it); :mod:`reindex` uses it
to repair a bag, and the readers here fall back to it when a file has no footer.

``read_bag`` returns, per topic, a :class:`TopicData`: ``log_time_ns`` and ``publish_time_ns``
(N,) int64 plus fields by type:

- sensor_msgs/msg/JointState: ``stamp_ns``, ``stamp_s`` (N,), ``name`` (names of the first
  message), ``names`` (per message), ``position``, ``velocity``, ``effort`` (N, k) with
  k = the longest array (shorter rows padded with NaN), ``frame_id``;
- trajectory_msgs/msg/JointTrajectory (first point of each message): ``stamp_ns``,
  ``stamp_s``, ``joint_names``, ``positions``, ``velocities``, ``accelerations``, ``effort``
  (N, k), ``time_from_start_s`` (N,);
- geometry_msgs/msg/PointStamped: ``stamp_ns``, ``stamp_s``, ``point`` (N, 3), ``frame_id``;
- rosgraph_msgs/msg/Clock: ``clock_ns``, ``clock_s`` (N,);
- any other type: ``stamp_ns``/``stamp_s`` when it has a header, and ``messages`` (the decoded
  objects); visualization_msgs/msg/MarkerArray also gets ``marker_count`` (N,).
"""

from __future__ import annotations

import io
import os
import re
import struct
import zlib
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Header, McapRecord, Message, Metadata, Schema
from mcap.stream_reader import MAGIC_SIZE, StreamReader, breakup_chunk

from delta_bag.errors import BagError, BagFormatError
from delta_bag.metadata import (
    METADATA_FILENAME,
    UNSET_START_NS,
    BagMetadata,
    FileInformation,
    TopicInformation,
    TopicMetadata,
    parse_metadata_yaml,
)
from delta_bag.qos import parse_qos_profiles

__all__ = [
    "McapScan",
    "ScannedBag",
    "RawMessage",
    "TopicData",
    "BagContents",
    "scan_bag",
    "open_bag",
    "iter_messages",
    "read_bag",
    "bag_mcap_files",
    "ordered_mcap_files",
]

_MAGIC = bytes([137, 77, 67, 65, 80, 48, 13, 10])
_OPCODE_FOOTER = 0x02
_INDEX = re.compile(r"_(\d+)\.mcap$")


# --------------------------------------------------------------------------------------
# Record-level scan that survives a torn file
# --------------------------------------------------------------------------------------
class McapScan:
    """Read an MCAP file record by record, keeping only complete records.

    Iterate :meth:`records` (chunks are opened into their Schema/Channel/Message records);
    afterwards ``complete`` tells whether the footer and closing magic were reached,
    ``valid_end`` is the byte offset just after the last complete record, ``chunks`` counts
    the complete chunks and ``problem`` says why the scan stopped early (None if it did not).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.complete = False
        self.valid_end = 0
        self.chunks = 0
        self.problem: str | None = None
        self.header: Header | None = None

    def records(self) -> Iterator[McapRecord]:
        """Complete records in file order (chunk contents expanded, CRCs checked)."""
        with open(self.path, "rb") as stream:
            size = os.fstat(stream.fileno()).st_size
            magic = stream.read(MAGIC_SIZE)
            if magic != _MAGIC:
                raise BagFormatError(f"{self.path} is not an MCAP file (bad magic)")
            offset = MAGIC_SIZE
            self.valid_end = offset
            while True:
                prefix = stream.read(9)
                if len(prefix) < 9:
                    self.problem = (
                        f"file ends at byte {offset} without a footer (its writer did not close it)"
                        if not prefix
                        else f"file ends inside a record header at byte {offset}"
                    )
                    return
                opcode, length = struct.unpack("<BQ", prefix)
                if offset + 9 + length > size:
                    self.problem = (
                        f"record (opcode 0x{opcode:02x}) at byte {offset} needs "
                        f"{length} bytes, the file ends {size - offset - 9} bytes on"
                    )
                    return
                body = stream.read(length)
                try:
                    records = self._parse(opcode, prefix + body)
                except (McapError, struct.error, ValueError, zlib.error) as error:
                    self.problem = (
                        f"corrupt record (opcode 0x{opcode:02x}) at byte {offset}: {error}"
                    )
                    return
                offset += 9 + length
                self.valid_end = offset
                yield from records
                if opcode == _OPCODE_FOOTER:
                    self.complete = stream.read(MAGIC_SIZE) == _MAGIC
                    if not self.complete:
                        self.problem = "footer not followed by the closing magic"
                    return

    def _parse(self, opcode: int, raw: bytes) -> list[McapRecord]:
        reader = StreamReader(
            io.BytesIO(raw), skip_magic=True, emit_chunks=True, validate_crcs=True
        )
        record = next(iter(reader.records), None)
        if record is None:
            return []
        if isinstance(record, Header):
            self.header = record
        if isinstance(record, Chunk):
            contents = breakup_chunk(record, validate_crc=True)
            self.chunks += 1
            return list(contents)
        return [record]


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


@dataclass(frozen=True)
class BagContents:
    """What a bag holds: its metadata and, per topic, its schema."""

    path: Path  # the bag directory, or the bare .mcap file
    mcap_files: tuple[Path, ...]
    metadata: BagMetadata  # from metadata.yaml, else rebuilt from the MCAP files
    schemas: Mapping[str, Schema]  # topic -> schema
    complete: bool  # every file has its footer (no truncation)

    @property
    def topics(self) -> list[TopicMetadata]:
        return [t.topic_metadata for t in self.metadata.topics_with_message_count]

    def topic_types(self) -> dict[str, str]:
        return {t.name: t.type for t in self.topics}


def bag_mcap_files(path: str | Path) -> tuple[Path | None, list[Path]]:
    """(bag directory or None, MCAP files in order) of a bag directory or a bare .mcap."""
    path = Path(path)
    if path.is_file():
        return None, [path]
    if not path.is_dir():
        raise BagFormatError(f"no bag at {path}: neither a directory nor a file")
    meta_path = path / METADATA_FILENAME
    if meta_path.is_file():
        metadata = parse_metadata_yaml(meta_path.read_text(encoding="utf-8"))
        if metadata.storage_identifier != "mcap":
            raise BagFormatError(f"{path}: storage '{metadata.storage_identifier}' is not mcap")
        files = [path / Path(p).name for p in metadata.relative_file_paths]
        missing = [str(f) for f in files if not f.is_file()]
        if missing:
            raise BagFormatError(f"{path}: metadata.yaml lists missing file(s) {missing}")
        return path, files
    files = ordered_mcap_files(path)
    if not files:
        raise BagFormatError(f"{path} holds no metadata.yaml and no .mcap file")
    return path, files


def ordered_mcap_files(directory: Path) -> list[Path]:
    """The ``*.mcap`` files of a directory in rosbag2's split order (NAME_0, NAME_1, ...)."""
    return sorted(
        Path(directory).glob("*.mcap"),
        key=lambda p: (int(m.group(1)) if (m := _INDEX.search(p.name)) else -1, p.name),
    )


def _has_footer(path: Path) -> bool:
    with open(path, "rb") as stream:
        size = os.fstat(stream.fileno()).st_size
        if size < 2 * MAGIC_SIZE + 9 + 20:
            return False
        stream.seek(size - MAGIC_SIZE - 9 - 20)
        tail = stream.read()
    return tail[-MAGIC_SIZE:] == _MAGIC and tail[0] == _OPCODE_FOOTER


def _topic_metadata(channel: Channel, schema: Schema | None) -> TopicMetadata:
    qos = channel.metadata.get("offered_qos_profiles", "")
    return TopicMetadata(
        name=channel.topic,
        type=schema.name if schema else "unknown/msg/Unknown",
        serialization_format=channel.message_encoding,
        offered_qos_profiles=tuple(parse_qos_profiles(qos)),
        type_description_hash=channel.metadata.get("topic_type_hash", ""),
    )


def _file_messages(
    path: Path, complete: bool, topics: set[str] | None
) -> Iterator[tuple[Channel, Message]]:
    """(channel, message) of one file: log-time order if indexed, else file order."""
    if complete:
        with open(path, "rb") as stream:
            reader = make_reader(stream)
            summary = reader.get_summary()
            if summary is not None:
                for _schema, channel, message in reader.iter_messages(
                    topics=None if topics is None else sorted(topics), log_time_order=True
                ):
                    yield channel, message
                return
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    buffered: list[tuple[int, int, Channel, Message]] = []
    for record in McapScan(path).records():
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Message):
            channel = channels.get(record.channel_id)
            if channel is None or (topics is not None and channel.topic not in topics):
                continue
            buffered.append((record.log_time, len(buffered), channel, record))
    buffered.sort(key=lambda item: (item[0], item[1]))
    for _t, _i, channel, message in buffered:
        yield channel, message


@dataclass(frozen=True)
class ScannedBag:
    """What a record-level scan of a bag's files found (see :func:`scan_bag`)."""

    metadata: BagMetadata  # rebuilt from the complete records
    schemas: Mapping[str, Schema]  # topic -> schema
    scans: tuple[McapScan, ...]  # one per file, after the scan


def scan_bag(files: Sequence[Path]) -> ScannedBag:
    """Rebuild a bag's metadata from the complete records of its MCAP files.

    Topics come from the Channel records (type from the Schema, QoS and type hash from the
    channel metadata), counts and times from the Message records in complete chunks; a
    ``rosbag2`` metadata record, if any, gives custom_data and ros_distro.
    """
    topics: dict[str, TopicMetadata] = {}
    counts: dict[str, int] = {}
    schemas_by_topic: dict[str, Schema] = {}
    file_infos: list[FileInformation] = []
    scans: list[McapScan] = []
    custom: Mapping[str, str] = {}
    distro = ""
    first_all, last_all, total = UNSET_START_NS, 0, 0
    for path in files:
        scan = McapScan(path)
        scans.append(scan)
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        first, last, n = UNSET_START_NS, 0, 0
        for record in scan.records():
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
                schema = schemas.get(record.schema_id)
                if record.topic not in topics:
                    topics[record.topic] = _topic_metadata(record, schema)
                    counts[record.topic] = 0
                    if schema is not None:
                        schemas_by_topic[record.topic] = schema
            elif isinstance(record, Message):
                channel = channels.get(record.channel_id)
                if channel is None:
                    continue
                counts[channel.topic] += 1
                n += 1
                first = min(first, record.log_time)
                last = max(last, record.log_time)
            elif isinstance(record, Metadata) and record.name == "rosbag2":
                text = record.metadata.get("serialized_metadata", "")
                if text:
                    try:
                        previous = parse_metadata_yaml(text)
                    except BagFormatError:
                        continue
                    custom, distro = previous.custom_data, previous.ros_distro
        file_infos.append(
            FileInformation(
                path=path.name,
                starting_time_ns=first,
                duration_ns=last - first if n else 0,
                message_count=n,
            )
        )
        if n:
            first_all, last_all = min(first_all, first), max(last_all, last)
        total += n
    metadata = BagMetadata(
        starting_time_ns=first_all,
        duration_ns=last_all - first_all if total else 0,
        message_count=total,
        topics_with_message_count=tuple(
            TopicInformation(meta, counts[name]) for name, meta in topics.items()
        ),
        relative_file_paths=tuple(p.name for p in files),
        files=tuple(file_infos),
        custom_data=dict(custom),
        ros_distro=distro or "jazzy",
    )
    return ScannedBag(metadata=metadata, schemas=schemas_by_topic, scans=tuple(scans))


def open_bag(path: str | Path) -> BagContents:
    """Metadata and schemas of a bag (directory or .mcap), without decoding the messages.

    When metadata.yaml is missing (a killed recorder), the metadata is rebuilt from the MCAP
    files' complete records, as ``reindex`` would.
    """
    bag_dir, files = bag_mcap_files(path)
    complete = all(_has_footer(f) for f in files)
    schemas: dict[str, Schema] = {}
    metadata = None
    if bag_dir is not None and (bag_dir / METADATA_FILENAME).is_file():
        metadata = parse_metadata_yaml((bag_dir / METADATA_FILENAME).read_text("utf-8"))
    if metadata is None or not complete:
        scanned = scan_bag(files)
        schemas.update(scanned.schemas)
        if metadata is None:
            metadata = scanned.metadata
    else:
        for f in files:
            with open(f, "rb") as stream:
                summary = make_reader(stream).get_summary()
            if summary is None:
                continue
            for channel in summary.channels.values():
                schema = summary.schemas.get(channel.schema_id)
                if schema is not None:
                    schemas.setdefault(channel.topic, schema)
    return BagContents(
        path=Path(path),
        mcap_files=tuple(files),
        metadata=metadata,
        schemas=schemas,
        complete=complete,
    )


def iter_messages(path: str | Path, topics: Iterable[str] | None = None) -> Iterator[RawMessage]:
    """Raw messages of a bag in log-time order (within each file; files in order)."""
    _bag_dir, files = bag_mcap_files(path)
    wanted = None if topics is None else set(topics)
    for f in files:
        for channel, message in _file_messages(f, _has_footer(f), wanted):
            yield RawMessage(channel.topic, message.data, message.log_time, message.publish_time)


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

    return {
        **_stamps(msgs),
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


def read_bag(path: str | Path, topics: Iterable[str] | None = None) -> dict[str, TopicData]:
    """Decode a bag into per-topic arrays.

    Parameters
    ----------
    path : str or Path
        A bag directory or a bare ``.mcap`` file (a killed recorder's file is read up to its
        last complete chunk).
    topics : iterable of str, optional
        Topics to read (all when None). A topic not in the bag raises KeyError naming it.

    Returns
    -------
    dict of str to TopicData
        By topic name, in the bag's topic order; every topic asked for (or in the bag) is
        present, with N = 0 arrays if it holds no message.
    """
    from mcap_ros2.decoder import DecoderFactory

    contents = open_bag(path)
    types = contents.topic_types()
    wanted = None if topics is None else list(topics)
    if wanted is not None:
        unknown = [t for t in wanted if t not in types]
        if unknown:
            raise KeyError(f"topic(s) {unknown} not in bag {path}; topics: {sorted(types)}")
    selected = list(types) if wanted is None else wanted
    factory = DecoderFactory()
    decoders: dict[str, Callable[[bytes], Any]] = {}
    decoded: dict[str, list[Any]] = {t: [] for t in selected}
    log_times: dict[str, list[int]] = {t: [] for t in selected}
    pub_times: dict[str, list[int]] = {t: [] for t in selected}
    for message in iter_messages(path, selected):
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
