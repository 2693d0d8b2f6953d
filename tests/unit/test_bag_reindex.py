"""A bag cut by SIGKILL or truncated anywhere is readable up to its last complete chunk, and
reindex rebuilds it (metadata.yaml + a complete MCAP file).

The expected message counts are computed from the intact file with the mcap library's own
chunk index and chunk parser, independently of delta_bag's scanner.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from delta_bag import BagWriter, read_bag, read_metadata, reindex
from delta_bag.errors import BagError, BagFormatError
from delta_bag.reindex import main as reindex_main


def joint_state_bytes(k: int) -> bytes:
    msg = JointState(name=["joint1", "joint2", "joint3"], position=[float(k), 0.5, -0.5])
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 1_000_000, 10**9)
    return serialize_message(msg)


def write_complete(path, n: int, chunk_size: int = 4096) -> list[bytes]:
    sent = [joint_state_bytes(k) for k in range(n)]
    with BagWriter(path, chunk_size=chunk_size) as bag:
        bag.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        bag.add_topic("/joint_states_copy", "sensor_msgs/msg/JointState")
        for k, data in enumerate(sent):
            bag.write("/joint_states" if k % 3 else "/joint_states_copy", data, k * 1_000_000)
    return sent


def messages_in_complete_chunks(intact, cut: int) -> int:
    """Messages in the chunks of ``intact`` that end at or before byte ``cut`` (mcap's parser)."""
    total = 0
    with open(intact, "rb") as stream:
        summary = make_reader(stream).get_summary()
        for index in summary.chunk_indexes:
            if index.chunk_start_offset + index.chunk_length > cut:
                continue
            stream.seek(index.chunk_start_offset + 1 + 8)
            chunk = Chunk.read(ReadDataStream(stream))
            total += sum(isinstance(r, Message) for r in breakup_chunk(chunk, validate_crc=True))
    return total


def all_message_bytes(path) -> list[bytes]:
    with open(path, "rb") as stream:
        return [
            m.data
            for _s, _c, m in make_reader(stream, validate_crcs=True).iter_messages(
                log_time_order=False
            )
        ]


def test_sigkilled_writer_is_read_and_reindexed(tmp_path):
    bag_dir = tmp_path / "killed"
    script = textwrap.dedent(f"""
        import os, signal, sys
        from rclpy.serialization import serialize_message
        from sensor_msgs.msg import JointState
        from delta_bag import BagWriter
        bag = BagWriter({str(bag_dir)!r}, chunk_size=4096)
        bag.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        for k in range(2500):
            msg = JointState(name=["joint1", "joint2", "joint3"], position=[float(k), 0.5, -0.5])
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 1_000_000, 10**9)
            bag.write("/joint_states", serialize_message(msg), k * 1_000_000)
        print(bag.durable_message_count, bag.message_count, flush=True)
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    result = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == -9, result.stderr
    durable, written = map(int, result.stdout.split())
    assert 0 < durable < written == 2500
    assert not (bag_dir / "metadata.yaml").exists()
    with pytest.raises(BagFormatError, match="reindex"):
        read_metadata(bag_dir)
    # readable as it is, up to its last complete chunk
    before = read_bag(bag_dir)["/joint_states"]
    assert len(before) == durable
    np.testing.assert_array_equal(before["position"][:, 0], np.arange(durable))
    # reindex: complete file, metadata.yaml, the same messages
    result = reindex(bag_dir)
    assert result.rewritten == ("killed_0.mcap",)
    assert result.problems and "without a footer" in result.problems[0]
    meta = read_metadata(bag_dir)
    assert meta.message_count == durable == meta.topic("/joint_states").message_count
    assert meta.starting_time_ns == 0 and meta.duration_ns == (durable - 1) * 1_000_000
    assert meta.files[0].path == "killed_0.mcap" and meta.files[0].message_count == durable
    # (CDR padding bytes are not initialized by the serializer: compare values, not bytes)
    after = read_bag(bag_dir)["/joint_states"]
    np.testing.assert_array_equal(after["position"][:, 0], np.arange(durable))
    np.testing.assert_array_equal(after["stamp_ns"], np.arange(durable) * 1_000_000)
    assert len(all_message_bytes(bag_dir / "killed_0.mcap")) == durable
    with open(bag_dir / "killed_0.mcap", "rb") as stream:
        stats = make_reader(stream, validate_crcs=True).get_summary().statistics
    assert stats.message_count == durable
    # and a second reindex of the now complete bag changes nothing
    again = reindex(bag_dir)
    assert again.rewritten == () and again.metadata == meta


@pytest.fixture(scope="module")
def intact(tmp_path_factory):
    path = tmp_path_factory.mktemp("intact") / "full"
    sent = write_complete(path, 1200)
    return path / "full_0.mcap", sent


def cut_points(intact_file):
    with open(intact_file, "rb") as stream:
        summary = make_reader(stream).get_summary()
    ends = [c.chunk_start_offset + c.chunk_length for c in summary.chunk_indexes]
    size = intact_file.stat().st_size
    rng = np.random.default_rng(7)
    points = {
        ends[0] - 1,
        ends[0],
        ends[0] + 5,
        ends[3] - 9,
        ends[3],
        ends[-1] - 1,
        ends[-1] + 3,
        size - 30,
        size - 1,
        40,
    }
    points.update(int(x) for x in rng.integers(100, size - 1, 12))
    return sorted(points)


def test_truncated_anywhere_keeps_exactly_the_complete_chunks(tmp_path, intact):
    intact_file, sent = intact
    with open(intact_file, "rb") as stream:
        assert len(make_reader(stream).get_summary().chunk_indexes) > 10
    for cut in cut_points(intact_file):
        bag_dir = tmp_path / f"cut{cut}"
        bag_dir.mkdir()
        with open(intact_file, "rb") as src, open(bag_dir / "full_0.mcap", "wb") as dst:
            dst.write(src.read(cut))
        expected = messages_in_complete_chunks(intact_file, cut)
        result = reindex(bag_dir)
        assert result.metadata.message_count == expected, f"cut at byte {cut}"
        assert all_message_bytes(bag_dir / "full_0.mcap") == sent[:expected], f"cut {cut}"


def test_reindex_of_a_complete_bag_reproduces_its_metadata(tmp_path, intact):
    intact_file, _ = intact
    original = read_metadata(intact_file.parent)
    copy = tmp_path / "full"
    shutil.copytree(intact_file.parent, copy)
    (copy / "metadata.yaml").unlink()
    result = reindex(copy)
    assert result.rewritten == () and result.problems == ()
    assert result.metadata == original
    assert (copy / "metadata.yaml").read_text() == (
        intact_file.parent / "metadata.yaml"
    ).read_text()


def test_corrupt_chunk_ends_the_scan(tmp_path, intact):
    intact_file, sent = intact
    with open(intact_file, "rb") as stream:
        summary = make_reader(stream).get_summary()
    third = summary.chunk_indexes[2]
    data = bytearray(intact_file.read_bytes())
    data[third.chunk_start_offset + 200] ^= 0xFF  # flip a byte inside chunk 3's data
    bag_dir = tmp_path / "corrupt"
    bag_dir.mkdir()
    (bag_dir / "full_0.mcap").write_bytes(
        bytes(data[: third.chunk_start_offset + third.chunk_length + 50])
    )
    result = reindex(bag_dir)
    expected = messages_in_complete_chunks(intact_file, third.chunk_start_offset)
    assert result.metadata.message_count == expected
    assert any("crc" in p.lower() for p in result.problems)


def test_cli(tmp_path, intact, capsys):
    intact_file, _ = intact
    copy = tmp_path / "cli"
    shutil.copytree(intact_file.parent, copy)
    assert reindex_main([str(copy)]) == 0
    out = capsys.readouterr().out
    assert "1200 messages" in out and "metadata.yaml" in out
    assert reindex_main([str(tmp_path / "missing")]) == 1
    assert "missing" in capsys.readouterr().err
    with pytest.raises(BagError, match="no .mcap"):
        reindex(tmp_path)
