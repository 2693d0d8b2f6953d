"""rosbag2_py's writing and reading API (ROS 2 Jazzy) on delta_bag's own writer and reader.

The classes have rosbag2_py's names, constructor signatures, attributes and methods for the
subset listed here; :mod:`delta_bag.rosbag2` exports either these or the real rosbag2_py ones.

- :class:`StorageOptions`, :class:`ConverterOptions`, :class:`StorageFilter`,
  :class:`TopicMetadata`, :class:`MessageDefinition`: rosbag2_py's ``_storage`` classes,
  mutable attributes, Jazzy's keyword names and defaults.
- :class:`SequentialWriter`: ``open(storage_options, converter_options)``,
  ``create_topic(topic_metadata)``, ``write(topic_name, data, timestamp)`` and
  ``write(topic_name, data, recv_timestamp, send_timestamp)``, ``close()``; closed when
  garbage-collected, as rosbag2_py's is.
- :class:`SequentialReader`: ``open(storage_options, converter_options)``, ``open_uri(uri)``,
  ``has_next()``, ``read_next() -> (topic, bytes, recv_timestamp)``, ``get_metadata()``,
  ``get_all_topics_and_types()``, ``get_all_message_definitions()``, ``set_filter(filter)``,
  ``reset_filter()``, ``seek(timestamp)``.

Not here (rosbag2_py has them): ``remove_topic``, ``split_bagfile``, ``take_snapshot``,
``set_read_order``, the compression writer and reader classes. Options this implementation does
not honour are refused with :class:`~delta_bag.errors.BagUnsupportedError` at ``open``: another
``storage_id`` than ``mcap``, ``storage_preset_profile`` other than ``""``, ``"none"`` and
``"zstd_fast"`` (zstd chunks), a ``storage_config_uri``, bag splitting
(``max_bagfile_size``/``max_bagfile_duration``), ``snapshot_mode``, a serialization conversion.
``max_cache_size`` is accepted and has no effect (messages go straight into the chunk in
progress). ``start_time_ns``/``end_time_ns`` drop writes outside that receive-time range, as
rosbag2's writer does; its reader ignores them, and so does this one.

What it leaves out or does differently, and its own extras: docs/platform.md.
"""

from __future__ import annotations

import contextlib
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from delta_bag.errors import BagError, BagUnsupportedError
from delta_bag.metadata import BagMetadata as _DeltaMetadata
from delta_bag.reader import BagContents, open_bag
from delta_bag.writer import DEFAULT_CHUNK_SIZE, BagWriter

__all__ = [
    "STORAGE_ID",
    "SERIALIZATION_FORMAT",
    "PRESET_PROFILES",
    "SERVICE_EVENT_SUFFIX",
    "BagStateError",
    "ConverterOptions",
    "StorageOptions",
    "StorageFilter",
    "TopicMetadata",
    "MessageDefinition",
    "Nanoseconds",
    "TopicInformation",
    "FileInformation",
    "BagMetadata",
    "SequentialWriter",
    "SequentialReader",
    "get_default_storage_id",
    "get_registered_readers",
    "get_registered_writers",
]

STORAGE_ID = "mcap"
"""The one storage written and read here (rosbag2 Jazzy's default)."""
SERIALIZATION_FORMAT = "cdr"
PRESET_PROFILES = {"": "none", "none": "none", "zstd_fast": "zstd"}
"""``storage_preset_profile`` -> chunk compression of :class:`delta_bag.BagWriter`."""
SERVICE_EVENT_SUFFIX = "/_service_event"
"""A topic ending so is a service-event topic (``StorageFilter.services_events`` applies)."""


class BagStateError(BagError, RuntimeError):
    """A call out of order: not open, at the end, closed (rosbag2_py raises RuntimeError)."""


def get_default_storage_id() -> str:
    """``"mcap"``: the storage of an empty ``StorageOptions.storage_id``."""
    return STORAGE_ID


def get_registered_readers() -> set[str]:
    """The storage plugins read here: ``{"mcap"}``."""
    return {STORAGE_ID}


def get_registered_writers() -> set[str]:
    """The storage plugins written here: ``{"mcap"}``."""
    return {STORAGE_ID}


# --------------------------------------------------------------------------------------
# Options and descriptions (rosbag2_py._storage)
# --------------------------------------------------------------------------------------
@dataclass
class ConverterOptions:
    """Serialization formats in and out (only ``cdr`` to ``cdr``, or empty, is accepted)."""

    input_serialization_format: str = ""
    output_serialization_format: str = ""


