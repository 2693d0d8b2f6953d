"""Integrity of rosbag2 MCAP storage files: every record checked, damage located and counted.

An MCAP file (https://mcap.dev/spec) is: magic, Header, the data section (Schema, Channel,
Chunk records each followed by its MessageIndex records, Metadata, Attachment, ...), DataEnd
(with the data section's CRC), the summary (repeated Schemas and Channels, Statistics, one
ChunkIndex per chunk, MetadataIndex, SummaryOffset), Footer (summary start, summary CRC),
magic. Every record is opcode (u8), length (u64), body.

:func:`scan_file` reads a file record by record and checks:

- framing: every record length stays inside the file (inside its chunk for a chunk's own
  records) and every opcode is one MCAP defines;
- each chunk: its fields add up to its record length, its compression is known (none, zstd,
  lz4; another is refused as unsupported), it decompresses to its stated size, its CRC matches
  (when the writer computed one: delta_bag does, rosbag2 does not), its records parse exactly to
  its end and are Schema, Channel or Message records only, every log time lies in the chunk's
  [start, end], and it agrees with the MessageIndex records after it (per channel, the same log
  times at the same offsets; for a chunk whose CRC matched, a disagreeing index is only noted);
- the summary (when the footer is intact): its CRC, every ChunkIndex entry against the chunk at
  that offset, the Statistics counts against the messages found; the data section's CRC
  (DataEnd, when non-zero) once nothing else was found wrong.

A damaged chunk is skipped whole, and the scan goes on after it: at the next record when the
chunk's framing held; otherwise at the next record the summary indexes or, without a summary
(a torn file), at the next offset where a complete chunk verifies. Each skipped stretch is a
:class:`LostRegion`: file, chunk number (0-based, in file order), byte offset and length,
log-time range and message count per topic, as far as the file tells them (ChunkIndex and
MessageIndex records give counts and times; the header of a torn chunk gives its time range;
otherwise the range between the neighbouring intact messages is given, marked as a bound).

:func:`assess` compares what the files hold with what metadata.yaml promises (per topic, per
file and in total) and with each file's Statistics record; :class:`BagIntegrity` is the verdict,
with a one-line summary of what is wrong and a JSON-ready account of what was skipped.
"""

from __future__ import annotations

import io
import struct
import zlib
from collections import Counter, defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.records import Channel, ChunkIndex, Header, Metadata, Schema, Statistics

from delta_bag.errors import BagFormatError, BagUnsupportedError
from delta_bag.metadata import BagMetadata
from delta_bag.storage import MCAP_MAGIC

__all__ = [
    "CHUNK_COMPRESSIONS",
    "LostRegion",
    "FileScan",
    "FileIntegrity",
    "BagIntegrity",
    "scan_file",
    "assess",
    "format_log_time",
]

CHUNK_COMPRESSIONS = ("", "zstd", "lz4")
"""MCAP chunk compressions read ("" = uncompressed)."""

OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_CHUNK_INDEX = 0x08
OP_ATTACHMENT = 0x09
OP_ATTACHMENT_INDEX = 0x0A
OP_STATISTICS = 0x0B
OP_METADATA = 0x0C
OP_METADATA_INDEX = 0x0D
OP_SUMMARY_OFFSET = 0x0E
OP_DATA_END = 0x0F
_DATA_OPCODES = frozenset(range(0x01, 0x10)) - {OP_FOOTER}  # a footer ends the file
_NOT_MESSAGES = frozenset(range(0x01, 0x10)) - {OP_CHUNK, OP_MESSAGE}
"""Record kinds that hold no message: one cut at the end of a torn file loses none."""

_MAGIC_SIZE = len(MCAP_MAGIC)
_PREFIX = struct.Struct("<BQ")  # opcode, record length
_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end, uncompressed size, CRC, compression length
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_U64 = struct.Struct("<Q")
_U32 = struct.Struct("<I")
_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary start, summary offsets, CRC
_FOOTER_SIZE = _FOOTER.size
_INDEX_HEAD = struct.Struct("<HI")  # channel id, byte length of the (log time, offset) pairs
_DATA_END_SIZE = 9 + 4
_MAX_CHUNK_SIZE = 1 << 34  # an uncompressed size beyond 16 GiB is a damaged field

StoredMessage = tuple[int, int, int, memoryview]
"""(log time [ns], publish time [ns], channel id, CDR bytes) of a message in an intact chunk."""


def format_log_time(ns: int) -> str:
    """A log time [ns] as seconds with microseconds."""
    return f"{ns / 1e9:.6f}"


@dataclass(frozen=True)
class LostRegion:
    """A stretch of a storage file that could not be read, and what it held."""

    file: str
    offset: int  # byte offset of its first record
    length: int  # bytes
    reason: str
    chunk: int | None = None  # chunk number, 0-based in file order (None: not a chunk)
    start_ns: int | None = None  # log-time range of its messages [ns], when known
    end_ns: int | None = None
    messages: int | None = None  # how many messages it held (None: unknown)
    per_topic: Mapping[str, int] = field(default_factory=dict)
    bounded: bool = False  # start/end are the neighbouring intact messages', not its own

    def describe(self) -> str:
        """One phrase: where, which log times, how many messages, why."""
        where = f"{self.file} chunk {self.chunk}" if self.chunk is not None else self.file
        where += f" at byte {self.offset} ({self.length} bytes"
        if self.start_ns is not None and self.end_ns is not None:
            span = f"{format_log_time(self.start_ns)}-{format_log_time(self.end_ns)} s"
            where += f", log time {'within ' if self.bounded else ''}{span}"
        elif self.start_ns is not None:
            where += f", log time after {format_log_time(self.start_ns)} s"
        elif self.end_ns is not None:
            where += f", log time before {format_log_time(self.end_ns)} s"
        if self.messages is None:
            where += ", an unknown number of messages)"
        else:
            top = sorted(self.per_topic.items(), key=lambda kv: (-kv[1], kv[0]))
            listed = ", ".join(f"{t} {n}" for t, n in top[:3])
            more = ", ..." if len(top) > 3 else ""
            where += f", {self.messages} messages" + (f": {listed}{more})" if top else ")")
        return f"{where} {self.reason}"

    def to_dict(self) -> dict[str, Any]:
        return {
            "file": self.file,
            "chunk": self.chunk,
            "offset": self.offset,
            "length": self.length,
            "start_ns": self.start_ns,
            "end_ns": self.end_ns,
            "time_range_is_bound": self.bounded,
            "messages": self.messages,
            "per_topic": dict(self.per_topic),
            "reason": self.reason,
            "description": self.describe(),
        }


