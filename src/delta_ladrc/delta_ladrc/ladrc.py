"""Linear ADRC for one joint: second-order plant, third-order discrete ESO, PD law.

Plant class (paper eqs. 4-5): ydd = f + b0 u, with f the total disturbance (everything but
b0 u: gravity, coupling, friction, the input-gain error (b - b0) u, the external torque).
Observer: :mod:`delta_ladrc.eso` (ZOH current form, triple eigenvalue at exp(-w_o h)).

Control law (paper eqs. 7-8, plus switchable tracking feedforward)::

    u(k) = ( kp (r - z1) + kd (rdot - z2) + [rddot] - z3 ) / b0

with z = z(k), the observer state AFTER it has taken the measurement y(k). Each step, in order:
(1) observer update with y(k) and the input applied over the last period, (2) the law, (3) rate
limit |u(k) - u(k-1)| <= rate_limit dt, then magnitude limit |u(k)| <= torque_limit, (4) store
the applied u(k): it is what the observer is fed at the next step. The observer's |z3| is
clamped to z3_limit_factor * b0 * torque_limit_nm (z3_limit_factor = inf: no clamp).

Gains from the bandwidths (Gao's parameterisation), closed-loop poles of the nominal loop:
- ``'discrete'`` (default): both controller poles exactly at z_c = exp(-w_c h) for the
  ZOH double integrator, kp = (1 - z_c)^2 / h^2, kd = (1 - z_c)(3 + z_c) / (2 h);
- ``'quasi_continuous'``: kp = w_c^2, kd = 2 w_c; only stable for w_c h < 1, refused otherwise.

``update()`` never raises: a non-finite input or dt holds the last command and sets ``fault``.
Start, faults, a dt off the sample time, saturation and the z3 clamp in full: docs/model.md,
"How the LADRC behaves at its edges".
"""

from __future__ import annotations

import math
import numbers
import warnings
from dataclasses import dataclass
from typing import Any

from delta_ladrc._reset import reset_inputs
from delta_ladrc.errors import ConfigError, ObserverTooFastWarning
from delta_ladrc.eso import Eso, observer_gains

__all__ = [
    'GAINS_MODES',
    'LadrcParams',
    'Ladrc',
    'b0_from_inertia',
    'controller_gains',
    'ladrc_law',
    'saturate',
]

GAINS_MODES = ('discrete', 'quasi_continuous')
#: Largest w_o h without an ObserverTooFastWarning (docs/model.md section 5).
OBSERVER_WARN_WO_H = 0.5
_DT_RTOL = 1e-9
_CACHE_SIZE = 32


def b0_from_inertia(inertia_kg_m2: float) -> float:
    """Nominal input gain b0 = 1 / M_ii of a joint.

    Parameters
    ----------
    inertia_kg_m2 : float
        Diagonal entry M_ii of the joint-space mass matrix in kg m^2, finite and > 0.

    Returns
    -------
    float
        b0 in rad/s^2 per N m.
    """
    m = float(inertia_kg_m2)
    if not math.isfinite(m) or m <= 0.0:
        raise ConfigError(f'inertia_kg_m2 must be finite and > 0 (kg m^2), got {inertia_kg_m2!r}')
    return 1.0 / m


def controller_gains(
    controller_bandwidth_rad_s: float, sample_time_s: float, gains: str = 'discrete'
) -> tuple[float, float]:
    """PD gains (kp in 1/s^2, kd in 1/s) of the LADRC law from the controller bandwidth.

    Parameters
    ----------
    controller_bandwidth_rad_s : float
        w_c in rad/s, > 0.
    sample_time_s : float
        h in s, > 0 (used by 'discrete' only).
    gains : {'discrete', 'quasi_continuous'}
        'discrete': both poles of the ZOH double-integrator loop at exp(-w_c h);
        'quasi_continuous': kp = w_c^2, kd = 2 w_c.

    Returns
    -------
    (kp, kd) : tuple of float
    """
    w_c = float(controller_bandwidth_rad_s)
    h = float(sample_time_s)
    if gains == 'discrete':
        one_m = -math.expm1(-w_c * h)  # 1 - z_c
        z_c = 1.0 - one_m
        return one_m * one_m / (h * h), one_m * (3.0 + z_c) / (2.0 * h)
    if gains == 'quasi_continuous':
        return w_c * w_c, 2.0 * w_c
    raise ConfigError(f'gains must be one of {GAINS_MODES}, got {gains!r}')


