"""metadata.yaml of a rosbag2 bag, version 9 (ROS 2 Jazzy), built and parsed.

Layout (rosbag2_storage yaml.hpp ``convert<BagMetadata>::encode``, keys in this order)::

    rosbag2_bagfile_information:
      version: 9
      storage_identifier: mcap
      duration: {nanoseconds: D}                      # last log time - first log time
      starting_time: {nanoseconds_since_epoch: T0}    # first log time (2**63-1 if empty)
      message_count: N
      topics_with_message_count:
        - topic_metadata:
            name: /topic
            type: pkg/msg/Type
            serialization_format: cdr
            offered_qos_profiles: [ ...version-9 QoS maps, see delta_bag.qos... ]
            type_description_hash: RIHS01_<hex>
          message_count: n
      compression_format: ""
      compression_mode: ""
      relative_file_paths: [NAME_0.mcap]
      files:
        - path: NAME_0.mcap
          starting_time: {nanoseconds_since_epoch: T0}
          duration: {nanoseconds: D}
          message_count: N
      custom_data: ~                                  # a null node when empty
      ros_distro: jazzy

written in yaml-cpp's block style (see delta_bag._yamlcpp; an empty sequence, such as the
``offered_qos_profiles`` of a topic no publisher offered, is ``[]`` on the line below its key,
two columns deeper). The MCAP file carries the same
map without the top key as the ``serialized_metadata`` of its ``rosbag2`` metadata record
(rosbag2_storage_mcap ``update_metadata``). ``ros2 bag info`` trusts this file.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from delta_bag import _yamlcpp
from delta_bag.errors import BagFormatError
from delta_bag.qos import QosProfile, parse_qos_profiles

__all__ = [
    "METADATA_VERSION",
    "METADATA_FILENAME",
    "TOP_KEY",
    "UNSET_START_NS",
    "TopicMetadata",
    "TopicInformation",
    "FileInformation",
    "BagMetadata",
    "dump_metadata_yaml",
    "dump_serialized_metadata",
    "parse_metadata_yaml",
    "read_metadata",
    "write_metadata",
]

METADATA_VERSION = 9
METADATA_FILENAME = "metadata.yaml"
TOP_KEY = "rosbag2_bagfile_information"
UNSET_START_NS = 2**63 - 1
"""starting_time of a bag (or file) that holds no message yet (rosbag2: nanoseconds::max())."""
_INT64_MAX = 2**63 - 1


def _check_count(value: Any, name: str) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 2**64 - 1:
        raise BagFormatError(f"metadata field '{name}' must be an integer >= 0, got {value!r}")


def _check_time(value: Any, name: str) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= _INT64_MAX:
        raise BagFormatError(
            f"metadata field '{name}' must be an integer in [0, 2**63-1] ns, got {value!r}"
        )


@dataclass(frozen=True)
class TopicMetadata:
    """One topic as rosbag2 describes it."""

    name: str  # topic name, starts with '/'
    type: str  # pkg/msg/Type
    serialization_format: str = "cdr"
    offered_qos_profiles: tuple[QosProfile, ...] = ()
    type_description_hash: str = ""  # RIHS01_<64 hex>, or "" when unknown

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.startswith("/"):
            raise BagFormatError(f"topic_metadata 'name' must start with '/', got {self.name!r}")
        if not isinstance(self.type, str) or self.type.count("/") != 2:
            raise BagFormatError(
                f"topic_metadata 'type' of {self.name} must be pkg/msg/Type, got {self.type!r}"
            )
        if not isinstance(self.serialization_format, str) or not self.serialization_format:
            raise BagFormatError(
                f"topic_metadata 'serialization_format' of {self.name} must be "
                f"a non-empty string, got {self.serialization_format!r}"
            )
        if not all(isinstance(p, QosProfile) for p in self.offered_qos_profiles):
            raise BagFormatError(
                f"topic_metadata 'offered_qos_profiles' of {self.name} must be QosProfile objects"
            )
        if not isinstance(self.type_description_hash, str):
            raise BagFormatError(
                f"topic_metadata 'type_description_hash' of {self.name} must be a string"
            )

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "type": self.type,
            "serialization_format": self.serialization_format,
            "offered_qos_profiles": [p.to_dict() for p in self.offered_qos_profiles],
            "type_description_hash": self.type_description_hash,
        }


@dataclass(frozen=True)
class TopicInformation:
    """A topic and how many messages the bag holds on it."""

    topic_metadata: TopicMetadata
    message_count: int = 0

    def __post_init__(self) -> None:
        _check_count(self.message_count, "message_count")

    def to_dict(self) -> dict[str, Any]:
        return {
            "topic_metadata": self.topic_metadata.to_dict(),
            "message_count": self.message_count,
        }


@dataclass(frozen=True)
class FileInformation:
    """One storage file of the bag (path relative to the bag directory)."""

    path: str
    starting_time_ns: int = UNSET_START_NS  # first log time in the file [ns since epoch]
    duration_ns: int = 0  # last - first log time in the file [ns]
    message_count: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.path, str) or not self.path:
            raise BagFormatError(f"files 'path' must be a non-empty string, got {self.path!r}")
        _check_time(self.starting_time_ns, "files.starting_time")
        _check_time(self.duration_ns, "files.duration")
        _check_count(self.message_count, "files.message_count")

    def to_dict(self) -> dict[str, Any]:
        return {
            "path": self.path,
            "starting_time": {"nanoseconds_since_epoch": self.starting_time_ns},
            "duration": {"nanoseconds": self.duration_ns},
            "message_count": self.message_count,
        }


@dataclass(frozen=True)
class BagMetadata:
    """Everything metadata.yaml (version 9) says about a bag."""

    starting_time_ns: int = UNSET_START_NS  # first log time [ns since epoch]
    duration_ns: int = 0  # last - first log time [ns]
    message_count: int = 0
    topics_with_message_count: tuple[TopicInformation, ...] = ()
    relative_file_paths: tuple[str, ...] = ()
    files: tuple[FileInformation, ...] = ()
    storage_identifier: str = "mcap"
    compression_format: str = ""
    compression_mode: str = ""
    custom_data: Mapping[str, str] = field(default_factory=dict)
    ros_distro: str = "jazzy"
    version: int = METADATA_VERSION

    def __post_init__(self) -> None:
        if (
            isinstance(self.version, bool)
            or not isinstance(self.version, int)
            or not 1 <= self.version <= METADATA_VERSION
        ):
            raise BagFormatError(
                f"metadata 'version' must be an integer in "
                f"[1, {METADATA_VERSION}], got {self.version!r}"
            )
        _check_time(self.starting_time_ns, "starting_time")
        _check_time(self.duration_ns, "duration")
        _check_count(self.message_count, "message_count")
        for name in ("storage_identifier", "compression_format", "compression_mode", "ros_distro"):
            if not isinstance(getattr(self, name), str):
                raise BagFormatError(f"metadata field '{name}' must be a string")
        if not all(isinstance(t, TopicInformation) for t in self.topics_with_message_count):
            raise BagFormatError(
                "metadata 'topics_with_message_count' must hold TopicInformation objects"
            )
        if not all(isinstance(f, FileInformation) for f in self.files):
            raise BagFormatError("metadata 'files' must hold FileInformation objects")
        if not all(isinstance(p, str) for p in self.relative_file_paths):
            raise BagFormatError("metadata 'relative_file_paths' must be strings")
        if not all(isinstance(k, str) and isinstance(v, str) for k, v in self.custom_data.items()):
            raise BagFormatError("metadata 'custom_data' must map strings to strings")

    def to_dict(self) -> dict[str, Any]:
        """The map under ``rosbag2_bagfile_information``, keys in rosbag2's order."""
        return {
            "version": self.version,
            "storage_identifier": self.storage_identifier,
            "duration": {"nanoseconds": self.duration_ns},
            "starting_time": {"nanoseconds_since_epoch": self.starting_time_ns},
            "message_count": self.message_count,
            "topics_with_message_count": [t.to_dict() for t in self.topics_with_message_count],
            "compression_format": self.compression_format,
            "compression_mode": self.compression_mode,
            "relative_file_paths": list(self.relative_file_paths),
            "files": [f.to_dict() for f in self.files],
            "custom_data": dict(self.custom_data) if self.custom_data else None,
            "ros_distro": self.ros_distro,
        }

    def topic(self, name: str) -> TopicInformation:
        """The entry of topic ``name`` (KeyError naming it if absent)."""
        for info in self.topics_with_message_count:
            if info.topic_metadata.name == name:
                return info
        raise KeyError(
            f"topic {name!r} not in the bag; topics: "
            f"{[t.topic_metadata.name for t in self.topics_with_message_count]}"
        )


