"""Cartesian reference trajectories of the Delta platform centre, with analytic derivatives.

Each sampler is a pure, deterministic function of time: ``sample(t) -> (p, pd, pdd)``, arrays
of shape (3,) in m, m/s, m/s^2, frame of docs/model.md section 1 (base plane z = 0, z up,
platform below, so z < 0). ``sample_flat(t)`` returns the same nine numbers as a tuple of floats
(px, py, pz, vx, vy, vz, ax, ay, az); it is the hot path (scalar ``math``, no numpy), used by
:class:`delta_trajectory.joint.JointReference` every control period.

Trajectories (t in s):

- :class:`Figure8Helix` (the paper's "8-shaped space helical" trajectory)::

      x = x0 + A sin(w t),  y = y0 + B sin(2 w t),  z = z0 + C sin(w t / 2)     period 4 pi / w

- :class:`Circle`, horizontal at height z0 (the paper's first experiment)::

      x = xc + R cos(phi),  y = yc + R sin(phi),  phi = phase +- 2 pi t / T     period T

- :class:`AdeptCycle`, the pick-and-place benchmark: from A = c - (d/2) u, 25 mm up, 305 mm
  across to B = c + (d/2) u, 25 mm down, optional dwell, then the same path back; each of the
  six straight segments is a rest-to-rest polynomial, so the path has exact vertical and
  horizontal legs and velocity, acceleration (and, with the septic profile, jerk) are
  continuous everywhere. Period = cycle time; throughput = 60 / cycle time cycles per minute.
- :class:`PointToPoint`: rest-to-rest from ``start`` to ``goal``, p = start + s(tau) (goal -
  start), tau = (t - t0) / T clipped to [0, 1], s quintic or septic.
- :class:`Hold`: a constant point.

Rest-to-rest profiles s(tau) on tau in [0, 1], s(0) = 0, s(1) = 1:

- quintic: s = 10 tau^3 - 15 tau^4 + 6 tau^5,  s' = 30 tau^2 (1 - tau)^2,
  s'' = 60 tau (1 - tau)(1 - 2 tau) (zero velocity and acceleration at both ends);
- septic: s = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7,  s' = 140 tau^3 (1 - tau)^3,
  s'' = 420 tau^2 (1 - tau)^2 (1 - 2 tau) (zero velocity, acceleration and jerk at both ends).

Parameters are frozen dataclasses validated on construction; a bad value raises
:class:`~delta_trajectory.errors.TrajectoryConfigError` naming the field and the accepted range.
Reachability is not a parameter check: it depends on the robot and is done by
:func:`delta_trajectory.feasibility.check_feasibility`.
"""

from __future__ import annotations

import abc
import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from delta_ros.param_spec import brief_repr
from delta_trajectory.errors import TrajectoryConfigError

__all__ = [
    "CartesianSampler",
    "Flat9",
    "PROFILES",
    "profile_function",
    "quintic_profile",
    "septic_profile",
    "Figure8HelixParams",
    "Figure8Helix",
    "CircleParams",
    "Circle",
    "AdeptCycleParams",
    "AdeptCycle",
    "PointToPointParams",
    "PointToPoint",
    "HoldParams",
    "Hold",
]

#: (px, py, pz, vx, vy, vz, ax, ay, az): m, m/s, m/s^2.
Flat9 = tuple[float, float, float, float, float, float, float, float, float]

_TWO_PI = 2.0 * math.pi


# --- rest-to-rest profiles ------------------------------------------------------------------
def quintic_profile(tau: float) -> tuple[float, float, float]:
    """Quintic rest-to-rest profile and its derivatives in tau.

    Parameters
    ----------
    tau : float
        Normalised time; clipped to [0, 1].

    Returns
    -------
    (s, ds/dtau, d2s/dtau2) : tuple of float
    """
    if tau <= 0.0:
        return 0.0, 0.0, 0.0
    if tau >= 1.0:
        return 1.0, 0.0, 0.0
    u = 1.0 - tau
    t2 = tau * tau
    return (
        t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2),
        30.0 * t2 * u * u,
        60.0 * tau * u * (1.0 - 2.0 * tau),
    )


