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

from delta_bag import BagWriter, iter_messages, read_bag, read_metadata, reindex
from delta_bag.errors import BagError, BagFormatError, BagIntegrityError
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
    # refused as it is (what it lost at its end is unknown), saying what is readable
    with pytest.raises(BagIntegrityError, match=f"without a footer.* {durable} messages in"):
        read_bag(bag_dir)
    # salvaged: readable up to its last complete chunk
    before = read_bag(bag_dir, salvage=True)["/joint_states"]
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


def test_a_corrupt_chunk_just_before_the_cut_is_reported_by_its_crc(tmp_path, intact):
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
    assert reindex_main([str(tmp_path / "missing")]) == 2  # refused, as analyze refuses
    assert "missing" in capsys.readouterr().err
    with pytest.raises(BagError, match="no .mcap"):
        reindex(tmp_path)


# ------------------------------------------------------------------------------------------
# Damage: reindex keeps every intact chunk, rewrites no complete file, keeps the original
# ------------------------------------------------------------------------------------------
def chunk_messages(intact_file) -> list[list[bytes]]:
    """Message bytes of each chunk of ``intact_file`` (mcap's index and parser)."""
    out = []
    with open(intact_file, "rb") as stream:
        summary = make_reader(stream).get_summary()
        for index in summary.chunk_indexes:
            stream.seek(index.chunk_start_offset + 1 + 8)
            chunk = Chunk.read(ReadDataStream(stream))
            out.append(
                [r.data for r in breakup_chunk(chunk, validate_crc=True) if isinstance(r, Message)]
            )
    return out


def test_reindex_of_a_damaged_complete_bag_rewrites_nothing_and_loses_nothing_intact(
    tmp_path, intact, capsys
):
    intact_file, sent = intact
    with open(intact_file, "rb") as stream:
        indexes = make_reader(stream).get_summary().chunk_indexes
    per_chunk = chunk_messages(intact_file)
    k = 4
    bag_dir = tmp_path / "damaged"
    shutil.copytree(intact_file.parent, bag_dir)
    (bag_dir / "metadata.yaml").unlink()
    data = bytearray(intact_file.read_bytes())
    data[indexes[k].chunk_start_offset + indexes[k].chunk_length // 2] ^= 0xFF
    (bag_dir / "full_0.mcap").write_bytes(bytes(data))
    assert reindex_main([str(bag_dir)]) == 3  # something is lost: non-zero
    printed = capsys.readouterr()
    n = len(per_chunk[k])
    start, end = indexes[k].message_start_time / 1e9, indexes[k].message_end_time / 1e9
    assert f"lost {n} messages in 1 chunk(s), log time {start:.6f}-{end:.6f} s" in printed.err
    assert f"chunk {k} at byte {indexes[k].chunk_start_offset}" in printed.out
    assert "is complete (its footer is intact): not rewritten" in printed.out
    # the file is untouched (no .orig needed), metadata.yaml counts what its summary records
    assert (bag_dir / "full_0.mcap").read_bytes() == bytes(data)
    assert sorted(p.name for p in bag_dir.iterdir()) == ["full_0.mcap", "metadata.yaml"]
    assert read_metadata(bag_dir).message_count == len(sent) == 1200
    # every intact chunk is still read, in order
    kept = [m.data for m in iter_messages(bag_dir, salvage=True)]
    assert kept == [b for i, c in enumerate(per_chunk) if i != k for b in c]
    assert len(kept) == 1200 - n


def test_reindex_of_a_torn_bag_keeps_every_intact_chunk_before_and_after_the_damage(
    tmp_path, intact, capsys
):
    intact_file, _sent = intact
    with open(intact_file, "rb") as stream:
        indexes = make_reader(stream).get_summary().chunk_indexes
    per_chunk = chunk_messages(intact_file)
    damaged, cut_in = 3, 9
    bag_dir = tmp_path / "torn"
    bag_dir.mkdir()
    data = bytearray(intact_file.read_bytes())
    data[indexes[damaged].chunk_start_offset + indexes[damaged].chunk_length // 2] ^= 0xFF
    cut = indexes[cut_in].chunk_start_offset + 77
    torn_bytes = bytes(data[:cut])
    (bag_dir / "full_0.mcap").write_bytes(torn_bytes)
    result = reindex(bag_dir)
    assert result.rewritten == ("full_0.mcap",) and result.kept_damaged == ()
    assert result.originals == (bag_dir / "full_0.mcap.orig",)
    assert (bag_dir / "full_0.mcap.orig").read_bytes() == torn_bytes  # the original, as it was
    expected = [b for i, c in enumerate(per_chunk[:cut_in]) if i != damaged for b in c]
    assert len(expected) > sum(len(c) for c in per_chunk[:damaged])  # chunks after it count
    assert all_message_bytes(bag_dir / "full_0.mcap") == expected
    assert result.metadata.message_count == len(expected)
    # what was lost: the damaged chunk (count known from its MessageIndex), the cut one
    damaged_region, cut_region = result.lost
    assert (damaged_region.chunk, damaged_region.messages) == (damaged, len(per_chunk[damaged]))
    assert cut_region.chunk == cut_in and cut_region.messages is None
    assert cut_region.start_ns == indexes[cut_in].message_start_time
    assert result.lost_messages == len(per_chunk[damaged])
    # the rewritten bag is complete and reads without salvage; a second reindex changes nothing
    assert len(read_bag(bag_dir)["/joint_states"]) + len(
        read_bag(bag_dir)["/joint_states_copy"]
    ) == len(expected)
    again = reindex(bag_dir)
    assert again.rewritten == () and again.lost == () and again.metadata == result.metadata
    assert (bag_dir / "full_0.mcap.orig").read_bytes() == torn_bytes
    # the command line says so and exits 3
    (bag_dir / "full_0.mcap").unlink()
    (bag_dir / "full_0.mcap.orig").rename(bag_dir / "full_0.mcap")
    assert reindex_main([str(bag_dir)]) == 3
    printed = capsys.readouterr()
    assert "the original is kept as full_0.mcap.orig" in printed.out
    assert (
        f"lost {len(per_chunk[damaged])} messages and an unknown number of messages in 1"
        in printed.err
    )


def test_a_second_rewrite_never_overwrites_a_kept_original(tmp_path, intact):
    intact_file, _ = intact
    bag_dir = tmp_path / "twice"
    bag_dir.mkdir()
    torn = intact_file.read_bytes()[: intact_file.stat().st_size // 2]
    (bag_dir / "full_0.mcap").write_bytes(torn)
    (bag_dir / "full_0.mcap.orig").write_bytes(b"an earlier original")
    result = reindex(bag_dir)
    assert result.originals == (bag_dir / "full_0.mcap.orig.1",)
    assert (bag_dir / "full_0.mcap.orig").read_bytes() == b"an earlier original"
    assert (bag_dir / "full_0.mcap.orig.1").read_bytes() == torn
