"""BagWriter -> MCAP -> read_bag: layout, mcap's validating reader, and value round trips.

Messages are real ROS messages serialized by rclpy.serialization; the expected arrays are
built from the Python message objects, independently of the bag code.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import PointStamped
from mcap.reader import NonSeekingReader, make_reader
from mcap_ros2._dynamic import generate_dynamic
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from delta_bag import BagError, BagExistsError, BagWriter, QosProfile, read_bag
from delta_bag.metadata import parse_metadata_yaml
from delta_bag.writer import DEFAULT_CHUNK_SIZE

TYPES = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/joint_states": "sensor_msgs/msg/JointState",
    "/joint_reference": "trajectory_msgs/msg/JointTrajectory",
    "/platform_pose": "geometry_msgs/msg/PointStamped",
    "/joint1/effort_command": "sensor_msgs/msg/JointState",
    "/robot_markers": "visualization_msgs/msg/MarkerArray",
}
STEP_NS = 1_000_000
T0_NS = 1_700_000_000_000_000_000


def stamp(ns: int) -> Time:
    return Time(sec=ns // 10**9, nanosec=ns % 10**9)


def messages_at(k: int) -> dict[str, object]:
    """The synthetic messages of step k (values are simple functions of k)."""
    t = stamp(k * STEP_NS)
    js = JointState()
    js.header.stamp, js.header.frame_id = t, "base"
    js.name = ["joint1", "joint2", "joint3"]
    js.position = [0.1 * k, -0.2 * k, 0.3 + k]
    js.velocity = [1.0, 2.0, 3.0 * k]
    js.effort = [k * 1e-3, 0.0, -k * 1e-3]
    ref = JointTrajectory()
    ref.header.stamp = t
    ref.joint_names = ["joint1", "joint2", "joint3"]
    ref.points = [
        JointTrajectoryPoint(
            positions=[k, 2.0 * k, 3.0 * k],
            velocities=[0.5, 0.25, k],
            accelerations=[-1.0, 0.0, k],
            time_from_start=Duration(sec=0, nanosec=k),
        )
    ]
    pose = PointStamped()
    pose.header.stamp = t
    pose.point.x, pose.point.y, pose.point.z = 0.01 * k, -0.02 * k, -1.0 + 1e-4 * k
    effort = JointState()
    effort.header.stamp = t
    effort.name, effort.effort = ["joint1"], [7.5 * k]
    markers = MarkerArray(markers=[Marker(id=i) for i in range(k % 4)])
    return {
        "/clock": Clock(clock=t),
        "/joint_states": js,
        "/joint_reference": ref,
        "/platform_pose": pose,
        "/joint1/effort_command": effort,
        "/robot_markers": markers,
    }


def write_bag(path, steps: int, **kwargs) -> dict[str, list[bytes]]:
    """Write ``steps`` steps; returns the bytes written per topic."""
    written: dict[str, list[bytes]] = {topic: [] for topic in TYPES}
    with BagWriter(path, **kwargs) as bag:
        for topic, type_name in TYPES.items():
            bag.add_topic(topic, type_name, [QosProfile(history="unknown", depth=0)])
        for k in range(steps):
            for topic, msg in messages_at(k).items():
                data = serialize_message(msg)
                bag.write(topic, data, T0_NS + k * STEP_NS, T0_NS + k * STEP_NS + 17)
                written[topic].append(data)
    return written


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("bags") / "run1"
    written = write_bag(path, 300)
    return path, written


def test_directory_layout(bag):
    path, _ = bag
    assert sorted(p.name for p in path.iterdir()) == ["metadata.yaml", "run1_0.mcap"]


def test_existing_directory_is_refused(tmp_path):
    target = tmp_path / "taken"
    target.mkdir()
    with pytest.raises(BagExistsError, match="taken"):
        BagWriter(target)
    afile = tmp_path / "afile"
    afile.write_text("x")
    with pytest.raises(BagExistsError, match="afile"):
        BagWriter(afile)
    assert afile.read_text() == "x"


@pytest.mark.parametrize(
    "kwargs,field",
    [
        ({"storage_name": "sqlite3"}, "storage_name"),
        ({"compression": "lz4"}, "compression"),
        ({"chunk_size": 10}, "chunk_size"),
        ({"max_chunk_span_ns": 0}, "max_chunk_span_ns"),
        ({"max_chunk_span_ns": 0.1}, "max_chunk_span_ns"),
    ],
)
def test_bad_options_are_refused_by_name(tmp_path, kwargs, field):
    with pytest.raises(BagError, match=field):
        BagWriter(tmp_path / "b", **kwargs)


def test_validating_reader_accepts_the_file_and_statistics_count_every_message(bag):
    path, written = bag
    with open(path / "run1_0.mcap", "rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        header = reader.get_header()
        summary = reader.get_summary()
        messages = list(reader.iter_messages(log_time_order=False))
    assert header.profile == "ros2"
    assert summary is not None and summary.statistics is not None
    stats = summary.statistics
    total = sum(len(v) for v in written.values())
    assert stats.message_count == total == len(messages)
    by_channel = {summary.channels[cid].topic: n for cid, n in stats.channel_message_counts.items()}
    assert by_channel == {topic: len(v) for topic, v in written.items()}
    assert stats.channel_count == len(TYPES)
    assert stats.schema_count == len(set(TYPES.values()))  # one schema per type
    assert stats.message_start_time == T0_NS
    assert stats.message_end_time == T0_NS + 299 * STEP_NS
    assert stats.metadata_count == 2  # rosbag2 record at open and at close
    # the messages hold exactly the bytes written, in order per topic
    got = {topic: [] for topic in TYPES}
    for _schema, channel, message in messages:
        got[channel.topic].append(message.data)
    assert got == written
    # the non-seeking reader walks every record and checks chunk CRCs too
    with open(path / "run1_0.mcap", "rb") as stream:
        assert sum(1 for _ in NonSeekingReader(stream, validate_crcs=True).iter_messages()) == total


def test_schemas_and_channels_are_rosbag2s(bag):
    path, _ = bag
    with open(path / "run1_0.mcap", "rb") as stream:
        summary = make_reader(stream).get_summary()
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        assert schema.name == TYPES[channel.topic]
        assert schema.encoding == "ros2msg"
        assert channel.message_encoding == "cdr"
        assert set(channel.metadata) == {"offered_qos_profiles", "topic_type_hash"}
        assert channel.metadata["topic_type_hash"].startswith("RIHS01_")
        qos = yaml.safe_load(channel.metadata["offered_qos_profiles"])
        assert qos == [QosProfile(history="unknown", depth=0).to_dict()]
        # every schema is a ros2msg definition mcap_ros2 can build a decoder from
        assert schema.name in generate_dynamic(schema.name, schema.data.decode())
    text = summary.schemas[
        next(c.schema_id for c in summary.channels.values() if c.topic == "/joint_states")
    ].data.decode()
    assert "MSG: std_msgs/Header" in text and "MSG: builtin_interfaces/Time" in text


def test_rosbag2_metadata_record_is_the_metadata_yaml_map(bag):
    path, _ = bag
    with open(path / "run1_0.mcap", "rb") as stream:
        records = [m for m in make_reader(stream).iter_metadata() if m.name == "rosbag2"]
    assert len(records) == 2 and all(set(r.metadata) == {"serialized_metadata"} for r in records)
    first = yaml.safe_load(records[0].metadata["serialized_metadata"])
    last = yaml.safe_load(records[-1].metadata["serialized_metadata"])
    on_disk = yaml.safe_load((path / "metadata.yaml").read_text())
    assert "rosbag2_bagfile_information" not in last  # rosbag2 stores the map itself
    assert last == on_disk["rosbag2_bagfile_information"]
    assert first["message_count"] == 0 and first["starting_time"] == {
        "nanoseconds_since_epoch": 2**63 - 1
    }
    assert parse_metadata_yaml(records[-1].metadata["serialized_metadata"]).message_count == 1800


def test_round_trip_values(bag):
    path, _ = bag
    data = read_bag(path)
    assert list(data) == list(TYPES)
    n = 300
    ks = np.arange(n)
    ns = ks * STEP_NS
    for _topic, series in data.items():
        assert len(series) == n
        np.testing.assert_array_equal(series.log_time_ns, T0_NS + ns)
        np.testing.assert_array_equal(series.publish_time_ns, T0_NS + ns + 17)
    js = data["/joint_states"]
    assert js.type == "sensor_msgs/msg/JointState"
    assert js["name"] == ["joint1", "joint2", "joint3"] and js["frame_id"] == "base"
    np.testing.assert_array_equal(js["stamp_ns"], ns)
    np.testing.assert_allclose(js["stamp_s"], ns / 1e9, rtol=0, atol=1e-15)
    expected = np.array([messages_at(k)["/joint_states"].position for k in range(n)])
    np.testing.assert_array_equal(js["position"], expected)
    np.testing.assert_array_equal(js["velocity"][:, 2], 3.0 * ks)
    np.testing.assert_array_equal(js["effort"][:, 0], ks * 1e-3)
    ref = data["/joint_reference"]
    assert ref["joint_names"] == ["joint1", "joint2", "joint3"]
    np.testing.assert_array_equal(ref["positions"], np.stack([ks, 2.0 * ks, 3.0 * ks], axis=1))
    np.testing.assert_array_equal(ref["velocities"][:, 2], ks)
    np.testing.assert_array_equal(ref["accelerations"][:, 0], -1.0)
    np.testing.assert_array_equal(ref["time_from_start_s"], ks * 1e-9)
    pose = data["/platform_pose"]
    assert pose["point"].shape == (n, 3)
    np.testing.assert_array_equal(pose["point"][:, 0], 0.01 * ks)
    np.testing.assert_array_equal(pose["point"][:, 2], -1.0 + 1e-4 * ks)
    np.testing.assert_array_equal(data["/clock"]["clock_ns"], ns)
    eff = data["/joint1/effort_command"]
    assert eff["position"].shape == (n, 0) and eff["name"] == ["joint1"]
    np.testing.assert_array_equal(eff["effort"][:, 0], 7.5 * ks)
    np.testing.assert_array_equal(data["/robot_markers"]["marker_count"], ks % 4)


def test_topic_selection_and_unknown_topic(bag):
    path, _ = bag
    data = read_bag(path, topics=["/platform_pose"])
    assert list(data) == ["/platform_pose"]
    with pytest.raises(KeyError, match="/nope"):
        read_bag(path, topics=["/nope"])


def test_bare_mcap_file_reads_like_the_directory(bag):
    path, _ = bag
    whole = read_bag(path, topics=["/joint_states"])["/joint_states"]
    bare = read_bag(path / "run1_0.mcap", topics=["/joint_states"])["/joint_states"]
    np.testing.assert_array_equal(whole["position"], bare["position"])
    np.testing.assert_array_equal(whole.log_time_ns, bare.log_time_ns)


def test_ragged_arrays_are_nan_padded(tmp_path):
    with BagWriter(tmp_path / "r") as bag:
        bag.add_topic("/j", "sensor_msgs/msg/JointState")
        for k, position in enumerate([[1.0], [1.0, 2.0, 3.0], []]):
            bag.write("/j", serialize_message(JointState(position=position)), k)
    position = read_bag(tmp_path / "r")["/j"]["position"]
    np.testing.assert_array_equal(
        position, [[1.0, np.nan, np.nan], [1.0, 2.0, 3.0], [np.nan, np.nan, np.nan]]
    )


def test_zstd_chunks_and_many_chunks(tmp_path):
    written = write_bag(tmp_path / "z", 400, compression="zstd", chunk_size=4096)
    with open(tmp_path / "z" / "z_0.mcap", "rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        summary = reader.get_summary()
        count = sum(1 for _ in reader.iter_messages())
    assert summary.statistics.chunk_count == len(summary.chunk_indexes) > 10
    assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
    assert count == sum(len(v) for v in written.values())
    data = read_bag(tmp_path / "z", topics=["/joint_states"])
    np.testing.assert_array_equal(data["/joint_states"]["position"][:, 2], 0.3 + np.arange(400))


def test_default_is_uncompressed_768_kib_chunks(bag):
    path, _ = bag
    assert DEFAULT_CHUNK_SIZE == 768 * 1024
    with open(path / "run1_0.mcap", "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert {c.compression for c in summary.chunk_indexes} == {""}
    assert all(c.uncompressed_size <= DEFAULT_CHUNK_SIZE + 4096 for c in summary.chunk_indexes)


def test_unknown_topic_write_and_type_clash_are_refused(tmp_path):
    with BagWriter(tmp_path / "u") as bag:
        bag.add_topic("/a", "std_msgs/msg/String")
        assert bag.add_topic("/a", "std_msgs/msg/String") == bag.add_topic(
            "/a", "std_msgs/msg/String"
        )
        with pytest.raises(BagError, match="/b"):
            bag.write("/b", b"\x00\x01\x00\x00", 0)
        with pytest.raises(BagError, match="std_msgs/msg/String"):
            bag.add_topic("/a", "std_msgs/msg/Int32")
    with pytest.raises(BagError, match="closed"):
        bag.add_topic("/c", "std_msgs/msg/String")


SPAN_NS = 100_000_000  # the recorder's default budget, 0.1 s


def _write_steps(bag: BagWriter, steps: int, watch: list[int]) -> None:
    """Three small messages per 1 ms step; after each write, how much log time is at risk."""
    for topic, type_name in (
        ("/clock", TYPES["/clock"]),
        ("/joint_states", TYPES["/joint_states"]),
    ):
        bag.add_topic(topic, type_name)
    bag.add_topic("/joint1/effort_command", TYPES["/joint1/effort_command"])
    log_times: list[int] = []
    for k in range(steps):
        t = k * STEP_NS
        for topic, msg in messages_at(k).items():
            if topic in ("/clock", "/joint_states", "/joint1/effort_command"):
                bag.write(topic, serialize_message(msg), t)
                log_times.append(t)
                at_risk = log_times[bag.durable_message_count :]
                durable_last = (
                    log_times[bag.durable_message_count - 1] if bag.durable_message_count else None
                )
                # the log time the messages not yet in the file span, from the last one in it
                watch.append(
                    at_risk[-1] - (durable_last if durable_last is not None else at_risk[0])
                )


def test_chunks_close_on_the_log_time_budget(tmp_path):
    watch: list[int] = []
    with BagWriter(tmp_path / "budget", max_chunk_span_ns=SPAN_NS) as bag:
        _write_steps(bag, 2000, watch)
    assert max(watch) < SPAN_NS and max(watch) >= SPAN_NS - 2 * STEP_NS  # tight, never over
    with open(tmp_path / "budget" / "budget_0.mcap", "rb") as stream:
        chunks = make_reader(stream, validate_crcs=True).get_summary().chunk_indexes
    # every chunk spans less than the budget from the end of the one before it
    assert chunks[0].message_end_time - chunks[0].message_start_time < SPAN_NS
    for before, after in zip(chunks, chunks[1:]):
        assert after.message_end_time - before.message_end_time < SPAN_NS
    assert len(chunks) == 21  # 2 s of steps: the first chunk 100 steps, then 99 each
    assert all(c.uncompressed_size < DEFAULT_CHUNK_SIZE // 2 for c in chunks)  # not the bytes
    # the byte budget alone (rosbag2's) leaves far more at risk: the same steps in one chunk
    watch = []
    with BagWriter(tmp_path / "bytes") as bag:
        _write_steps(bag, 2000, watch)
    assert max(watch) == 1999 * STEP_NS


def test_a_sigkilled_writer_loses_less_than_its_log_time_budget(tmp_path):
    import subprocess
    import sys
    import textwrap

    bag_dir = tmp_path / "killed"
    script = textwrap.dedent(f"""
        import os, signal
        from rclpy.serialization import serialize_message
        from sensor_msgs.msg import JointState
        from delta_bag import BagWriter
        bag = BagWriter({str(bag_dir)!r}, max_chunk_span_ns={SPAN_NS})
        bag.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        for k in range(2345):
            msg = JointState(name=["joint1"], position=[float(k)])
            bag.write("/joint_states", serialize_message(msg), k * 1_000_000)
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=120)
    assert result.returncode == -9, result.stderr
    kept = read_bag(bag_dir, salvage=True)["/joint_states"]
    lost_ns = 2344 * STEP_NS - int(kept.log_time_ns[-1])
    print(f"SIGKILLed writer: {2345 - len(kept)} of 2345 steps lost, {lost_ns / 1e9:.3f} s")
    assert 0 <= lost_ns < SPAN_NS and 2345 - len(kept) == lost_ns // STEP_NS
    np.testing.assert_array_equal(kept["position"][:, 0], np.arange(len(kept)))


def test_custom_data_added_before_close_is_in_the_metadata_and_the_file(tmp_path):
    """A record known only at the end (a by-hand run's, built from the announcements) goes into
    metadata.yaml and the MCAP file's rosbag2 record; once closed the bag refuses a change."""
    from delta_bag import BagError, BagWriter
    from delta_bag.metadata import read_metadata

    bag = BagWriter(tmp_path / "bag", custom_data={"a": "1"})
    bag.update_custom_data({"b": 2})
    bag.close()
    assert read_metadata(tmp_path / "bag").custom_data == {"a": "1", "b": "2"}
    with pytest.raises(BagError, match="closed"):
        bag.update_custom_data({"c": "3"})
