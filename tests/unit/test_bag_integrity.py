"""Reading verifies a bag: hand-made faults (a flipped byte in a chunk's records, a broken record
length, a cut file with its old metadata.yaml) are refused with one line naming the chunk, its
log-time range and its message count; salvage keeps exactly the intact chunks' messages;
compressed bags (zstd files, zstd and lz4 chunks) are read; unsupported storage is named.

What each chunk holds is computed independently of delta_bag, with the mcap library's own
summary (chunk indexes) and chunk parser, on the intact file.
"""

from __future__ import annotations

import shutil
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType, Writer
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from delta_bag import (
    BagIntegrityError,
    BagUnsupportedError,
    BagWriter,
    iter_messages,
    open_bag,
    read_bag,
    read_metadata,
)
from delta_bag.errors import BagFormatError
from delta_bag.metadata import dump_metadata_yaml

STEPS = 3000
TOPICS = ("/a", "/b")


def joint_state_bytes(k: int) -> bytes:
    msg = JointState(name=["joint1", "joint2", "joint3"], position=[float(k), 0.5, -0.5])
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 1_000_000, 10**9)
    return serialize_message(msg)


def topic_of(k: int) -> str:
    return "/a" if k % 3 else "/b"


@pytest.fixture(scope="module")
def intact(tmp_path_factory):
    """A complete bag of 3000 messages on two topics in ~90 chunks of 4 KiB."""
    path = tmp_path_factory.mktemp("intact") / "full"
    with BagWriter(path, chunk_size=4096) as bag:
        for topic in TOPICS:
            bag.add_topic(topic, "sensor_msgs/msg/JointState")
        for k in range(STEPS):
            bag.write(topic_of(k), joint_state_bytes(k), k * 1_000_000)
    return path


def chunks_of(mcap_file: Path) -> list[dict]:
    """Per chunk (mcap's own index and parser): offset, length, times, messages by topic."""
    out = []
    with open(mcap_file, "rb") as stream:
        summary = make_reader(stream).get_summary()
        topics = {c.id: c.topic for c in summary.channels.values()}
        for index in summary.chunk_indexes:
            stream.seek(index.chunk_start_offset + 1 + 8)
            chunk = Chunk.read(ReadDataStream(stream))
            messages = [
                r for r in breakup_chunk(chunk, validate_crc=True) if isinstance(r, Message)
            ]
            out.append(
                {
                    "offset": index.chunk_start_offset,
                    "length": index.chunk_length,
                    "start": index.message_start_time,
                    "end": index.message_end_time,
                    "messages": [(topics[m.channel_id], m.log_time, m.data) for m in messages],
                    "records_at": index.chunk_start_offset
                    + 9
                    + 8 * 3
                    + 4
                    + 4
                    + len(index.compression)
                    + 8,
                }
            )
    return out


def copy_bag(intact: Path, tmp_path: Path, name: str) -> tuple[Path, Path]:
    target = tmp_path / name
    shutil.copytree(intact, target)
    return target, target / "full_0.mcap"


def patch(path: Path, at: int, fn) -> None:
    data = bytearray(path.read_bytes())
    fn(data, at)
    path.write_bytes(bytes(data))


def flip(data: bytearray, at: int) -> None:
    data[at] ^= 0xFF


def expected_without(chunks: list[dict], skipped: set[int]) -> list[tuple[str, int, bytes]]:
    return [m for i, c in enumerate(chunks) if i not in skipped for m in c["messages"]]


def salvaged(bag: Path) -> list[tuple[str, int, bytes]]:
    return [(m.topic, m.log_time_ns, m.data) for m in iter_messages(bag, salvage=True)]


def test_an_intact_bag_verifies(intact):
    contents = open_bag(intact)
    assert contents.integrity.ok and contents.integrity.warnings == ()
    assert contents.integrity.found_total == STEPS
    assert contents.integrity.files[0].chunks == len(chunks_of(intact / "full_0.mcap")) > 80


