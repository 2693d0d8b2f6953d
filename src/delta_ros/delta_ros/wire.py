"""sensor_msgs/JointState and trajectory_msgs/JointTrajectory as CDR bytes, without a Python
message on the 1 kHz path.

The per-step messages (/joint_states, /jointN/effort_command) are JointStates of a fixed set of
joints. Building a Python message, converting it to C and serializing it costs rclpy tens of
microseconds per message on each side; the bytes themselves are a dozen fields. ``JointStateWire``
encodes the bytes rmw_fastrtps would put on the wire (XCDR1, little endian, the layout of
``rclpy.serialization.serialize_message``; padding is written as zeros where Fast DDS leaves
whatever was in its buffer) and decodes any serialized JointState, whatever its names: the
decoder reads the lengths it finds, so a message from another publisher is read as correctly as
one of ours. Published with ``Publisher.publish(bytes)`` and taken with ``raw=True``
subscriptions (docs/model.md section 6).

/joint_reference carries a window of up to ``reference_window_steps`` points ahead in one
JointTrajectory: ``JointTrajectoryWire`` encodes the trajectory node's windows, and
``decode_joint_trajectory`` reads any serialized JointTrajectory into a ``TrajectoryWindow`` of
per-joint columns (one unpack for the usual layout; every other layout read field by field).

CDR as used here: a 4-byte encapsulation header (``00 01 00 00``: CDR, little endian), then the
fields in order, each primitive aligned to its size counted from the end of that header; a
string is a uint32 length (including the terminating NUL), the bytes and the NUL; a sequence is
a uint32 count and its elements.

JointState: header (stamp: int32 sec, uint32 nanosec; frame_id: string), name: string[],
position, velocity, effort: float64[].

JointTrajectory: header, joint_names: string[], points: JointTrajectoryPoint[]; a point:
positions, velocities, accelerations, effort: float64[], time_from_start (int32 sec, uint32
nanosec).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Any, NamedTuple

ENCAPSULATION = b"\x00\x01\x00\x00"
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")


class WireError(ValueError):
    """Bytes that are not a little-endian CDR message of the type expected."""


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


def _read_strings(view: memoryview, offset: int, size: int) -> tuple[list[str], int]:
    """The CDR string sequence at ``offset`` (4-aligned: its count, then each string's length,
    bytes and NUL) of a message body ``size`` bytes long, and the offset after it."""
    (count,) = _U32.unpack_from(view, offset)
    offset += 4
    if 4 * count > size - offset:
        raise WireError("strings past the end of the message")
    names = []
    for _ in range(count):
        offset += _pad(offset, 4)
        (length,) = _U32.unpack_from(view, offset)
        offset += 4
        if length < 1 or offset + length > size:
            raise WireError("string past the end of the message")
        names.append(bytes(view[offset : offset + length - 1]).decode())
        offset += length
    return names, offset


def _string_check(text: str, offset: int) -> tuple[int, bytes]:
    """(offset in the message, the bytes that must be there) of a string written at
    ``offset`` (from the data start): its length and characters, not the padding before it."""
    data = text.encode() + b"\x00"
    return 4 + offset + _pad(offset, 4), _U32.pack(len(data)) + data


def header_stamp_ns(data: bytes) -> int:
    """The header stamp [ns] of a serialized message that begins with a std_msgs/Header (a
    JointState, a JointTrajectory), read without decoding the rest; raises WireError on bytes
    too short or not little-endian CDR."""
    if len(data) < 4 + _STAMP.size or data[:2] != ENCAPSULATION[:2]:
        raise WireError("not a little-endian CDR message")
    sec, nanosec = _STAMP.unpack_from(data, 4)
    return sec * 1_000_000_000 + nanosec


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
    stamp_ns = header_stamp_ns(data)
    view = memoryview(data)[4:]
    size = len(view)
    try:
        offset = _STAMP.size
        (length,) = _U32.unpack_from(view, offset)  # frame_id
        offset += 4 + length
        offset += _pad(offset, 4)
        names, offset = _read_strings(view, offset, size)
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
        stamp_ns=stamp_ns,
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


# --- trajectory_msgs/JointTrajectory -------------------------------------------------------------


class TrajectoryWindow(NamedTuple):
    """A decoded JointTrajectory, in columns: point k of joint ``joint_names[i]`` is at
    ``start_ns + offsets_ns[k]`` [ns] with position ``positions[i][k]``, velocity
    ``velocities[i][k]``, acceleration ``accelerations[i][k]`` and effort ``efforts[i][k]``.

    Each of the four is a tuple of ``len(joint_names)`` columns of ``len(offsets_ns)`` values,
    or ``()`` when the points carry none of it (no points, or every point's array empty)."""

    joint_names: tuple[str, ...]
    start_ns: int  # header.stamp
    offsets_ns: tuple[int, ...]  # each point's time_from_start
    positions: tuple[tuple[float, ...], ...]
    velocities: tuple[tuple[float, ...], ...]
    accelerations: tuple[tuple[float, ...], ...]
    efforts: tuple[tuple[float, ...], ...]
    frame_id: str = ""


_CACHED_LAYOUTS = 16  # point layouts kept per cache (window sizes, alignments) [-]


def _points_format(start: int, n: int, counts: int, points: int) -> tuple[str, int]:
    """The struct format (no byte order) of a points sequence at ``start`` (from the data
    start, 4-aligned): its count, then ``points`` points of ``counts`` arrays of ``n`` values
    each and ``4 - counts`` empty ones, and time_from_start; and the offset after it."""
    parts = ["I"]
    offset = start + 4
    for _ in range(points):
        for array in range(4):
            parts.append("x" * _pad(offset, 4) + "I")
            offset += _pad(offset, 4) + 4
            if array < counts and n:
                parts.append("x" * _pad(offset, 8) + f"{n}d")
                offset += _pad(offset, 8) + 8 * n
        parts.append("iI")  # time_from_start, 4-aligned after a count or doubles
        offset += 8
    return "".join(parts), offset


def _cached(cache: dict, key: tuple, make) -> struct.Struct:
    layout = cache.get(key)
    if layout is None:
        if len(cache) >= _CACHED_LAYOUTS:
            cache.clear()
        layout = cache[key] = make()
    return layout


class JointTrajectoryWire:
    """Encoder of the trajectory node's JointTrajectories: one set of joints, every point with
    positions, velocities and accelerations of each joint and no effort.

    ``encode(start_ns, offsets_ns, positions, velocities, accelerations)`` returns the
    serialized message: header stamp ``start_ns``, and per point k time_from_start
    ``offsets_ns[k]`` [ns] and the three sequences ``positions[k]`` ... (each of
    ``len(joint_names)`` floats). The bytes are those rmw_fastrtps puts on the wire for the same
    typed message, padding written as zeros (``serialize_message`` leaves it uninitialised and
    appends its unused reserve). The part after the stamp up to the points (frame_id, names) is
    built once; the points are packed with one precompiled Struct per window size.
    """

    def __init__(self, joint_names: Sequence[str], frame_id: str = "") -> None:
        self.joint_names = tuple(joint_names)
        body = _string(frame_id, _STAMP.size)
        offset = _STAMP.size + len(body)
        body += b"\x00" * _pad(offset, 4) + _U32.pack(len(self.joint_names))
        for name in self.joint_names:
            body += _string(name, _STAMP.size + len(body))
        offset = _STAMP.size + len(body)
        body += b"\x00" * _pad(offset, 4)
        self._fixed = body  # frame_id, names, the padding before the points count
        self._points_at = _STAMP.size + len(body)  # offset of the points count
        self._layouts: dict[tuple, struct.Struct] = {}

    def _layout(self, points: int) -> struct.Struct:
        n = len(self.joint_names)
        return _cached(
            self._layouts,
            (points,),
            lambda: struct.Struct("<" + _points_format(self._points_at, n, 3, points)[0]),
        )

    def encode(
        self,
        start_ns: int,
        offsets_ns: Sequence[int],
        positions: Sequence[Sequence[float]],
        velocities: Sequence[Sequence[float]],
        accelerations: Sequence[Sequence[float]],
    ) -> bytes:
        n = len(self.joint_names)
        count = len(offsets_ns)
        if not len(positions) == len(velocities) == len(accelerations) == count:
            raise ValueError(
                f"{count} offsets, {len(positions)} positions, {len(velocities)} velocities, "
                f"{len(accelerations)} accelerations: one of each per point"
            )
        values: list = [count]
        for offset_ns, q, qd, qdd in zip(offsets_ns, positions, velocities, accelerations):
            if not len(q) == len(qd) == len(qdd) == n:
                raise ValueError(
                    f"a point has {len(q)}, {len(qd)}, {len(qdd)} values for {n} joints"
                )
            values += (n, *q, n, *qd, n, *qdd, 0, *divmod(int(offset_ns), 1_000_000_000))
        sec, nanosec = divmod(int(start_ns), 1_000_000_000)
        return b"".join(
            (
                ENCAPSULATION,
                _STAMP.pack(sec, nanosec),
                self._fixed,
                self._layout(count).pack(*values),
            )
        )


_FAST_LAYOUTS: dict[tuple, tuple[struct.Struct, int]] = {}  # (offset % 8, n, points) -> layout


def _fast_layout(at: int, n: int, points: int) -> tuple[struct.Struct, int]:
    """The Struct of a points sequence at ``at`` of ``points`` points with n, n, n, 0 values
    (the trajectory node's), and its size."""

    def make() -> tuple[struct.Struct, int]:
        fmt, end = _points_format(at % 8, n, 3, points)
        return struct.Struct("<" + fmt), end - at % 8

    return _cached(_FAST_LAYOUTS, (at % 8, n, points), make)


def decode_joint_trajectory(data: bytes) -> TrajectoryWindow:
    """Read a serialized JointTrajectory (any names, frame_id, number of points, arrays) into a
    ``TrajectoryWindow``; raises WireError on bytes that are not one (short, not little-endian
    CDR, lengths past the end) and on a message whose points hold an array of neither
    ``len(joint_names)`` nor 0 values, or hold that array in some points and not in others.

    The trajectory node's layout (positions, velocities and accelerations of every joint, no
    effort) is read with one precompiled unpack; any other one point by point, to the same
    result for the same bytes."""
    start_ns = header_stamp_ns(data)
    view = memoryview(data)[4:]
    size = len(view)
    try:
        offset = _STAMP.size
        (length,) = _U32.unpack_from(view, offset)  # frame_id
        offset += 4
        if length < 1 or offset + length > size:
            raise WireError("frame_id past the end of the message")
        frame_id = bytes(view[offset : offset + length - 1]).decode()
        offset += length
        offset += _pad(offset, 4)
        names, offset = _read_strings(view, offset, size)
        offset += _pad(offset, 4)
        (points,) = _U32.unpack_from(view, offset)
        if 20 * points > size - offset - 4:  # a point is 20 bytes at least
            raise WireError("points past the end of the message")
        n = len(names)
        columns = None
        if n and points:
            layout, length = _fast_layout(offset, n, points)
            if offset + length <= size:
                columns = _fast_columns(layout.unpack_from(view, offset), n, points)
        if columns is None:
            columns = _read_points(view, offset + 4, n, points)
    except struct.error as error:
        raise WireError(f"truncated message: {error}") from None
    except UnicodeDecodeError as error:
        raise WireError(f"a string is not UTF-8: {error}") from None
    offsets_ns, positions, velocities, accelerations, efforts = columns
    return TrajectoryWindow(
        tuple(names),
        start_ns,
        offsets_ns,
        positions,
        velocities,
        accelerations,
        efforts,
        frame_id,
    )


def _fast_columns(values: tuple, n: int, points: int) -> tuple | None:
    """The columns of the trajectory node's layout from its unpacked ``values`` (the points
    count, then per point: n, n values, n, n values, n, n values, 0, sec, nanosec), or None
    when the counts say the layout is another."""
    stride = 3 * n + 6
    if not (
        values[1::stride].count(n) == points
        and values[2 + n :: stride].count(n) == points
        and values[3 + 2 * n :: stride].count(n) == points
        and values[4 + 3 * n :: stride].count(0) == points
    ):
        return None
    secs, nanosecs = values[5 + 3 * n :: stride], values[6 + 3 * n :: stride]
    if secs.count(0) == points:  # a window shorter than a second (the usual case)
        offsets_ns = nanosecs
    else:
        offsets_ns = tuple([s * 1_000_000_000 + ns for s, ns in zip(secs, nanosecs)])
    return (
        offsets_ns,
        tuple(values[2 + i :: stride] for i in range(n)),
        tuple(values[3 + n + i :: stride] for i in range(n)),
        tuple(values[4 + 2 * n + i :: stride] for i in range(n)),
        (),
    )


_KINDS = ("positions", "velocities", "accelerations", "effort")


def _read_points(view: memoryview, offset: int, n: int, points: int) -> tuple:
    """The columns of ``points`` points from ``offset`` on, read field by field."""
    size = len(view)
    arrays: list[list[tuple[float, ...]]] = [[], [], [], []]
    offsets_ns = []
    for _ in range(points):
        for kind in arrays:
            offset += _pad(offset, 4)
            (count,) = _U32.unpack_from(view, offset)
            offset += 4
            if count:
                offset += _pad(offset, 8)
                if 8 * count > size - offset:
                    raise WireError("array past the end of the message")
                kind.append(struct.unpack_from(f"<{count}d", view, offset))
                offset += 8 * count
            else:
                kind.append(())
        offset += _pad(offset, 4)
        sec, nanosec = _STAMP.unpack_from(view, offset)
        offset += _STAMP.size
        offsets_ns.append(sec * 1_000_000_000 + nanosec)
    columns = []
    for kind, values in zip(_KINDS, arrays):
        lengths = {len(v) for v in values}
        if lengths <= {0}:
            columns.append(())
        elif lengths == {n}:
            flat = [x for v in values for x in v]
            columns.append(tuple(tuple(flat[i::n]) for i in range(n)))
        else:
            raise WireError(
                f"the points hold {sorted(lengths)} {kind} for {n} joint names (0 or {n} in all)"
            )
    return (tuple(offsets_ns), *columns)


# ---------------------------------------------------------------------------------------------
# Messages of other types that differ from a sample only in a few fields (CdrTemplate).

_PRIMITIVES = {
    "boolean": "?",
    "octet": "c",
    "uint8": "B",
    "int8": "b",
    "uint16": "H",
    "int16": "h",
    "uint32": "I",
    "int32": "i",
    "uint64": "Q",
    "int64": "q",
    "float": "f",
    "double": "d",
}


def _field_kind(kind: str) -> tuple[str, str, int | None]:
    """('scalar' | 'sequence' | 'array', element type, array length) of an rclpy field type
    (``get_fields_and_field_types``); bounds of bounded strings and sequences are dropped."""
    if kind.startswith("sequence<"):
        return "sequence", kind[len("sequence<") : -1].split(",")[0].strip(), None
    if kind.endswith("]"):
        element, _, length = kind[:-1].rpartition("[")
        return "array", element, int(length)
    return "scalar", kind, None


class _Hole(NamedTuple):
    """Where ``CdrTemplate.encode`` writes values: a fixed run of primitives (``layout``), or a
    sequence of elements of ``doubles`` float64 each (its count, padding and values)."""

    layout: struct.Struct | None
    doubles: int
    pad: int  # variable hole: bytes of padding between the count and the first value


class CdrTemplate:
    """CDR bytes of messages that are a sample message but for a few fields (the holes).

    The sample's type is read through rclpy's introspection (``get_fields_and_field_types``)
    and written as ``serialize_message`` writes it (XCDR1, little endian, module docstring);
    every field but the holes is serialized once. A hole is a field's path from the message,
    names and sequence indices, e.g. ``("header", "stamp")`` or ``("markers", 4, "points")``,
    listed in the order of the message. Each call of ``encode`` gives one value sequence per
    hole: the primitives of the field flattened in field order (a stamp: ``(sec, nanosec)``; a
    Point: ``(x, y, z)``), or, for a hole that is a sequence of elements made of float64 only
    (e.g. ``geometry_msgs/Point[]``), all its elements' values flattened, or those values
    already packed as little-endian float64 bytes (``numpy.ndarray.tobytes`` of a '<f8'
    array): any number of elements if the sample's sequence has some, none if it is empty (the
    padding after the sequence depends on that; keep a template per case).
    """

    def __init__(self, sample: Any, holes: Sequence[tuple]) -> None:
        self._wanted = [tuple(h) for h in holes]
        self._chunks: list[bytes] = []
        self._holes: list[_Hole] = []
        self._buffer = bytearray()
        self._offset = 0
        self._fmt: list[str] | None = None  # the format of the fixed hole being compiled
        self._message(sample, ())
        if len(self._holes) != len(self._wanted):
            found = len(self._holes)
            raise ValueError(
                f"hole {self._wanted[found]!r} is not a field of the sample (or out of order)"
            )
        self._tail = bytes(self._buffer)
        del self._buffer, self._fmt

    # -- compiling
    def _primitive(self, code: str, value: Any) -> None:
        size = struct.calcsize(code)
        pad = _pad(self._offset, min(size, 8))
        if self._fmt is not None:
            self._fmt.append("x" * pad + code)
        else:
            self._buffer += b"\x00" * pad + struct.pack("<" + code, value)
        self._offset += pad + size

    def _string(self, text: str) -> None:
        if self._fmt is not None:
            raise ValueError("a hole cannot hold a string")
        data = text.encode() + b"\x00"
        self._primitive("I", len(data))
        self._buffer += data
        self._offset += len(data)

    def _value(self, value: Any, element: str, path: tuple) -> None:
        code = _PRIMITIVES.get(element)
        if code is not None:
            self._primitive(code, value)
        elif element == "string" or element.startswith("string<"):
            self._string(value)
        elif "/" in element:
            self._message(value, path)
        else:
            raise ValueError(f"field type {element!r} is not supported")

    def _message(self, msg: Any, path: tuple) -> None:
        for name, kind in msg.get_fields_and_field_types().items():
            here = (*path, name)
            wanted = len(self._holes) < len(self._wanted) and self._wanted[len(self._holes)]
            if here == wanted:
                self._hole(getattr(msg, name), kind, here)
            else:
                self._field(getattr(msg, name), kind, here)

    def _field(self, value: Any, kind: str, path: tuple) -> None:
        shape, element, _ = _field_kind(kind)
        if shape == "scalar":
            self._value(value, element, path)
            return
        if shape == "sequence":
            self._primitive("I", len(value))
        for i, item in enumerate(value):
            here = (*path, i)
            wanted = len(self._holes) < len(self._wanted) and self._wanted[len(self._holes)]
            if here == wanted and "/" in element:
                self._hole(item, element, here)
            else:
                self._value(item, element, here)

    def _hole(self, value: Any, kind: str, path: tuple) -> None:
        if self._fmt is not None:
            raise ValueError(f"hole {path!r} inside another hole")
        shape, element, _ = _field_kind(kind)
        if shape == "sequence":  # a variable hole: the count, then elements of float64 only
            pad = _pad(self._offset, 4)
            self._buffer += b"\x00" * pad
            self._offset += pad + 4  # the count, written per call
            self._chunks.append(bytes(self._buffer))
            self._buffer = bytearray()
            self._fmt = []
            for i, item in enumerate(value[:1]):
                self._value(item, element, (*path, i))
            codes = "".join(self._fmt)
            values = codes.lstrip("x")
            if values.strip("d"):
                raise ValueError(f"hole {path!r}: a sequence hole holds float64 values only")
            self._offset += 8 * len(values) * max(len(value) - 1, 0)
            self._holes.append(_Hole(None, len(values), len(codes) - len(values)))
        else:
            self._chunks.append(bytes(self._buffer))
            self._buffer = bytearray()
            self._fmt = []
            self._value(value, element, path)
            self._holes.append(_Hole(struct.Struct("<" + "".join(self._fmt)), 0, 0))
        self._fmt = None

    # -- encoding
    def encode(self, *values: Sequence[float | int]) -> bytes:
        """The serialized message with each hole's values (class docstring), in hole order."""
        if len(values) != len(self._holes):
            raise ValueError(f"{len(self._holes)} holes, {len(values)} value sequences given")
        out = [ENCAPSULATION]
        for chunk, hole, given in zip(self._chunks, self._holes, values):
            out.append(chunk)
            if hole.layout is not None:
                out.append(hole.layout.pack(*given))
                continue
            packed = isinstance(given, (bytes, bytearray, memoryview))
            size = len(given) // 8 if packed else len(given)
            count = size // hole.doubles if hole.doubles else 0
            if (
                (packed and len(given) % 8)
                or count * hole.doubles != size
                or (count > 0) != (hole.doubles > 0)
            ):
                raise ValueError(
                    f"{len(given)} {'bytes' if packed else 'values'} for a sequence hole of "
                    + (f"elements of {hole.doubles} float64" if hole.doubles else "no elements")
                )
            out.append(_U32.pack(count) + b"\x00" * hole.pad)
            out.append(bytes(given) if packed else struct.pack(f"<{size}d", *given))
        out.append(self._tail)
        return b"".join(out)