@dataclass
class StorageOptions:
    """Where a bag is and how it is stored (see the module docstring for what is honoured)."""

    uri: str
    storage_id: str = ""
    max_bagfile_size: int = 0
    max_bagfile_duration: int = 0
    max_cache_size: int = 0
    storage_preset_profile: str = ""
    storage_config_uri: str = ""
    snapshot_mode: bool = False
    start_time_ns: int = -1
    end_time_ns: int = -1
    custom_data: dict[str, str] = field(default_factory=dict)


@dataclass
class StorageFilter:
    """Which topics a reader returns: rosbag2's MCAP storage rule.

    A topic is returned unless it is in the exclude list or fully matches
    ``regex_to_exclude``; and then only if both the include list and ``regex`` are empty, or it
    is in the include list, or it fully matches ``regex``. The lists are ``topics`` and
    ``exclude_topics``, or for a service-event topic (``.../_service_event``)
    ``services_events`` and ``exclude_service_events``.
    """

    topics: list[str] = field(default_factory=list)
    services_events: list[str] = field(default_factory=list)
    regex: str = ""
    exclude_topics: list[str] = field(default_factory=list)
    exclude_service_events: list[str] = field(default_factory=list)
    regex_to_exclude: str = ""

    def selects(self, topic: str) -> bool:
        """Whether ``topic`` passes this filter."""
        event = topic.endswith(SERVICE_EVENT_SUFFIX)
        include = self.services_events if event else self.topics
        exclude = self.exclude_service_events if event else self.exclude_topics
        if topic in exclude or (
            self.regex_to_exclude and re.fullmatch(self.regex_to_exclude, topic)
        ):
            return False
        if not include and not self.regex:
            return True
        return topic in include or bool(self.regex and re.fullmatch(self.regex, topic))


@dataclass
class TopicMetadata:
    """One topic as rosbag2 describes it; ``id`` is the storage's topic id (ignored when
    writing, 0 when read back)."""

    id: int
    name: str
    type: str
    serialization_format: str
    offered_qos_profiles: list[Any] = field(default_factory=list)
    type_description_hash: str = ""

    def equals(self, other: TopicMetadata) -> bool:
        """rosbag2's equality: id, name, type, serialization format and type hash (not QoS)."""
        return (self.id, self.name, self.type, self.serialization_format) == (
            other.id,
            other.name,
            other.type,
            other.serialization_format,
        ) and self.type_description_hash == other.type_description_hash


@dataclass
class MessageDefinition:
    """A message type's definition as stored with the bag (``ros2msg`` text, or ``unknown``)."""

    topic_type: str
    encoding: str
    encoded_message_definition: str
    type_hash: str


@dataclass(frozen=True)
class Nanoseconds:
    """A time or duration [ns]; rosbag2_py gives rclpy's ``Time``/``Duration``, which have the
    same ``nanoseconds``."""

    nanoseconds: int


@dataclass
class TopicInformation:
    """A topic of the bag and its message count."""

    topic_metadata: TopicMetadata
    message_count: int


@dataclass
class FileInformation:
    """One storage file: path relative to the bag, first log time, span, message count."""

    path: str
    starting_time: Nanoseconds
    duration: Nanoseconds
    message_count: int


@dataclass
class BagMetadata:
    """metadata.yaml in rosbag2_py's shape (``SequentialReader.get_metadata``)."""

    version: int = 9
    bag_size: int = 0
    storage_identifier: str = ""
    relative_file_paths: list[str] = field(default_factory=list)
    files: list[FileInformation] = field(default_factory=list)
    duration: Nanoseconds = Nanoseconds(0)
    starting_time: Nanoseconds = Nanoseconds(0)
    message_count: int = 0
    topics_with_message_count: list[TopicInformation] = field(default_factory=list)
    compression_format: str = ""
    compression_mode: str = ""
    custom_data: dict[str, str] = field(default_factory=dict)
    ros_distro: str = ""


def _topic_metadata(meta: Any) -> TopicMetadata:
    return TopicMetadata(
        id=0,
        name=meta.name,
        type=meta.type,
        serialization_format=meta.serialization_format,
        offered_qos_profiles=list(meta.offered_qos_profiles),
        type_description_hash=meta.type_description_hash,
    )


