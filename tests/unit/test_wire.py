"""The JointState and JointTrajectory wire codecs against rclpy's own serialization (an independent
implementation)."""

import contextlib
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from delta_ros.stamps import duration_from_ns, ns_from_stamp, stamp_from_ns
from delta_ros.wire import (
    JointStateWire,
    JointTrajectoryWire,
    WireError,
    decode_clock,
    decode_joint_state,
    decode_joint_trajectory,
    encode_clock,
)

# ROS strings are C strings: no NUL inside
text = st.text(
    alphabet=st.characters(blacklist_characters="\x00", blacklist_categories=("Cs",)), max_size=12
)
names = st.lists(text, min_size=0, max_size=5)
value = st.floats(allow_nan=True, allow_infinity=True, width=64)
stamps = st.integers(min_value=0, max_value=2**31 * 1_000_000_000 - 1)


def same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


def same_arrays(a, b) -> bool:
    return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))


@settings(max_examples=300, deadline=None)
@given(names=names, stamp_ns=stamps, frame=text, data=st.data())
def test_encoded_bytes_deserialize_to_the_message_that_was_meant(names, stamp_ns, frame, data):
    arrays = [
        data.draw(
            st.sampled_from(
                [[], data.draw(st.lists(value, min_size=len(names), max_size=len(names)))]
            )
        )
        for _ in range(3)
    ]
    wire = JointStateWire(names, frame_id=frame)
    msg = deserialize_message(wire.encode(stamp_ns, *arrays), JointState)
    assert ns_from_stamp(msg.header.stamp) == stamp_ns
    assert msg.header.frame_id == frame
    assert list(msg.name) == names
    for got, want in zip((msg.position, msg.velocity, msg.effort), arrays):
        assert same_arrays(list(got), want)


@settings(max_examples=300, deadline=None)
@given(
    names=names,
    stamp_ns=stamps,
    frame=text,
    position=st.lists(value, max_size=6),
    velocity=st.lists(value, max_size=6),
    effort=st.lists(value, max_size=6),
)
def test_decoding_reads_what_rclpy_serialized(names, stamp_ns, frame, position, velocity, effort):
    msg = JointState(name=names, position=position, velocity=velocity, effort=effort)
    msg.header.stamp = stamp_from_ns(stamp_ns)
    msg.header.frame_id = frame
    decoded = decode_joint_state(serialize_message(msg))
    assert decoded.stamp_ns == stamp_ns
    assert list(decoded.name) == names
    for got, want in zip(
        (decoded.position, decoded.velocity, decoded.effort), (position, velocity, effort)
    ):
        assert same_arrays(got, want)


def test_the_encoding_is_rclpys_except_for_padding():
    """Byte for byte where rclpy writes data (Fast DDS leaves padding uninitialised)."""
    wire = JointStateWire(["joint1", "joint2", "joint3"])
    ours = wire.encode(2_000_500_000, [0.1, -0.2, 0.3], [1.0, 2.0, 3.0], [-4.0, 5.5, 6.25])
    msg = JointState(name=["joint1", "joint2", "joint3"])
    msg.header.stamp = stamp_from_ns(2_000_500_000)
    msg.position, msg.velocity, msg.effort = [0.1, -0.2, 0.3], [1.0, 2.0, 3.0], [-4.0, 5.5, 6.25]
    theirs = serialize_message(msg)
    assert len(ours) == len(theirs)
    reencoded = serialize_message(deserialize_message(ours, JointState))
    assert decode_joint_state(reencoded) == decode_joint_state(theirs) == decode_joint_state(ours)


@settings(max_examples=300, deadline=None)
@given(cut=st.integers(min_value=0, max_value=155), junk=st.binary(max_size=200))
def test_short_or_foreign_bytes_are_refused_with_wire_error_only(cut, junk):
    good = JointStateWire(["joint1", "joint2", "joint3"]).encode(1, [1.0] * 3, [2.0] * 3, [3.0] * 3)
    with pytest.raises(WireError):
        decode_joint_state(good[:cut])
    with contextlib.suppress(WireError):
        decode_joint_state(junk)


@settings(max_examples=200, deadline=None)
@given(stamp_ns=stamps)
def test_clock_bytes_are_rclpys(stamp_ns):
    msg = ClockMsg(clock=stamp_from_ns(stamp_ns))
    assert encode_clock(stamp_ns) == serialize_message(msg)
    assert decode_clock(serialize_message(msg)) == stamp_ns
    assert ns_from_stamp(deserialize_message(encode_clock(stamp_ns), ClockMsg).clock) == stamp_ns
    with pytest.raises(WireError):
        decode_clock(encode_clock(stamp_ns)[:-1])