def test_a_flipped_byte_in_a_chunk_is_refused_naming_chunk_time_and_count(intact, tmp_path):
    chunks = chunks_of(intact / "full_0.mcap")
    k = 5
    bag, mcap_file = copy_bag(intact, tmp_path, "flipped")
    patch(mcap_file, chunks[k]["offset"] + chunks[k]["length"] // 2, flip)
    n = len(chunks[k]["messages"])
    per_topic = {t: sum(m[0] == t for m in chunks[k]["messages"]) for t in TOPICS}
    for read in (read_bag, open_bag, lambda p: list(iter_messages(p))):
        with pytest.raises(BagIntegrityError) as refused:
            read(bag)
        text = str(refused.value)
        assert "\n" not in text
        assert f"chunk {k} at byte {chunks[k]['offset']} ({chunks[k]['length']} bytes" in text
        start, end = chunks[k]["start"] / 1e9, chunks[k]["end"] / 1e9
        assert f"log time {start:.6f}-{end:.6f} s, {n} messages: " in text
        assert f"/a {per_topic['/a']}" in text and f"/b {per_topic['/b']}" in text
        assert "fails its CRC" in text
        assert f"[{STEPS - n} messages readable of the {STEPS} metadata.yaml promises]" in text


def test_salvage_keeps_every_message_of_every_intact_chunk(intact, tmp_path):
    chunks = chunks_of(intact / "full_0.mcap")
    k = 5
    bag, mcap_file = copy_bag(intact, tmp_path, "flipped")
    patch(mcap_file, chunks[k]["offset"] + chunks[k]["length"] // 2, flip)
    expected = expected_without(chunks, {k})
    assert len(expected) == STEPS - len(chunks[k]["messages"]) < STEPS
    assert salvaged(bag) == expected
    integrity = open_bag(bag, salvage=True).integrity
    (region,) = integrity.lost
    assert (region.chunk, region.offset, region.length) == (
        k,
        chunks[k]["offset"],
        chunks[k]["length"],
    )
    assert (region.start_ns, region.end_ns) == (chunks[k]["start"], chunks[k]["end"])
    assert region.messages == len(chunks[k]["messages"])
    assert dict(region.per_topic) == {
        t: sum(m[0] == t for m in chunks[k]["messages"]) for t in TOPICS
    }
    assert integrity.missing() == dict(region.per_topic)
    # decoded values: every step but the skipped chunk's
    data = read_bag(bag, salvage=True)
    kept = sorted(t // 1_000_000 for topic, t, _ in expected if topic == "/a")
    np.testing.assert_array_equal(data["/a"]["position"][:, 0], kept)


def _zero_crcs(data: bytearray, chunks: list[dict]) -> None:
    """What rosbag2 writes: no chunk CRC and no data-section CRC."""
    for chunk in chunks:
        struct.pack_into("<I", data, chunk["offset"] + 9 + 24, 0)
    footer = len(data) - 8 - 29
    (summary_start,) = struct.unpack_from("<Q", data, footer + 9)
    assert data[summary_start - 13] == 0x0F  # DataEnd
    struct.pack_into("<I", data, summary_start - 4, 0)


def _lengthen_chunk_record(data: bytearray, chunk: dict) -> None:
    """The chunk's record length 1000 bytes too long: it now ends inside the next chunk."""
    struct.pack_into("<Q", data, chunk["offset"] + 1, chunk["length"] - 9 + 1000)


def _chunk_record_past_the_end(data: bytearray, chunk: dict) -> None:
    struct.pack_into("<Q", data, chunk["offset"] + 1, 1 << 40)


def _break_inner_length(data: bytearray, chunk: dict) -> None:
    at = chunk["records_at"]
    opcode, length = struct.unpack_from("<BQ", data, at)
    assert opcode in (0x03, 0x04, 0x05)
    struct.pack_into("<Q", data, at + 1, length + 7)


def _flip_log_time(data: bytearray, chunk: dict) -> None:
    """The lowest byte of the log time of a message in the middle of the chunk."""
    at = chunk["records_at"]
    messages = []
    while at < chunk["offset"] + chunk["length"]:
        opcode, length = struct.unpack_from("<BQ", data, at)
        if opcode == 0x05:
            messages.append(at)
        at += 9 + length
    data[messages[len(messages) // 2] + 9 + 2 + 4] ^= 0x01


@pytest.mark.parametrize(
    "fault,crcs,reason",
    [
        (_lengthen_chunk_record, True, "has a broken length: its fields add up to"),
        (_chunk_record_past_the_end, True, "is unreadable: a chunk record that claims"),
        (_break_inner_length, True, "fails its CRC"),
        (_break_inner_length, False, "of its data that claims"),
        (_flip_log_time, False, "disagrees with its MessageIndex"),
    ],
    ids=[
        "chunk-length",
        "chunk-length-past-end",
        "record-length",
        "record-length-no-crc",
        "log-time-no-crc",
    ],
)
@pytest.mark.parametrize("torn", [False, True], ids=["complete", "torn"])
def test_broken_lengths_and_fields_are_refused_and_salvaged(
    intact, tmp_path, fault, crcs, reason, torn
):
    """Complete: the summary's index says where the next chunk is. Torn (no summary: the file
    cut after its last chunk's indexes): the scan finds the next chunk that verifies."""
    chunks = chunks_of(intact / "full_0.mcap")
    k = 7
    bag, mcap_file = copy_bag(intact, tmp_path, "broken")
    data = bytearray(mcap_file.read_bytes())
    if not crcs:
        _zero_crcs(data, chunks)
    if torn:
        footer = len(data) - 8 - 29
        (summary_start,) = struct.unpack_from("<Q", data, footer + 9)
        del data[summary_start - 13 :]  # DataEnd, summary, footer
    mcap_file.write_bytes(bytes(data))
    if torn:
        (bag / "metadata.yaml").unlink()
        assert open_bag(bag, salvage=True).integrity.lost == ()
    else:
        assert open_bag(bag).integrity.ok  # no false alarm (on a CRC-less file too)
    fault(data, chunks[k])
    mcap_file.write_bytes(bytes(data))
    with pytest.raises(BagIntegrityError) as refused:
        read_bag(bag)
    text = str(refused.value)
    n = len(chunks[k]["messages"])
    # a chunk whose own length field is broken is skipped up to the next record found: in a
    # torn file that is the next chunk that verifies (its MessageIndex records are skipped too)
    broken_length = fault in (_lengthen_chunk_record, _chunk_record_past_the_end)
    length = (
        chunks[k + 1]["offset"] - chunks[k]["offset"]
        if torn and broken_length
        else chunks[k]["length"]
    )
    where = f"chunk {k} at byte {chunks[k]['offset']} ({length} bytes"
    assert where in text and reason in text, text
    start, end = chunks[k]["start"] / 1e9, chunks[k]["end"] / 1e9
    assert f"log time {start:.6f}-{end:.6f} s, {n} messages: " in text, text
    assert salvaged(bag) == expected_without(chunks, {k})


def test_a_cut_bag_with_its_old_metadata_yaml_says_promised_and_found(intact, tmp_path):
    chunks = chunks_of(intact / "full_0.mcap")
    m = 40
    bag, mcap_file = copy_bag(intact, tmp_path, "cut")
    cut = chunks[m]["offset"] + chunks[m]["length"] // 3
    mcap_file.write_bytes(mcap_file.read_bytes()[:cut])
    kept = expected_without(chunks, set(range(m, len(chunks))))
    found = {t: sum(x[0] == t for x in kept) for t in TOPICS}
    promised = {t: read_metadata(bag).topic(t).message_count for t in TOPICS}
    assert promised == {"/a": 2000, "/b": 1000} and found["/a"] < 2000
    with pytest.raises(BagIntegrityError) as refused:
        read_bag(bag)
    text = str(refused.value)
    assert text.startswith(
        f"bag {bag} is damaged: metadata.yaml promises {STEPS} messages, the files hold "
        f"{len(kept)} (/a 2000 promised, {found['/a']} found, /b 1000 promised, "
        f"{found['/b']} found)"
    ), text
    assert f"chunk {m} at byte {chunks[m]['offset']}" in text and "is cut" in text
    assert "ends without a footer" in text and "\n" not in text
    contents = open_bag(bag, salvage=True)
    assert contents.integrity.missing() == {t: promised[t] - found[t] for t in TOPICS}
    assert contents.integrity.found_total == len(kept)
    assert salvaged(bag) == kept
    # the cut chunk's own header still gives its log-time range; its count is unknown
    (region,) = contents.integrity.lost
    assert (region.start_ns, region.end_ns, region.messages) == (
        chunks[m]["start"],
        chunks[m]["end"],
        None,
    )


def _rosbag2_file_compression(bag: Path, mode: str = "FILE") -> Path:
    """Compress the bag's file as rosbag2's zstd file compression does, edit metadata.yaml."""
    mcap_file = bag / f"{bag.name}_0.mcap"
    compressed = mcap_file.with_name(mcap_file.name + ".zstd")
    compressed.write_bytes(zstandard.ZstdCompressor().compress(mcap_file.read_bytes()))
    mcap_file.unlink()
    meta = read_metadata(bag)
    from dataclasses import replace

    meta = replace(
        meta,
        compression_format="zstd",
        compression_mode=mode,
        relative_file_paths=(compressed.name,),
    )
    (bag / "metadata.yaml").write_text(dump_metadata_yaml(meta))
    return compressed


def test_a_file_compressed_bag_is_read(intact, tmp_path):
    bag = tmp_path / "full"
    shutil.copytree(intact, bag)
    compressed = _rosbag2_file_compression(bag)
    text = (bag / "metadata.yaml").read_text()
    assert "compression_format: zstd\n  compression_mode: FILE" in text
    assert "- full_0.mcap.zstd" in text and "- path: full_0.mcap\n" in text
    original = [(m.topic, m.log_time_ns, m.data) for m in iter_messages(intact)]
    assert [(m.topic, m.log_time_ns, m.data) for m in iter_messages(bag)] == original
    assert len(original) == STEPS
    contents = open_bag(bag)
    assert contents.integrity.ok and contents.integrity.files[0].compression == "zstd"
    np.testing.assert_array_equal(
        read_bag(bag)["/b"]["position"][:, 0], read_bag(intact)["/b"]["position"][:, 0]
    )
    # a bare .mcap.zstd file reads too, and rosbag2 reads the mode in any case
    assert sum(1 for _ in iter_messages(compressed)) == STEPS
    lower = tmp_path / "lower"
    shutil.copytree(intact, lower / "full")
    _rosbag2_file_compression(lower / "full", mode="file")
    assert sum(1 for _ in iter_messages(lower / "full")) == STEPS


def test_a_cut_file_compressed_bag_is_refused_and_salvaged(intact, tmp_path):
    bag = tmp_path / "full"
    shutil.copytree(intact, bag)
    compressed = _rosbag2_file_compression(bag)
    raw = compressed.read_bytes()
    compressed.write_bytes(raw[: len(raw) * 2 // 3])
    with pytest.raises(BagIntegrityError, match="the zstd stream ends inside its frame"):
        read_bag(bag)
    contents = open_bag(bag, salvage=True)
    partial = zstandard.ZstdDecompressor().decompressobj().decompress(raw[: len(raw) * 2 // 3])
    chunks = chunks_of(intact / "full_0.mcap")
    complete = [c for c in chunks if c["offset"] + c["length"] <= len(partial)]
    assert 0 < len(complete) < len(chunks)
    assert contents.integrity.found_total == sum(len(c["messages"]) for c in complete)


@pytest.mark.parametrize("compression", [CompressionType.ZSTD, CompressionType.LZ4])
def test_chunk_compressed_files_are_read_and_checked(tmp_path, compression):
    """zstd and lz4 chunks, written by the mcap library itself (no metadata.yaml)."""
    path = tmp_path / "chunked.mcap"
    schema_text = b"float64 x"
    with open(path, "wb") as stream:
        writer = Writer(stream, chunk_size=2048, compression=compression)
        writer.start(profile="ros2", library="test")
        schema = writer.register_schema("std_msgs/msg/Float64", "ros2msg", schema_text)
        channel = writer.register_channel("/x", "cdr", schema)
        for k in range(2000):
            writer.add_message(channel, k * 1000, b"\x00\x01\x00\x00" + struct.pack("<d", k), k)
        writer.finish()
    contents = open_bag(path)
    assert contents.integrity.ok
    assert contents.integrity.files[0].chunk_compressions == (compression.name.lower(),)
    values = read_bag(path)["/x"]["messages"]
    assert [m.x for m in values] == list(range(2000))
    # a flipped byte in a compressed chunk is found (its decompression or its CRC fails)
    with open(path, "rb") as stream:
        index = make_reader(stream).get_summary().chunk_indexes[3]
    data = bytearray(path.read_bytes())
    data[index.chunk_start_offset + index.chunk_length // 2] ^= 0x55
    path.write_bytes(bytes(data))
    with pytest.raises(BagIntegrityError, match=f"chunk 3 at byte {index.chunk_start_offset}"):
        read_bag(path)
    assert open_bag(path, salvage=True).integrity.lost[0].chunk == 3


def _minimal_mcap_with_chunk_compression(name: str) -> bytes:
    """Magic, Header, one Chunk compressed with ``name``, DataEnd, empty Footer, magic."""
    magic = b"\x89MCAP0\r\n"

    def record(opcode: int, body: bytes) -> bytes:
        return struct.pack("<BQ", opcode, len(body)) + body

    def text(s: str) -> bytes:
        return struct.pack("<I", len(s)) + s.encode()

    payload = b"\x00" * 64
    chunk = (
        struct.pack("<QQQI", 0, 0, 64, zlib.crc32(payload))
        + text(name)
        + struct.pack("<Q", len(payload))
        + payload
    )
    footer = struct.pack("<QQI", 0, 0, 0)
    return (
        magic
        + record(0x01, text("ros2") + text("test"))
        + record(0x06, chunk)
        + record(0x0F, struct.pack("<I", 0))
        + record(0x02, footer)
        + magic
    )


def test_unsupported_storage_is_named_as_such(intact, tmp_path):
    meta = read_metadata(intact)
    from dataclasses import replace

    cases = {
        "sqlite": (
            replace(meta, storage_identifier="sqlite3"),
            "storage 'sqlite3' is not supported",
        ),
        "message": (
            replace(meta, compression_format="zstd", compression_mode="MESSAGE"),
            "compression_mode 'MESSAGE' .* is not supported",
        ),
        "lz4file": (
            replace(meta, compression_format="lz4", compression_mode="FILE"),
            "file compression_format 'lz4' is not supported",
        ),
    }
    for name, (changed, pattern) in cases.items():
        bag = tmp_path / name
        shutil.copytree(intact, bag)
        (bag / "metadata.yaml").write_text(dump_metadata_yaml(changed))
        with pytest.raises(BagUnsupportedError, match=pattern):
            read_bag(bag)
    db3 = tmp_path / "db" / "db_0.db3"
    db3.parent.mkdir()
    db3.write_bytes(b"SQLite format 3\x00" + b"\x00" * 100)
    with pytest.raises(BagUnsupportedError, match="sqlite3 storage"):
        read_bag(db3)
    with pytest.raises(BagUnsupportedError, match="sqlite3 storage"):
        read_bag(db3.parent)
    renamed = tmp_path / "renamed.mcap"
    renamed.write_bytes(db3.read_bytes())
    with pytest.raises(BagUnsupportedError, match="sqlite3 storage is not supported"):
        read_bag(renamed)
    brotli = tmp_path / "brotli.mcap"
    brotli.write_bytes(_minimal_mcap_with_chunk_compression("brotli"))
    with pytest.raises(BagUnsupportedError, match="compressed with 'brotli', which is not"):
        open_bag(brotli, salvage=True)  # not damage: salvage does not skip it
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"not a bag at all" * 8)
    with pytest.raises(BagFormatError, match="not an MCAP file \\(bad magic\\)") as error:
        read_bag(garbage)
    assert not isinstance(error.value, (BagUnsupportedError, BagIntegrityError))


def test_damage_outside_the_chunks_loses_no_message(intact, tmp_path):
    """A damaged footer, summary or message index: every message still verifies and reads;
    what is damaged is said (warnings), nothing is refused."""
    from delta_bag import reindex

    chunks = chunks_of(intact / "full_0.mcap")
    everything = expected_without(chunks, set())
    size = (intact / "full_0.mcap").stat().st_size
    footer = size - 8 - 29
    with open(intact / "full_0.mcap", "rb") as stream:
        index = make_reader(stream).get_summary().chunk_indexes[2]
    message_index = min(index.message_index_offsets.values())
    cases = {
        "footer": (footer, "its footer is damaged or missing after a complete data"),
        "pointer": (footer + 12, "its footer points at byte"),
        "summary": (footer - 40, "its summary fails its CRC"),
        "index": (message_index + 9 + 6 + 3, "the MessageIndex of chunk 2"),
    }
    for name, (at, warning) in cases.items():
        bag, mcap_file = copy_bag(intact, tmp_path, name)
        patch(mcap_file, at, flip)
        contents = open_bag(bag)
        assert contents.integrity.ok, name
        assert any(warning in w for w in contents.integrity.warnings), contents.integrity.warnings
        assert [(m.topic, m.log_time_ns, m.data) for m in contents.messages()] == everything
    # reindex rewrites the file whose footer is damaged (keeping it), loses nothing
    result = reindex(tmp_path / "footer")
    assert result.rewritten == ("full_0.mcap",) and result.lost == ()
    assert (tmp_path / "footer" / "full_0.mcap.orig").stat().st_size == size
    assert salvaged(tmp_path / "footer") == everything


def test_the_readme_reliability_section_names_tests_that_exist():
    import re

    repo = Path(__file__).resolve().parents[2]
    text = (repo / "docs" / "reliability.md").read_text()  # the README's section, moved there
    section = text[text.index("## The bags\n") : text.index("## Stopping nodes\n")]
    named = re.findall(r"`((?:tests/[\w/]+\.py)?::test_\w+)`", section)
    assert len(named) >= 20
    current = None
    for reference in named:
        path, _, test = reference.partition("::")
        current = path or current  # "::test" names a test of the file named before it
        source = (repo / current).read_text()
        assert re.search(rf"^def {test}\(", source, re.M), f"{current}::{test}"


def test_reindex_of_a_cut_file_compressed_bag_reports_its_lost_tail(intact, tmp_path, capsys):
    from delta_bag.reindex import main as reindex_main

    bag = tmp_path / "full"
    shutil.copytree(intact, bag)
    compressed = _rosbag2_file_compression(bag)
    raw = compressed.read_bytes()
    compressed.write_bytes(raw[: len(raw) // 2])
    before = compressed.read_bytes()
    readable = open_bag(bag, salvage=True).integrity.found_total
    assert reindex_main([str(bag)]) == 3
    printed = capsys.readouterr()
    assert "the zstd stream ends inside its frame" in printed.out
    assert "an unknown number" in printed.err
    assert compressed.read_bytes() == before  # a compressed file is not rewritten
    meta = read_metadata(bag)
    assert meta.message_count == readable and meta.compression_mode == "FILE"
    assert meta.relative_file_paths == ("full_0.mcap.zstd",)
    assert meta.files[0].path == "full_0.mcap"
