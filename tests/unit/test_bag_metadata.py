"""metadata.yaml, version 9, field by field against docs/model.md section 7 and rosbag2's
yaml-cpp output, and the parse / dump round trip."""

from __future__ import annotations

import re

import pytest
import yaml
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from delta_bag import BagWriter, QosProfile
from delta_bag.errors import BagFormatError
from delta_bag.metadata import (
    BagMetadata,
    FileInformation,
    TopicInformation,
    TopicMetadata,
    dump_metadata_yaml,
    parse_metadata_yaml,
    read_metadata,
)

TOP_KEYS = [
    "version",
    "storage_identifier",
    "duration",
    "starting_time",
    "message_count",
    "topics_with_message_count",
    "compression_format",
    "compression_mode",
    "relative_file_paths",
    "files",
    "custom_data",
    "ros_distro",
]
TOPIC_KEYS = [
    "name",
    "type",
    "serialization_format",
    "offered_qos_profiles",
    "type_description_hash",
]
QOS_KEYS = [
    "history",
    "depth",
    "reliability",
    "durability",
    "deadline",
    "lifespan",
    "liveliness",
    "liveliness_lease_duration",
    "avoid_ros_namespace_conventions",
]
INFINITE = {"sec": 9223372036, "nsec": 854775807}

# A complete metadata.yaml as Jazzy's rosbag2 (yaml-cpp 0.8.0) lays it out, written by hand. The
# empty offered_qos_profiles of /silent: yaml-cpp opens a block sequence after "key:" with a
# newline, and EmitEndSeq, finding no child, forces flow style and writes "[]" at the
# sequence's own column (src/emitter.cpp), two columns deeper than its key.
EXPECTED_TEXT = """\
rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 2000000
  starting_time:
    nanoseconds_since_epoch: 1000
  message_count: 3
  topics_with_message_count:
    - topic_metadata:
        name: /joint_states
        type: sensor_msgs/msg/JointState
        serialization_format: cdr
        offered_qos_profiles:
          - history: unknown
            depth: 0
            reliability: reliable
            durability: volatile
            deadline:
              sec: 9223372036
              nsec: 854775807
            lifespan:
              sec: 9223372036
              nsec: 854775807
            liveliness: automatic
            liveliness_lease_duration:
              sec: 9223372036
              nsec: 854775807
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
      message_count: 3
    - topic_metadata:
        name: /silent
        type: std_msgs/msg/String
        serialization_format: cdr
        offered_qos_profiles:
          []
        type_description_hash: RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
      message_count: 0
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - fixed_0.mcap
  files:
    - path: fixed_0.mcap
      starting_time:
        nanoseconds_since_epoch: 1000
      duration:
        nanoseconds: 2000000
      message_count: 3
  custom_data: ~
  ros_distro: jazzy"""  # noqa: E501 - verbatim metadata.yaml: type hashes do not wrap


@pytest.fixture()
def fixed_bag(tmp_path, monkeypatch):
    monkeypatch.delenv("ROS_DISTRO", raising=False)
    path = tmp_path / "fixed"
    with BagWriter(path) as bag:
        bag.add_topic(
            "/joint_states", "sensor_msgs/msg/JointState", [QosProfile(history="unknown", depth=0)]
        )
        bag.add_topic("/silent", "std_msgs/msg/String")
        for k in range(3):
            bag.write("/joint_states", serialize_message(JointState()), 1000 + k * 1_000_000)
    return path


def test_text_is_rosbag2s_layout(fixed_bag):
    assert (fixed_bag / "metadata.yaml").read_text() == EXPECTED_TEXT


def test_every_key_and_type(fixed_bag):
    root = yaml.safe_load((fixed_bag / "metadata.yaml").read_text())
    assert list(root) == ["rosbag2_bagfile_information"]
    info = root["rosbag2_bagfile_information"]
    assert list(info) == TOP_KEYS
    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    assert info["duration"] == {"nanoseconds": 2_000_000}
    assert info["starting_time"] == {"nanoseconds_since_epoch": 1000}
    assert info["message_count"] == 3 and isinstance(info["message_count"], int)
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    assert info["relative_file_paths"] == ["fixed_0.mcap"]
    assert info["files"] == [
        {
            "path": "fixed_0.mcap",
            "starting_time": {"nanoseconds_since_epoch": 1000},
            "duration": {"nanoseconds": 2_000_000},
            "message_count": 3,
        }
    ]
    assert list(info["files"][0]) == ["path", "starting_time", "duration", "message_count"]
    assert info["custom_data"] is None
    assert info["ros_distro"] == "jazzy"
    topics = info["topics_with_message_count"]
    assert [list(t) for t in topics] == [["topic_metadata", "message_count"]] * 2
    js, silent = (t["topic_metadata"] for t in topics)
    for meta in (js, silent):
        assert list(meta) == TOPIC_KEYS
        assert meta["serialization_format"] == "cdr"
        assert re.fullmatch(r"[a-z_]+/msg/[A-Za-z]+", meta["type"])
        assert re.fullmatch(r"RIHS01_[0-9a-f]{64}", meta["type_description_hash"])
        assert isinstance(meta["offered_qos_profiles"], list)
    assert [t["message_count"] for t in topics] == [3, 0]
    (qos,) = js["offered_qos_profiles"]
    assert list(qos) == QOS_KEYS
    assert all(
        isinstance(qos[k], str) for k in ("history", "reliability", "durability", "liveliness")
    )
    assert qos["deadline"] == qos["lifespan"] == qos["liveliness_lease_duration"] == INFINITE
    assert isinstance(qos["depth"], int) and qos["avoid_ros_namespace_conventions"] is False


