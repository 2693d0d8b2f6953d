"""Full message definitions and type hashes (delta_bag.msgdefs), checked against the
installed .msg/.json files read independently and against mcap_ros2's ros2msg parser."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mcap_ros2._dynamic import generate_dynamic

from delta_bag import msgdefs
from delta_bag.errors import DefinitionNotFoundError

PROJECT_TYPES = [
    "rosgraph_msgs/msg/Clock",
    "sensor_msgs/msg/JointState",
    "trajectory_msgs/msg/JointTrajectory",
    "geometry_msgs/msg/PointStamped",
    "visualization_msgs/msg/MarkerArray",
]


def installed(type_name: str, ext: str = ".msg") -> Path:
    package, _, name = type_name.split("/")
    for prefix in msgdefs.search_prefixes():
        path = prefix / "share" / package / "msg" / f"{name}{ext}"
        if path.is_file():
            return path
    raise AssertionError(f"{type_name} not installed")


def test_joint_state_definition_has_its_dependencies_in_rosbag2_form():
    text = msgdefs.message_definition("sensor_msgs/msg/JointState")
    joint_state = installed("sensor_msgs/msg/JointState").read_text()
    header = installed("std_msgs/msg/Header").read_text()
    stamp = installed("builtin_interfaces/msg/Time").read_text()
    sep = "=" * 80
    # rosbag2: root text, then "\n" + 80 '=' + "\n" + "MSG: <name as the field wrote it>\n" + text
    expected = (
        joint_state
        + "\n"
        + sep
        + "\nMSG: std_msgs/Header\n"
        + header
        + "\n"
        + sep
        + "\nMSG: builtin_interfaces/Time\n"
        + stamp
    )
    assert text == expected


def test_each_dependency_appears_once_and_sections_are_the_installed_files():
    text = msgdefs.message_definition("visualization_msgs/msg/MarkerArray")
    names = [line[5:] for line in text.split("\n") if line.startswith("MSG: ")]
    assert len(names) == len(set(names))
    # Header is used by Marker and by sensor_msgs/CompressedImage: still once.
    assert "std_msgs/Header" in names and "builtin_interfaces/Time" in names
    sections = msgdefs.split_definition(text, "visualization_msgs/msg/MarkerArray")
    assert len(sections) == len(names) + 1
    for name, body in sections.items():
        package, _, short = msgdefs.split_type_name(name)
        expected = installed(f"{package}/msg/{short}").read_text()
        assert body.rstrip("\n") == expected.rstrip("\n")


@pytest.mark.parametrize("type_name", PROJECT_TYPES)
def test_definition_parses_as_ros2msg_and_decodes_a_real_message(type_name):
    import importlib

    from rclpy.serialization import serialize_message

    text = msgdefs.message_definition(type_name)
    decoders = generate_dynamic(type_name, text)
    assert type_name in decoders
    package, _, name = type_name.split("/")
    msg = getattr(importlib.import_module(f"{package}.msg"), name)()
    if hasattr(msg, "header"):
        msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
        msg.header.frame_id = "base"
    decoded = decoders[type_name](serialize_message(msg))
    if hasattr(msg, "header"):
        assert (decoded.header.stamp.sec, decoded.header.stamp.nanosec) == (12, 345)
        assert decoded.header.frame_id == "base"


@pytest.mark.parametrize("type_name", PROJECT_TYPES)
def test_type_hash_is_the_one_rosidl_generated(type_name):
    entries = json.loads(installed(type_name, ".json").read_text())["type_hashes"]
    expected = next(e["hash_string"] for e in entries if e["type_name"] == type_name)
    value = msgdefs.type_hash(type_name)
    assert value == expected
    assert value.startswith("RIHS01_") and len(value) == 7 + 64


def test_dependencies_follow_the_rosbag2_field_regex():
    text = (
        "# comment Foo/Bar x\nint32 A=1\nHeader header\nfoo_msgs/Thing[3] things\n"
        "string[<=4] names\nbuiltin_interfaces/Time stamp\nPoint[] points\n"
    )
    assert msgdefs.parse_dependencies(text, "pkg") == [
        "builtin_interfaces/Time",
        "foo_msgs/Thing",
        "pkg/Header",
        "pkg/Point",
    ]


@pytest.mark.parametrize("name", ["nope_msgs/msg/Nothing", "std_msgs/msg/NoSuchType"])
def test_missing_type_is_refused_by_name(name):
    with pytest.raises(DefinitionNotFoundError, match=name.split("/")[-1]):
        msgdefs.message_definition(name)
    with pytest.raises(DefinitionNotFoundError):
        msgdefs.type_hash(name)


def test_bad_type_name_is_refused():
    with pytest.raises(DefinitionNotFoundError, match="pkg/msg/Type"):
        msgdefs.split_type_name("JointState")
