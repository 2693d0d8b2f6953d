"""Discrete linear extended state observer (ESO) of a second-order plant, ZOH current form.

Plant seen by the observer (paper eq. 5), x1 = y (rad), x2 = ydot (rad/s), x3 = f (rad/s^2),
the "total disturbance"::

    x1' = x2,   x2' = x3 + b0 u,   x3' = fdot  (modelled as 0)

Exact zero-order-hold discretisation with sample time h (u held over each period)::

    Ad = [[1, h, h^2/2], [0, 1, h], [0, 0, 1]],   Bd = b0 [h^2/2, h, 0]^T,   C = [1, 0, 0]

Current observer (Miklosovic, Radke and Gao 2006; Herbst 2013): predict with the input that was
APPLIED over the last period, then correct with the measurement of this instant::

    zp(k) = Ad z(k-1) + Bd u(k-1)
    z(k)  = zp(k) + L (y(k) - C zp(k))
          = (I - L C) Ad z(k-1) + (I - L C) Bd u(k-1) + L y(k)

    L = [1 - beta^3,  3/(2h) (1 - beta)^2 (1 + beta),  (1 - beta)^3 / h^2]^T,  beta = exp(-w_o h)

which puts all three eigenvalues of (I - L C) Ad exactly at beta (the discrete image of the
continuous triple pole at -w_o). u(k-1) must be the applied (saturated, rate-limited) input,
otherwise the observer attributes the missing acceleration to f and winds up.

Treatment of z3 beyond the actuator's authority: after each correction z3 is clamped to
[-z3_limit, +z3_limit] (rad/s^2). With the applied input fed back, z3 estimates the true total
disturbance and does not wind up during saturation; the clamp only bounds excursions that the
actuator could not cancel anyway (a measurement glitch, a disturbance larger than the torque
limit). Choose z3_limit above the largest total disturbance expected in normal operation so
the observer stays linear there. The default is no clamp (infinity).

The per-step update uses plain Python floats (no numpy): it runs once per 1 ms control step.
"""

from __future__ import annotations

import math

import numpy as np

from delta_ladrc.errors import ConfigError

__all__ = [
    'Eso',
    'observer_gains',
    'observer_matrices',
    'observer_error_matrix',
    'observer_update_matrices',
]

_CACHE_SIZE = 32


def _check_positive(name: str, value: float, unit: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f'{name} must be a finite number > 0 ({unit}), got {value!r}') from None
    if not math.isfinite(v) or v <= 0.0:
        raise ConfigError(f'{name} must be finite and > 0 ({unit}), got {value!r}')
    return v


def observer_gains(
    observer_bandwidth_rad_s: float, sample_time_s: float
) -> tuple[float, float, float]:
    """Gains L of the ZOH current-form ESO with its triple eigenvalue at exp(-w_o h).

    Parameters
    ----------
    observer_bandwidth_rad_s : float
        w_o in rad/s, > 0.
    sample_time_s : float
        h in s, > 0.

    Returns
    -------
    (l1, l2, l3) : tuple of float
        l1 (dimensionless), l2 (1/s), l3 (1/s^2).
    """
    w_o = _check_positive('observer_bandwidth_rad_s', observer_bandwidth_rad_s, 'rad/s')
    h = _check_positive('sample_time_s', sample_time_s, 's')
    beta = math.exp(-w_o * h)
    one_m = -math.expm1(-w_o * h)  # 1 - beta without cancellation for small w_o h
    l1 = 1.0 - beta**3
    l2 = 1.5 / h * one_m * one_m * (1.0 + beta)
    l3 = one_m**3 / (h * h)
    return l1, l2, l3