def septic_profile(tau: float) -> tuple[float, float, float]:
    """Septic (jerk-continuous) rest-to-rest profile and its derivatives in tau.

    Parameters
    ----------
    tau : float
        Normalised time; clipped to [0, 1].

    Returns
    -------
    (s, ds/dtau, d2s/dtau2) : tuple of float
    """
    if tau <= 0.0:
        return 0.0, 0.0, 0.0
    if tau >= 1.0:
        return 1.0, 0.0, 0.0
    u = 1.0 - tau
    t2 = tau * tau
    t3 = t2 * tau
    return (
        t2 * t2 * (35.0 + tau * (-84.0 + tau * (70.0 - 20.0 * tau))),
        140.0 * t3 * u * u * u,
        420.0 * t2 * u * u * (1.0 - 2.0 * tau),
    )


PROFILES: dict[str, Callable[[float], tuple[float, float, float]]] = {
    "quintic": quintic_profile,
    "septic": septic_profile,
}


def profile_function(name: str) -> Callable[[float], tuple[float, float, float]]:
    """The rest-to-rest profile called ``name`` ('quintic' or 'septic')."""
    try:
        return PROFILES[name]
    except KeyError:
        raise TrajectoryConfigError(
            f"unknown profile {brief_repr(name)} (accepted: {', '.join(PROFILES)})"
        ) from None


# --- validation helpers ---------------------------------------------------------------------
def _real(
    owner: str,
    name: str,
    value: Any,
    lo: float | None,
    hi: float | None,
    lo_open: bool = False,
    hi_open: bool = False,
) -> float:
    left = "(-inf" if lo is None else ("(" if lo_open else "[") + f"{lo:g}"
    right = "inf)" if hi is None else f"{hi:g}" + (")" if hi_open else "]")
    rng = f"{left}, {right}"
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise TrajectoryConfigError(
            f"{owner}.{name} must be a real number in {rng}, got {brief_repr(value)}"
        )
    try:
        v = float(value)
    except OverflowError:  # an integer beyond any float: outside every range
        v = math.nan
    bad = not math.isfinite(v)
    if lo is not None:
        bad = bad or (v <= lo if lo_open else v < lo)
    if hi is not None:
        bad = bad or (v >= hi if hi_open else v > hi)
    if bad:
        raise TrajectoryConfigError(f"{owner}.{name} = {brief_repr(value)} is outside {rng}")
    return v


#: Accepted box for any point of a trajectory parameter [m]: |x|, |y| <= 2, -3 <= z < 0.
_XY_MAX_M = 2.0
_Z_MIN_M = -3.0


def _point(owner: str, name: str, value: Any) -> tuple[float, float, float]:
    rng = "[x, y, z] with |x|, |y| <= 2 m and -3 m <= z < 0 m (platform below the base)"
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        raise TrajectoryConfigError(
            f"{owner}.{name} must be a point {rng}, got {brief_repr(value)}"
        )
    if len(value) != 3:
        raise TrajectoryConfigError(
            f"{owner}.{name} must have 3 coordinates {rng}, got {len(value)}"
        )
    x = _real(owner, name + "[0]", value[0], -_XY_MAX_M, _XY_MAX_M)
    y = _real(owner, name + "[1]", value[1], -_XY_MAX_M, _XY_MAX_M)
    z = _real(owner, name + "[2]", value[2], _Z_MIN_M, 0.0, hi_open=True)
    return (x, y, z)


def _choice(owner: str, name: str, value: Any, accepted: Sequence[str]) -> str:
    if not isinstance(value, str) or value not in accepted:
        raise TrajectoryConfigError(
            f"{owner}.{name} = {brief_repr(value)} is not one of {', '.join(accepted)}"
        )
    return value


