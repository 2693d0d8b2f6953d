"""PID joint controller, parallel form, derivative on the filtered measurement.

Continuous law (e = r - y)::

    u = kp e + ki * integral(e) dt - kd s / (Tf s + 1) y  [+ J_n rddot]

Discretisation at step k with dt = t(k) - t(k-1) (backward Euler for both dynamic terms, stable
for every Tf >= 0; Tf = 0 gives the plain backward difference)::

    I(k) = I(k-1) + ki dt e(k)
    D(k) = (Tf D(k-1) - kd (y(k) - y(k-1))) / (Tf + dt)
    u(k) = sat( kp e(k) + I(k) + D(k) [+ J_n rddot(k)] )

Derivative on the measurement: a reference step gives no derivative kick, and the reference
velocity is not used. That is the textbook baseline, but a poor tracker: with D opposing ydot
alone, kp e ~ kd ydot, so a 1 Hz, 0.3 rad sine on the nominal joint is tracked with 15.8 mrad
rms error (matched w_c = 40 rad/s). ``velocity_feedforward=True`` lets the derivative act on
the error with the reference's analytic velocity, D(k) = (Tf D(k-1) + kd (rdot(k) dt -
(y(k) - y(k-1)))) / (Tf + dt) (no kick either: rdot is smooth), as the LADRC law's
kd (rdot - z2) does: 1.1 mrad on the same sine, 0.05 mrad with acceleration feedforward too.
The feedback loop, hence the matched pole placement, is the same in both forms. Both
feedforwards are OFF by default: the baseline against LADRC is plain PID (the paper's
comparison); switch them on to study feedforward separately. Note that the LADRC law always
uses rdot and by default rddot, so PID with both off is the weaker tracker by construction.

Anti-windup by conditional integration: the integrator step is rejected when the limited command
differs from the unlimited one and the error pushes further into the limit. Limits as in LADRC:
rate limit first (if > 0), then magnitude.

Matched bandwidth (docs/model.md 5): on the nominal inertia J_n = 1/b0, the poles of
J_n s^3 + kd s^2 + kp s + ki at (s + w_c)^3 give kd = 3 J_n w_c, kp = 3 J_n w_c^2,
ki = J_n w_c^3; with a derivative filter, :meth:`PidParams.matched` keeps the triple pole at
-w_c exactly and puts the fourth (filter) pole at -(1/Tf - 3 w_c).

Protocol (docs/CONTRACTS.md): ``reset(y, u0)`` loads the integrator with u0 so the first command
is u0 when the reference equals the measurement; non-finite input or dt holds the last command
and sets ``fault``; ``update()`` never raises. ``retune(params)`` between two updates changes
gains, filter, limits and feedforward and keeps I, D, the previous measurement and the last
command (bumpless).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

from delta_ladrc._reset import reset_inputs
from delta_ladrc.errors import ConfigError

__all__ = ['PidParams', 'Pid']


def _number(
    name: str, value: Any, unit: str, *, minimum: float, strict: bool, allow_inf: bool = False
) -> None:
    rng = f'> {minimum:g}' if strict else f'>= {minimum:g}'
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigError(f'{name} must be a number {rng} ({unit}), got {value!r}')
    bad = math.isnan(value) or (math.isinf(value) and not allow_inf)
    bad = bad or (value <= minimum if strict else value < minimum)
    if bad:
        extra = ', inf allowed' if allow_inf else ', finite'
        raise ConfigError(f'{name} must be {rng} ({unit}{extra}), got {value!r}')


@dataclass(frozen=True)
class PidParams:
    """Parameters of one joint's PID, validated on construction (ConfigError names the field)."""

    kp_nm_rad: float  # proportional gain, N m/rad, finite > 0
    ki_nm_rad_s: float = 0.0  # integral gain, N m/(rad s), finite >= 0
    kd_nm_s_rad: float = 0.0  # derivative gain, N m s/rad, finite >= 0
    derivative_filter_time_s: float = 0.0  # Tf of kd s/(Tf s + 1), s, finite >= 0
    torque_limit_nm: float = 300.0  # |u| bound, N m, > 0 (inf: none)
    rate_limit_nm_s: float = 0.0  # |du/dt| bound, N m/s, >= 0 (0: none)
    acceleration_feedforward: bool = False  # add J_n rddot (off: the fair plain-PID baseline)
    velocity_feedforward: bool = False  # D on (rdot - ydot) instead of -ydot (see module)
    nominal_inertia_kg_m2: float = 0.0  # J_n, kg m^2, > 0 when feedforward is on

    def __post_init__(self) -> None:
        _number('kp_nm_rad', self.kp_nm_rad, 'N m/rad', minimum=0.0, strict=True)
        _number('ki_nm_rad_s', self.ki_nm_rad_s, 'N m/(rad s)', minimum=0.0, strict=False)
        _number('kd_nm_s_rad', self.kd_nm_s_rad, 'N m s/rad', minimum=0.0, strict=False)
        _number(
            'derivative_filter_time_s',
            self.derivative_filter_time_s,
            's',
            minimum=0.0,
            strict=False,
        )
        _number(
            'torque_limit_nm', self.torque_limit_nm, 'N m', minimum=0.0, strict=True, allow_inf=True
        )
        _number(
            'rate_limit_nm_s',
            self.rate_limit_nm_s,
            'N m/s, 0 = none',
            minimum=0.0,
            strict=False,
            allow_inf=True,
        )
        if not isinstance(self.acceleration_feedforward, bool):
            raise ConfigError(
                f'acceleration_feedforward must be a bool, got {self.acceleration_feedforward!r}'
            )
        if not isinstance(self.velocity_feedforward, bool):
            raise ConfigError(
                f'velocity_feedforward must be a bool, got {self.velocity_feedforward!r}'
            )
        _number(
            'nominal_inertia_kg_m2', self.nominal_inertia_kg_m2, 'kg m^2', minimum=0.0, strict=False
        )
        for name in (
            'kp_nm_rad',
            'ki_nm_rad_s',
            'kd_nm_s_rad',
            'derivative_filter_time_s',
            'torque_limit_nm',
            'rate_limit_nm_s',
            'nominal_inertia_kg_m2',
        ):
            object.__setattr__(self, name, float(getattr(self, name)))  # plain floats in the loop
        if self.acceleration_feedforward and self.nominal_inertia_kg_m2 <= 0.0:
            raise ConfigError(
                'nominal_inertia_kg_m2 must be > 0 (kg m^2) when '
                f'acceleration_feedforward is on, got {self.nominal_inertia_kg_m2!r}'
            )

    @classmethod
    def matched(
        cls,
        controller_bandwidth_rad_s: float,
        b0: float,
        *,
        derivative_filter_time_s: float | None = None,
        **kwargs: Any,
    ) -> PidParams:
        """Gains placing three poles of the nominal loop J_n s^2 y = u exactly at -w_c.

        With Tf = 0 this is docs/model.md's matched baseline: J_n s^3 + kd s^2 + kp s + ki =
        J_n (s + w_c)^3, i.e. kd = 3 J_n w_c, kp = 3 J_n w_c^2, ki = J_n w_c^3. With a derivative
        filter Tf > 0 the loop is of fourth order,
        J_n Tf s^4 + J_n s^3 + (kp Tf + kd) s^2 + (kp + ki Tf) s + ki, and the gains are placed so
        that it equals J_n Tf (s + w_c)^3 (s + p), p = 1/Tf - 3 w_c (the filter pole, > 0):
        ki = J_n Tf p w_c^3, kp = J_n Tf (w_c^3 + 3 w_c^2 p) - ki Tf,
        kd = J_n Tf (3 w_c^2 + 3 w_c p) - kp Tf; all tend to the Tf = 0 values as Tf -> 0.

        Parameters
        ----------
        controller_bandwidth_rad_s : float
            w_c in rad/s, finite > 0.
        b0 : float
            Nominal input gain in rad/s^2 per N m, finite > 0; J_n = 1/b0.
        derivative_filter_time_s : float, optional
            Tf in s, 0 <= Tf < 1/(3 w_c); default 1/(10 w_c) (fourth pole at -7 w_c).
        **kwargs
            Other fields (torque_limit_nm, rate_limit_nm_s, acceleration_feedforward).

        Returns
        -------
        PidParams
            With nominal_inertia_kg_m2 = J_n.
        """
        _number(
            'controller_bandwidth_rad_s',
            controller_bandwidth_rad_s,
            'rad/s',
            minimum=0.0,
            strict=True,
        )
        _number('b0', b0, 'rad/s^2 per N m', minimum=0.0, strict=True)
        w = float(controller_bandwidth_rad_s)
        j_n = 1.0 / float(b0)
        tf = 0.1 / w if derivative_filter_time_s is None else derivative_filter_time_s
        _number('derivative_filter_time_s', tf, 's', minimum=0.0, strict=False)
        tf = float(tf)
        if tf == 0.0:
            kp, ki, kd = 3.0 * j_n * w * w, j_n * w**3, 3.0 * j_n * w
        else:
            if tf * w * 3.0 >= 1.0:
                raise ConfigError(
                    f'derivative_filter_time_s must be < 1/(3 w_c) = {1.0 / (3.0 * w):.6g} s for '
                    f'matched gains (w_c = {w:g} rad/s), got {tf!r}'
                )
            p = 1.0 / tf - 3.0 * w
            ki = j_n * tf * p * w**3
            kp = j_n * tf * (w**3 + 3.0 * w * w * p) - ki * tf
            kd = j_n * tf * (3.0 * w * w + 3.0 * w * p) - kp * tf
        return cls(
            kp_nm_rad=kp,
            ki_nm_rad_s=ki,
            kd_nm_s_rad=kd,
            derivative_filter_time_s=tf,
            nominal_inertia_kg_m2=j_n,
            **kwargs,
        )