def dump_serialized_metadata(metadata: BagMetadata) -> str:
    """The ``serialized_metadata`` string of the MCAP ``rosbag2`` record (no top key)."""
    return _yamlcpp.dump(metadata.to_dict())


def dump_metadata_yaml(metadata: BagMetadata) -> str:
    """The text of metadata.yaml (top key ``rosbag2_bagfile_information``)."""
    return _yamlcpp.dump({TOP_KEY: metadata.to_dict()})


def _get(node: Mapping[str, Any], key: str, where: str) -> Any:
    if not isinstance(node, Mapping) or key not in node:
        raise BagFormatError(f"metadata: '{where}{key}' is missing")
    return node[key]


def _ns(node: Any, key: str, where: str) -> int:
    value = _get(node, key, where)
    if isinstance(value, Mapping):
        inner = "nanoseconds_since_epoch" if key == "starting_time" else "nanoseconds"
        value = _get(value, inner, f"{where}{key}.")
    if isinstance(value, bool) or not isinstance(value, int):
        raise BagFormatError(f"metadata: '{where}{key}' must be an integer, got {value!r}")
    return min(value, _INT64_MAX)


def _load_yaml(text: str) -> Any:
    """YAML as yaml-cpp-written metadata means it: a plain scalar is text unless it is a
    canonical decimal integer, ``true``/``false`` or a null (yaml-cpp writes the string "42"
    or "yes" unquoted; YAML 1.1 resolvers would turn them into numbers and booleans)."""
    import yaml

    class TextLoader(yaml.SafeLoader):
        pass

    TextLoader.yaml_implicit_resolvers = {}
    TextLoader.add_implicit_resolver(
        "tag:yaml.org,2002:null", re.compile(r"^(?:~|null|Null|NULL|)$"), ["~", "n", "N", ""]
    )
    TextLoader.add_implicit_resolver(
        "tag:yaml.org,2002:bool", re.compile(r"^(?:true|false)$"), ["t", "f"]
    )
    TextLoader.add_implicit_resolver(
        "tag:yaml.org,2002:int", re.compile(r"^-?(?:0|[1-9][0-9]*)$"), list("-0123456789")
    )
    try:
        return yaml.load(text, Loader=TextLoader)  # a SafeLoader: no arbitrary objects
    except yaml.YAMLError as error:
        raise BagFormatError(f"metadata is not valid YAML: {error}") from None


