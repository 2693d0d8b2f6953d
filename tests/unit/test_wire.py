"""The JointState wire codec against rclpy's own serialization (an independent implementation)."""

import contextlib
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from delta_ros.stamps import ns_from_stamp, stamp_from_ns
from delta_ros.wire import (
    JointStateWire,
    WireError,
    decode_clock,
    decode_joint_state,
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
