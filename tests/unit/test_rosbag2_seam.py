"""delta_bag.rosbag2, rosbag2_py's API over delta_bag (delta_bag.sequential) or the real one.

- A bag written through the seam's SequentialWriter (rosbag2_py's calls: open, create_topic,
  write with receive and send times, close) is read back, messages, receive and publish times
  identical to what was written, through the seam's SequentialReader, through delta_bag.reader,
  through the mcap library's own reader with mcap_ros2's decoder, and through rosbags when it is
  installed (each an implementation of its own); QoS offers and custom_data come back too.
- The reader's filter, seek and end, the writer's refusals and time range, the extras
  (custom_data after open, a killed writer's bag refused and salvaged).
- The backend choice: DELTA_BAG_BACKEND and whether rosbag2_py imports; with a stand-in
  rosbag2_py module the seam exports that module's classes, and converts QoS through its
  functions.
- The signature check: ``JAZZY`` below is rosbag2_py's Jazzy API for the subset, transcribed
  from ros2/rosbag2's jazzy branch (the pybind11 bindings in rosbag2_py/src/rosbag2_py/
  _storage.cpp, _writer.cpp, _reader.cpp for the keyword names and defaults; the stubs
  rosbag2_py/_storage.pyi, _writer.pyi, _reader.pyi for the attributes and methods). Our
  classes are checked against it with inspect here; where rosbag2_py imports (a sourced
  Jazzy), the table itself is checked against the real classes' pybind11 signatures, so a
  transcription error cannot hide there.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import os
import re
import sys
import types
from pathlib import Path

import pytest
from geometry_msgs.msg import PointStamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

import delta_bag.rosbag2 as seam
from delta_bag import BagIntegrityError, QosProfile, iter_messages, read_bag
from delta_bag import sequential as ours
from delta_bag.errors import BagError, BagExistsError, BagUnsupportedError
from delta_bag.run_record import VERSION_KEY, record_from_custom_data

REQUIRED = inspect.Parameter.empty
T0_NS = 1_700_000_000_000_000_000
STEP_NS = 1_000_000
TYPES = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/joint_states": "sensor_msgs/msg/JointState",
    "/platform_pose": "geometry_msgs/msg/PointStamped",
}
MSG_CLASSES = {"/clock": Clock, "/joint_states": JointState, "/platform_pose": PointStamped}
OFFERS = {
    "/clock": [QosProfile(depth=1, reliability="best_effort")],
    "/joint_states": [QosProfile(depth=10), QosProfile(depth=100, durability="transient_local")],
    "/platform_pose": [],
}
CUSTOM = {VERSION_KEY: "1", "note": "written through delta_bag.rosbag2"}


def message(topic: str, k: int) -> object:
    t_ns = T0_NS + k * STEP_NS
    if topic == "/clock":
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(t_ns, 10**9)
        return msg
    if topic == "/joint_states":
        msg = JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 10**9)
        msg.name = ["joint1", "joint2", "joint3"]
        msg.position = [0.1 * k, -0.2 * k, 0.3 + k]
        msg.velocity = [1.0, 2.0, 3.0 * k]
        return msg
    msg = PointStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 10**9)
    msg.point.x, msg.point.y, msg.point.z = 0.01 * k, -0.02 * k, -1.0 + 1e-4 * k
    return msg


Written = list[tuple[str, bytes, int, int]]  # topic, CDR bytes, receive time, send time


def write_through_seam(path: Path, steps: int = 50, **options) -> Written:
    """Write ``steps`` steps of the three topics with rosbag2_py's calls, as its examples do."""
    writer = seam.SequentialWriter()
    writer.open(
        seam.StorageOptions(uri=str(path), storage_id="mcap", custom_data=dict(CUSTOM), **options),
        seam.ConverterOptions("cdr", "cdr"),
    )
    for name, type_name in TYPES.items():
        writer.create_topic(
            seam.TopicMetadata(
                id=0,
                name=name,
                type=type_name,
                serialization_format="cdr",
                offered_qos_profiles=seam.qos_profiles(OFFERS[name]),
            )
        )
    written: Written = []
    for k in range(steps):
        receive_ns = T0_NS + k * STEP_NS
        for name in TYPES:
            data = serialize_message(message(name, k))
            if name == "/platform_pose" and k % 2:  # the three-argument form: send = receive
                writer.write(name, data, receive_ns)
                written.append((name, data, receive_ns, receive_ns))
            else:
                send_ns = receive_ns - 1000 - k
                writer.write(name, data, receive_ns, send_ns)
                written.append((name, data, receive_ns, send_ns))
    writer.close()
    return written