def test_parse_round_trip(fixed_bag):
    meta = read_metadata(fixed_bag)
    assert meta.message_count == 3 and meta.version == 9
    assert meta.topic("/joint_states").topic_metadata.offered_qos_profiles == (
        QosProfile(history="unknown", depth=0),
    )
    assert dump_metadata_yaml(meta) == EXPECTED_TEXT
    assert parse_metadata_yaml(dump_metadata_yaml(meta)) == meta


def test_custom_data_and_ros_distro(tmp_path, monkeypatch):
    monkeypatch.setenv("ROS_DISTRO", "jazzy")
    with BagWriter(tmp_path / "c", custom_data={"scenario": "fig8", "seed": "42"}) as bag:
        bag.add_topic("/a", "std_msgs/msg/String")
    text = (tmp_path / "c" / "metadata.yaml").read_text()
    # yaml-cpp writes the string "42" plain (IsValidPlainScalar knows no numbers): seed: 42
    assert "\n  custom_data:\n    scenario: fig8\n    seed: 42\n  ros_distro: jazzy" in text
    assert read_metadata(tmp_path / "c").custom_data == {"scenario": "fig8", "seed": "42"}
    info = yaml.safe_load(text)["rosbag2_bagfile_information"]
    assert info["message_count"] == 0
    assert info["starting_time"] == {"nanoseconds_since_epoch": 2**63 - 1}  # rosbag2: max()


def test_reads_a_version_8_file_with_qos_as_a_string():
    text = """\
rosbag2_bagfile_information:
  version: 8
  storage_identifier: sqlite3
  duration:
    nanoseconds: 6500190420
  starting_time:
    nanoseconds_since_epoch: 1640005214154089744
  message_count: 14
  topics_with_message_count:
    - topic_metadata:
        name: /chatter
        type: std_msgs/msg/String
        serialization_format: cdr
        offered_qos_profiles: "- history: 3\\n  depth: 0\\n  reliability: 1\\n  durability: 2\\n  deadline:\\n    sec: 9223372036\\n    nsec: 854775807\\n  lifespan:\\n    sec: 9223372036\\n    nsec: 854775807\\n  liveliness: 1\\n  liveliness_lease_duration:\\n    sec: 9223372036\\n    nsec: 854775807\\n  avoid_ros_namespace_conventions: false"
        type_description_hash: ""
      message_count: 14
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - rosbag2_2021_12_20-14_00_13_0.db3
  files:
    - path: rosbag2_2021_12_20-14_00_13_0.db3
      starting_time:
        nanoseconds_since_epoch: 1640005214154089744
      duration:
        nanoseconds: 6500190420
      message_count: 14
  custom_data: ~
  ros_distro: humble"""  # noqa: E501 - verbatim version-8 metadata.yaml: one-line QoS string
    meta = parse_metadata_yaml(text)
    assert meta.version == 8 and meta.message_count == 14 and meta.ros_distro == "humble"
    (profile,) = meta.topic("/chatter").topic_metadata.offered_qos_profiles
    assert (profile.history, profile.reliability, profile.durability) == (
        "unknown",
        "reliable",
        "volatile",
    )


@pytest.mark.parametrize(
    "text,field",
    [
        ("rosbag2_bagfile_information: {version: 9}", "storage_identifier"),
        ("[1, 2]", "rosbag2_bagfile_information"),
        ("rosbag2_bagfile_information: {version: 2}", "version"),
        (": : :", "YAML"),
    ],
)
def test_malformed_metadata_is_refused_naming_the_problem(text, field):
    with pytest.raises(BagFormatError, match=field):
        parse_metadata_yaml(text)


@pytest.mark.parametrize(
    "build,field",
    [
        (lambda: TopicMetadata(name="no_slash", type="a/msg/B"), "name"),
        (lambda: TopicMetadata(name="/a", type="JointState"), "type"),
        (lambda: FileInformation(path="", message_count=0), "path"),
        (lambda: FileInformation(path="x", duration_ns=-1), "duration"),
        (
            lambda: TopicInformation(TopicMetadata(name="/a", type="a/msg/B"), message_count=-2),
            "message_count",
        ),
        (lambda: BagMetadata(version=10), "version"),
        (lambda: BagMetadata(starting_time_ns=2**63), "starting_time"),
    ],
)
def test_invalid_values_are_refused_by_name(build, field):
    with pytest.raises(BagFormatError, match=field):
        build()