def _bag_metadata(metadata: _DeltaMetadata, bag_size: int) -> BagMetadata:
    return BagMetadata(
        version=metadata.version,
        bag_size=bag_size,
        storage_identifier=metadata.storage_identifier,
        relative_file_paths=list(metadata.relative_file_paths),
        files=[
            FileInformation(
                path=f.path,
                starting_time=Nanoseconds(f.starting_time_ns),
                duration=Nanoseconds(f.duration_ns),
                message_count=f.message_count,
            )
            for f in metadata.files
        ],
        duration=Nanoseconds(metadata.duration_ns),
        starting_time=Nanoseconds(metadata.starting_time_ns),
        message_count=metadata.message_count,
        topics_with_message_count=[
            TopicInformation(_topic_metadata(t.topic_metadata), t.message_count)
            for t in metadata.topics_with_message_count
        ],
        compression_format=metadata.compression_format,
        compression_mode=metadata.compression_mode,
        custom_data=dict(metadata.custom_data),
        ros_distro=metadata.ros_distro,
    )


def _check_storage_id(storage_id: str) -> None:
    if storage_id not in ("", STORAGE_ID):
        raise BagUnsupportedError(
            f"storage_id {storage_id!r} is not supported here (only {STORAGE_ID!r}; "
            "a sourced ROS 2 Jazzy's rosbag2_py has the others)"
        )


def _check_conversion(converter_options: ConverterOptions, *, reading: bool) -> None:
    formats = {
        converter_options.input_serialization_format or SERIALIZATION_FORMAT,
        converter_options.output_serialization_format or SERIALIZATION_FORMAT,
    }
    if reading:  # rosbag2's reader compares only the output format with the bag's
        formats = {converter_options.output_serialization_format or SERIALIZATION_FORMAT}
    if formats != {SERIALIZATION_FORMAT}:
        raise BagUnsupportedError(
            f"serialization conversion {converter_options.input_serialization_format!r} -> "
            f"{converter_options.output_serialization_format!r} is not supported here "
            f"(only {SERIALIZATION_FORMAT!r})"
        )