@dataclass
class _Chunk:
    """A chunk record as found, before its verdict (which needs its MessageIndex records)."""

    number: int
    offset: int
    length: int  # whole record, prefix included
    start_ns: int | None = None
    end_ns: int | None = None
    compression: str = ""
    crc_matched: bool = False
    problem: str | None = None
    messages: list[tuple[int, int, int, memoryview, int]] = field(default_factory=list)
    schemas: list[Schema] = field(default_factory=list)
    channels: list[Channel] = field(default_factory=list)
    index: dict[int, list[tuple[int, int]]] = field(default_factory=dict)
    index_end: int = 0  # where its next MessageIndex record would start
    framing_broken: bool = False  # its record length disagrees with its own fields


@dataclass
class _Summary:
    start: int
    chunk_indexes: list[ChunkIndex]
    statistics: Statistics | None
    schemas: dict[int, Schema]
    channels: dict[int, Channel]
    record_starts: list[int]  # offsets where the data section has a record, per the summary


@dataclass
class FileScan:
    """What :func:`scan_file` found in one storage file."""

    name: str
    size: int
    footer_ok: bool = False  # footer and closing magic intact
    finished: bool = False  # the data section was closed (DataEnd, or an intact footer)
    end_of_data: int = _MAGIC_SIZE  # byte offset after the last record read
    header: Header | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    messages: list[StoredMessage] = field(default_factory=list)  # intact, in file order
    chunks: int = 0  # chunk records found (intact or not)
    intact_chunks: int = 0
    chunk_compressions: set[str] = field(default_factory=set)
    lost: list[LostRegion] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    rosbag2_records: list[str] = field(default_factory=list)  # serialized_metadata texts
    statistics: Statistics | None = None
    torn: str | None = None  # why the data section is unfinished (None: it is finished)
    cut_stream: str | None = None  # a compressed file whose stream breaks off: what happened

    def topic_of(self, channel_id: int) -> str:
        channel = self.channels.get(channel_id)
        return channel.topic if channel is not None else f"<channel {channel_id}>"

    def found_per_topic(self) -> Counter[str]:
        return Counter(self.topic_of(m[2]) for m in self.messages)

    def lost_per_topic(self) -> Counter[str]:
        total: Counter[str] = Counter()
        for region in self.lost:
            total.update(region.per_topic)
        return total

    def last_log_ns(self) -> int | None:
        return max((m[0] for m in self.messages), default=None)


def _parse(cls: Any, body: memoryview) -> Any:
    return cls.read(ReadDataStream(io.BytesIO(body)))


_PARSE_ERRORS = (McapError, struct.error, ValueError, IndexError, KeyError)


def _message_index(body: memoryview) -> tuple[int, list[tuple[int, int]]]:
    channel_id, length = _INDEX_HEAD.unpack_from(body, 0)
    if length % 16 or _INDEX_HEAD.size + length > len(body):
        raise ValueError(f"MessageIndex entries of {length} bytes do not fit its record")
    entries = body[_INDEX_HEAD.size : _INDEX_HEAD.size + length]
    return channel_id, list(struct.iter_unpack("<QQ", entries))


def _decompress(compression: str, data: memoryview, size: int) -> bytes | memoryview:
    if compression == "":
        return data
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    import lz4.frame

    return lz4.frame.decompress(bytes(data))