@pytest.fixture()
def bag(tmp_path: Path) -> tuple[Path, Written]:
    path = tmp_path / "seam_bag"
    return path, write_through_seam(path)


def read_all(reader) -> list[tuple[str, bytes, int]]:
    out = []
    while reader.has_next():
        topic, data, t_ns = reader.read_next()
        out.append((topic, bytes(data), t_ns))
    return out


# ------------------------------------------------------------------------------------------
# written through the seam, read back five ways
# ------------------------------------------------------------------------------------------
def test_the_seam_reader_gives_back_every_message_and_receive_time(bag):
    path, written = bag
    reader = seam.SequentialReader()
    reader.open(seam.StorageOptions(uri=str(path), storage_id="mcap"), seam.ConverterOptions())
    assert read_all(reader) == [(t, d, r) for t, d, r, _ in written]
    topics = {t.name: t for t in reader.get_all_topics_and_types()}
    assert {name: t.type for name, t in topics.items()} == TYPES
    assert {name: seam.offered_qos(t) for name, t in topics.items()} == {
        name: tuple(offers) for name, offers in OFFERS.items()
    }
    assert all(t.serialization_format == "cdr" for t in topics.values())
    assert all(t.type_description_hash.startswith("RIHS01_") for t in topics.values())
    metadata = reader.get_metadata()
    assert metadata.custom_data == CUSTOM
    assert metadata.message_count == len(written)
    assert metadata.starting_time.nanoseconds == T0_NS
    assert metadata.duration.nanoseconds == 49 * STEP_NS
    assert metadata.storage_identifier == "mcap"
    assert metadata.relative_file_paths == ["seam_bag_0.mcap"]
    assert metadata.bag_size == (path / "seam_bag_0.mcap").stat().st_size
    counts = {t.topic_metadata.name: t.message_count for t in metadata.topics_with_message_count}
    assert counts == dict.fromkeys(TYPES, 50)
    definitions = {d.topic_type: d for d in reader.get_all_message_definitions()}
    assert set(definitions) == set(TYPES.values())
    assert all(d.encoding == "ros2msg" for d in definitions.values())
    assert (
        "float64[] position" in definitions["sensor_msgs/msg/JointState"].encoded_message_definition
    )


def test_delta_bag_reader_gives_back_messages_receive_and_send_times(bag):
    path, written = bag
    got = [(m.topic, m.data, m.log_time_ns, m.publish_time_ns) for m in iter_messages(path)]
    assert got == written
    arrays = read_bag(path, ["/joint_states"])["/joint_states"]
    assert arrays["position"][7].tolist() == pytest.approx([0.7, -1.4, 7.3])
    assert arrays["stamp_ns"][7] == T0_NS + 7 * STEP_NS