# --------------------------------------------------------------------------------------
# Writer
# --------------------------------------------------------------------------------------
class SequentialWriter:
    """rosbag2_py's SequentialWriter on :class:`delta_bag.BagWriter`.

    Parameters
    ----------
    max_chunk_span_ns : int, optional
        delta_bag only: the chunk in progress is closed before a message this much log time
        [ns] or more after the last one already in the file, so a crash loses less than that.
    chunk_size : int
        delta_bag only: chunk size [bytes] (default 768 KiB, rosbag2's).

    Examples
    --------
    >>> writer = SequentialWriter()                                     # doctest: +SKIP
    >>> writer.open(StorageOptions(uri="run1", storage_id="mcap"), ConverterOptions("cdr", "cdr"))
    >>> writer.create_topic(TopicMetadata(0, "/chatter", "std_msgs/msg/String", "cdr"))
    >>> writer.write("/chatter", cdr_bytes, log_time_ns)
    >>> writer.close()
    """

    def __init__(
        self, *, max_chunk_span_ns: int | None = None, chunk_size: int = DEFAULT_CHUNK_SIZE
    ) -> None:
        self._max_chunk_span_ns = max_chunk_span_ns
        self._chunk_size = chunk_size
        self._bag: BagWriter | None = None
        self._options: StorageOptions | None = None
        self._metadata: _DeltaMetadata | None = None

    def open(self, storage_options: StorageOptions, converter_options: ConverterOptions) -> None:
        """Create the bag directory ``storage_options.uri`` (it must not exist) and its
        storage file. A second ``open`` of an open writer does nothing, as in rosbag2."""
        if self._bag is not None and self._metadata is None:
            return
        if self._metadata is not None:
            raise BagStateError("this writer's bag is closed; use a new SequentialWriter")
        _check_storage_id(storage_options.storage_id)
        _check_conversion(converter_options, reading=False)
        profile = storage_options.storage_preset_profile
        if profile not in PRESET_PROFILES:
            raise BagUnsupportedError(
                f"storage_preset_profile {profile!r} is not supported here "
                f"(one of {sorted(PRESET_PROFILES)})"
            )
        refused = [
            name
            for name, value in (
                ("storage_config_uri", storage_options.storage_config_uri),
                ("max_bagfile_size", storage_options.max_bagfile_size),
                ("max_bagfile_duration", storage_options.max_bagfile_duration),
                ("snapshot_mode", storage_options.snapshot_mode),
            )
            if value
        ]
        if refused:
            raise BagUnsupportedError(
                f"StorageOptions {', '.join(refused)} not supported here (one storage file per "
                "bag, no snapshots, no storage configuration file)"
            )
        self._bag = BagWriter(
            storage_options.uri,
            storage_name=STORAGE_ID,
            compression=PRESET_PROFILES[profile],
            chunk_size=self._chunk_size,
            custom_data=dict(storage_options.custom_data),
            max_chunk_span_ns=self._max_chunk_span_ns,
        )
        self._options = storage_options

    def _open_bag(self) -> BagWriter:
        if self._bag is None or self._metadata is not None:
            raise BagStateError("Bag is not open. Call open() before writing.")
        return self._bag

    def create_topic(
        self,
        topic_metadata: TopicMetadata,
        *,
        message_definition: MessageDefinition | None = None,
    ) -> None:
        """Add a topic (its schema once per type, its channel); a known name is a no-op.

        The definition is looked up from the installed message files when not given (an
        ``unknown``-encoded empty schema when none is installed), as rosbag2 does.
        """
        bag = self._open_bag()
        if topic_metadata.serialization_format != SERIALIZATION_FORMAT:
            raise BagUnsupportedError(
                f"topic {topic_metadata.name}: serialization_format "
                f"{topic_metadata.serialization_format!r} is not supported here "
                f"(only {SERIALIZATION_FORMAT!r})"
            )
        definition = None
        if message_definition is not None:
            if message_definition.encoding != "ros2msg":
                raise BagUnsupportedError(
                    f"topic {topic_metadata.name}: message definition encoding "
                    f"{message_definition.encoding!r} is not supported here (only 'ros2msg')"
                )
            definition = message_definition.encoded_message_definition
        bag.add_topic(
            topic_metadata.name,
            topic_metadata.type,
            topic_metadata.offered_qos_profiles,
            type_hash=topic_metadata.type_description_hash or None,
            message_definition=definition,
        )

    def write(
        self,
        topic_name: str,
        data: bytes,
        timestamp: int,
        send_timestamp: int | None = None,
    ) -> None:
        """Append one serialized message: ``timestamp`` is its receive (log) time [ns],
        ``send_timestamp`` its publish time (the receive time when omitted)."""
        bag = self._open_bag()
        if not bag.has_topic(topic_name):
            raise BagError(
                f"Failed to write on topic '{topic_name}'. Call create_topic() before first write."
            )
        options = self._options
        assert options is not None
        if (options.start_time_ns >= 0 and timestamp < options.start_time_ns) or (
            options.end_time_ns >= 0 and timestamp > options.end_time_ns
        ):
            return
        bag.write(topic_name, bytes(data), timestamp, send_timestamp)

    def close(self) -> None:
        """Finish the storage file and write metadata.yaml (idempotent)."""
        if self._bag is not None and self._metadata is None:
            self._metadata = self._bag.close()

    # -- delta_bag only ----------------------------------------------------------------------
    @property
    def bag(self) -> BagWriter:
        """The :class:`delta_bag.BagWriter` underneath (open or closed)."""
        if self._bag is None:
            raise BagStateError("Bag is not open. Call open() first.")
        return self._bag

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return self._bag.message_count if self._bag is not None else 0

    @property
    def durable_message_count(self) -> int:
        """Messages already in complete chunks handed to the OS (they survive a SIGKILL)."""
        return self._bag.durable_message_count if self._bag is not None else 0

    @property
    def closed(self) -> bool:
        return self._metadata is not None

    def update_custom_data(self, custom_data: Mapping[str, str]) -> None:
        """Add to the bag's ``custom_data`` before it is closed (rosbag2 takes it at open only):
        the final ``rosbag2`` record and metadata.yaml carry it."""
        self._open_bag().update_custom_data(custom_data)

    def flush(self) -> None:
        """End the chunk in progress and hand it to the OS."""
        self._open_bag().flush()

    def abandon(self) -> None:
        """Close the storage file as it is, without summary or metadata.yaml (after a failed
        write: what is on file stays readable up to its last complete chunk)."""
        bag = self._open_bag()
        bag.abandon()
        self._metadata = bag.metadata()

    def metadata(self) -> _DeltaMetadata:
        """The bag's :class:`delta_bag.BagMetadata` as it stands (final once closed)."""
        return self.bag.metadata()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):  # nothing to report to in a finalizer
            self.close()