def _decode_chunk(body: memoryview, number: int, offset: int, file: str) -> _Chunk:
    """Check a chunk record and take its records apart (``problem`` says what is wrong)."""
    chunk = _Chunk(number=number, offset=offset, length=9 + len(body))
    if len(body) < _CHUNK_HEAD.size + 8:
        chunk.problem = f"is {len(body)} bytes long, shorter than a chunk's fields"
        return chunk
    start, end, size, crc, name_length = _CHUNK_HEAD.unpack_from(body, 0)
    if start <= end:
        chunk.start_ns, chunk.end_ns = start, end
    pos = _CHUNK_HEAD.size
    if pos + name_length + 8 > len(body):
        chunk.problem = "has a compression field that runs past its record"
        return chunk
    raw_name = bytes(body[pos : pos + name_length])
    pos += name_length
    (records_length,) = _U64.unpack_from(body, pos)
    pos += 8
    if pos + records_length != len(body):
        chunk.framing_broken = True  # its record length cannot be trusted to find the next
        chunk.problem = (
            f"has a broken length: its fields add up to {9 + pos + records_length} bytes, "
            f"its record length says {chunk.length}"
        )
        return chunk
    try:
        compression = raw_name.decode("ascii")
    except UnicodeDecodeError:
        compression = None
    if compression not in CHUNK_COMPRESSIONS:
        if compression is not None and compression.isprintable() and 0 < len(compression) <= 16:
            raise BagUnsupportedError(
                f"{file}: chunk {number} at byte {offset} is compressed with '{compression}', "
                f"which is not supported (chunk compressions read: none, zstd, lz4)"
            )
        chunk.problem = f"has a garbled compression field {raw_name!r}"
        return chunk
    chunk.compression = compression
    if size > _MAX_CHUNK_SIZE:
        chunk.problem = f"claims an uncompressed size of {size} bytes"
        return chunk
    try:
        data = _decompress(compression, body[pos:], size)
    except Exception as error:  # zstd and lz4 raise their own error types
        chunk.problem = f"does not decompress ({compression}: {error})"
        return chunk
    if len(data) != size:
        chunk.problem = f"decompresses to {len(data)} bytes, its header says {size}"
        return chunk
    if crc:
        computed = zlib.crc32(data)
        if computed != crc:
            chunk.problem = f"fails its CRC (stored 0x{crc:08x}, computed 0x{computed:08x})"
            return chunk
        chunk.crc_matched = True
    view = memoryview(data)
    at = 0
    while at < size:
        if size - at < 9:
            chunk.problem = f"ends inside a record header ({size - at} bytes at {at})"
            return chunk
        opcode, length = _PREFIX.unpack_from(view, at)
        first = at + 9
        if first + length > size:
            chunk.problem = (
                f"has a record at byte {at} of its data that claims {length} bytes, "
                f"only {size - first} follow"
            )
            return chunk
        record = view[first : first + length]
        if opcode == OP_MESSAGE:
            if length < _MESSAGE_HEAD.size:
                chunk.problem = f"has a {length}-byte Message record (its header alone is 22)"
                return chunk
            channel_id, _sequence, log_ns, publish_ns = _MESSAGE_HEAD.unpack_from(record, 0)
            if not start <= log_ns <= end:
                chunk.problem = (
                    f"holds a message at log time {log_ns} ns, outside its range "
                    f"[{start}, {end}] ns"
                )
                return chunk
            chunk.messages.append(
                (log_ns, publish_ns, channel_id, record[_MESSAGE_HEAD.size :], at)
            )
        elif opcode in (OP_SCHEMA, OP_CHANNEL):
            try:
                parsed = _parse(Schema if opcode == OP_SCHEMA else Channel, record)
            except _PARSE_ERRORS as error:
                kind = "Schema" if opcode == OP_SCHEMA else "Channel"
                chunk.problem = f"has a {kind} record at byte {at} that does not parse ({error})"
                return chunk
            (chunk.schemas if opcode == OP_SCHEMA else chunk.channels).append(parsed)
        else:
            chunk.problem = (
                f"holds a record of opcode 0x{opcode:02x} at byte {at} "
                "(a chunk holds Schema, Channel and Message records only)"
            )
            return chunk
        at = first + length
    return chunk


def _index_disagreement(chunk: _Chunk, complete: bool) -> str | None:
    """Why ``chunk``'s MessageIndex records disagree with its messages (None: they agree)."""
    if not chunk.index:
        return None
    held: dict[int, list[tuple[int, int]]] = defaultdict(list)
    for log_ns, _pub, channel_id, _data, at in chunk.messages:
        held[channel_id].append((log_ns, at))
    for channel_id, entries in chunk.index.items():
        mine = held.get(channel_id, [])
        if sorted(entries) != sorted(mine):
            detail = (
                f"lists {len(entries)} messages on channel {channel_id}, the chunk holds "
                f"{len(mine)}"
                if len(entries) != len(mine)
                else f"gives other log times or offsets on channel {channel_id}"
            )
            return f"disagrees with its MessageIndex, which {detail}"
    if complete:
        unlisted = sorted(set(held) - set(chunk.index))
        if unlisted:
            return f"holds messages on channel(s) {unlisted} that its MessageIndex omits"
    return None


def _read_summary(buf: bytes, scan: FileScan) -> _Summary | None:
    """The summary section, if the footer is intact and the summary verifies."""
    size = len(buf)
    if size < 2 * _MAGIC_SIZE + _FOOTER_SIZE or buf[-_MAGIC_SIZE:] != MCAP_MAGIC:
        return None
    footer_at = size - _MAGIC_SIZE - _FOOTER_SIZE
    opcode, length, start, offsets_start, crc = _FOOTER.unpack_from(buf, footer_at)
    if opcode != OP_FOOTER or length != 20:
        return None
    scan.footer_ok = True
    if start == 0:
        return None
    if not _MAGIC_SIZE <= start <= footer_at or offsets_start > footer_at:
        scan.warnings.append(
            f"{scan.name}: its footer points at byte {start}, outside the file: no summary used"
        )
        return None
    if crc:
        computed = zlib.crc32(buf[start : footer_at + 1 + 8 + 8 + 8])
        if computed != crc:
            scan.warnings.append(
                f"{scan.name}: its summary fails its CRC (stored 0x{crc:08x}, computed "
                f"0x{computed:08x}): the summary's indexes and statistics are not used"
            )
            return None
    summary = _Summary(start, [], None, {}, {}, [])
    view = memoryview(buf)
    at = start
    try:
        while at < footer_at:
            opcode, length = _PREFIX.unpack_from(buf, at)
            end = at + 9 + length
            if end > footer_at:
                raise ValueError(f"a record at byte {at} runs past the footer")
            body = view[at + 9 : end]
            if opcode == OP_CHUNK_INDEX:
                summary.chunk_indexes.append(_parse(ChunkIndex, body))
            elif opcode == OP_STATISTICS:
                summary.statistics = _parse(Statistics, body)
            elif opcode == OP_SCHEMA:
                schema = _parse(Schema, body)
                summary.schemas[schema.id] = schema
            elif opcode == OP_CHANNEL:
                channel = _parse(Channel, body)
                summary.channels[channel.id] = channel
            elif opcode in (OP_METADATA_INDEX, OP_ATTACHMENT_INDEX):
                (record_offset,) = _U64.unpack_from(body, 0)
                summary.record_starts.append(record_offset)
            at = end
    except _PARSE_ERRORS as error:
        scan.warnings.append(f"{scan.name}: its summary does not parse ({error}): not used")
        return None
    summary.chunk_indexes.sort(key=lambda c: c.chunk_start_offset)
    summary.record_starts += [c.chunk_start_offset for c in summary.chunk_indexes]
    data_end = start - _DATA_END_SIZE
    if data_end >= _MAGIC_SIZE and buf[data_end] == OP_DATA_END:
        summary.record_starts.append(data_end)
    summary.record_starts.sort()
    return summary