def observer_matrices(b0: float, sample_time_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ZOH-discretised extended model of the double integrator.

    Parameters
    ----------
    b0 : float
        Input gain in rad/s^2 per N m (1/(kg m^2)), > 0.
    sample_time_s : float
        h in s, > 0.

    Returns
    -------
    Ad : ndarray, shape (3, 3)
    Bd : ndarray, shape (3,)
    C : ndarray, shape (3,)
    """
    b0 = _check_positive('b0', b0, '1/(kg m^2)')
    h = _check_positive('sample_time_s', sample_time_s, 's')
    ad = np.array([[1.0, h, 0.5 * h * h], [0.0, 1.0, h], [0.0, 0.0, 1.0]])
    bd = b0 * np.array([0.5 * h * h, h, 0.0])
    c = np.array([1.0, 0.0, 0.0])
    return ad, bd, c


def observer_update_matrices(
    observer_bandwidth_rad_s: float, b0: float, sample_time_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Matrices of z(k) = M z(k-1) + N u(k-1) + L y(k) (current form).

    Returns
    -------
    M : ndarray, shape (3, 3)
        (I - L C) Ad.
    N : ndarray, shape (3,)
        (I - L C) Bd.
    L : ndarray, shape (3,)
        Observer gain.
    """
    ad, bd, c = observer_matrices(b0, sample_time_s)
    gain = np.array(observer_gains(observer_bandwidth_rad_s, sample_time_s))
    i_lc = np.eye(3) - np.outer(gain, c)
    return i_lc @ ad, i_lc @ bd, gain


def observer_error_matrix(observer_bandwidth_rad_s: float, sample_time_s: float) -> np.ndarray:
    """(I - L C) Ad, the estimation-error transition matrix, shape (3, 3)."""
    m, _, _ = observer_update_matrices(observer_bandwidth_rad_s, 1.0, sample_time_s)
    return m


class Eso:
    """Third-order discrete ESO (current form) for one joint, scalar state.

    Parameters
    ----------
    observer_bandwidth_rad_s : float
        w_o in rad/s, > 0.
    b0 : float
        Input gain in rad/s^2 per N m, > 0.
    sample_time_s : float
        Configured sample time h in s, > 0. :meth:`set_sample_time` switches to another one
        (the gains are recomputed and cached).
    z3_limit : float
        Bound on |z3| in rad/s^2, > 0; ``math.inf`` (default) disables the clamp.

    Attributes
    ----------
    z1, z2, z3 : float
        Position (rad), velocity (rad/s) and total-disturbance (rad/s^2) estimates.
    """

    __slots__ = (
        'observer_bandwidth_rad_s',
        'b0',
        'z3_limit',
        'sample_time_s',
        'z1',
        'z2',
        'z3',
        '_h',
        '_hh2',
        '_l1',
        '_l2',
        '_l3',
        '_cache',
    )

    def __init__(
        self,
        observer_bandwidth_rad_s: float,
        b0: float,
        sample_time_s: float,
        z3_limit: float = math.inf,
    ) -> None:
        self.observer_bandwidth_rad_s = _check_positive(
            'observer_bandwidth_rad_s', observer_bandwidth_rad_s, 'rad/s'
        )
        self.b0 = _check_positive('b0', b0, '1/(kg m^2)')
        self.sample_time_s = _check_positive('sample_time_s', sample_time_s, 's')
        z3_limit = float(z3_limit)
        if math.isnan(z3_limit) or z3_limit <= 0.0:
            raise ConfigError(f'z3_limit must be > 0 (rad/s^2, inf = no clamp), got {z3_limit!r}')
        self.z3_limit = z3_limit
        self._cache: dict[float, tuple[float, float, float, float]] = {}
        self.z1 = 0.0
        self.z2 = 0.0
        self.z3 = 0.0
        self._h = 0.0
        self.set_sample_time(self.sample_time_s)

    def set_sample_time(self, sample_time_s: float) -> None:
        """Use the gains for sample time ``sample_time_s`` (s, > 0) from now on (cached)."""
        h = float(sample_time_s)
        if h == self._h:
            return
        coeffs = self._cache.get(h)
        if coeffs is None:
            l1, l2, l3 = observer_gains(self.observer_bandwidth_rad_s, h)
            coeffs = (0.5 * h * h, l1, l2, l3)
            if len(self._cache) >= _CACHE_SIZE:
                self._cache.clear()
            self._cache[h] = coeffs
        self._h = h
        self._hh2, self._l1, self._l2, self._l3 = coeffs

    def retune(
        self, observer_bandwidth_rad_s: float, b0: float, z3_limit: float = math.inf
    ) -> None:
        """New bandwidth w_o (rad/s), input gain b0 and z3 bound (rad/s^2); the state is kept.

        The gains are recomputed for the sample time in use. z1, z2, z3 stay exactly as they are
        (a z3 beyond a lowered bound is clamped by the next update), so the next update is the
        one an observer built with these values and holding this state would make.
        """
        w_o = _check_positive('observer_bandwidth_rad_s', observer_bandwidth_rad_s, 'rad/s')
        b0 = _check_positive('b0', b0, '1/(kg m^2)')
        z3_limit = float(z3_limit)
        if math.isnan(z3_limit) or z3_limit <= 0.0:
            raise ConfigError(f'z3_limit must be > 0 (rad/s^2, inf = no clamp), got {z3_limit!r}')
        self.observer_bandwidth_rad_s = w_o
        self.b0 = b0
        self.z3_limit = z3_limit
        self._cache.clear()
        h = self._h
        self._h = 0.0
        self.set_sample_time(h)

    @property
    def current_sample_time_s(self) -> float:
        """Sample time (s) the gains are currently built for."""
        return self._h

    @property
    def gains(self) -> tuple[float, float, float]:
        """Current observer gains (l1, l2 in 1/s, l3 in 1/s^2)."""
        return self._l1, self._l2, self._l3

    @property
    def state(self) -> tuple[float, float, float]:
        """(z1 rad, z2 rad/s, z3 rad/s^2)."""
        return self.z1, self.z2, self.z3

    def reset(self, z1: float, z2: float = 0.0, z3: float = 0.0) -> None:
        """Set the state (rad, rad/s, rad/s^2); z3 is clamped to the bound."""
        self.z1 = float(z1)
        self.z2 = float(z2)
        lim = self.z3_limit
        self.z3 = min(max(float(z3), -lim), lim)

    def predict(self, u_prev: float) -> None:
        """Time update only, zp(k) = Ad z(k-1) + Bd u(k-1): used when y(k) is missing.

        Parameters
        ----------
        u_prev : float
            Input in N m applied over the last period.
        """
        h = self._h
        acc = self.z3 + self.b0 * u_prev
        self.z1 = self.z1 + h * self.z2 + self._hh2 * acc
        self.z2 = self.z2 + h * acc

    def update(self, y: float, u_prev: float) -> None:
        """One observer step: predict with the applied input, correct with the measurement.

        Parameters
        ----------
        y : float
            Measured position y(k) in rad.
        u_prev : float
            Input u(k-1) in N m that was applied over [t(k-1), t(k)).
        """
        h = self._h
        z3 = self.z3
        acc = z3 + self.b0 * u_prev
        p1 = self.z1 + h * self.z2 + self._hh2 * acc
        p2 = self.z2 + h * acc
        e = y - p1
        self.z1 = p1 + self._l1 * e
        self.z2 = p2 + self._l2 * e
        z3 = z3 + self._l3 * e
        lim = self.z3_limit
        if z3 > lim:
            z3 = lim
        elif z3 < -lim:
            z3 = -lim
        self.z3 = z3