class Pid:
    """PID joint controller (protocol of docs/CONTRACTS.md, section delta_ladrc).

    Attributes
    ----------
    fault : str or None
        Why the latest update held its command, or None.
    fault_count : int
        Number of updates that held their command.
    """

    __slots__ = (
        'params',
        'fault',
        'fault_count',
        '_kp',
        '_ki',
        '_kd',
        '_tf',
        '_limit',
        '_rate',
        '_ff',
        '_vff',
        '_u',
        '_i',
        '_d',
        '_y_prev',
        '_initialised',
    )

    def __init__(self, params: PidParams) -> None:
        self.retune(params)
        self._u = 0.0
        self._i = 0.0
        self._d = 0.0
        self._y_prev = 0.0
        self._initialised = False
        self.fault: str | None = None
        self.fault_count = 0

    @property
    def command_nm(self) -> float:
        """Last applied torque, N m."""
        return self._u

    @property
    def integral_nm(self) -> float:
        """Integrator state I in N m."""
        return self._i

    def _note_fault(self, why: str) -> None:
        self.fault = why
        self.fault_count += 1

    def retune(self, params: PidParams) -> None:
        """Switch to new gains, filter, limits and feedforward between two updates, bumplessly.

        Kept: the integrator I and the filtered derivative D (both torques, so a new ki or kd
        acts on the error from here on, without a jump), the previous measurement, the last
        applied command (the rate limit's reference) and the initialisation. The next update is
        the one a controller built with ``params`` and holding this state computes.

        Raises
        ------
        ConfigError
            Not a PidParams; nothing is changed then.
        """
        if not isinstance(params, PidParams):
            raise ConfigError(f'params must be PidParams, got {type(params).__name__}')
        self.params = params
        self._kp = float(params.kp_nm_rad)
        self._ki = float(params.ki_nm_rad_s)
        self._kd = float(params.kd_nm_s_rad)
        self._tf = float(params.derivative_filter_time_s)
        self._limit = float(params.torque_limit_nm)
        self._rate = float(params.rate_limit_nm_s)
        self._ff = float(params.nominal_inertia_kg_m2) if params.acceleration_feedforward else 0.0
        self._vff = 1.0 if params.velocity_feedforward else 0.0

    def reset(self, position_rad: float, command_nm: float = 0.0) -> None:
        """Bumpless start: integrator = command_nm (clipped), derivative state 0.

        Parameters
        ----------
        position_rad : float
            Measured joint angle in rad (non-finite: stays uninitialised, ``fault`` set).
        command_nm : float
            Torque in N m being applied now.
        """
        checked = reset_inputs(self, position_rad, command_nm)
        if checked is None:
            return
        y, u0 = checked
        self._i = u0
        self._d = 0.0
        self._u = u0
        self._y_prev = y
        self._initialised = True

    def _limit_command(self, u: float, u_prev: float, dt: float) -> float:
        if self._rate > 0.0:
            step = self._rate * dt
            if u > u_prev + step:
                u = u_prev + step
            elif u < u_prev - step:
                u = u_prev - step
        lim = self._limit
        return lim if u > lim else (-lim if u < -lim else u)

    def update(
        self,
        position_rad: float,
        ref_position_rad: float,
        ref_velocity_rad_s: float,
        ref_acceleration_rad_s2: float,
        dt_s: float,
    ) -> float:
        """One control step; returns the applied torque in N m.

        ``ref_velocity_rad_s`` is used only with ``velocity_feedforward``; it must be finite
        in any case (the contract's reference triple)."""
        try:
            if not (dt_s > 0.0 and dt_s < math.inf):
                self._note_fault('invalid dt')
                return self._u
            if not (
                math.isfinite(position_rad)
                and math.isfinite(ref_position_rad)
                and math.isfinite(ref_velocity_rad_s)
                and math.isfinite(ref_acceleration_rad_s2)
            ):
                self._note_fault(
                    'non-finite measurement'
                    if not math.isfinite(position_rad)
                    else 'non-finite reference'
                )
                return self._u
            if not self._initialised:
                self.reset(position_rad, 0.0)
            y = position_rad
            e = ref_position_rad - y
            tf = self._tf
            d = (
                tf * self._d
                + self._kd * (self._vff * ref_velocity_rad_s * dt_s - (y - self._y_prev))
            ) / (tf + dt_s)
            base = self._kp * e + d + self._ff * ref_acceleration_rad_s2
            i_new = self._i + self._ki * dt_s * e
            u_prev = self._u
            u_raw = base + i_new
            u = self._limit_command(u_raw, u_prev, dt_s)
            if u != u_raw and (u_raw - u) * e > 0.0:
                # conditional integration: do not integrate further into the limit
                i_new = self._i
                u = self._limit_command(base + i_new, u_prev, dt_s)
            if u - u != 0.0:
                self._note_fault('non-finite command')
                return u_prev
            self._i = i_new
            self._d = d
            self._y_prev = y
            self._u = u
            self.fault = None
            return u
        except (TypeError, ValueError, OverflowError, ArithmeticError):
            self._note_fault('invalid input')
            return self._u