def _verifies_as_chunk(buf: bytes, at: int, limit: int, file: str) -> bool:
    """Whether a complete, verifying chunk record starts at ``at`` (the resync test)."""
    if at + 9 + _CHUNK_HEAD.size + 8 > limit:
        return False
    _opcode, length = _PREFIX.unpack_from(buf, at)
    end = at + 9 + length
    if end > limit or length < _CHUNK_HEAD.size + 8:
        return False
    start, stop, size, crc, name_length = _CHUNK_HEAD.unpack_from(buf, at + 9)
    if name_length > 16 or start > stop or size > _MAX_CHUNK_SIZE:
        return False
    if bytes(buf[at + 9 + 32 : at + 9 + 32 + name_length]) not in (b"", b"zstd", b"lz4"):
        return False
    (records_length,) = _U64.unpack_from(buf, at + 9 + 32 + name_length)
    if _CHUNK_HEAD.size + name_length + 8 + records_length != length:
        return False
    try:
        chunk = _decode_chunk(memoryview(buf)[at + 9 : end], 0, at, file)
    except BagUnsupportedError:
        return False
    if chunk.problem is not None:
        return False
    if crc:
        return chunk.crc_matched
    # no CRC to trust: also ask that a plausible record follows
    if end == limit:
        return True
    if end + 9 > limit:
        return False
    opcode, next_length = _PREFIX.unpack_from(buf, end)
    return opcode in _DATA_OPCODES and end + 9 + next_length <= limit


def _fields_end(buf: bytes, at: int) -> int | None:
    """Where a chunk record starting at ``at`` ends by its own fields (None: unreadable)."""
    try:
        name_length = _CHUNK_HEAD.unpack_from(buf, at + 9)[4]
        (records_length,) = _U64.unpack_from(buf, at + 9 + _CHUNK_HEAD.size + name_length)
    except struct.error:
        return None
    return at + 9 + _CHUNK_HEAD.size + name_length + 8 + records_length


def _indexes_after(buf: bytes, at: int | None, stop: int) -> dict[int, list[tuple[int, int]]]:
    """The MessageIndex records that start at ``at`` and follow one another before ``stop``:
    how a chunk whose own length field is broken still tells its message count."""
    found: dict[int, list[tuple[int, int]]] = {}
    view = memoryview(buf)
    while at is not None and at + 9 <= stop:
        opcode, length = _PREFIX.unpack_from(buf, at)
        if opcode != OP_MESSAGE_INDEX or at + 9 + length > stop:
            break
        try:
            channel_id, entries = _message_index(view[at + 9 : at + 9 + length])
        except _PARSE_ERRORS:
            break
        found[channel_id] = entries
        at += 9 + length
    return found


def _next_record(
    buf: bytes, after: int, limit: int, summary: _Summary | None, file: str
) -> int | None:
    """Where to resume after a broken record at ``after``: the next record the summary knows,
    else the next offset where a complete chunk verifies (None: nothing readable follows)."""
    if summary is not None:
        return next((s for s in summary.record_starts if after < s < limit), None)
    at = after + 1
    while True:
        at = buf.find(OP_CHUNK.to_bytes(1, "little"), at, limit)
        if at < 0:
            return None
        if _verifies_as_chunk(buf, at, limit, file):
            return at
        at += 1


def _indexed_counts(
    buf: bytes, index: ChunkIndex, scan: FileScan
) -> tuple[int | None, dict[int, int]]:
    """Messages per channel of an indexed chunk, from its MessageIndex records."""
    per_channel: dict[int, int] = {}
    view = memoryview(buf)
    try:
        for channel_id, at in index.message_index_offsets.items():
            opcode, length = _PREFIX.unpack_from(buf, at)
            if opcode != OP_MESSAGE_INDEX or at + 9 + length > len(buf):
                raise ValueError(f"no MessageIndex record at byte {at}")
            found_channel, entries = _message_index(view[at + 9 : at + 9 + length])
            if found_channel != channel_id:
                raise ValueError(f"the MessageIndex at byte {at} is for channel {found_channel}")
            per_channel[channel_id] = len(entries)
    except _PARSE_ERRORS as error:
        scan.warnings.append(
            f"{scan.name}: the MessageIndex of chunk at byte {index.chunk_start_offset} does "
            f"not parse ({error}): its message count is unknown"
        )
        return None, {}
    return sum(per_channel.values()), per_channel