@settings(max_examples=300, deadline=None)
@given(
    stamp_ns=stamps,
    values=st.lists(value, min_size=9, max_size=9),
    names=st.sampled_from([["joint1", "joint2", "joint3"], ["joint1", "joint2", "jointX"], []]),
    counts=st.sampled_from([(3, 3, 3), (3, 3, 0), (0, 0, 1)]),
    frame=st.sampled_from(["", "base"]),
)
def test_the_fast_path_reads_what_the_generic_decoder_reads(stamp_ns, values, names, counts, frame):
    """Bytes from rclpy (padding uninitialised) of the expected layout or of another one."""
    expected = JointStateWire(["joint1", "joint2", "joint3"], expect=[(3, 3, 3)])
    msg = JointState(name=names)
    msg.header.stamp = stamp_from_ns(stamp_ns)
    msg.header.frame_id = frame
    msg.position, msg.velocity, msg.effort = (
        values[3 * i : 3 * i + n] for i, n in enumerate(counts)
    )
    data = serialize_message(msg)
    fast, generic = expected.decode(data), decode_joint_state(data)
    assert fast.stamp_ns == generic.stamp_ns and fast.name == generic.name
    for a, b in zip(fast[2:], generic[2:]):
        assert same_arrays(a, b)


# --- trajectory_msgs/JointTrajectory -------------------------------------------------------------

JOINTS3 = ["joint1", "joint2", "joint3"]
durations = st.integers(min_value=0, max_value=2**31 * 1_000_000_000 - 1)


def typed_trajectory(names, start_ns, offsets, positions, velocities, accelerations, efforts=None):
    msg = JointTrajectory(joint_names=list(names))
    msg.header.stamp = stamp_from_ns(start_ns)
    msg.points = [
        JointTrajectoryPoint(
            positions=list(q),
            velocities=list(qd),
            accelerations=list(qdd),
            effort=list(efforts[k]) if efforts else [],
            time_from_start=duration_from_ns(offset),
        )
        for k, (offset, q, qd, qdd) in enumerate(zip(offsets, positions, velocities, accelerations))
    ]
    return msg


def window_of(msg: JointTrajectory) -> dict:
    """What a TrajectoryWindow must hold, read from the typed message (columns per joint)."""
    n = len(msg.joint_names)

    def columns(field: str) -> tuple:
        rows = [tuple(getattr(p, field)) for p in msg.points]
        if all(not r for r in rows):
            return ()
        return tuple(tuple(r[i] for r in rows) for i in range(n))

    return {
        "joint_names": tuple(msg.joint_names),
        "start_ns": ns_from_stamp(msg.header.stamp),
        "offsets_ns": tuple(ns_from_stamp(p.time_from_start) for p in msg.points),
        "positions": columns("positions"),
        "velocities": columns("velocities"),
        "accelerations": columns("accelerations"),
        "efforts": columns("effort"),
        "frame_id": msg.header.frame_id,
    }


def same_fields(got: dict, want: dict) -> bool:
    """Equal, NaN equal to NaN (``window_of`` dicts or a TrajectoryWindow's ``_asdict()``)."""
    if got.keys() != want.keys():
        return False
    for key, value in want.items():
        if key in ("positions", "velocities", "accelerations", "efforts"):
            if len(got[key]) != len(value) or not all(
                same_arrays(a, b) for a, b in zip(got[key], value)
            ):
                return False
        elif got[key] != value:
            return False
    return True


def same_window(window, want: dict) -> bool:
    return same_fields(window._asdict(), want)


@st.composite
def node_windows(draw, names=None):
    """A window as the trajectory node sends it: positions, velocities, accelerations of every
    joint at every point, no effort."""
    names = draw(st.lists(text, max_size=4)) if names is None else names
    points = draw(st.integers(min_value=0, max_value=7))
    rows = st.lists(value, min_size=len(names), max_size=len(names))
    arrays = [draw(st.lists(rows, min_size=points, max_size=points)) for _ in range(3)]
    offsets = draw(st.lists(durations, min_size=points, max_size=points))
    return names, draw(stamps), offsets, *arrays


@settings(max_examples=300, deadline=None)
@given(window=node_windows())
def test_trajectory_bytes_are_rclpys_where_rclpy_writes_data(window):
    """Deserialized, our bytes are the typed message; byte for byte they are rclpy's
    serialization except for the padding (zeros in ours, uninitialised in rclpy's, which also
    appends its unused reserve). tests/ros/test_reference_wire.py: the same bytes as a typed
    publication puts on the wire, padding and all."""
    names, start_ns, offsets, positions, velocities, accelerations = window
    ours = JointTrajectoryWire(names).encode(
        start_ns, offsets, positions, velocities, accelerations
    )
    typed = typed_trajectory(*window)
    assert same_fields(window_of(deserialize_message(ours, JointTrajectory)), window_of(typed))
    theirs = serialize_message(typed)
    assert len(theirs) >= len(ours)
    assert all(a == b or a == 0 for a, b in zip(ours, theirs)), "ours differs in data"
    assert same_window(decode_joint_trajectory(ours), window_of(typed))


