"""``ros2 bag info`` (delta_bag.info) against a bag whose contents the test knows: every field
rosbag2 prints (files, size, storage, distribution, duration, start, end, message count, per
topic type, count and serialization format, compression) plus the integrity verdict; a damaged
bag is reported as damaged with exit code 3, a path with no bag is refused with exit 2."""

from __future__ import annotations

from datetime import UTC, datetime

from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from delta_bag import BagWriter
from delta_bag.info import main as info_main

START_NS = 1_700_000_000_250_000_000  # 2023-11-14 22:13:20.250 UTC


def _bag(path, n_state: int = 300, n_copy: int = 100) -> None:
    data = serialize_message(JointState(name=["joint1"], position=[0.5]))
    with BagWriter(str(path), chunk_size=4096) as bag:
        bag.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        bag.add_topic("/copy", "sensor_msgs/msg/JointState")
        for k in range(n_state):
            bag.write("/joint_states", data, START_NS + k * 1_000_000)
        for k in range(n_copy):
            bag.write("/copy", data, START_NS + k * 3_000_000)


def _fields(text: str) -> dict[str, str]:
    out = {}
    for line in text.splitlines():
        if ":" in line and not line.startswith(" "):
            key, _, value = line.partition(":")
            out[key.strip()] = value.strip()
    return out


def test_info_prints_rosbag2s_fields_and_the_verdict(tmp_path, capsys) -> None:
    bag = tmp_path / "run"
    _bag(bag)
    assert info_main([str(bag)]) == 0
    text = capsys.readouterr().out
    f = _fields(text)
    assert f["Files"] == "run_0.mcap"
    assert f["Storage id"] == "mcap" and f["ROS Distro"] == "jazzy"
    last_ns = START_NS + 299 * 1_000_000  # /joint_states ends last (0.299 s vs 0.297 s)
    assert f["Duration"] == f"{(last_ns - START_NS) / 1e9:.9f}s" == "0.299000000s"
    start = datetime.fromtimestamp(START_NS // 10**9, UTC)
    assert f["Start"] == f"{start:%b %d %Y %H:%M:%S}.250 (1700000000.250000000)"
    assert f["End"].endswith("(1700000000.549000000)")
    assert f["Messages"] == "400"
    assert (
        "Topic: /joint_states | Type: sensor_msgs/msg/JointState | Count: 300 | "
        "Serialization Format: cdr" in text
    )
    assert "Topic: /copy | Type: sensor_msgs/msg/JointState | Count: 100" in text
    assert f["Compression"] == "none"
    assert f["Integrity"].startswith("intact")
    size = (bag / "run_0.mcap").stat().st_size
    assert f["Bag size"] == (f"{size / 1024:.1f} KiB" if size >= 1024 else f"{size} B")


def test_a_damaged_bag_is_reported_with_exit_3(tmp_path, capsys) -> None:
    bag = tmp_path / "run"
    _bag(bag)
    mcap = bag / "run_0.mcap"
    raw = bytearray(mcap.read_bytes())
    raw[len(raw) // 3] ^= 0xFF  # inside a chunk: its CRC no longer matches
    mcap.write_bytes(bytes(raw))
    assert info_main([str(bag)]) == 3
    f = _fields(capsys.readouterr().out)
    assert "damaged" in f["Integrity"] and f["Messages"] == "400"  # metadata.yaml's promise


def test_no_bag_is_refused_in_one_line(tmp_path, capsys) -> None:
    assert info_main([str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "missing" in err[0]