def test_the_mcap_librarys_reader_gives_back_messages_and_times(bag):
    path, written = bag
    with open(path / "seam_bag_0.mcap", "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        got, decoded = [], []
        for schema, channel, record, msg in reader.iter_decoded_messages(log_time_order=True):
            got.append((channel.topic, bytes(record.data), record.log_time, record.publish_time))
            decoded.append((channel.topic, schema.name, msg))
        summary = reader.get_summary()
    assert got == written
    assert summary is not None and summary.statistics.message_count == len(written)
    for (topic, type_name, msg), (_, data, _, _) in zip(decoded, written):
        assert type_name == TYPES[topic]
        original = deserialize_message(data, MSG_CLASSES[topic])
        if topic == "/joint_states":
            assert list(msg.position) == list(original.position)
            assert msg.header.stamp.nanosec == original.header.stamp.nanosec
        elif topic == "/platform_pose":
            assert (msg.point.x, msg.point.z) == (original.point.x, original.point.z)
        else:
            assert (msg.clock.sec, msg.clock.nanosec) == (
                original.clock.sec,
                original.clock.nanosec,
            )


def test_rosbags_reads_the_bag_if_installed(bag):
    rosbag2 = pytest.importorskip("rosbags.rosbag2", reason="rosbags is not installed")
    typesys = pytest.importorskip("rosbags.typesys")
    path, written = bag
    store = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)
    with rosbag2.Reader(path) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == TYPES
        assert reader.message_count == len(written)
        assert reader.start_time == T0_NS
        got = [(c.topic, bytes(raw), t) for c, t, raw in reader.messages()]
        decoded = [  # PointStamped: rosbags refuses trailing bytes, which rclpy's
            # serialization leaves after some types here (JointState's), and mcap_ros2 ignores
            store.deserialize_cdr(raw, c.msgtype)
            for c, _, raw in reader.messages()
            if c.topic == "/platform_pose"
        ]
    assert got == [(t, d, r) for t, d, r, _ in written]
    assert (decoded[7].point.x, decoded[7].point.z) == pytest.approx((0.07, -1.0 + 7e-4))
    assert decoded[7].header.stamp.nanosec == (T0_NS + 7 * STEP_NS) % 10**9


# ------------------------------------------------------------------------------------------
# reading: filter, seek, end
# ------------------------------------------------------------------------------------------
def test_filter_and_seek_select_as_rosbag2_does(bag):
    path, written = bag
    reader = seam.SequentialReader()
    reader.open_uri(str(path))
    reader.set_filter(seam.StorageFilter(topics=["/clock"]))
    assert [m[0] for m in read_all(reader)] == ["/clock"] * 50
    reader.seek(T0_NS + 40 * STEP_NS)
    reader.set_filter(seam.StorageFilter(regex="/(joint|platform)_.*", exclude_topics=["/clock"]))
    rest = read_all(reader)
    assert [(t, r) for t, _, r in rest] == [
        (t, r) for t, _, r, _ in written if t != "/clock" and r >= T0_NS + 40 * STEP_NS
    ]
    reader.reset_filter()
    reader.seek(0)
    assert len(read_all(reader)) == len(written)
    assert not reader.has_next()
    with pytest.raises(RuntimeError, match="Bag is at end"):
        reader.read_next()


def test_storage_filter_rule():
    rule = ours.StorageFilter(
        topics=["/a"], regex="/b.*", regex_to_exclude="/bad", exclude_topics=["/a"]
    )
    assert [t for t in ["/a", "/b1", "/bad", "/c", "/b"] if rule.selects(t)] == ["/b1", "/b"]
    assert ours.StorageFilter().selects("/anything")
    assert ours.StorageFilter(regex="/b").selects("/b") and not ours.StorageFilter(
        regex="/b"
    ).selects("/bb")
    events = ours.StorageFilter(topics=["/x"], services_events=["/s/_service_event"])
    assert events.selects("/x") and events.selects("/s/_service_event")
    assert not events.selects("/t/_service_event")
    assert ours.StorageFilter(services_events=["/s/_service_event"]).selects("/x")


def test_calls_out_of_order_raise_runtime_errors(tmp_path):
    reader = ours.SequentialReader()
    with pytest.raises(RuntimeError, match="not open"):
        reader.has_next()
    writer = ours.SequentialWriter()
    topic = ours.TopicMetadata(0, "/a", "std_msgs/msg/String", "cdr")
    with pytest.raises(RuntimeError, match="not open"):
        writer.create_topic(topic)
    writer.open(ours.StorageOptions(uri=str(tmp_path / "b")), ours.ConverterOptions())
    with pytest.raises(BagError, match="Call create_topic"):
        writer.write("/a", b"\x00\x01\x00\x00", 1)
    writer.create_topic(topic)
    writer.create_topic(topic)  # a known topic again: nothing happens, as in rosbag2
    writer.close()
    writer.close()
    with pytest.raises(RuntimeError, match="not open"):
        writer.write("/a", b"\x00\x01\x00\x00", 1)


