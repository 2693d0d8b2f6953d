"""/robot_markers: the Delta robot as a visualization_msgs/MarkerArray (arms, forearms, platform,
traced path) in frame ``base`` (z up, base plane z = 0), for Foxglove or RViz.

``robot_marker_array`` builds the typed message; ``RobotMarkersWire`` the same message's CDR
bytes (``delta_ros.wire.CdrTemplate``: everything but the stamps and the points serialized
once), which the plant publishes.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from delta_ros.wire import CdrTemplate
from delta_sim.kinematics import DeltaKinematics

# (type, id, colour rgba, width [m]) of the markers, in the array's order
_MARKERS = (
    (Marker.LINE_LIST, 0, (0.9, 0.5, 0.1, 1.0), 0.03),  # arms
    (Marker.LINE_LIST, 1, (0.2, 0.6, 0.9, 1.0), 0.015),  # forearms
    (Marker.LINE_STRIP, 2, (0.5, 0.5, 0.5, 1.0), 0.02),  # base
    (Marker.LINE_STRIP, 3, (0.1, 0.8, 0.3, 1.0), 0.02),  # platform
    (Marker.LINE_STRIP, 4, (0.9, 0.1, 0.1, 0.8), 0.004),  # traced path
)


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


def marker_points(
    kinematics: DeltaKinematics, theta: np.ndarray, p: np.ndarray, path: Sequence
) -> list[np.ndarray]:
    """Each marker's points (n, 3) [m], in the array's order, for joint angles ``theta`` (rad,
    (3,)), platform position ``p`` (m, (3,)) and the traced ``path`` (positions, oldest
    first; no trace below two)."""
    joints = kinematics.R * kinematics.u  # (3, 3) motor axes
    elbows = kinematics.elbows(theta)  # (3, 3)
    ball_joints = p + kinematics.r * kinematics.u  # (3, 3)
    return [
        np.stack([joints, elbows], axis=1).reshape(-1, 3),
        np.stack([elbows, ball_joints], axis=1).reshape(-1, 3),
        np.vstack([joints, joints[:1]]),
        np.vstack([ball_joints, ball_joints[:1]]),
        np.asarray(path, dtype=float).reshape(-1, 3) if len(path) > 1 else np.empty((0, 3)),
    ]


def robot_marker_array(
    kinematics: DeltaKinematics,
    theta: np.ndarray,
    p: np.ndarray,
    path: Sequence[np.ndarray],
    stamp: Time,
) -> MarkerArray:
    """Markers for joint angles ``theta`` (rad, (3,)) and platform position ``p`` (m, (3,))."""
    markers = []
    for (kind, ident, rgba, width), rows in zip(
        _MARKERS, marker_points(kinematics, theta, p, path)
    ):
        marker = _marker(kind, ident, stamp, rgba, width)
        marker.points = _points(rows)
        markers.append(marker)
    return MarkerArray(markers=markers)


class RobotMarkersWire:
    """The bytes of ``robot_marker_array(kinematics, theta, p, path, stamp)`` (the same message
    once deserialized), packing only the stamps and the points."""

    def __init__(self, kinematics: DeltaKinematics) -> None:
        self.kinematics = kinematics
        self._templates: dict[bool, CdrTemplate] = {}  # by whether the trace has points
        self._holes = [
            hole
            for i in range(len(_MARKERS))
            for hole in (("markers", i, "header", "stamp"), ("markers", i, "points"))
        ]

    def encode(self, theta: np.ndarray, p: np.ndarray, path: Sequence, stamp_ns: int) -> bytes:
        """Serialized MarkerArray for ``theta``, ``p`` and ``path`` (``marker_points``),
        stamped ``stamp_ns`` [ns]."""
        rows = marker_points(self.kinematics, theta, p, path)
        traced = len(rows[-1]) > 0
        template = self._templates.get(traced)
        if template is None:
            sample = robot_marker_array(self.kinematics, theta, p, rows[-1][:2], Time())
            template = self._templates[traced] = CdrTemplate(sample, self._holes)
        stamp = divmod(int(stamp_ns), 1_000_000_000)
        values: list = []
        for points in rows:
            values.append(stamp)
            values.append(np.ascontiguousarray(points, dtype="<f8").tobytes())
        return template.encode(*values)


class Trace:
    """The last ``keep`` platform positions [m], oldest first (``points``: one (n, 3) array)."""

    def __init__(self, keep: int = 400) -> None:
        self.keep = keep
        self._buffer = np.empty((2 * keep, 3))
        self._n = 0

    def append(self, p: np.ndarray) -> None:
        if self._n == len(self._buffer):  # keep the newest, at the front
            self._buffer[: self.keep] = self._buffer[self._n - self.keep : self._n]
            self._n = self.keep
        self._buffer[self._n] = p
        self._n += 1

    def __len__(self) -> int:
        return min(self._n, self.keep)

    @property
    def points(self) -> np.ndarray:
        """(n, 3) view, n <= ``keep``, oldest first."""
        return self._buffer[max(0, self._n - self.keep) : self._n]