def test_trajectory_bytes_of_a_node_window_deserialize_to_the_typed_message():
    """Exact message equality (no NaN): 100 points of three joints, and a short last window."""
    for points in (100, 37, 1, 0):
        offsets = [k * 1_000_000 for k in range(points)]
        rows = [[[0.1 * k + j + a for j in range(3)] for k in range(points)] for a in range(3)]
        ours = JointTrajectoryWire(JOINTS3).encode(7_300_000_000, offsets, *rows)
        assert deserialize_message(ours, JointTrajectory) == typed_trajectory(
            JOINTS3, 7_300_000_000, offsets, *rows
        )


@settings(max_examples=300, deadline=None)
@given(window=node_windows())
def test_trajectory_decoding_reads_what_rclpy_serialized(window):
    typed = typed_trajectory(*window)
    assert same_window(decode_joint_trajectory(serialize_message(typed)), window_of(typed))


@st.composite
def foreign_trajectories(draw):
    """Any consistent JointTrajectory: names in any order, each of the four arrays present in
    every point or in none, a frame_id."""
    names = draw(st.lists(st.sampled_from(JOINTS3 + ["x", "wrist"]), max_size=4, unique=True))
    points = draw(st.integers(min_value=0, max_value=6))
    present = [draw(st.booleans()) for _ in range(4)]
    n = len(names)

    def rows(here: bool) -> list:
        size = n if here else 0
        row = st.lists(value, min_size=size, max_size=size)
        return draw(st.lists(row, min_size=points, max_size=points))

    arrays = [rows(here) for here in present]
    offsets = draw(st.lists(durations, min_size=points, max_size=points))
    msg = typed_trajectory(names, draw(stamps), offsets, *arrays[:3], efforts=arrays[3])
    msg.header.frame_id = draw(text)
    return msg


@settings(max_examples=400, deadline=None)
@given(msg=foreign_trajectories())
def test_any_consistent_trajectory_decodes_to_its_fields(msg):
    """Efforts, other joint orders, empty arrays, a frame_id: read as rclpy reads them."""
    assert same_window(decode_joint_trajectory(serialize_message(msg)), window_of(msg))


def test_a_foreign_layout_of_the_usual_size_is_not_misread():
    """Efforts instead of accelerations: same length as the node's layout, other counts."""
    msg = typed_trajectory(
        JOINTS3,
        5,
        [0, 1],
        [[1.0, 2.0, 3.0]] * 2,
        [[4.0, 5.0, 6.0]] * 2,
        [[], []],
        efforts=[[7.0, 8.0, 9.0]] * 2,
    )
    window = decode_joint_trajectory(serialize_message(msg))
    assert window.accelerations == () and window.efforts == ((7.0, 7.0), (8.0, 8.0), (9.0, 9.0))
    assert same_window(window, window_of(msg))
    other_order = typed_trajectory(
        ["joint3", "joint1", "joint2"],
        5,
        [0],
        [[3.0, 1.0, 2.0]],
        [[0.3, 0.1, 0.2]],
        [[-3.0, -1.0, -2.0]],
    )
    window = decode_joint_trajectory(serialize_message(other_order))
    i = window.joint_names.index("joint1")
    assert (window.positions[i], window.velocities[i], window.accelerations[i]) == (
        (1.0,),
        (0.1,),
        (-1.0,),
    )


@pytest.mark.parametrize(
    "rows",
    [
        [[1.0, 2.0, 3.0], [1.0, 2.0]],  # a point with too few positions
        [[1.0, 2.0, 3.0], []],  # positions in one point and not in the other
        [[1.0, 2.0, 3.0, 4.0], [1.0, 2.0, 3.0, 4.0]],  # more positions than joint names
    ],
)
def test_an_inconsistent_trajectory_is_refused_with_wire_error(rows):
    msg = typed_trajectory(JOINTS3, 0, [0, 1], rows, [[0.0] * 3] * 2, [[0.0] * 3] * 2)
    with pytest.raises(WireError):
        decode_joint_trajectory(serialize_message(msg))


@settings(max_examples=300, deadline=None)
@given(cut=st.integers(min_value=0, max_value=375), junk=st.binary(max_size=400))
def test_short_or_foreign_trajectory_bytes_are_refused_with_wire_error_only(cut, junk):
    rows = [[[1.0, 2.0, 3.0]] * 3] * 3
    good = JointTrajectoryWire(JOINTS3).encode(1, [0, 1, 2], *rows)
    assert len(good) == 376
    with pytest.raises(WireError):
        decode_joint_trajectory(good[:cut])
    with contextlib.suppress(WireError):
        decode_joint_trajectory(junk)


def test_the_trajectory_encoder_refuses_points_of_another_size():
    wire = JointTrajectoryWire(JOINTS3)
    with pytest.raises(ValueError):
        wire.encode(0, [0], [[1.0, 2.0]], [[1.0, 2.0, 3.0]], [[1.0, 2.0, 3.0]])
    with pytest.raises(ValueError):
        wire.encode(0, [0, 1], [[1.0, 2.0, 3.0]], [[1.0, 2.0, 3.0]], [[1.0, 2.0, 3.0]])