# ------------------------------------------------------------------------------------------
# writing: options, refusals, time range, compression
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("options", "converter", "words"),
    [
        ({"storage_id": "sqlite3"}, ("", ""), "storage_id 'sqlite3'"),
        ({"storage_preset_profile": "resilient"}, ("", ""), "storage_preset_profile"),
        ({"max_bagfile_size": 1 << 20}, ("", ""), "max_bagfile_size"),
        ({"max_bagfile_duration": 10}, ("", ""), "max_bagfile_duration"),
        ({"snapshot_mode": True}, ("", ""), "snapshot_mode"),
        ({"storage_config_uri": "mcap.yaml"}, ("", ""), "storage_config_uri"),
        ({}, ("cdr", "json"), "serialization conversion"),
    ],
)
def test_what_is_not_implemented_is_refused_at_open(tmp_path, options, converter, words):
    writer = ours.SequentialWriter()
    with pytest.raises(BagUnsupportedError, match=re.escape(words)):
        writer.open(
            ours.StorageOptions(uri=str(tmp_path / "b"), **options),
            ours.ConverterOptions(*converter),
        )
    assert not (tmp_path / "b").exists()


def test_an_existing_directory_is_refused(tmp_path):
    (tmp_path / "b").mkdir()
    with pytest.raises(BagExistsError, match="Bag directory already exists"):
        ours.SequentialWriter().open(
            ours.StorageOptions(uri=str(tmp_path / "b")), ours.ConverterOptions()
        )


def test_start_and_end_time_drop_writes_outside_the_range(tmp_path):
    path = tmp_path / "ranged"
    written = write_through_seam(
        path, 20, start_time_ns=T0_NS + 5 * STEP_NS, end_time_ns=T0_NS + 9 * STEP_NS
    )
    kept = [w for w in written if T0_NS + 5 * STEP_NS <= w[2] <= T0_NS + 9 * STEP_NS]
    got = [(m.topic, m.data, m.log_time_ns, m.publish_time_ns) for m in iter_messages(path)]
    assert got == kept and len(kept) == 15