class _RecordReader:
    """One pass over the data section's records: what ``scan_file`` gathers before its verdicts."""

    def __init__(self, buf: bytes, name: str, scan: FileScan, summary: _Summary | None) -> None:
        self.buf, self.name, self.scan, self.summary = buf, name, scan, summary
        footer_at = len(buf) - _MAGIC_SIZE - _FOOTER_SIZE
        self.limit = (
            summary.start if summary is not None else footer_at if scan.footer_ok else len(buf)
        )
        self.indexed = {c.chunk_start_offset: c for c in summary.chunk_indexes} if summary else {}
        self.numbers = {offset: i for i, offset in enumerate(self.indexed)}
        self.view = memoryview(buf)
        self.pending: list[_Chunk] = []  # chunks found; their verdict waits for their MessageIndex
        self.spans: list[
            tuple[int, int, int]
        ] = []  # (offset, first, last log time): loose messages
        self.open_chunk: _Chunk | None = None
        self.next_number = 0
        self.data_crc, self.data_end_at = 0, 0
        self.at = _MAGIC_SIZE

    def close(self, index_complete: bool) -> None:
        """The open chunk's MessageIndex records are all read: set it aside for its verdict."""
        chunk = self.open_chunk
        if chunk is None:
            return
        disagreement = _index_disagreement(chunk, index_complete)
        if disagreement is not None:
            if chunk.crc_matched:
                self.scan.warnings.append(
                    f"{self.name}: the MessageIndex of chunk {chunk.number} at byte "
                    f"{chunk.offset} is damaged (the chunk {disagreement}); the chunk "
                    "verifies by its CRC and is read"
                )
            elif chunk.problem is None:
                chunk.problem = disagreement
        self.pending.append(chunk)
        self.open_chunk = None

    def skipped(self, start: int, stop: int, reason: str) -> None:
        """Bytes [start, stop) could not be read as records."""
        summary, buf = self.summary, self.buf
        if summary is not None:
            inside = [c for c in summary.chunk_indexes if start <= c.chunk_start_offset < stop]
            for index in inside:
                where = index.chunk_start_offset
                self.pending.append(
                    _Chunk(
                        number=self.numbers[where],
                        offset=where,
                        length=index.chunk_length,
                        problem=reason
                        if where == start
                        else f"is inside a broken stretch from byte {start}: the record "
                        f"there {reason.removeprefix('is unreadable: a ')}",
                    )
                )
            if not inside:
                self.scan.warnings.append(
                    f"{self.name}: bytes {start}-{stop} are unreadable (a record that {reason}); "
                    "the summary indexes no chunk there: no message is lost"
                )
            return
        chunk = _Chunk(number=self.next_number, offset=start, length=stop - start, problem=reason)
        self.next_number += 1
        if buf[start] == OP_CHUNK and start + 9 + _CHUNK_HEAD.size <= len(buf):
            first, last = _CHUNK_HEAD.unpack_from(buf, start + 9)[:2]
            if first <= last:
                chunk.start_ns, chunk.end_ns = first, last
            chunk.index = _indexes_after(buf, _fields_end(buf, start), stop)
        self.pending.append(chunk)

    def read_all(self) -> None:
        """Read record after record up to the summary (or DataEnd, or what cannot be read)."""
        while self.at < self.limit and self._step():
            pass

    def _step(self) -> bool:
        """Read the record at ``self.at``; False when the data section ends here."""
        at, limit = self.at, self.limit
        if limit - at < 9:
            self.close(index_complete=False)
            self.skipped(
                at, limit, f"is cut: the file ends {limit - at} bytes into a record header"
            )
            self.at = limit
            return False
        opcode, length = _PREFIX.unpack_from(self.buf, at)
        end = at + 9 + length
        if opcode not in _DATA_OPCODES or end > limit:
            return self._broken_record(opcode, length)
        body = self.view[at + 9 : end]
        if opcode == OP_MESSAGE_INDEX:
            self._message_index(body, end)
        else:
            self.close(index_complete=True)
            if opcode == OP_CHUNK:
                chunk = self._open_chunk(body, end)
                if chunk.framing_broken:
                    return self._resync_after_chunk(chunk)
                self._check_chunk_index(chunk)
            else:
                self._loose_record(opcode, length, body, end)
        self.at = end
        self.scan.end_of_data = end
        return opcode != OP_DATA_END

    def _broken_record(self, opcode: int, length: int) -> bool:
        """A record with an unknown opcode or a length past the limit: skip to the next one."""
        at, limit, name, scan = self.at, self.limit, self.name, self.scan
        self.close(index_complete=False)
        kind = "chunk record" if opcode == OP_CHUNK else f"record (opcode 0x{opcode:02x})"
        why = (
            "has no valid opcode"
            if opcode not in _DATA_OPCODES
            else f"claims {length} bytes, only {limit - at - 9} follow"
        )
        resume = _next_record(self.buf, at, limit, self.summary, name)
        if resume is None and self.summary is None and not scan.footer_ok:
            # the end of a torn file: a record cut short, or garbage after the last record
            if opcode in _NOT_MESSAGES:
                scan.warnings.append(
                    f"{name}: the file ends inside a {kind} at byte {at} (no message is lost there)"
                )
            else:
                self.skipped(at, limit, f"is cut: a {kind} that {why}")
            return False
        self.skipped(
            at, resume if resume is not None else limit, f"is unreadable: a {kind} that {why}"
        )
        if resume is None:
            return False
        self.at = resume
        return True

    def _message_index(self, body: memoryview, end: int) -> None:
        """A MessageIndex record: the open chunk's, when it follows that chunk's records."""
        chunk = self.open_chunk
        if chunk is not None and self.at == chunk.index_end:
            try:
                channel_id, entries = _message_index(body)
                chunk.index[channel_id] = entries
            except _PARSE_ERRORS as error:
                self.scan.warnings.append(
                    f"{self.name}: a MessageIndex record at byte {self.at} does not parse ({error})"
                )
            chunk.index_end = end

    def _open_chunk(self, body: memoryview, end: int) -> _Chunk:
        """Decode the chunk record at ``self.at``; it stays open for its MessageIndex records."""
        number = self.numbers.get(self.at, self.next_number)
        chunk = self.open_chunk = _decode_chunk(body, number, self.at, self.name)
        chunk.index_end = end
        self.next_number = number + 1
        return chunk

    def _resync_after_chunk(self, chunk: _Chunk) -> bool:
        """The open ``chunk``'s length field lies: close it and resume at the next record."""
        at = self.at
        resume = _next_record(self.buf, at, self.limit, self.summary, self.name)
        stop = resume if resume is not None else self.limit
        if self.summary is None:
            chunk.length = stop - at
            chunk.index = _indexes_after(self.buf, _fields_end(self.buf, at), stop)
        self.close(index_complete=False)
        if resume is None:
            return False
        self.at = resume
        return True

    def _check_chunk_index(self, chunk: _Chunk) -> None:
        """The open ``chunk`` against the summary's ChunkIndex entry for its offset."""
        at = self.at
        index = self.indexed.get(at)
        if self.summary is not None and chunk.problem is None:
            if index is None:
                self.scan.warnings.append(
                    f"{self.name}: chunk at byte {at} is not in the summary's index"
                )
            elif index.chunk_length != chunk.length:
                chunk.problem = (
                    f"is {chunk.length} bytes, its index entry says {index.chunk_length}"
                )

    def _loose_record(self, opcode: int, length: int, body: memoryview, end: int) -> None:
        """A record outside any chunk: Header, Schema, Channel, Message, Metadata, DataEnd."""
        at, name, scan = self.at, self.name, self.scan
        if opcode == OP_HEADER:
            try:
                scan.header = _parse(Header, body)
            except _PARSE_ERRORS as error:
                scan.warnings.append(f"{name}: its Header record does not parse ({error})")
        elif opcode in (OP_SCHEMA, OP_CHANNEL):
            try:
                record = _parse(Schema if opcode == OP_SCHEMA else Channel, body)
                (scan.schemas if opcode == OP_SCHEMA else scan.channels)[record.id] = record
            except _PARSE_ERRORS as error:
                scan.warnings.append(f"{name}: a record at byte {at} does not parse ({error})")
        elif opcode == OP_MESSAGE:
            if length < _MESSAGE_HEAD.size:
                self.skipped(at, end, "is a Message record shorter than its header")
            else:
                channel_id, _seq, log_ns, publish_ns = _MESSAGE_HEAD.unpack_from(body, 0)
                scan.messages.append((log_ns, publish_ns, channel_id, body[_MESSAGE_HEAD.size :]))
                self.spans.append((at, log_ns, log_ns))
        elif opcode == OP_METADATA:
            try:
                metadata = _parse(Metadata, body)
                if metadata.name == "rosbag2":
                    scan.rosbag2_records.append(metadata.metadata.get("serialized_metadata", ""))
            except _PARSE_ERRORS as error:
                scan.warnings.append(f"{name}: a Metadata record at byte {at} is damaged ({error})")
        elif opcode == OP_DATA_END:
            scan.finished = True
            self.data_end_at = at
            if length >= 4:
                (self.data_crc,) = _U32.unpack_from(body, 0)