def _flag(owner: str, name: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise TrajectoryConfigError(
            f"{owner}.{name} must be true or false, got {brief_repr(value)}"
        )
    return bool(value)


def _set(obj: Any, name: str, value: Any) -> None:
    object.__setattr__(obj, name, value)


# --- the sampler protocol -------------------------------------------------------------------
class CartesianSampler(abc.ABC):
    """A platform reference p(t) with analytic derivatives.

    Subclasses implement :meth:`sample_flat`; :meth:`sample` wraps it in arrays.
    """

    #: Repeat period [s], or None when the trajectory does not repeat.
    period_s: float | None = None

    @abc.abstractmethod
    def sample_flat(self, t: float) -> Flat9:
        """Position, velocity, acceleration at time ``t`` [s] as nine floats.

        Returns
        -------
        (px, py, pz, vx, vy, vz, ax, ay, az) : tuple of float
            m, m/s, m/s^2.
        """

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference at time ``t`` [s].

        Returns
        -------
        p, pd, pdd : numpy.ndarray, shape (3,)
            Position [m], velocity [m/s], acceleration [m/s^2].
        """
        f = self.sample_flat(t)
        return np.array(f[0:3]), np.array(f[3:6]), np.array(f[6:9])

    def point(self, t: float) -> np.ndarray:
        """Position [m], shape (3,), at time ``t`` [s]."""
        return np.array(self.sample_flat(t)[0:3])


# --- figure-8 space helix -------------------------------------------------------------------
@dataclass(frozen=True)
class Figure8HelixParams:
    """Figure-8 space helix ``x = x0 + A sin(w t), y = y0 + B sin(2 w t),
    z = z0 + C sin(w t/2)``."""

    centre_m: tuple[float, float, float] = (
        0.0,
        0.0,
        -1.0,
    )  # (x0, y0, z0) [m], |x|,|y| <= 2, z in [-3, 0)
    amplitude_x_m: float = 0.2  # A [m], [0, 1]
    amplitude_y_m: float = 0.1  # B [m], [0, 1]
    amplitude_z_m: float = 0.05  # C [m], [0, 1]
    angular_frequency_rad_s: float = _TWO_PI  # w [rad/s], (0, 200]

    def __post_init__(self) -> None:
        o = type(self).__name__
        _set(self, "centre_m", _point(o, "centre_m", self.centre_m))
        _set(self, "amplitude_x_m", _real(o, "amplitude_x_m", self.amplitude_x_m, 0.0, 1.0))
        _set(self, "amplitude_y_m", _real(o, "amplitude_y_m", self.amplitude_y_m, 0.0, 1.0))
        _set(self, "amplitude_z_m", _real(o, "amplitude_z_m", self.amplitude_z_m, 0.0, 1.0))
        _set(
            self,
            "angular_frequency_rad_s",
            _real(
                o, "angular_frequency_rad_s", self.angular_frequency_rad_s, 0.0, 200.0, lo_open=True
            ),
        )


class Figure8Helix(CartesianSampler):
    """Figure-8 space helix; see :class:`Figure8HelixParams`. Period 4 pi / w."""

    def __init__(self, params: Figure8HelixParams | None = None) -> None:
        self.params = params if params is not None else Figure8HelixParams()
        p = self.params
        self._c = p.centre_m
        self._a, self._b, self._cz = p.amplitude_x_m, p.amplitude_y_m, p.amplitude_z_m
        self._w = p.angular_frequency_rad_s
        self.period_s = 2.0 * _TWO_PI / self._w

    def sample_flat(self, t: float) -> Flat9:
        w = self._w
        w1, w2, wh = w * t, 2.0 * w * t, 0.5 * w * t
        s1, c1 = math.sin(w1), math.cos(w1)
        s2, c2 = math.sin(w2), math.cos(w2)
        sh, ch = math.sin(wh), math.cos(wh)
        a, b, cz = self._a, self._b, self._cz
        x0, y0, z0 = self._c
        return (
            x0 + a * s1,
            y0 + b * s2,
            z0 + cz * sh,
            a * w * c1,
            2.0 * b * w * c2,
            0.5 * cz * w * ch,
            -a * w * w * s1,
            -4.0 * b * w * w * s2,
            -0.25 * cz * w * w * sh,
        )


# --- circle ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class CircleParams:
    """Horizontal circle at the centre's height, constant speed 2 pi R / T."""

    centre_m: tuple[float, float, float] = (
        0.0,
        0.0,
        -1.0,
    )  # (xc, yc, z0) [m], |x|,|y| <= 2, z in [-3, 0)
    radius_m: float = 0.15  # R [m], (0, 1]
    period_s: float = 1.0  # T, one revolution [s], [0.05, 1000]
    phase_rad: float = 0.0  # phi at t = 0, from +x [rad], [-2 pi, 2 pi]
    clockwise: bool = False  # seen from above (+z); false = counter-clockwise

    def __post_init__(self) -> None:
        o = type(self).__name__
        _set(self, "centre_m", _point(o, "centre_m", self.centre_m))
        _set(self, "radius_m", _real(o, "radius_m", self.radius_m, 0.0, 1.0, lo_open=True))
        _set(self, "period_s", _real(o, "period_s", self.period_s, 0.05, 1000.0))
        _set(self, "phase_rad", _real(o, "phase_rad", self.phase_rad, -_TWO_PI, _TWO_PI))
        _set(self, "clockwise", _flag(o, "clockwise", self.clockwise))


class Circle(CartesianSampler):
    """Horizontal circle; see :class:`CircleParams`."""

    def __init__(self, params: CircleParams | None = None) -> None:
        self.params = params if params is not None else CircleParams()
        p = self.params
        self._c = p.centre_m
        self._r = p.radius_m
        self._w = (-1.0 if p.clockwise else 1.0) * _TWO_PI / p.period_s
        self._phase = p.phase_rad
        self.period_s = p.period_s

    def sample_flat(self, t: float) -> Flat9:
        w, r = self._w, self._r
        phi = self._phase + w * t
        s, c = math.sin(phi), math.cos(phi)
        x0, y0, z0 = self._c
        rw2 = r * w * w
        return (x0 + r * c, y0 + r * s, z0, -r * w * s, r * w * c, 0.0, -rw2 * c, -rw2 * s, 0.0)


# --- Adept cycle ----------------------------------------------------------------------------
@dataclass(frozen=True)
class AdeptCycleParams:
    """Adept pick-and-place cycle: up, across, down, (dwell), then back the same way.

    The motion time of each half cycle is ``cycle_time_s / 2 - dwell_s``; each vertical leg
    takes ``vertical_time_fraction`` of it and the horizontal leg the rest. The default 0.18
    is close to the allocation that equalises the legs' peak accelerations, sqrt(h) / (2 sqrt(h)
    + sqrt(d)) = 0.182 for h = 25 mm, d = 305 mm.
    """

    centre_m: tuple[float, float, float] = (
        0.0,
        0.0,
        -1.0,
    )  # stroke midpoint at pick/place height [m]
    stroke_m: float = 0.305  # d, horizontal leg [m], (0, 2]
    lift_m: float = 0.025  # h, vertical legs [m], (0, 0.5]
    direction_deg: float = 0.0  # azimuth of A -> B in the xy-plane, from +x [deg], [-360, 360]
    cycle_time_s: float = 0.8  # one full cycle A -> B -> A [s], [0.05, 100]
    dwell_s: float = 0.0  # rest at B and at A after each half [s], [0, cycle_time_s / 2)
    vertical_time_fraction: float = (
        0.18  # share of a half's motion time per vertical leg [-], (0, 0.5)
    )
    profile: str = "septic"  # rest-to-rest profile of each leg: quintic | septic

    def __post_init__(self) -> None:
        o = type(self).__name__
        _set(self, "centre_m", _point(o, "centre_m", self.centre_m))
        _set(self, "stroke_m", _real(o, "stroke_m", self.stroke_m, 0.0, 2.0, lo_open=True))
        _set(self, "lift_m", _real(o, "lift_m", self.lift_m, 0.0, 0.5, lo_open=True))
        _set(self, "direction_deg", _real(o, "direction_deg", self.direction_deg, -360.0, 360.0))
        _set(self, "cycle_time_s", _real(o, "cycle_time_s", self.cycle_time_s, 0.05, 100.0))
        _set(
            self,
            "dwell_s",
            _real(o, "dwell_s", self.dwell_s, 0.0, 0.5 * self.cycle_time_s, hi_open=True),
        )
        _set(
            self,
            "vertical_time_fraction",
            _real(o, "vertical_time_fraction", self.vertical_time_fraction, 0.0, 0.5, True, True),
        )
        _set(self, "profile", _choice(o, "profile", self.profile, tuple(PROFILES)))

    @property
    def cycles_per_minute(self) -> float:
        """Throughput, 60 / cycle_time_s [1/min]."""
        return 60.0 / self.cycle_time_s


class AdeptCycle(CartesianSampler):
    """Adept cycle, repeated forever with period ``cycle_time_s``; see :class:`AdeptCycleParams`.

    At t = 0 (and every multiple of the cycle time) the platform is at rest at
    A = centre - (stroke / 2) u, u = (cos dir, sin dir, 0), at the centre's height.
    """

    def __init__(self, params: AdeptCycleParams | None = None) -> None:
        self.params = params if params is not None else AdeptCycleParams()
        p = self.params
        self._s = PROFILES[p.profile]
        d = math.radians(p.direction_deg)
        self._ux, self._uy = math.cos(d), math.sin(d)
        self._c = p.centre_m
        self._d, self._h = p.stroke_m, p.lift_m
        self.period_s = p.cycle_time_s
        self._half = 0.5 * p.cycle_time_s
        motion = self._half - p.dwell_s
        self._tv = p.vertical_time_fraction * motion  # duration of a vertical leg
        self._th = motion - 2.0 * self._tv  # duration of the horizontal leg
        self._motion = motion

    @property
    def cycles_per_minute(self) -> float:
        """Throughput, 60 / cycle_time_s [1/min]."""
        return self.params.cycles_per_minute

    @property
    def pick_point_m(self) -> np.ndarray:
        """A, the start of the cycle [m], shape (3,)."""
        x0, y0, z0 = self._c
        return np.array([x0 - 0.5 * self._d * self._ux, y0 - 0.5 * self._d * self._uy, z0])

    @property
    def place_point_m(self) -> np.ndarray:
        """B, the far end of the stroke [m], shape (3,)."""
        x0, y0, z0 = self._c
        return np.array([x0 + 0.5 * self._d * self._ux, y0 + 0.5 * self._d * self._uy, z0])

    def sample_flat(self, t: float) -> Flat9:
        tc = t % self.period_s  # periodic for every t, negative t included
        if tc < self._half:
            sign, u = 1.0, tc
        else:
            sign, u = -1.0, tc - self._half
        tv, th, h, d = self._tv, self._th, self._h, self._d
        # Horizontal leg: lateral coordinate q from -d/2 (A) to +d/2 (B) on the forward half.
        if u <= tv:
            s, ds, dds = self._s(u / tv)
            z, vz, az = h * s, h * ds / tv, h * dds / (tv * tv)
            q, vq, aq = 0.0, 0.0, 0.0
        elif u < tv + th:
            s, ds, dds = self._s((u - tv) / th)
            z, vz, az = h, 0.0, 0.0
            q, vq, aq = d * s, d * ds / th, d * dds / (th * th)
        else:
            s, ds, dds = self._s((u - tv - th) / tv)
            z, vz, az = h * (1.0 - s), -h * ds / tv, -h * dds / (tv * tv)
            q, vq, aq = d, 0.0, 0.0
        # Lateral position from A (forward half) or from B (backward half).
        lat = sign * (q - 0.5 * d)
        vq, aq = sign * vq, sign * aq
        ux, uy = self._ux, self._uy
        x0, y0, z0 = self._c
        return (
            x0 + lat * ux,
            y0 + lat * uy,
            z0 + z,
            vq * ux,
            vq * uy,
            vz,
            aq * ux,
            aq * uy,
            az,
        )


# --- point to point -------------------------------------------------------------------------
@dataclass(frozen=True)
class PointToPointParams:
    """Rest-to-rest straight move from ``start_m`` to ``goal_m`` starting at ``start_time_s``."""

    start_m: tuple[float, float, float] = (0.0, 0.0, -1.0)  # [m], |x|,|y| <= 2, z in [-3, 0)
    goal_m: tuple[float, float, float] = (0.1, 0.0, -1.0)  # [m], |x|,|y| <= 2, z in [-3, 0)
    duration_s: float = 0.5  # T [s], [0.01, 1000]
    start_time_s: float = 0.0  # t0, rest at start_m before [s], [0, 1000]
    profile: str = "septic"  # quintic | septic

    def __post_init__(self) -> None:
        o = type(self).__name__
        _set(self, "start_m", _point(o, "start_m", self.start_m))
        _set(self, "goal_m", _point(o, "goal_m", self.goal_m))
        _set(self, "duration_s", _real(o, "duration_s", self.duration_s, 0.01, 1000.0))
        _set(self, "start_time_s", _real(o, "start_time_s", self.start_time_s, 0.0, 1000.0))
        _set(self, "profile", _choice(o, "profile", self.profile, tuple(PROFILES)))


class PointToPoint(CartesianSampler):
    """Rest-to-rest move; see :class:`PointToPointParams`. At rest outside [t0, t0 + T]."""

    def __init__(self, params: PointToPointParams | None = None) -> None:
        self.params = params if params is not None else PointToPointParams()
        p = self.params
        self._s = PROFILES[p.profile]
        self._p0 = p.start_m
        self._dp = tuple(g - s for g, s in zip(p.goal_m, p.start_m))
        self._t0, self._T = p.start_time_s, p.duration_s

    def sample_flat(self, t: float) -> Flat9:
        T = self._T
        s, ds, dds = self._s((t - self._t0) / T)
        v, a = ds / T, dds / (T * T)
        (x0, y0, z0), (dx, dy, dz) = self._p0, self._dp
        return (
            x0 + s * dx,
            y0 + s * dy,
            z0 + s * dz,
            v * dx,
            v * dy,
            v * dz,
            a * dx,
            a * dy,
            a * dz,
        )


# --- hold -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class HoldParams:
    """A constant platform position."""

    point_m: tuple[float, float, float] = (0.0, 0.0, -1.0)  # [m], |x|,|y| <= 2, z in [-3, 0)

    def __post_init__(self) -> None:
        _set(self, "point_m", _point(type(self).__name__, "point_m", self.point_m))


class Hold(CartesianSampler):
    """Constant point; see :class:`HoldParams`."""

    def __init__(self, params: HoldParams | None = None) -> None:
        self.params = params if params is not None else HoldParams()
        self._flat: Flat9 = (*self.params.point_m, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    def sample_flat(self, t: float) -> Flat9:
        return self._flat


def params_fields(params_cls: type) -> tuple[str, ...]:
    """Field names of a parameter dataclass, in declaration order."""
    return tuple(f.name for f in dataclasses.fields(params_cls))