def ladrc_law(
    z1: float,
    z2: float,
    z3: float,
    ref_position_rad: float,
    ref_velocity_rad_s: float,
    ref_acceleration_rad_s2: float,
    kp: float,
    kd: float,
    b0: float,
    acceleration_feedforward: bool = True,
) -> float:
    """Unsaturated LADRC command u = (kp (r - z1) + kd (rdot - z2) + [rddot] - z3) / b0, N m.

    With ``acceleration_feedforward=False`` this is the paper's law (eqs. 7-8) exactly.
    """
    u0 = kp * (ref_position_rad - z1) + kd * (ref_velocity_rad_s - z2)
    if acceleration_feedforward:
        u0 += ref_acceleration_rad_s2
    return (u0 - z3) / b0


def saturate(
    u: float, u_prev: float, torque_limit_nm: float, rate_limit_nm_s: float, dt_s: float
) -> float:
    """Rate limit (if rate_limit_nm_s > 0) then magnitude limit; returns the applied torque, N m."""
    if rate_limit_nm_s > 0.0:
        step = rate_limit_nm_s * dt_s
        if u > u_prev + step:
            u = u_prev + step
        elif u < u_prev - step:
            u = u_prev - step
    if u > torque_limit_nm:
        return torque_limit_nm
    if u < -torque_limit_nm:
        return -torque_limit_nm
    return u


def _finite_positive(name: str, value: Any, unit: str) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigError(f'{name} must be a number > 0 ({unit}), got {value!r}')
    if not math.isfinite(value) or value <= 0.0:
        raise ConfigError(f'{name} must be finite and > 0 ({unit}), got {value!r}')


@dataclass(frozen=True)
class LadrcParams:
    """Parameters of one joint's LADRC, validated on construction.

    Raises
    ------
    ConfigError
        A field outside its range (the message names it), or quasi-continuous gains with
        w_c h >= 1.

    Warns
    -----
    ObserverTooFastWarning
        w_o h > 0.5.
    """

    controller_bandwidth_rad_s: float  # w_c, rad/s, finite > 0
    observer_bandwidth_rad_s: float  # w_o, rad/s, finite > 0 (usually 3-10 w_c)
    b0: float  # input gain, rad/s^2 per N m = 1/M_ii, finite > 0
    sample_time_s: float = 1e-3  # h, s, finite > 0
    gains: str = 'discrete'  # 'discrete' | 'quasi_continuous'
    acceleration_feedforward: bool = True  # add rddot to the law (False: paper's law)
    torque_limit_nm: float = 300.0  # |u| bound, N m, > 0 (inf: none)
    rate_limit_nm_s: float = 0.0  # |du/dt| bound, N m/s, >= 0 (0: none)
    z3_limit_factor: float = 2.0  # |z3| <= factor b0 torque_limit, >= 1 (inf: none)

    def __post_init__(self) -> None:
        _finite_positive('controller_bandwidth_rad_s', self.controller_bandwidth_rad_s, 'rad/s')
        _finite_positive('observer_bandwidth_rad_s', self.observer_bandwidth_rad_s, 'rad/s')
        _finite_positive('b0', self.b0, 'rad/s^2 per N m')
        _finite_positive('sample_time_s', self.sample_time_s, 's')
        if self.gains not in GAINS_MODES:
            raise ConfigError(f'gains must be one of {GAINS_MODES}, got {self.gains!r}')
        if not isinstance(self.acceleration_feedforward, bool):
            raise ConfigError(
                f'acceleration_feedforward must be a bool, got {self.acceleration_feedforward!r}'
            )
        tl = self.torque_limit_nm
        if isinstance(tl, bool) or not isinstance(tl, numbers.Real) or math.isnan(tl) or tl <= 0:
            raise ConfigError(f'torque_limit_nm must be > 0 (N m, inf = none), got {tl!r}')
        rl = self.rate_limit_nm_s
        if isinstance(rl, bool) or not isinstance(rl, numbers.Real) or math.isnan(rl) or rl < 0:
            raise ConfigError(f'rate_limit_nm_s must be >= 0 (N m/s, 0 = none), got {rl!r}')
        zf = self.z3_limit_factor
        if isinstance(zf, bool) or not isinstance(zf, numbers.Real) or math.isnan(zf) or zf < 1:
            raise ConfigError(f'z3_limit_factor must be >= 1 (inf = no clamp), got {zf!r}')
        for name in (
            'controller_bandwidth_rad_s',
            'observer_bandwidth_rad_s',
            'b0',
            'sample_time_s',
            'torque_limit_nm',
            'rate_limit_nm_s',
            'z3_limit_factor',
        ):
            object.__setattr__(self, name, float(getattr(self, name)))  # plain floats in the loop
        wch = self.controller_bandwidth_rad_s * self.sample_time_s
        if self.gains == 'quasi_continuous' and wch >= 1.0:
            raise ConfigError(
                'controller_bandwidth_rad_s: quasi_continuous gains need w_c h < 1, got '
                f'w_c h = {wch:.4g} (w_c = {self.controller_bandwidth_rad_s!r} rad/s, '
                f'h = {self.sample_time_s!r} s); use gains=discrete or a lower bandwidth'
            )
        woh = self.observer_bandwidth_rad_s * self.sample_time_s
        if woh > OBSERVER_WARN_WO_H:
            warnings.warn(
                f'observer_bandwidth_rad_s: w_o h = {woh:.3g} > {OBSERVER_WARN_WO_H}; the loop '
                'loses its tolerance to delay, filtering and b0 error (docs/model.md 5)',
                ObserverTooFastWarning,
                stacklevel=3,
            )

    @property
    def kp(self) -> float:
        """Proportional gain of the law, 1/s^2."""
        return controller_gains(self.controller_bandwidth_rad_s, self.sample_time_s, self.gains)[0]

    @property
    def kd(self) -> float:
        """Derivative gain of the law, 1/s."""
        return controller_gains(self.controller_bandwidth_rad_s, self.sample_time_s, self.gains)[1]

    @property
    def observer_gains(self) -> tuple[float, float, float]:
        """ESO gains (l1, l2 1/s, l3 1/s^2) at the configured sample time."""
        return observer_gains(self.observer_bandwidth_rad_s, self.sample_time_s)

    @property
    def z3_limit(self) -> float:
        """Bound on |z3| in rad/s^2 (inf when not clamped)."""
        return self.z3_limit_factor * self.b0 * self.torque_limit_nm