def _judge_ending(scan: FileScan, size: int) -> None:
    """Whether the data section was closed, from the footer and DataEnd."""
    if scan.footer_ok:
        scan.finished = True
    elif scan.finished:
        scan.warnings.append(
            f"{scan.name}: its footer is damaged or missing after a complete data section "
            "(DataEnd reached): every record was read; reindex rebuilds the summary"
        )
    else:
        scan.torn = (
            f"{scan.name} ends without a footer: its writer did not close it, or it was cut (its "
            f"data ends at byte {scan.end_of_data} of {size})"
        )


def _check_data_crc(scan: FileScan, view: memoryview, data_crc: int, data_end_at: int) -> None:
    """The data section against DataEnd's CRC, once every chunk verified."""
    if data_crc and not scan.lost:
        computed = zlib.crc32(view[:data_end_at])
        if computed != data_crc:
            scan.warnings.append(
                f"{scan.name}: its data section fails its CRC (stored 0x{data_crc:08x}, computed "
                f"0x{computed:08x}) while every chunk verifies: the damage is in records "
                "outside the chunks (indexes, metadata), no message is lost"
            )


def scan_file(buf: bytes, name: str) -> FileScan:
    """Check every record of one MCAP file (see the module docstring). Damage does not raise:
    it is recorded in the result (``lost``, ``torn``, ``warnings``).

    Raises
    ------
    BagFormatError
        The file does not start with the MCAP magic.
    BagUnsupportedError
        A chunk uses a compression this reader does not know.
    """
    scan = FileScan(name=name, size=len(buf))
    if not buf.startswith(MCAP_MAGIC):
        raise BagFormatError(f"{name} is not an MCAP file (bad magic)")
    summary = _read_summary(buf, scan)
    reader = _RecordReader(buf, name, scan, summary)
    reader.read_all()
    reader.close(
        index_complete=scan.finished or (summary is not None and reader.at >= reader.limit)
    )
    _judge_ending(scan, len(buf))
    if summary is not None:
        scan.statistics = summary.statistics
        for schema_id, schema in summary.schemas.items():
            scan.schemas.setdefault(schema_id, schema)
        for channel_id, channel in summary.channels.items():
            scan.channels.setdefault(channel_id, channel)
    _settle(scan, reader.pending, summary, buf, reader.spans)
    _check_data_crc(scan, reader.view, reader.data_crc, reader.data_end_at)
    return scan


