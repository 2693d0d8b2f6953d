"""Writing rosbag2 bags (ROS 2 Jazzy, storage ``mcap``) without rosbag2.

What ``ros2 bag record -s mcap`` writes, and so what :class:`BagWriter` writes:

- a new directory ``DIR/`` (an existing one is refused: a bag is never overwritten) holding
  ``DIR/<basename(DIR)>_0.mcap`` and, once the bag is closed, ``DIR/metadata.yaml``
  (version 9, see :mod:`delta_bag.metadata`);
- the MCAP file: header profile ``ros2``; one Schema per message type (name ``pkg/msg/Type``,
  encoding ``ros2msg``, data = the full definition with dependencies, see
  :mod:`delta_bag.msgdefs`); one Channel per topic (message encoding ``cdr``, metadata
  ``offered_qos_profiles`` = the YAML dump of the publishers' QoS and ``topic_type_hash``);
  Message records with log time (receive time) and publish time, grouped in chunks of
  768 KiB (the mcap C++ library's default chunk size, which rosbag2 keeps), uncompressed by
  default (rosbag2's default; ``compression="zstd"`` is its ``zstd_fast`` preset);
- a Metadata record named ``rosbag2`` with ``serialized_metadata`` (the metadata map without its
  top key) right after opening and again just before closing, as rosbag2's SequentialWriter
  does; then the summary: repeated schemas and channels, Statistics, chunk and metadata
  indexes, summary offsets, footer.

Crash safety: the file is written with unbuffered OS writes, and the writer only writes at
chunk boundaries, so everything up to the last complete chunk is in the file (the kernel's page
cache survives a SIGKILL of the process); what a crash loses is the chunk in progress. A chunk
is closed when it reaches ``chunk_size`` bytes, and, with ``max_chunk_span_ns`` = S, before a
message whose log time is S or more after the last log time already in the file (after the
chunk's first message, for the first chunk): the messages at risk then always lie within less
than S of log time (simulated time in a sim-time recording). ``ros2 run delta_bag reindex DIR``
rebuilds such a bag (:mod:`delta_bag.reindex`).

Differences from rosbag2 that readers do not see: chunk CRCs and the data section's CRC are
computed (rosbag2 turns both off), and the header's library string names this writer.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from types import TracebackType
from typing import Any

from mcap.writer import CompressionType, Writer

from delta_bag import msgdefs
from delta_bag.errors import BagError, BagExistsError, DefinitionNotFoundError
from delta_bag.metadata import (
    UNSET_START_NS,
    BagMetadata,
    FileInformation,
    TopicInformation,
    TopicMetadata,
    dump_serialized_metadata,
    write_metadata,
)
from delta_bag.qos import QosProfile, dump_qos_profiles

__all__ = ["DEFAULT_CHUNK_SIZE", "PROFILE", "LIBRARY", "COMPRESSIONS", "BagWriter"]

DEFAULT_CHUNK_SIZE = 768 * 1024
"""Chunk size [bytes]: mcap C++ ``DefaultChunkSize``, which rosbag2's MCAP plugin keeps."""
PROFILE = "ros2"
COMPRESSIONS = ("none", "zstd")
try:
    _MCAP_VERSION = version("mcap")
except PackageNotFoundError:  # pragma: no cover - mcap is a hard dependency
    _MCAP_VERSION = "unknown"
LIBRARY = f"delta_bag 0.1 (mcap-python {_MCAP_VERSION}; rosbag2_storage_mcap layout)"
"""Header library string (rosbag2 writes the mcap C++ default, ``libmcap <version>``)."""


class _FileSink:
    """A write-only file that hands every write straight to the OS (no user-space buffer)."""

    def __init__(self, path: Path) -> None:
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._position = 0
        self.write_calls = 0

    def write(self, data: bytes) -> int:
        if not data:
            return 0
        view = memoryview(data)
        while view:
            written = os.write(self._fd, view)
            view = view[written:]
        self._position += len(data)
        self.write_calls += 1
        return len(data)

    def tell(self) -> int:
        return self._position

    def flush(self) -> None:
        pass

    def close(self, sync: bool = True) -> None:
        if self._fd < 0:
            return
        try:
            if sync:
                os.fsync(self._fd)
        finally:
            os.close(self._fd)
            self._fd = -1


@dataclass
class _Topic:
    channel_id: int
    metadata: TopicMetadata
    message_count: int = 0


def _ros_distro() -> str:
    return os.environ.get("ROS_DISTRO") or "jazzy"