# ------------------------------------------------------------------------------------------
# yaml-cpp's emitter (delta_bag._yamlcpp): the rules read in yaml-cpp 0.8.0's emitter.cpp,
# emitterutils.cpp and exp.h, expected texts written by hand from them.
# ------------------------------------------------------------------------------------------
def test_empty_groups_are_flow_at_their_block_column():
    from delta_bag._yamlcpp import dump

    assert dump([]) == "[]" and dump({}) == "{}"
    value = {"a": [], "b": {}, "c": [[], {}, [1]], "d": {"e": [], "f": 0}, "g": [{"h": []}]}
    assert dump(value) == (
        "a:\n  []\nb:\n  {}\nc:\n  -\n    []\n  - {}\n  -\n    - 1\n"
        "d:\n  e:\n    []\n  f: 0\ng:\n  - h:\n      []"
    )


@pytest.mark.parametrize(
    "text,emitted",
    [
        ("", '""'),
        ("~", '"~"'),
        ("null", '"null"'),
        ("NULL", '"NULL"'),
        ("nULL", "nULL"),
        ("true", "true"),  # yaml-cpp does not quote what YAML 1.1 would read as bool or int
        ("42", "42"),
        ("1.5e3", "1.5e3"),
        ("my run_0.mcap", "my run_0.mcap"),
        ("/joint1/effort_command", "/joint1/effort_command"),
        ("a: b", '"a: b"'),
        ("a:", '"a:"'),
        ("a:b", "a:b"),
        (":a", ":a"),
        ("a #b", '"a #b"'),
        ("a#b", "a#b"),
        ("-", '"-"'),
        ("- a", '"- a"'),
        ("-a", "-a"),
        ("?", '"?"'),
        ("#a", '"#a"'),
        ("'a", "\"'a\""),
        ("it's", "it's"),
        ("a&b", '"a&b"'),
        ("*a", '"*a"'),
        (" a", '" a"'),
        ("a ", '"a "'),
        ("a\tb", '"a\\tb"'),
        ("a\nb", '"a\\nb"'),
        ('say "x"', 'say "x"'),
        ('"x"', '"\\"x\\""'),
        ("back\\slash", "back\\slash"),
        ("\x01", '"\\x01"'),
        ("\x7f", "\"\x7f\""),  # DEL: not plain, but written as it is inside the quotes
        ("caf\u00e9", "caf\u00e9"),
        ("\u0085", "\u0085"),  # NEL is printable to yaml-cpp
        ("\u0086", '"\\x86"'),
        ("\ufeffa", '"\\ufeffa"'),
    ],
)
def test_strings_are_plain_exactly_when_yaml_cpp_writes_them_plain(text, emitted):
    from delta_bag._yamlcpp import quote

    assert quote(text) == emitted
    # and the emitted form reads back as the same string through the metadata parser (but
    # DEL and NEL, which PyYAML refuses in a stream or reads as a line break)
    if not {"\x7f", "\x85"} & set(text):
        meta = BagMetadata(ros_distro=text)
        assert parse_metadata_yaml(dump_metadata_yaml(meta)).ros_distro == text


def test_the_opening_rosbag2_record_and_channel_qos_are_yaml_cpp_text(fixed_bag):
    """The record written when the bag opens has no topic yet: an empty sequence."""
    from mcap.reader import make_reader

    with open(fixed_bag / "fixed_0.mcap", "rb") as stream:
        reader = make_reader(stream)
        records = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
        channels = {c.topic: c for c in reader.get_summary().channels.values()}
    assert records[0].metadata["serialized_metadata"] == (
        "version: 9\nstorage_identifier: mcap\nduration:\n  nanoseconds: 0\n"
        "starting_time:\n  nanoseconds_since_epoch: 9223372036854775807\nmessage_count: 0\n"
        "topics_with_message_count:\n  []\n"
        'compression_format: ""\ncompression_mode: ""\n'
        "relative_file_paths:\n  - fixed_0.mcap\nfiles:\n  - path: fixed_0.mcap\n"
        "    starting_time:\n      nanoseconds_since_epoch: 9223372036854775807\n"
        "    duration:\n      nanoseconds: 0\n    message_count: 0\n"
        "custom_data: ~\nros_distro: jazzy"
    )
    # the closing record is metadata.yaml's map without its top key, two columns shallower
    closing = records[-1].metadata["serialized_metadata"]
    body = EXPECTED_TEXT.split("\n")[1:]
    assert closing == "\n".join(line[2:] for line in body)
    # a channel's offered_qos_profiles is YAML::Dump of the sequence: "[]" when empty
    assert channels["/silent"].metadata["offered_qos_profiles"] == "[]"
    assert (
        channels["/joint_states"]
        .metadata["offered_qos_profiles"]
        .startswith("- history: unknown\n  depth: 0\n  reliability: reliable\n")
    )