def _text(value: Any) -> str:
    """The text of a scalar that rosbag2 reads as a string (``as<std::string>()``)."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    return value if isinstance(value, str) else str(value)


def parse_metadata_yaml(text: str) -> BagMetadata:
    """Parse metadata.yaml text (or a ``serialized_metadata`` string) of version >= 4.

    Raises
    ------
    BagFormatError
        Not YAML, a required key is missing, or a value has the wrong type.
    """
    root = _load_yaml(text)
    if isinstance(root, Mapping) and TOP_KEY in root:
        root = root[TOP_KEY]
    if not isinstance(root, Mapping):
        raise BagFormatError(f"metadata: no '{TOP_KEY}' map")
    version = _get(root, "version", "")
    if isinstance(version, bool) or not isinstance(version, int) or version < 4:
        raise BagFormatError(f"metadata: unsupported version {version!r} (4..9 are read)")
    for key in (
        "storage_identifier",
        "duration",
        "starting_time",
        "message_count",
        "topics_with_message_count",
        "relative_file_paths",
    ):
        _get(root, key, "")
    topics = []
    for index, entry in enumerate(_get(root, "topics_with_message_count", "") or []):
        where = f"topics_with_message_count[{index}]."
        meta = _get(entry, "topic_metadata", where)
        where += "topic_metadata."
        qos = meta.get("offered_qos_profiles", "") if isinstance(meta, Mapping) else ""
        topics.append(
            TopicInformation(
                topic_metadata=TopicMetadata(
                    name=_get(meta, "name", where),
                    type=_get(meta, "type", where),
                    serialization_format=_get(meta, "serialization_format", where),
                    offered_qos_profiles=tuple(parse_qos_profiles(qos)),
                    type_description_hash=meta.get("type_description_hash", "") or "",
                ),
                message_count=_get(entry, "message_count", where[: -len("topic_metadata.")]),
            )
        )
    files = []
    for index, entry in enumerate(root.get("files") or []):
        where = f"files[{index}]."
        files.append(
            FileInformation(
                path=_text(_get(entry, "path", where)),
                starting_time_ns=_ns(entry, "starting_time", where),
                duration_ns=_ns(entry, "duration", where),
                message_count=_get(entry, "message_count", where),
            )
        )
    custom = root.get("custom_data") or {}
    if not isinstance(custom, Mapping):
        raise BagFormatError(f"metadata: 'custom_data' must be a map, got {custom!r}")
    return BagMetadata(
        version=version,
        storage_identifier=_text(_get(root, "storage_identifier", "")),
        duration_ns=_ns(root, "duration", ""),
        starting_time_ns=_ns(root, "starting_time", ""),
        message_count=_get(root, "message_count", ""),
        topics_with_message_count=tuple(topics),
        compression_format=_text(root.get("compression_format", "")),
        compression_mode=_text(root.get("compression_mode", "")),
        relative_file_paths=tuple(_text(p) for p in _get(root, "relative_file_paths", "") or ()),
        files=tuple(files),
        custom_data={_text(k): _text(v) for k, v in custom.items()},
        ros_distro=_text(root.get("ros_distro", "")),
    )


def read_metadata(bag_dir: str | Path) -> BagMetadata:
    """Parse ``bag_dir/metadata.yaml``."""
    path = Path(bag_dir) / METADATA_FILENAME
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise BagFormatError(
            f"cannot read {path}: {error.strerror} (a bag whose recorder was "
            "killed has none: rebuild it with 'ros2 run delta_bag reindex "
            f"{bag_dir}')"
        ) from None
    return parse_metadata_yaml(text)


def write_metadata(bag_dir: str | Path, metadata: BagMetadata) -> Path:
    """Write ``bag_dir/metadata.yaml`` (atomically: temporary file, then rename)."""
    path = Path(bag_dir) / METADATA_FILENAME
    tmp = path.with_name(f".{METADATA_FILENAME}.tmp")
    tmp.write_text(dump_metadata_yaml(metadata), encoding="utf-8")
    tmp.replace(path)
    return path