class McapBagFile:
    """One rosbag2 MCAP storage file and the bookkeeping of its metadata (no directory logic)."""

    def __init__(
        self,
        path: Path,
        *,
        compression: str = "none",
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        custom_data: Mapping[str, str] | None = None,
        ros_distro: str | None = None,
        initial_record: bool = True,
        file_name: str | None = None,
        max_chunk_span_ns: int | None = None,
    ) -> None:
        if max_chunk_span_ns is not None and (
            isinstance(max_chunk_span_ns, bool)
            or not isinstance(max_chunk_span_ns, int)
            or max_chunk_span_ns <= 0
        ):
            raise BagError(
                f"max_chunk_span_ns must be a positive integer [ns] or None, got "
                f"{max_chunk_span_ns!r}"
            )
        if compression not in COMPRESSIONS:
            raise BagError(f"compression must be one of {list(COMPRESSIONS)}, got {compression!r}")
        if (
            isinstance(chunk_size, bool)
            or not isinstance(chunk_size, int)
            or not 1024 <= chunk_size <= 2**31
        ):
            raise BagError(
                f"chunk_size must be an integer in [1024, 2**31] bytes, got {chunk_size!r}"
            )
        self.path = Path(path)
        self.file_name = file_name or self.path.name  # the name metadata refers to
        self.compression = compression
        self.custom_data = dict(custom_data or {})
        self.ros_distro = ros_distro if ros_distro is not None else _ros_distro()
        self._sink = _FileSink(self.path)
        self._mcap = Writer(
            self._sink,
            chunk_size=chunk_size,
            compression=CompressionType.ZSTD if compression == "zstd" else CompressionType.NONE,
            enable_crcs=True,
            enable_data_crcs=True,
        )
        self.max_chunk_span_ns = max_chunk_span_ns
        self._durable_last_ns: int | None = None  # latest log time handed to the OS
        self._pending_first_ns: int | None = None  # log times in the chunk in progress
        self._pending_last_ns: int | None = None
        self._mcap.start(profile=PROFILE, library=LIBRARY)
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        self.message_count = 0
        self.durable_message_count = 0
        self._first_ns = UNSET_START_NS
        self._last_ns = 0
        self._closed = False
        if initial_record:
            self._write_rosbag2_record(self.metadata())

    # -- topics and messages -------------------------------------------------------------
    def add_topic(
        self,
        name: str,
        type_name: str,
        offered_qos_profiles: Iterable[QosProfile | Mapping[str, Any]] = (),
        type_hash: str | None = None,
        message_definition: str | None = None,
        serialization_format: str = "cdr",
        definition_encoding: str = "ros2msg",
        raw_qos: str | None = None,
    ) -> int:
        self._check_open()
        profiles = tuple(
            p if isinstance(p, QosProfile) else QosProfile.from_dict(p)
            for p in offered_qos_profiles
        )
        if message_definition is None:
            try:
                message_definition = msgdefs.message_definition(type_name)
            except DefinitionNotFoundError:
                # rosbag2: MessageDefinition::empty_message_definition_for(type)
                message_definition, definition_encoding = "", "unknown"
        if type_hash is None:
            try:
                type_hash = msgdefs.type_hash(type_name)
            except DefinitionNotFoundError:
                type_hash = ""
        metadata = TopicMetadata(
            name=name,
            type=type_name,
            serialization_format=serialization_format,
            offered_qos_profiles=profiles,
            type_description_hash=type_hash,
        )
        existing = self._topics.get(name)
        if existing is not None:
            if existing.metadata.type != type_name:
                raise BagError(
                    f"topic {name} is already in the bag with type "
                    f"{existing.metadata.type}, not {type_name}"
                )
            return existing.channel_id
        schema_id = self._schemas.get(type_name)
        if schema_id is None:
            schema_id = self._mcap.register_schema(
                name=type_name,
                encoding=definition_encoding,
                data=message_definition.encode("utf-8"),
            )
            self._schemas[type_name] = schema_id
        channel_id = self._mcap.register_channel(
            topic=name,
            message_encoding=serialization_format,
            schema_id=schema_id,
            metadata={
                "offered_qos_profiles": dump_qos_profiles(profiles) if raw_qos is None else raw_qos,
                "topic_type_hash": type_hash,
            },
        )
        self._topics[name] = _Topic(channel_id, metadata)
        return channel_id

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int) -> None:
        entry = self._topics.get(topic)
        if entry is None:
            raise BagError(
                f"topic {topic!r} was not added to the bag (add_topic first); "
                f"topics: {sorted(self._topics)}"
            )
        if self._closed:
            raise BagError(f"bag file {self.path} is closed")
        if log_time_ns < 0 or publish_time_ns < 0:
            raise BagError(
                f"negative timestamp on {topic}: log {log_time_ns} ns, publish {publish_time_ns} ns"
            )
        if self.max_chunk_span_ns is not None and self._pending_first_ns is not None:
            since = (
                self._durable_last_ns
                if self._durable_last_ns is not None
                else self._pending_first_ns
            )
            if log_time_ns - since >= self.max_chunk_span_ns:
                self._mcap.flush()  # the chunk in progress would span the budget: close it
                self._made_durable()
        calls = self._sink.write_calls
        self._mcap.add_message(
            channel_id=entry.channel_id,
            log_time=log_time_ns,
            data=data,
            publish_time=publish_time_ns,
        )
        entry.message_count += 1
        self.message_count += 1
        if log_time_ns < self._first_ns:
            self._first_ns = log_time_ns
        if log_time_ns > self._last_ns:
            self._last_ns = log_time_ns
        if self._pending_first_ns is None:
            self._pending_first_ns = self._pending_last_ns = log_time_ns
        else:
            self._pending_first_ns = min(self._pending_first_ns, log_time_ns)
            self._pending_last_ns = max(self._pending_last_ns or 0, log_time_ns)
        if self._sink.write_calls != calls:  # a chunk went to the OS: all so far is on file
            self._made_durable()

    def _made_durable(self) -> None:
        """Everything written so far is in the file."""
        self.durable_message_count = self.message_count
        if self._pending_last_ns is not None:
            self._durable_last_ns = max(self._durable_last_ns or 0, self._pending_last_ns)
        self._pending_first_ns = self._pending_last_ns = None

    def flush(self) -> None:
        """Close the chunk in progress and hand it to the OS."""
        self._check_open()
        self._mcap.flush()
        self._made_durable()

    # -- metadata ------------------------------------------------------------------------
    @property
    def topics(self) -> list[TopicMetadata]:
        return [t.metadata for t in self._topics.values()]

    def has_topic(self, name: str) -> bool:
        return name in self._topics

    def metadata(self) -> BagMetadata:
        start = self._first_ns
        duration = self._last_ns - start if self.message_count else 0
        file_info = FileInformation(
            path=self.file_name,
            starting_time_ns=start,
            duration_ns=duration,
            message_count=self.message_count,
        )
        return BagMetadata(
            starting_time_ns=start,
            duration_ns=duration,
            message_count=self.message_count,
            topics_with_message_count=tuple(
                TopicInformation(t.metadata, t.message_count) for t in self._topics.values()
            ),
            relative_file_paths=(self.file_name,),
            files=(file_info,),
            compression_format="",
            compression_mode="",
            custom_data=self.custom_data,
            ros_distro=self.ros_distro,
        )

    def _write_rosbag2_record(self, metadata: BagMetadata) -> None:
        self._mcap.add_metadata(
            "rosbag2", {"serialized_metadata": dump_serialized_metadata(metadata)}
        )

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f"bag file {self.path} is closed")

    def close(self) -> BagMetadata:
        """Write the final ``rosbag2`` record and the summary, close the file."""
        if self._closed:
            return self.metadata()
        metadata = self.metadata()
        try:
            self._write_rosbag2_record(metadata)
            self._mcap.finish()
        finally:
            self._closed = True
            self._sink.close()
        self.durable_message_count = self.message_count
        return metadata

    def abandon(self) -> None:
        """Close the OS file without a summary (what a crash leaves; used by tests)."""
        self._closed = True
        self._sink.close(sync=False)