class Ladrc:
    """LADRC joint controller (protocol of docs/CONTRACTS.md, section delta_ladrc).

    Parameters
    ----------
    params : LadrcParams

    Attributes
    ----------
    fault : str or None
        Why the latest update held its command, or None.
    fault_count : int
        Number of updates that held their command.
    dt_mismatch_count : int
        Number of updates whose dt differed from the configured sample time.
    """

    __slots__ = (
        'params',
        'fault',
        'fault_count',
        'dt_mismatch_count',
        '_eso',
        '_u',
        '_initialised',
        '_kp',
        '_kd',
        '_dt',
        '_gain_cache',
        '_b0',
        '_ff',
        '_limit',
        '_rate',
        '_h_nominal',
    )

    def __init__(self, params: LadrcParams) -> None:
        if not isinstance(params, LadrcParams):
            raise ConfigError(f'params must be LadrcParams, got {type(params).__name__}')
        self.params = params
        self._b0 = params.b0
        self._ff = params.acceleration_feedforward
        self._limit = float(params.torque_limit_nm)
        self._rate = float(params.rate_limit_nm_s)
        self._h_nominal = float(params.sample_time_s)
        self._eso = Eso(
            params.observer_bandwidth_rad_s,
            params.b0,
            params.sample_time_s,
            z3_limit=params.z3_limit,
        )
        self._gain_cache: dict[float, tuple[float, float]] = {}
        self._dt = 0.0
        self._kp = 0.0
        self._kd = 0.0
        self._use_sample_time(self._h_nominal)
        self._u = 0.0
        self._initialised = False
        self.fault: str | None = None
        self.fault_count = 0
        self.dt_mismatch_count = 0

    @property
    def b0(self) -> float:
        """Input gain b0 in rad/s^2 per N m."""
        return self._b0

    @property
    def observer_state(self) -> tuple[float, float, float]:
        """(z1 rad, z2 rad/s, z3 rad/s^2); the equivalent disturbance torque is z3 / b0."""
        return self._eso.state

    @property
    def command_nm(self) -> float:
        """Last applied torque, N m."""
        return self._u

    @property
    def gains(self) -> tuple[float, float]:
        """(kp 1/s^2, kd 1/s) in use for the current dt."""
        return self._kp, self._kd

    @property
    def observer(self) -> Eso:
        """The observer (read it; do not step it from outside)."""
        return self._eso

    def _use_sample_time(self, h: float) -> None:
        gains = self._gain_cache.get(h)
        if gains is None:
            gains = controller_gains(self.params.controller_bandwidth_rad_s, h, self.params.gains)
            if len(self._gain_cache) >= _CACHE_SIZE:
                self._gain_cache.clear()
            self._gain_cache[h] = gains
        self._kp, self._kd = gains
        self._eso.set_sample_time(h)
        self._dt = h

    def retune(self, params: LadrcParams) -> None:
        """Switch to new parameters between two updates, bumplessly.

        Kept: the observer state (z1, z2, z3), the last applied command (the input the observer
        is fed at the next update, and the rate limit's reference), the initialisation and the
        fault counters. Changed: the law's gains, b0, the feedforward switch, the limits and the
        observer's gains (w_o, b0, z3 bound). The next update is therefore exactly the one a
        controller built with ``params`` and holding this state would compute: the torque moves
        only by what the new gains and limits imply.

        Parameters
        ----------
        params : LadrcParams
            Its ``sample_time_s`` must be this controller's (a running loop's period is fixed).

        Raises
        ------
        ConfigError
            Not a LadrcParams, or another sample time; nothing is changed then.
        """
        if not isinstance(params, LadrcParams):
            raise ConfigError(f'params must be LadrcParams, got {type(params).__name__}')
        if params.sample_time_s != self._h_nominal:
            raise ConfigError(
                f'sample_time_s cannot change on a running controller ({self._h_nominal!r} s, '
                f'got {params.sample_time_s!r} s)'
            )
        self._eso.retune(params.observer_bandwidth_rad_s, params.b0, params.z3_limit)
        self.params = params
        self._b0 = params.b0
        self._ff = params.acceleration_feedforward
        self._limit = float(params.torque_limit_nm)
        self._rate = float(params.rate_limit_nm_s)
        self._gain_cache.clear()
        self._use_sample_time(self._dt)

    def reset(self, position_rad: float, command_nm: float = 0.0) -> None:
        """Bumpless start from a measurement.

        Parameters
        ----------
        position_rad : float
            Measured joint angle in rad. Non-finite: the controller stays uninitialised (the next
            finite measurement initialises it) and ``fault`` is set.
        command_nm : float
            Torque in N m being applied now (e.g. a holding torque); clipped to the torque
            limit. With the reference equal to ``position_rad`` and at rest, the first command
            of ``update()`` equals it.
        """
        checked = reset_inputs(self, position_rad, command_nm)
        if checked is None:
            return
        y, u0 = checked
        self._eso.reset(y, 0.0, -self._b0 * u0)
        self._u = u0
        self._initialised = True

    def _note_fault(self, why: str) -> None:
        self.fault = why
        self.fault_count += 1

    def update(
        self,
        position_rad: float,
        ref_position_rad: float,
        ref_velocity_rad_s: float,
        ref_acceleration_rad_s2: float,
        dt_s: float,
    ) -> float:
        """One control step; returns the applied (saturated) torque in N m.

        Parameters
        ----------
        position_rad : float
            Measured joint angle y(k), rad.
        ref_position_rad, ref_velocity_rad_s, ref_acceleration_rad_s2 : float
            Reference r, rdot, rddot at t(k) (rad, rad/s, rad/s^2).
        dt_s : float
            Time since the previous update, s (the interval the previous command was held).
        """
        try:
            if not (dt_s > 0.0 and dt_s < math.inf):
                self._note_fault('invalid dt')
                return self._u
            if not self._initialised:
                if not math.isfinite(position_rad):
                    self._note_fault('non-finite measurement')
                    return self._u
                self.reset(position_rad, 0.0)
            h = self._h_nominal
            if dt_s != self._dt:
                if abs(dt_s - h) <= _DT_RTOL * h:
                    if self._dt != h:
                        self._use_sample_time(h)
                else:
                    self._use_sample_time(float(dt_s))
            if self._dt != h:
                self.dt_mismatch_count += 1
            eso = self._eso
            u_prev = self._u
            if not math.isfinite(position_rad):
                eso.predict(u_prev)
                self._note_fault('non-finite measurement')
                return u_prev
            # (1) observer first: z(k) from y(k) and the input applied over the last period
            eso.update(position_rad, u_prev)
            if not (
                math.isfinite(ref_position_rad)
                and math.isfinite(ref_velocity_rad_s)
                and math.isfinite(ref_acceleration_rad_s2)
            ):
                self._note_fault('non-finite reference')
                return u_prev
            # (2) the law on z(k)
            u = ladrc_law(
                eso.z1,
                eso.z2,
                eso.z3,
                ref_position_rad,
                ref_velocity_rad_s,
                ref_acceleration_rad_s2,
                self._kp,
                self._kd,
                self._b0,
                self._ff,
            )
            if u - u != 0.0:  # inf or nan: the observer diverged (e.g. absurd inputs)
                eso.reset(position_rad, 0.0, -self._b0 * u_prev)
                self._note_fault('observer diverged; re-initialised')
                return u_prev
            # (3) limits, (4) remember the applied input for the next observer step
            u = saturate(u, u_prev, self._limit, self._rate, self._dt)
            self._u = u
            self.fault = None
            return u
        except (TypeError, ValueError, OverflowError, ArithmeticError):
            self._note_fault('invalid input')
            return self._u