def test_zstd_fast_profile_writes_zstd_chunks(tmp_path):
    path = tmp_path / "zstd"
    written = write_through_seam(path, 30, storage_preset_profile="zstd_fast")
    with open(path / "zstd_0.mcap", "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
    assert [(m.topic, m.data) for m in iter_messages(path)] == [(t, d) for t, d, _, _ in written]


# ------------------------------------------------------------------------------------------
# delta_bag's extras
# ------------------------------------------------------------------------------------------
def test_custom_data_added_before_close_carries_the_run_record(tmp_path):
    record = {
        "delta.run_record": (
            '{"record_version": 1, "controller_interface_version": 1, "scenario": "s", '
            '"mode": "lockstep", "duration_s": 1.0, "controllers": {}, "parameters": {}, '
            '"options": {}, "source": "announced"}'
        )
    }
    writer = ours.SequentialWriter()
    writer.open(
        ours.StorageOptions(uri=str(tmp_path / "b"), custom_data={VERSION_KEY: "1"}),
        ours.ConverterOptions(),
    )
    writer.update_custom_data(record)
    writer.close()
    reader = ours.SequentialReader()
    reader.open_uri(str(tmp_path / "b"))
    custom = reader.get_metadata().custom_data
    assert custom == {VERSION_KEY: "1", **record}
    parsed = record_from_custom_data(custom)
    assert parsed is not None and parsed.scenario == "s" and parsed.source == "announced"


def test_a_killed_writers_bag_is_refused_then_salvaged(tmp_path):
    path = tmp_path / "killed"
    writer = ours.SequentialWriter(chunk_size=4096)
    writer.open(ours.StorageOptions(uri=str(path)), ours.ConverterOptions("cdr", "cdr"))
    writer.create_topic(ours.TopicMetadata(0, "/joint_states", TYPES["/joint_states"], "cdr"))
    sent = []
    for k in range(300):
        data = serialize_message(message("/joint_states", k))
        writer.write("/joint_states", data, T0_NS + k * STEP_NS)
        sent.append(data)
    durable = writer.durable_message_count
    assert 0 < durable < 300
    writer.abandon()  # what a SIGKILL leaves: no summary, no metadata.yaml
    assert writer.closed
    with pytest.raises(BagIntegrityError):
        ours.SequentialReader().open_uri(str(path))
    reader = ours.SequentialReader(salvage=True)
    reader.open_uri(str(path))
    assert not reader.integrity.ok
    assert [d for _, d, _ in read_all(reader)] == sent[:durable]


# ------------------------------------------------------------------------------------------
# the backend choice
# ------------------------------------------------------------------------------------------
def _importer(available: bool):
    def load(name: str) -> types.ModuleType:
        if not available:
            raise ModuleNotFoundError(f"No module named {name!r}")
        return types.ModuleType(name)

    return load


@pytest.mark.parametrize(
    ("env", "available", "expected"),
    [
        ({}, False, "delta_bag"),
        ({}, True, "rosbag2_py"),
        ({"DELTA_BAG_BACKEND": "auto"}, True, "rosbag2_py"),
        ({"DELTA_BAG_BACKEND": "delta_bag"}, True, "delta_bag"),
        ({"DELTA_BAG_BACKEND": "rosbag2_py"}, True, "rosbag2_py"),
    ],
)
def test_the_backend_is_rosbag2_py_when_it_imports(env, available, expected):
    assert seam.choose_backend(env, _importer(available)) == expected


def test_a_forced_backend_that_cannot_be_had_is_an_error():
    with pytest.raises(BagError, match="rosbag2_py does not import"):
        seam.choose_backend({"DELTA_BAG_BACKEND": "rosbag2_py"}, _importer(False))
    with pytest.raises(BagError, match="expected one of"):
        seam.choose_backend({"DELTA_BAG_BACKEND": "sqlite"}, _importer(True))


def test_this_process_backend_matches_whether_rosbag2_py_imports():
    try:
        importlib.import_module("rosbag2_py")
        real = True
    except ImportError:
        real = False
    forced = os.environ.get("DELTA_BAG_BACKEND", "")
    expected = (
        forced if forced in ("rosbag2_py", "delta_bag") else ("rosbag2_py" if real else "delta_bag")
    )
    assert expected == seam.BACKEND
    assert seam.implementation().__name__ == (
        "rosbag2_py" if expected == "rosbag2_py" else "delta_bag.sequential"
    )
    if expected == "delta_bag":
        assert seam.SequentialWriter is ours.SequentialWriter


def test_with_rosbag2_py_the_seam_exports_its_classes_and_converts_qos(monkeypatch):
    """A stand-in rosbag2_py module: the exported names are its objects; qos_profiles hands the
    version-9 YAML to its to_rclcpp_qos_vector, offered_qos reads its rclpy QoSProfiles."""
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy

    fake = types.ModuleType("rosbag2_py")
    for name in seam.API:
        setattr(fake, name, type(name, (), {}))
    calls = []
    fake.to_rclcpp_qos_vector = lambda text, version: calls.append((text, version)) or ["q1", "q2"]
    rclpy_qos = QoSProfile(
        depth=7,
        reliability=ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
        deadline=Duration(seconds=1, nanoseconds=5),
        lifespan=Duration(seconds=2),
        liveliness=LivelinessPolicy.MANUAL_BY_TOPIC,
        liveliness_lease_duration=Duration(nanoseconds=2**63 - 1),
    )
    fake.convert_rclcpp_qos_to_rclpy_qos = lambda qos: rclpy_qos
    monkeypatch.setitem(sys.modules, "rosbag2_py", fake)
    monkeypatch.setattr(seam, "backend", lambda: "rosbag2_py")
    assert seam.BACKEND == "rosbag2_py"
    for name in seam.API:
        assert getattr(seam, name) is getattr(fake, name)
    offers = OFFERS["/joint_states"]
    assert seam.qos_profiles(offers) == ["q1", "q2"]
    ((text, version),) = calls
    assert version == 9 and "durability: transient_local" in text and "depth: 100" in text
    topic = types.SimpleNamespace(offered_qos_profiles=["an rclcpp QoS"])
    (profile,) = seam.offered_qos(topic)
    assert profile == QosProfile(
        depth=7,
        reliability="best_effort",
        durability="transient_local",
        deadline_ns=1_000_000_005,
        lifespan_ns=2_000_000_000,
        liveliness="manual_by_topic",
    )


# ------------------------------------------------------------------------------------------
# rosbag2_py's Jazzy signatures
# ------------------------------------------------------------------------------------------
JAZZY: dict[str, list[tuple[str, object]]] = {
    # class -> constructor parameters (name, default or REQUIRED), _storage.cpp's pybind11::arg
    "ConverterOptions": [("input_serialization_format", ""), ("output_serialization_format", "")],
    "StorageOptions": [
        ("uri", REQUIRED),
        ("storage_id", ""),
        ("max_bagfile_size", 0),
        ("max_bagfile_duration", 0),
        ("max_cache_size", 0),
        ("storage_preset_profile", ""),
        ("storage_config_uri", ""),
        ("snapshot_mode", False),
        ("start_time_ns", -1),
        ("end_time_ns", -1),
        ("custom_data", {}),
    ],
    "StorageFilter": [
        ("topics", []),
        ("services_events", []),
        ("regex", ""),
        ("exclude_topics", []),
        ("exclude_service_events", []),
        ("regex_to_exclude", ""),
    ],
    "TopicMetadata": [
        ("id", REQUIRED),
        ("name", REQUIRED),
        ("type", REQUIRED),
        ("serialization_format", REQUIRED),
        ("offered_qos_profiles", []),
        ("type_description_hash", ""),
    ],
    "MessageDefinition": [
        ("topic_type", REQUIRED),
        ("encoding", REQUIRED),
        ("encoded_message_definition", REQUIRED),
        ("type_hash", REQUIRED),
    ],
}
JAZZY_METHODS = {
    # class -> method -> positional argument counts accepted (_writer.pyi, _reader.pyi)
    "SequentialWriter": {"open": {2}, "create_topic": {1}, "write": {3, 4}, "close": {0}},
    "SequentialReader": {
        "open": {2},
        "open_uri": {1},
        "has_next": {0},
        "read_next": {0},
        "get_metadata": {0},
        "get_all_topics_and_types": {0},
        "get_all_message_definitions": {0},
        "set_filter": {1},
        "reset_filter": {0},
        "seek": {1},
    },
}
JAZZY_BAG_METADATA = [  # BagMetadata's attributes (_storage.pyi)
    "version",
    "bag_size",
    "storage_identifier",
    "relative_file_paths",
    "files",
    "duration",
    "starting_time",
    "message_count",
    "topics_with_message_count",
    "compression_format",
    "compression_mode",
    "custom_data",
    "ros_distro",
]


def _parameters(cls: type) -> list[tuple[str, object]]:
    """(name, default or REQUIRED) of a dataclass constructor, without keyword-only extras."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    out = []
    for p in inspect.signature(cls).parameters.values():
        if p.kind is p.KEYWORD_ONLY:
            continue  # delta_bag's own extras
        factory = fields[p.name].default_factory
        out.append((p.name, factory() if factory is not dataclasses.MISSING else p.default))
    return out


@pytest.mark.parametrize("name", sorted(JAZZY))
def test_our_constructors_have_jazzys_names_order_and_defaults(name):
    cls = getattr(ours, name)
    assert _parameters(cls) == JAZZY[name]
    assert [f.name for f in dataclasses.fields(cls)] == [n for n, _ in JAZZY[name]]  # attributes


def _accepts(method, count: int) -> bool:
    try:
        inspect.signature(method).bind(*range(count))
    except TypeError:
        return False
    return True


@pytest.mark.parametrize("name", sorted(JAZZY_METHODS))
def test_our_writer_and_reader_have_jazzys_methods(name):
    cls = getattr(ours, name)
    assert _accepts(cls, 0) and not _accepts(cls, 1)  # SequentialWriter(), SequentialReader()
    instance = cls()
    for method, counts in JAZZY_METHODS[name].items():
        assert callable(getattr(instance, method, None)), f"{name}.{method}"
        for count in range(6):
            assert _accepts(getattr(instance, method), count) == (count in counts), (method, count)


def test_our_metadata_has_jazzys_attributes():
    assert [f.name for f in dataclasses.fields(ours.BagMetadata)] == JAZZY_BAG_METADATA


def _split_top_level(text: str) -> list[str]:
    parts, depth, current = [], 0, ""
    for char in text:
        if char in "[(":
            depth += 1
        elif char in "])":
            depth -= 1
        if char == "," and depth == 0:
            parts.append(current.strip())
            current = ""
        else:
            current += char
    return [*parts, current.strip()] if current.strip() else parts


def pybind_parameters(doc: str) -> list[tuple[str, object]]:
    """(name, default or REQUIRED) from a pybind11 signature line
    ``__init__(self: T, uri: str, storage_id: str = '', ...) -> None``."""
    inner = doc.strip().splitlines()[0]
    inner = inner[inner.index("(") + 1 : inner.rindex(")")]
    out = []
    for part in _split_top_level(inner)[1:]:  # without self
        name, _, rest = part.partition(":")
        default = REQUIRED
        if " = " in rest:
            text = rest.split(" = ", 1)[1].strip()
            default = {"''": "", "[]": [], "{}": {}, "False": False, "True": True}.get(text, text)
            if isinstance(default, str) and re.fullmatch(r"-?\d+", default):
                default = int(default)
        out.append((name.strip(), default))
    return out


def test_the_signature_parser_reads_a_pybind11_line():
    line = (
        "__init__(self: rosbag2_py._storage.StorageOptions, uri: str, storage_id: str = '', "
        "max_bagfile_size: int = 0, end_time_ns: int = -1, custom_data: Dict[str, str] = {}, "
        "snapshot_mode: bool = False) -> None\n"
    )
    assert pybind_parameters(line) == [
        ("uri", REQUIRED),
        ("storage_id", ""),
        ("max_bagfile_size", 0),
        ("end_time_ns", -1),
        ("custom_data", {}),
        ("snapshot_mode", False),
    ]


@pytest.mark.parametrize("name", sorted(JAZZY))
def test_the_table_matches_the_real_rosbag2_py_where_it_imports(name):
    real = pytest.importorskip("rosbag2_py", reason="no rosbag2_py here (not a sourced Jazzy)")
    doc = getattr(real, name).__init__.__doc__
    assert pybind_parameters(doc) == JAZZY[name]
    for method in JAZZY_METHODS.get(name, {}):
        assert hasattr(getattr(real, name), method)


@pytest.mark.parametrize("name", sorted(JAZZY_METHODS))
def test_the_real_writer_and_reader_have_the_tables_methods(name):
    real = pytest.importorskip("rosbag2_py", reason="no rosbag2_py here (not a sourced Jazzy)")
    cls = getattr(real, name)
    missing = [m for m in JAZZY_METHODS[name] if not hasattr(cls, m)]
    assert not missing
    metadata = real.BagMetadata()
    assert all(hasattr(metadata, a) for a in JAZZY_BAG_METADATA)


def test_bags_cross_between_the_real_rosbag2_py_and_ours(tmp_path):
    """Where rosbag2_py imports: its writer's bag reads with ours, ours with its reader."""
    real = pytest.importorskip("rosbag2_py", reason="no rosbag2_py here (not a sourced Jazzy)")
    sent = [serialize_message(message("/joint_states", k)) for k in range(20)]
    for writers, readers, name in ((real, ours, "real_bag"), (ours, real, "our_bag")):
        writer = writers.SequentialWriter()
        writer.open(
            writers.StorageOptions(uri=str(tmp_path / name), storage_id="mcap"),
            writers.ConverterOptions("cdr", "cdr"),
        )
        writer.create_topic(
            writers.TopicMetadata(0, "/joint_states", TYPES["/joint_states"], "cdr")
        )
        for k, data in enumerate(sent):
            writer.write("/joint_states", data, T0_NS + k * STEP_NS)
        writer.close()
        reader = readers.SequentialReader()
        reader.open(
            readers.StorageOptions(uri=str(tmp_path / name), storage_id="mcap"),
            readers.ConverterOptions("", ""),
        )
        assert [t.name for t in reader.get_all_topics_and_types()] == ["/joint_states"]
        assert read_all(reader) == [
            ("/joint_states", d, T0_NS + k * STEP_NS) for k, d in enumerate(sent)
        ]
