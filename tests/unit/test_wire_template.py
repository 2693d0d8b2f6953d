"""CdrTemplate against rclpy's own serialization: the plant's /platform_pose, /tf and
/robot_markers bytes deserialize to the typed messages it used to publish, and differ from
``serialize_message``'s bytes only where ours hold padding zeros (rclpy leaves padding
uninitialised, and may append its buffer's unused reserve)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PointStamped
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from delta_ros.stamps import stamp_from_ns
from delta_ros.wire import CdrTemplate, JointStateWire
from delta_sim.description import DeltaDescription
from delta_sim.kinematics import DeltaKinematics
from delta_sim.params import default_robot_params
from delta_sim.ros.auxiliary import point_stamped_wire
from delta_sim.ros.markers import RobotMarkersWire, Trace, robot_marker_array
from delta_sim.ros.robot_tf import TransformWire, transform_message

P = default_robot_params()
KIN = DeltaKinematics(P)
DESCRIPTION = DeltaDescription(P)
stamps = st.integers(min_value=0, max_value=2**31 * 1_000_000_000 - 1)
value = st.floats(allow_nan=False, allow_infinity=True, width=64)


def _like_rclpy(ours: bytes, msg) -> None:
    """The same message once deserialized as serialize_message's bytes, and any byte that
    differs is padding (zero in ours: Fast DDS leaves its padding uninitialised)."""
    theirs = serialize_message(msg)
    assert len(ours) <= len(theirs)
    kind = type(msg)
    assert deserialize_message(ours, kind) == deserialize_message(theirs, kind)
    assert all(ours[i] == 0 for i in range(len(ours)) if ours[i] != theirs[i])


@settings(max_examples=200, deadline=None)
@given(stamp_ns=stamps, point=st.tuples(value, value, value))
def test_platform_pose_bytes_are_the_typed_point_stamped(stamp_ns, point):
    msg = PointStamped()
    msg.header.stamp = stamp_from_ns(stamp_ns)
    msg.header.frame_id = "base"
    msg.point.x, msg.point.y, msg.point.z = point
    ours = point_stamped_wire("base").encode(divmod(stamp_ns, 10**9), point)
    _like_rclpy(ours, msg)


def test_a_nan_platform_pose_survives():
    ours = point_stamped_wire("base").encode((1, 2), (math.nan, 0.5, -math.inf))
    msg = deserialize_message(ours, PointStamped)
    assert math.isnan(msg.point.x) and msg.point.y == 0.5 and msg.point.z == -math.inf


def test_disturbance_bytes_are_the_typed_joint_state():
    joints = ("joint1", "joint2", "joint3")
    msg = JointState(name=list(joints))
    msg.header.stamp = stamp_from_ns(1_230_000_000)
    msg.effort = [15.0, -7.25, 1e-3]
    _like_rclpy(JointStateWire(joints).encode(1_230_000_000, (), (), msg.effort.tolist()), msg)


def _poses(n: int, seed: int = 3):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        p = np.array([0.0, 0.0, -0.9]) + rng.uniform(-0.15, 0.15, 3)
        yield KIN.inverse(p), p


def test_tf_bytes_are_the_typed_tf_message():
    wire = TransformWire()
    for k, (theta, p) in enumerate(_poses(20)):
        stamp_ns = k * 20_000_000 + 7
        transforms = DESCRIPTION.transforms(theta, p)
        _like_rclpy(
            wire.encode(transforms, stamp_ns),
            transform_message(transforms, stamp_from_ns(stamp_ns)),
        )
    assert len(deserialize_message(wire.encode(transforms, 5), TFMessage).transforms) == len(
        DESCRIPTION.moving
    )


@pytest.mark.parametrize("n_path", [0, 1, 2, 3, 17, 400])
def test_marker_bytes_are_the_typed_marker_array(n_path):
    wire = RobotMarkersWire(KIN)
    poses = list(_poses(n_path + 1))
    path = [p for _, p in poses[:n_path]]
    for stamp_ns in (0, 2_050_000_001):
        for theta, p in poses[-2:]:
            ours = wire.encode(theta, p, np.array(path).reshape(-1, 3), stamp_ns)
            _like_rclpy(ours, robot_marker_array(KIN, theta, p, path, stamp_from_ns(stamp_ns)))
    markers = deserialize_message(ours, MarkerArray).markers
    assert [len(m.points) for m in markers] == [6, 6, 4, 4, n_path if n_path > 1 else 0]


def test_the_trace_keeps_the_newest_points_oldest_first():
    trace = Trace(keep=4)
    assert len(trace) == 0 and trace.points.shape == (0, 3)
    for i in range(11):
        trace.append(np.array([i, -i, 0.5 * i]))
        newest = np.arange(max(0, i - 3), i + 1)
        assert len(trace) == len(newest)
        np.testing.assert_array_equal(trace.points[:, 0], newest)
        np.testing.assert_array_equal(trace.points[:, 1], -newest)


def test_a_template_refuses_what_it_cannot_write():
    sample = PointStamped()
    with pytest.raises(ValueError, match="not a field"):
        CdrTemplate(sample, [("header", "nope")])
    with pytest.raises(ValueError, match="not a field"):
        CdrTemplate(sample, [("point",), ("header", "stamp")])  # out of order
    with pytest.raises(ValueError, match="string"):
        CdrTemplate(sample, [("header",)])  # frame_id is a string
    with pytest.raises(ValueError, match="string"):
        CdrTemplate(JointState(name=["a"]), [("name",)])
    coloured = robot_marker_array(KIN, *next(_poses(1)), [], Time())
    coloured.markers[0].colors = [coloured.markers[0].color]
    with pytest.raises(ValueError, match="float64 values only"):
        CdrTemplate(coloured, [("markers", 0, "colors")])  # float32
    template = CdrTemplate(sample, [("header", "stamp"), ("point",)])
    with pytest.raises(ValueError, match="2 holes"):
        template.encode((1, 2))
    empty = robot_marker_array(KIN, *next(_poses(1)), [], Time())
    holes = [("markers", 4, "points")]
    with pytest.raises(ValueError, match="no elements"):
        CdrTemplate(empty, holes).encode([1.0, 2.0, 3.0])
    traced = robot_marker_array(KIN, *next(_poses(1)), np.zeros((2, 3)), Time())
    with pytest.raises(ValueError, match="elements of 3 float64"):
        CdrTemplate(traced, holes).encode([1.0, 2.0])
    with pytest.raises(ValueError, match="elements of 3 float64"):
        CdrTemplate(traced, holes).encode([])
    with pytest.raises(ValueError, match="bytes"):
        CdrTemplate(traced, holes).encode(b"\x00" * 23)


def test_moving_transforms_are_the_descriptions_bit_for_bit():
    from delta_sim.ros.robot_tf import MovingTransforms

    for params in (P, P.replace(base_radius_m=0.25, platform_radius_m=0.05)):
        description = DeltaDescription(params)
        kin = DeltaKinematics(params)
        moving = MovingTransforms(description)
        for theta, _ in _poses(25, seed=11):
            p = kin.forward(theta)
            for ours, theirs in zip(
                moving(theta, p), description.transforms(theta, p), strict=True
            ):
                assert ours[0] == theirs[0]
                for a, b in zip(ours[1:], theirs[1:]):
                    assert a.shape == b.shape and a.tobytes() == b.tobytes()
            assert len(moving(theta)) == len(description.transforms(theta))