# --------------------------------------------------------------------------------------
# Reader
# --------------------------------------------------------------------------------------
class SequentialReader:
    """rosbag2_py's SequentialReader on :func:`delta_bag.open_bag`.

    Messages come in log-time order within each storage file, files in order (rosbag2's
    ``ReceivedTimestamp`` order), as ``(topic, CDR bytes, receive time [ns])``.

    Parameters
    ----------
    salvage : bool
        delta_bag only: read every intact chunk of a damaged or short bag instead of refusing
        it at ``open``; ``integrity`` then says exactly what was skipped.

    Examples
    --------
    >>> reader = SequentialReader()                                     # doctest: +SKIP
    >>> reader.open(StorageOptions(uri="run1"), ConverterOptions("", ""))
    >>> types = {t.name: t.type for t in reader.get_all_topics_and_types()}
    >>> while reader.has_next():
    ...     topic, data, t_ns = reader.read_next()
    """

    def __init__(self, *, salvage: bool = False) -> None:
        self.salvage = salvage
        self._contents: BagContents | None = None
        self._messages: list[tuple[int, str, memoryview]] = []
        self._position = 0
        self._filter = StorageFilter()
        self._seek_ns: int | None = None

    def open(self, storage_options: StorageOptions, converter_options: ConverterOptions) -> None:
        """Open and verify the bag at ``storage_options.uri`` (a directory or a storage file).

        Raises
        ------
        BagIntegrityError
            Damaged or short (not with ``salvage``).
        BagUnsupportedError
            Another storage, or a conversion, was asked for, or the bag is stored so.
        BagFormatError
            No bag there.
        """
        _check_storage_id(storage_options.storage_id)
        _check_conversion(converter_options, reading=True)
        contents = open_bag(storage_options.uri, salvage=self.salvage)
        self._contents = contents
        self._messages = [
            (log_ns, topic, data)
            for file_messages in contents.stored
            for log_ns, _publish_ns, topic, data in file_messages
        ]
        self._position = 0
        self._filter = StorageFilter()
        self._seek_ns = None

    def open_uri(self, uri: str) -> None:
        """``open`` with default options."""
        self.open(StorageOptions(uri=uri), ConverterOptions())

    def _opened(self) -> BagContents:
        if self._contents is None:
            raise BagStateError("Bag is not open. Call open() before reading.")
        return self._contents

    def has_next(self) -> bool:
        """Whether a message passing the filter (and at or after the seek time) is left."""
        self._opened()
        messages = self._messages
        while self._position < len(messages):
            log_ns, topic, _data = messages[self._position]
            if (self._seek_ns is None or log_ns >= self._seek_ns) and self._filter.selects(topic):
                return True
            self._position += 1
        return False

    def read_next(self) -> tuple[str, bytes, int]:
        """The next message: ``(topic, serialized data, receive timestamp [ns])``."""
        if not self.has_next():
            raise BagStateError("Bag is at end. No next message.")
        log_ns, topic, data = self._messages[self._position]
        self._position += 1
        return topic, bytes(data), log_ns

    def get_metadata(self) -> BagMetadata:
        """The bag's metadata (metadata.yaml, or rebuilt from the storage files without it)."""
        contents = self._opened()
        size = sum(Path(p).stat().st_size for p in contents.mcap_files)
        return _bag_metadata(contents.metadata, size)

    def get_all_topics_and_types(self) -> list[TopicMetadata]:
        """Every topic of the bag, in metadata order (filters do not apply)."""
        return [_topic_metadata(t) for t in self._opened().topics]

    def get_all_message_definitions(self) -> list[MessageDefinition]:
        """One definition per message type, from the bag's schemas (``type_hash`` empty, as
        rosbag2's MCAP storage leaves it)."""
        out: dict[str, MessageDefinition] = {}
        for schema in self._opened().schemas.values():
            out.setdefault(
                schema.name,
                MessageDefinition(
                    topic_type=schema.name,
                    encoding=schema.encoding,
                    encoded_message_definition=bytes(schema.data).decode("utf-8", "replace"),
                    type_hash="",
                ),
            )
        return list(out.values())

    def set_filter(self, storage_filter: StorageFilter) -> None:
        """Return only the topics ``storage_filter`` selects, from the current position on."""
        self._opened()
        self._filter = storage_filter

    def reset_filter(self) -> None:
        """Return every topic again."""
        self.set_filter(StorageFilter())

    def seek(self, timestamp: int) -> None:
        """Go to the first message whose receive time is ``timestamp`` [ns] or later (earlier
        times are skipped from then on, in every file)."""
        self._opened()
        self._seek_ns = timestamp
        self._position = 0

    # -- delta_bag only ----------------------------------------------------------------------
    @property
    def contents(self) -> BagContents:
        """What :func:`delta_bag.open_bag` found: metadata, schemas, integrity, messages."""
        return self._opened()

    @property
    def integrity(self) -> Any:
        """The :class:`delta_bag.BagIntegrity` of the open bag (``ok``: nothing wrong)."""
        return self._opened().integrity
