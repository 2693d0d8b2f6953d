"""/robot_markers: the Delta robot as a visualization_msgs/MarkerArray (arms, forearms, platform,
traced path) in frame ``base`` (z up, base plane z = 0), for Foxglove or RViz."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from delta_sim.kinematics import DeltaKinematics


def _points(rows: np.ndarray) -> list[Point]:
    return [Point(x=float(r[0]), y=float(r[1]), z=float(r[2])) for r in rows]


def _marker(
    kind: int, ident: int, stamp: Time, rgba: tuple[float, float, float, float], width: float
) -> Marker:
    marker = Marker(type=kind, id=ident, action=Marker.ADD, ns="delta")
    marker.header.frame_id = "base"
    marker.header.stamp = stamp
    marker.pose.orientation.w = 1.0
    marker.scale.x = marker.scale.y = marker.scale.z = width
    marker.color = ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])
    return marker


def robot_marker_array(
    kinematics: DeltaKinematics,
    theta: np.ndarray,
    p: np.ndarray,
    path: Sequence[np.ndarray],
    stamp: Time,
) -> MarkerArray:
    """Markers for joint angles ``theta`` (rad, (3,)) and platform position ``p`` (m, (3,))."""
    joints = kinematics.R * kinematics.u  # (3, 3) motor axes
    elbows = kinematics.elbows(theta)  # (3, 3)
    ball_joints = p + kinematics.r * kinematics.u  # (3, 3)
    arms = _marker(Marker.LINE_LIST, 0, stamp, (0.9, 0.5, 0.1, 1.0), 0.03)
    arms.points = _points(np.stack([joints, elbows], axis=1).reshape(-1, 3))
    forearms = _marker(Marker.LINE_LIST, 1, stamp, (0.2, 0.6, 0.9, 1.0), 0.015)
    forearms.points = _points(np.stack([elbows, ball_joints], axis=1).reshape(-1, 3))
    base = _marker(Marker.LINE_STRIP, 2, stamp, (0.5, 0.5, 0.5, 1.0), 0.02)
    base.points = _points(np.vstack([joints, joints[:1]]))
    platform = _marker(Marker.LINE_STRIP, 3, stamp, (0.1, 0.8, 0.3, 1.0), 0.02)
    platform.points = _points(np.vstack([ball_joints, ball_joints[:1]]))
    trace = _marker(Marker.LINE_STRIP, 4, stamp, (0.9, 0.1, 0.1, 0.8), 0.004)
    trace.points = _points(np.asarray(path)) if len(path) > 1 else []
    return MarkerArray(markers=[arms, forearms, base, platform, trace])