class BagWriter:
    """A rosbag2 bag directory being recorded (use as a context manager).

    Parameters
    ----------
    directory : str or Path
        The bag directory to create; it must not exist.
    storage_name : str, optional
        Storage identifier, as ``ros2 bag record -s``: only ``"mcap"`` (the default).
    compression : {"none", "zstd"}
        Chunk compression; ``"none"`` is rosbag2's default.
    chunk_size : int
        Chunk size [bytes] (default 768 KiB, rosbag2's).
    custom_data : mapping of str to str, optional
        ``custom_data`` of metadata.yaml.
    max_chunk_span_ns : int, optional
        Log-time budget of a chunk [ns]: the chunk in progress is closed before a message
        this much or more after the last log time already in the file, so a crash loses less
        than this much log time (None: the byte budget alone, as rosbag2).

    Raises
    ------
    BagExistsError
        ``directory`` exists.
    BagError
        Another storage or compression was asked for.

    Examples
    --------
    >>> with BagWriter("run1") as bag:                                  # doctest: +SKIP
    ...     bag.add_topic("/chatter", "std_msgs/msg/String", [QosProfile()])
    ...     bag.write("/chatter", cdr_bytes, log_time_ns, publish_time_ns)
    """

    def __init__(
        self,
        directory: str | Path,
        *,
        storage_name: str | None = None,
        compression: str = "none",
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        custom_data: Mapping[str, str] | None = None,
        max_chunk_span_ns: int | None = None,
    ) -> None:
        if storage_name not in (None, "mcap"):
            raise BagError(
                f"storage_name must be 'mcap' (the only storage written here), got {storage_name!r}"
            )
        self.directory = Path(directory)
        if self.directory.exists() or self.directory.is_symlink():
            raise BagExistsError(
                f"Bag directory already exists ({self.directory}), can't overwrite existing bag"
            )
        if compression not in COMPRESSIONS:
            raise BagError(f"compression must be one of {list(COMPRESSIONS)}, got {compression!r}")
        self.directory.mkdir(parents=True)
        name = self.directory.resolve().name
        self._file = McapBagFile(
            self.directory / f"{name}_0.mcap",
            compression=compression,
            chunk_size=chunk_size,
            custom_data=custom_data,
            max_chunk_span_ns=max_chunk_span_ns,
        )
        self._metadata: BagMetadata | None = None

    @property
    def mcap_path(self) -> Path:
        """The storage file, ``DIR/<basename>_0.mcap``."""
        return self._file.path

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return self._file.message_count

    @property
    def durable_message_count(self) -> int:
        """Messages already handed to the OS in complete chunks (they survive a SIGKILL)."""
        return self._file.durable_message_count

    @property
    def closed(self) -> bool:
        return self._metadata is not None

    @property
    def topics(self) -> list[TopicMetadata]:
        """The topics added so far."""
        return self._file.topics

    def update_custom_data(self, custom_data: Mapping[str, str]) -> None:
        """Add to the bag's ``custom_data`` before it is closed (a record known only at the end):
        the final ``rosbag2`` metadata record and metadata.yaml carry it."""
        if self.closed:
            raise BagError("the bag is closed: custom_data can no longer change")
        self._file.custom_data.update({str(k): str(v) for k, v in custom_data.items()})

    def has_topic(self, name: str) -> bool:
        return self._file.has_topic(name)

    def add_topic(
        self,
        name: str,
        type: str,
        offered_qos_profiles: Iterable[QosProfile | Mapping[str, Any]] = (),
        type_hash: str | None = None,
        message_definition: str | None = None,
    ) -> int:
        """Add a topic: its Schema (once per type) and Channel. Returns the channel id.

        Parameters
        ----------
        name : str
            Topic name (starts with ``/``).
        type : str
            ``pkg/msg/Type``.
        offered_qos_profiles : iterable of QosProfile or v9 dicts
            The QoS its publishers offered (one per publisher).
        type_hash : str, optional
            ``RIHS01_<hex>``; looked up in the installed ``Type.json`` when None.
        message_definition : str, optional
            Full ``ros2msg`` text; built from the installed .msg files when None (an
            ``unknown``-encoded empty schema, as rosbag2 writes, if they are not installed).
        """
        if self._metadata is not None:
            raise BagError(f"bag {self.directory} is closed")
        return self._file.add_topic(name, type, offered_qos_profiles, type_hash, message_definition)

    def write(
        self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None
    ) -> None:
        """Append one serialized (CDR) message.

        Parameters
        ----------
        topic : str
            A topic added with :meth:`add_topic`.
        data : bytes
            The CDR-serialized message (with its 4-byte encapsulation header).
        log_time_ns : int
            Receive time [ns] (sim time in a sim-time recording, else since the Unix epoch).
        publish_time_ns : int, optional
            Publish time [ns]; the log time when None.
        """
        self._file.write(
            topic, data, log_time_ns, log_time_ns if publish_time_ns is None else publish_time_ns
        )

    def flush(self) -> None:
        """End the chunk in progress and hand it to the OS (it then survives a crash)."""
        self._file.flush()

    def metadata(self) -> BagMetadata:
        """The bag's metadata as it stands (final once closed)."""
        return self._metadata if self._metadata is not None else self._file.metadata()

    def close(self) -> BagMetadata:
        """Finish the MCAP file (summary, statistics, ``rosbag2`` record), write metadata.yaml.

        Idempotent; returns the final metadata.
        """
        if self._metadata is None:
            metadata = self._file.close()
            write_metadata(self.directory, metadata)
            self._metadata = metadata
        return self._metadata

    def abandon(self) -> None:
        """Close the storage file as it is, without summary or metadata.yaml (after a write
        failed, a full disk: what is on file stays readable up to its last complete chunk, and
        ``reindex`` or a salvaging read recovers it)."""
        self._file.abandon()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()