def _settle(
    scan: FileScan,
    chunks: list[_Chunk],
    summary: _Summary | None,
    buf: bytes,
    spans: list[tuple[int, int, int]],
) -> None:
    """Give each chunk its verdict: its messages join the file's, or it is lost."""
    indexed = {c.chunk_start_offset: c for c in summary.chunk_indexes} if summary else {}
    for chunk in chunks:
        for schema in chunk.schemas:
            scan.schemas.setdefault(schema.id, schema)
        for channel in chunk.channels:
            scan.channels.setdefault(channel.id, channel)
    chunks = sorted(chunks, key=lambda c: c.offset)
    scan.chunks = len(indexed) if summary is not None else len(chunks)
    lost: list[tuple[_Chunk, int | None, dict[int, int]]] = []
    for chunk in chunks:
        if chunk.compression:
            scan.chunk_compressions.add(chunk.compression)
        if chunk.problem is None:
            scan.intact_chunks += 1
            scan.messages.extend(m[:4] for m in chunk.messages)
            if chunk.messages:
                times = [m[0] for m in chunk.messages]
                spans.append((chunk.offset, min(times), max(times)))
            continue
        index = indexed.get(chunk.offset)
        messages: int | None = None
        per_channel: dict[int, int] = {}
        if index is not None:
            messages, per_channel = _indexed_counts(buf, index, scan)
            chunk.start_ns, chunk.end_ns = index.message_start_time, index.message_end_time
            chunk.length = index.chunk_length
        elif chunk.index:
            per_channel = {c: len(e) for c, e in chunk.index.items()}
            messages = sum(per_channel.values())
            times = [t for entries in chunk.index.values() for t, _ in entries]
            if times and chunk.start_ns is None:
                chunk.start_ns, chunk.end_ns = min(times), max(times)
        lost.append((chunk, messages, per_channel))
    found = {c.offset for c in chunks}
    for offset, index in indexed.items():
        if offset not in found:  # indexed, but no chunk record where the index says
            ghost = _Chunk(
                number=list(indexed).index(offset),
                offset=offset,
                length=index.chunk_length,
                start_ns=index.message_start_time,
                end_ns=index.message_end_time,
                problem="is not where the summary's index puts it",
            )
            lost.append((ghost, *_indexed_counts(buf, index, scan)))
    spans.sort()
    for chunk, messages, per_channel in sorted(lost, key=lambda item: item[0].offset):
        start, end, bounded = chunk.start_ns, chunk.end_ns, False
        if start is None:  # no time range of its own: the neighbouring messages' range
            before = [last for offset, _first, last in spans if offset < chunk.offset]
            after = [
                first for offset, first, _last in spans if offset >= chunk.offset + chunk.length
            ]
            start = max(before) if before else None
            end = min(after) if after else None
            bounded = True
        scan.lost.append(
            LostRegion(
                file=scan.name,
                offset=chunk.offset,
                length=chunk.length,
                reason=chunk.problem or "",
                chunk=chunk.number,
                start_ns=start,
                end_ns=end,
                messages=messages,
                per_topic={scan.topic_of(c): n for c, n in per_channel.items() if n},
                bounded=bounded,
            )
        )
    _orphans(scan)


def _orphans(scan: FileScan) -> None:
    """Messages on a channel whose Channel record is lost cannot be attributed: lost too."""
    orphaned = [m for m in scan.messages if m[2] not in scan.channels]
    if not orphaned:
        return
    scan.messages = [m for m in scan.messages if m[2] in scan.channels]
    by_channel: dict[int, list[int]] = defaultdict(list)
    for message in orphaned:
        by_channel[message[2]].append(message[0])
    for channel_id, times in sorted(by_channel.items()):
        scan.lost.append(
            LostRegion(
                file=scan.name,
                offset=0,
                length=0,
                reason=f"are on channel {channel_id}, whose Channel record is lost",
                start_ns=min(times),
                end_ns=max(times),
                messages=len(times),
                per_topic={f"<channel {channel_id}>": len(times)},
            )
        )


# --------------------------------------------------------------------------------------
# The bag's verdict
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FileIntegrity:
    """One storage file's state, as scanned."""

    name: str
    compression: str  # file compression ("" or "zstd")
    footer_ok: bool
    finished: bool
    chunks: int
    intact_chunks: int
    messages: int  # readable messages
    chunk_compressions: tuple[str, ...]
    last_log_ns: int | None

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "file_compression": self.compression,
            "footer_ok": self.footer_ok,
            "finished": self.finished,
            "chunks": self.chunks,
            "intact_chunks": self.intact_chunks,
            "readable_messages": self.messages,
            "chunk_compressions": list(self.chunk_compressions),
            "last_log_ns": self.last_log_ns,
        }


