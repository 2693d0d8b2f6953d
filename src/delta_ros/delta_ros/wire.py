"""sensor_msgs/JointState as CDR bytes, without a Python message on the 1 kHz path.

The per-step messages (/joint_states, /jointN/effort_command) are JointStates of a fixed set of
joints. Building a Python message, converting it to C and serializing it costs rclpy tens of
microseconds per message on each side; the bytes themselves are a dozen fields. ``JointStateWire``
encodes the bytes rmw_fastrtps would put on the wire (XCDR1, little endian, the layout of
``rclpy.serialization.serialize_message``; padding is written as zeros where Fast DDS leaves
whatever was in its buffer) and decodes any serialized JointState, whatever its names: the
decoder reads the lengths it finds, so a message from another publisher is read as correctly as
one of ours. Published with ``Publisher.publish(bytes)`` and taken with ``raw=True``
subscriptions (docs/model.md section 6).

CDR as used here: a 4-byte encapsulation header (``00 01 00 00``: CDR, little endian), then the
fields in order, each primitive aligned to its size counted from the end of that header; a
string is a uint32 length (including the terminating NUL), the bytes and the NUL; a sequence is
a uint32 count and its elements.

JointState: header (stamp: int32 sec, uint32 nanosec; frame_id: string), name: string[],
position, velocity, effort: float64[].
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import NamedTuple

ENCAPSULATION = b"\x00\x01\x00\x00"
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")


class WireError(ValueError):
    """Bytes that are not a little-endian CDR JointState."""


class DecodedJointState(NamedTuple):
    """What the control loop reads of a JointState: stamp [ns], names, and the three arrays."""

    stamp_ns: int
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


def _pad(offset: int, alignment: int) -> int:
    """Bytes of padding before a field of ``alignment`` at ``offset`` (from the data start)."""
    return -offset % alignment


def _string(text: str, offset: int) -> bytes:
    data = text.encode() + b"\x00"
    return b"\x00" * _pad(offset, 4) + _U32.pack(len(data)) + data


def _string_check(text: str, offset: int) -> tuple[int, bytes]:
    """(offset in the message, the bytes that must be there) of a string written at
    ``offset`` (from the data start): its length and characters, not the padding before it."""
    data = text.encode() + b"\x00"
    return 4 + offset + _pad(offset, 4), _U32.pack(len(data)) + data


class JointStateWire:
    """Encoder of the JointStates of one set of joints, and decoder of any JointState.

    ``encode(stamp_ns, position, velocity, effort)`` returns the serialized message: the part
    after the stamp (frame_id and names) is built once; each call packs the stamp and the three
    arrays (each of ``len(names)`` values, or empty).

    ``decode(data)`` reads a message laid out as ``expect`` says (array lengths, e.g.
    ``(3, 3, 3)``; names and frame_id as given) with one precompiled unpack, after checking its
    length, names and counts; anything else goes to ``decode_joint_state``. Both give the same
    result for the same bytes.
    """

    def __init__(
        self,
        names: Sequence[str],
        frame_id: str = "",
        expect: Sequence[tuple[int, int, int]] = (),
    ) -> None:
        self.names = tuple(names)
        body = _string(frame_id, _STAMP.size)
        checks = [_string_check(frame_id, _STAMP.size)]
        offset = _STAMP.size + len(body)
        body += b"\x00" * _pad(offset, 4) + _U32.pack(len(self.names))
        checks.append((4 + offset + _pad(offset, 4), _U32.pack(len(self.names))))
        for name in self.names:
            offset = _STAMP.size + len(body)
            body += _string(name, offset)
            checks.append(_string_check(name, offset))
        self._fixed = body  # frame_id and names, from the end of the stamp
        self._after_stamp = _STAMP.size + len(body)  # offset of the position count
        self._arrays: dict[tuple[int, int, int], tuple[struct.Struct, ...]] = {}
        self._checks = tuple(checks)
        self._decoders: dict[int, tuple[struct.Struct, tuple[int, int, int]]] = {}
        for counts in expect:
            fmt = (
                "<4xiI"
                + "x" * len(self._fixed)
                + "".join(part.format[1:] for part in self._layout(tuple(counts)))
            )
            layout = struct.Struct(fmt)
            self._decoders[layout.size] = (layout, tuple(counts))

    def decode(self, data: bytes) -> DecodedJointState:
        """The message in ``data``; the fast path for the expected layouts (class docstring)."""
        known = self._decoders.get(len(data))
        if known is not None and data[:2] == ENCAPSULATION[:2]:
            layout, (n1, n2, n3) = known
            if all(data[at : at + len(want)] == want for at, want in self._checks):
                values = layout.unpack_from(data)
                if values[2] == n1 and values[3 + n1] == n2 and values[4 + n1 + n2] == n3:
                    return DecodedJointState(
                        values[0] * 1_000_000_000 + values[1],
                        self.names,
                        values[3 : 3 + n1],
                        values[4 + n1 : 4 + n1 + n2],
                        values[5 + n1 + n2 : 5 + n1 + n2 + n3],
                    )
        return decode_joint_state(data)

    def _layout(self, counts: tuple[int, int, int]) -> tuple[struct.Struct, ...]:
        """One Struct per array (its padding, count, padding, values), for these counts."""
        layout = self._arrays.get(counts)
        if layout is None:
            parts = []
            offset = self._after_stamp
            for n in counts:
                fmt = "<" + "x" * _pad(offset, 4) + "I"
                offset += _pad(offset, 4) + 4
                if n:
                    fmt += "x" * _pad(offset, 8) + f"{n}d"
                    offset += _pad(offset, 8) + 8 * n
                parts.append(struct.Struct(fmt))
            layout = self._arrays[counts] = tuple(parts)
        return layout

    def encode(
        self,
        stamp_ns: int,
        position: Sequence[float] = (),
        velocity: Sequence[float] = (),
        effort: Sequence[float] = (),
    ) -> bytes:
        arrays = (position, velocity, effort)
        layout = self._layout(tuple(len(a) for a in arrays))
        sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
        out = [ENCAPSULATION, _STAMP.pack(sec, nanosec), self._fixed]
        for part, values in zip(layout, arrays):
            out.append(part.pack(len(values), *values))
        return b"".join(out)


def decode_joint_state(data: bytes) -> DecodedJointState:
    """Read a serialized JointState (any names, any array lengths); raises WireError on bytes
    that are not one (short, not little-endian CDR, lengths past the end)."""
    if len(data) < 4 + _STAMP.size or data[:2] != ENCAPSULATION[:2]:
        raise WireError("not a little-endian CDR message")
    view = memoryview(data)[4:]
    size = len(view)
    try:
        sec, nanosec = _STAMP.unpack_from(view, 0)
        offset = _STAMP.size
        (length,) = _U32.unpack_from(view, offset)  # frame_id
        offset += 4 + length
        offset += _pad(offset, 4)
        (count,) = _U32.unpack_from(view, offset)
        offset += 4
        names = []
        for _ in range(count):
            offset += _pad(offset, 4)
            (length,) = _U32.unpack_from(view, offset)
            offset += 4
            if length < 1 or offset + length > size:
                raise WireError("string past the end of the message")
            names.append(bytes(view[offset : offset + length - 1]).decode())
            offset += length
        arrays = []
        for _ in range(3):
            offset += _pad(offset, 4)
            (count,) = _U32.unpack_from(view, offset)
            offset += 4
            if count:
                offset += _pad(offset, 8)
                if offset + 8 * count > size:
                    raise WireError("array past the end of the message")
                arrays.append(struct.unpack_from(f"<{count}d", view, offset))
                offset += 8 * count
            else:
                arrays.append(())
    except struct.error as error:
        raise WireError(f"truncated message: {error}") from None
    except UnicodeDecodeError as error:
        raise WireError(f"a joint name is not UTF-8: {error}") from None
    return DecodedJointState(
        stamp_ns=sec * 1_000_000_000 + nanosec,
        name=tuple(names),
        position=arrays[0],
        velocity=arrays[1],
        effort=arrays[2],
    )


_CLOCK = struct.Struct("<4siI")


def encode_clock(stamp_ns: int) -> bytes:
    """rosgraph_msgs/Clock of ``stamp_ns`` as CDR bytes."""
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return _CLOCK.pack(ENCAPSULATION, sec, nanosec)


def decode_clock(data: bytes) -> int:
    """The time [ns] of a serialized rosgraph_msgs/Clock; raises WireError on other bytes."""
    if len(data) < _CLOCK.size or data[:2] != ENCAPSULATION[:2]:
        raise WireError("not a little-endian CDR Clock")
    _, sec, nanosec = _CLOCK.unpack_from(data)
    return sec * 1_000_000_000 + nanosec