@dataclass(frozen=True)
class BagIntegrity:
    """What a bag's files hold against what they promise; ``ok`` when nothing is wrong."""

    path: str
    files: tuple[FileIntegrity, ...]
    lost: tuple[LostRegion, ...]  # every stretch that was skipped
    found: Mapping[str, int]  # readable messages per topic
    unreadable: Mapping[str, int]  # per topic, messages known to be in the lost stretches
    promised: Mapping[str, int] | None  # per topic, by metadata.yaml (None: no metadata.yaml)
    promised_total: int | None
    problems: tuple[str, ...]  # each a thing wrong with the data; empty: the bag is intact
    warnings: tuple[str, ...]  # damage that loses no message (indexes, summary)
    cut_streams: tuple[str, ...] = ()  # compressed files whose stream breaks or ends early

    @property
    def ok(self) -> bool:
        return not self.problems

    @property
    def found_total(self) -> int:
        return sum(self.found.values())

    @property
    def skipped_messages(self) -> int:
        """Messages known to be in the skipped stretches."""
        return sum(r.messages or 0 for r in self.lost)

    @property
    def unknown_regions(self) -> int:
        """Skipped stretches whose message count the file does not tell."""
        return sum(r.messages is None for r in self.lost)

    def missing(self) -> dict[str, int]:
        """Per topic, messages metadata.yaml promises beyond those readable."""
        if self.promised is None:
            return {}
        return {
            t: n - self.found.get(t, 0)
            for t, n in self.promised.items()
            if n > self.found.get(t, 0)
        }

    def summary(self) -> str:
        """One line: what is wrong (or that nothing is)."""
        if self.ok:
            return f"bag {self.path} is intact: {self.found_total} messages"
        damaged = bool(self.lost or self.cut_streams)
        items = list(self.problems)
        if len(items) > 3:
            items = [*items[:3], f"and {len(items) - 3} more"]
        promised = (
            f" of the {self.promised_total} metadata.yaml promises"
            if self.promised_total is not None
            else ""
        )
        return (
            f"bag {self.path} is {'damaged' if damaged else 'short'}: {'; '.join(items)} "
            f"[{self.found_total} messages readable{promised}]"
        )

    def report_lines(self) -> list[str]:
        """Exactly what was skipped or is missing, one line each."""
        lines = [f"skipped {r.describe()}" for r in self.lost]
        lines += [p for p in self.problems if not any(p == r.describe() for r in self.lost)]
        missing = self.missing()
        if missing and self.promised is not None:
            lines.append(
                "missing against metadata.yaml: "
                + ", ".join(f"{t} {n} of {self.promised[t]}" for t, n in missing.items())
            )
        return lines

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready account (``incomplete``: something was skipped, short or mismatched)."""
        return {
            "incomplete": not self.ok,
            "summary": self.summary(),
            "problems": list(self.problems),
            "warnings": list(self.warnings),
            "skipped": [r.to_dict() for r in self.lost],
            "skipped_messages": self.skipped_messages,
            "skipped_regions_of_unknown_size": self.unknown_regions,
            "readable_messages": self.found_total,
            "readable": dict(self.found),
            "promised_messages": self.promised_total,
            "promised": None if self.promised is None else dict(self.promised),
            "missing": self.missing(),
            "files": [f.to_dict() for f in self.files],
        }


def _counts(diffs: Sequence[tuple[str, int, int, int]]) -> str:
    """The first mismatching topics, in the bag's topic order (the full list is in to_dict)."""
    top = diffs[:4]
    text = ", ".join(
        f"{t} {p} promised, {f} found" + (f" (+{u} unreadable)" if u else "") for t, p, f, u in top
    )
    return text + (", ..." if len(diffs) > 4 else "")


def assess(
    path: str,
    metadata: BagMetadata | None,
    scans: Sequence[FileScan],
    compressions: Sequence[str] = (),
    load_problems: Sequence[str] = (),
) -> BagIntegrity:
    """The verdict on a bag: its files' scans against its metadata.yaml (None: none) and
    against each file's Statistics record."""
    problems: list[str] = []
    warnings: list[str] = [w for s in scans for w in s.warnings]
    lost = tuple(r for s in scans for r in s.lost)
    problems += [r.describe() for r in lost]
    problems += list(load_problems)
    found: Counter[str] = Counter()
    unreadable: Counter[str] = Counter()
    files = []
    for i, scan in enumerate(scans):
        found.update(scan.found_per_topic())
        unreadable.update(scan.lost_per_topic())
        last = scan.last_log_ns()
        files.append(
            FileIntegrity(
                name=scan.name,
                compression=compressions[i] if i < len(compressions) else "",
                footer_ok=scan.footer_ok,
                finished=scan.finished,
                chunks=scan.chunks,
                intact_chunks=scan.intact_chunks,
                messages=len(scan.messages),
                chunk_compressions=tuple(sorted(scan.chunk_compressions)),
                last_log_ns=last,
            )
        )
        if scan.torn is not None:
            after = f", last readable log time {format_log_time(last)} s" if last else ""
            problems.append(
                f"{scan.torn}{after}; {len(scan.messages)} messages in {scan.intact_chunks} "
                "intact chunks are readable, what it had not yet written is not in the file"
            )
        stats = scan.statistics
        known = sum(r.messages or 0 for r in scan.lost)
        if stats is not None and not any(r.messages is None for r in scan.lost):
            held = len(scan.messages) + known
            if stats.message_count != held:
                problems.append(
                    f"{scan.name}: its Statistics record counts {stats.message_count} messages, "
                    f"{len(scan.messages)} are readable and {known} unreadable"
                )
    promised: dict[str, int] | None = None
    promised_total: int | None = None
    if metadata is not None:
        promised = {
            t.topic_metadata.name: t.message_count for t in metadata.topics_with_message_count
        }
        promised_total = metadata.message_count
        diffs = [
            (t, promised.get(t, 0), found.get(t, 0), unreadable.get(t, 0))
            for t in dict.fromkeys([*promised, *found, *unreadable])
            if promised.get(t, 0) != found.get(t, 0) + unreadable.get(t, 0)
        ]
        total_found, total_unreadable = sum(found.values()), sum(unreadable.values())
        if diffs or promised_total != total_found + total_unreadable:
            text = f"metadata.yaml promises {promised_total} messages, the files hold {total_found}"
            if total_unreadable:
                text += f" readable and {total_unreadable} unreadable"
            # first: the numbers a reader of the one-line summary needs most
            problems.insert(0, text + (f" ({_counts(diffs)})" if diffs else ""))
        if len(scans) > 1:
            by_name = {f.path: f.message_count for f in metadata.files}
            for scan in scans:
                name = scan.name.removesuffix(".zstd")
                known = sum(r.messages or 0 for r in scan.lost)
                if name in by_name and by_name[name] != len(scan.messages) + known:
                    problems.append(
                        f"metadata.yaml promises {by_name[name]} messages in {name}, it holds "
                        f"{len(scan.messages)} readable and {known} unreadable"
                    )
    return BagIntegrity(
        path=path,
        files=tuple(files),
        lost=lost,
        found=dict(found),
        unreadable=dict(unreadable),
        promised=promised,
        promised_total=promised_total,
        problems=tuple(problems),
        warnings=tuple(warnings),
        cut_streams=tuple(load_problems),
    )
