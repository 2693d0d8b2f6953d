"""Feasibility of a joint reference for the robot, checked on the run's own time grid.

Before any run, the reference is sampled at t_k = k dt, k = 0 .. round(duration / dt) (the grid
the controllers will clock it on) and every sample must satisfy, in this order:

1. reachable: the Cartesian reference has an inverse-kinematics solution ('unreachable');
2. within the joint range [joint_min_rad, joint_max_rad] of RobotParams ('joint-limit');
3. regular: cond(A) <= max_condition_a and min_i |s_i . b_i| / (l L) >= min_transmission
   (DeltaKinematics.singularity_measures; 'near-singular');
4. |qd_i| <= speed limit, |qdd_i| <= acceleration limit, when given ('over-speed',
   'over-acceleration');
5. |tau_i| <= torque_fraction * torque limit, with the torque of the TRUTH model's inverse
   dynamics (friction included, no disturbance)::

       tau = M(q) qdd + C(q, qd) qd + G(q) + F(qd)

   ('over-torque'; the limit defaults to RobotParams.torque_limit_nm).

The first failing sample raises :class:`~delta_trajectory.errors.InfeasibleTrajectoryError`
with its time, Cartesian point, joint angles and reason (or, with ``raise_on_failure=False``,
is recorded in the report). The :class:`FeasibilityReport` holds the peaks over the whole grid.

Cost. The reference is sampled point by point (its own scalar hot path, ~10 us per sample); the
checks then run on blocks of samples at once, with delta_sim's batched models:
``delta_sim.kinematics.batch_geometry`` (forward kinematics, A = [s_i^T]) and
``batch_measures`` (cond(A) from batched singular values, the transmission), and
``delta_sim.dynamics.truth_inverse_dynamics_many`` (the truth inverse dynamics in the closed form
the plant integrates; both cross-checked against the single-point models in the tests). A 10 s
reference at 1 ms is checked in a fraction of a second instead of 5-9 s sample by sample. Other
dynamics objects are evaluated sample by sample with
their own ``inverse_dynamics``. The order of the checks, the first failing sample and every
message are those of the sample-by-sample definition above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from delta_sim.dynamics import TruthDynamics, truth_inverse_dynamics_many
from delta_sim.errors import SingularityError, UnreachableError
from delta_sim.kinematics import DeltaKinematics, batch_geometry, batch_measures
from delta_sim.params import RobotParams
from delta_trajectory.errors import InfeasibleTrajectoryError, TrajectoryConfigError

__all__ = [
    "FeasibilityReport",
    "check_feasibility",
    "JointReferenceLike",
]


class JointReferenceLike(Protocol):
    """Anything with ``sample(t) -> (q, qd, qdd)``; a ``sample_cartesian(t)`` is used if present.

    With ``sample_cartesian``, a ``sample_full(t) -> (p, pd, pdd, q, qd, qdd)`` (one evaluation
    of both, as :class:`~delta_trajectory.joint.JointReference` has) is used if present.
    """

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


class _Dynamics(Protocol):
    params: Any

    def inverse_dynamics(self, theta: Any, thetad: Any, thetadd: Any) -> np.ndarray: ...


def _v3(x: np.ndarray) -> tuple[float, float, float]:
    return (float(x[0]), float(x[1]), float(x[2]))


@dataclass(frozen=True)
class FeasibilityReport:
    """Peaks of a reference over the checked grid (per joint where a tuple of 3)."""

    duration_s: float  # checked span [0, duration] [s]
    dt_s: float  # grid step [s]
    n_samples: int  # number of samples checked
    peak_joint_speed_rad_s: tuple[float, float, float]  # max_k |qd_i| [rad/s]
    peak_joint_accel_rad_s2: tuple[float, float, float]  # max_k |qdd_i| [rad/s^2]
    peak_torque_nm: tuple[float, float, float]  # max_k |tau_i|, truth model [N m]
    rms_torque_nm: tuple[float, float, float]  # rms_k tau_i, truth model [N m]
    peak_torque_time_s: float  # time of the largest |tau_i| over all joints [s]
    peak_platform_speed_m_s: float  # max_k |pd| [m/s]
    peak_platform_accel_m_s2: float  # max_k |pdd| [m/s^2]
    min_transmission: float  # min_k min_i |s_i . b_i| / (l L) [-]
    max_condition_a: float  # max_k cond(A) [-]
    joint_min_rad: tuple[float, float, float]  # min_k q_i [rad]
    joint_max_rad: tuple[float, float, float]  # max_k q_i [rad]
    z_range_m: tuple[float, float]  # (min, max) of the platform height [m]
    torque_limit_nm: float  # allowed |tau_i| (fraction applied) [N m]
    speed_limit_rad_s: float | None  # allowed |qd_i| or None (not checked) [rad/s]
    accel_limit_rad_s2: float | None  # allowed |qdd_i| or None (not checked) [rad/s^2]
    violations: tuple[str, ...] = field(
        default=()
    )  # messages of failing samples (first per reason)

    @property
    def feasible(self) -> bool:
        """True when no sample failed."""
        return not self.violations

    @property
    def torque_utilisation(self) -> float:
        """max_i peak |tau_i| / torque limit [-]."""
        return max(self.peak_torque_nm) / self.torque_limit_nm

    def summary(self) -> str:
        """A few lines for a terminal."""

        def f3(v: tuple[float, ...], fmt: str = "{:.3g}") -> str:
            return "(" + ", ".join(fmt.format(x) for x in v) + ")"

        lines = [
            f"checked {self.n_samples} samples over {self.duration_s:g} s (dt = {self.dt_s:g} s): "
            + ("feasible" if self.feasible else f"{len(self.violations)} violation(s)"),
            f"  platform peaks: {self.peak_platform_speed_m_s:.3g} m/s, "
            f"{self.peak_platform_accel_m_s2:.3g} m/s^2, z in [{self.z_range_m[0]:.4f}, "
            f"{self.z_range_m[1]:.4f}] m",
            f"  joint speed peaks {f3(self.peak_joint_speed_rad_s)} rad/s, acceleration peaks "
            f"{f3(self.peak_joint_accel_rad_s2)} rad/s^2",
            f"  truth torque peaks {f3(self.peak_torque_nm)} N m (rms {f3(self.rms_torque_nm)}), "
            f"{100 * self.torque_utilisation:.1f} % of {self.torque_limit_nm:g} N m",
            f"  joint range {f3(tuple(math.degrees(v) for v in self.joint_min_rad), '{:.1f}')} .. "
            f"{f3(tuple(math.degrees(v) for v in self.joint_max_rad), '{:.1f}')} deg; "
            f"min transmission {self.min_transmission:.3f}, max cond(A) {self.max_condition_a:.3f}",
        ]
        lines += [f"  violation: {v}" for v in self.violations]
        return "\n".join(lines)


def _positive(name: str, value: Any, allow_none: bool = False) -> float | None:
    if value is None and allow_none:
        return None
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not (math.isfinite(value) and value > 0)
    ):
        raise TrajectoryConfigError(f"{name} must be a real number in (0, inf), got {value!r}")
    return float(value)


#: Samples per block of the batched checks (bounds memory on long horizons).
BLOCK_SAMPLES = 4096


def _same_geometry(a: RobotParams, b: RobotParams) -> bool:
    names = ("base_radius_m", "platform_radius_m", "upper_arm_length_m", "forearm_length_m")
    return all(getattr(a, k) == getattr(b, k) for k in names)


def _first_max(values: NDArray[np.float64]) -> int:
    """Index of the first entry within round-off (1e-12 relative) of the largest.

    Symmetric trajectories give equal peaks on two joints or in every period; this picks the
    first one instead of whichever round-off favours.
    """
    v = np.where(np.isnan(values), -np.inf, values)
    top = float(np.max(v))
    return int(np.argmax(v >= top - 1e-12 * abs(top)))


# Order of the checks within one sample (the module docstring's list, refined).
_SAMPLE, _JOINT, _ASSEMBLE, _COND, _TRANS, _SPEED, _ACCEL, _TORQUE = range(8)


def check_feasibility(
    reference: JointReferenceLike,
    kinematics: DeltaKinematics,
    dynamics: _Dynamics,
    duration_s: float,
    dt_s: float = 1e-3,
    torque_limit_nm: float | None = None,
    *,
    torque_fraction: float = 1.0,
    speed_limit_rad_s: float | None = None,
    accel_limit_rad_s2: float | None = None,
    max_condition_a: float | None = None,
    min_transmission: float | None = None,
    check_joint_limits: bool = True,
    raise_on_failure: bool = True,
) -> FeasibilityReport:
    """Sample ``reference`` at t_k = k dt_s over [0, duration_s] and check every sample.

    Parameters
    ----------
    reference : JointReferenceLike
        ``sample(t) -> (q, qd, qdd)``; if it has ``sample_cartesian(t)`` (a
        :class:`~delta_trajectory.joint.JointReference`), its point is reported, else FK(q).
    kinematics : DeltaKinematics
        Singularity measures, FK, and default thresholds.
    dynamics : TruthDynamics
        Inverse dynamics for the torque (use the truth model; a ``TruthDynamics`` is evaluated
        in blocks, any other object sample by sample); ``dynamics.params`` gives the default
        torque limit and the joint range.
    duration_s : float
        Span to check [s], (0, inf).
    dt_s : float, optional
        Grid step [s], (0, inf); use the control period (default 1e-3).
    torque_limit_nm : float, optional
        Per-joint torque limit [N m]; default ``dynamics.params.torque_limit_nm``.
    torque_fraction : float, optional
        Share of the limit the feedforward may use, (0, 1]; default 1 (leave room for feedback
        and disturbances by lowering it).
    speed_limit_rad_s, accel_limit_rad_s2 : float, optional
        Joint rate [rad/s] and acceleration [rad/s^2] limits; None (default) = not checked.
    max_condition_a, min_transmission : float, optional
        Singularity thresholds; default those of ``kinematics`` (20 and 0.05).
    check_joint_limits : bool, optional
        Check [joint_min_rad, joint_max_rad] of the robot parameters (default True).
    raise_on_failure : bool, optional
        Raise at the first failing sample (default); if False, check every sample and list the
        first failure of each reason in ``report.violations``.

    Returns
    -------
    FeasibilityReport

    Raises
    ------
    InfeasibleTrajectoryError
        With the time, point, joint angles and reason of the first failing sample.
    TrajectoryConfigError
        For a bad argument (naming it).
    """
    duration = _positive("duration_s", duration_s)
    dt = _positive("dt_s", dt_s)
    assert duration is not None and dt is not None
    params = dynamics.params
    limit = _positive(
        "torque_limit_nm", params.torque_limit_nm if torque_limit_nm is None else torque_limit_nm
    )
    assert limit is not None
    if isinstance(torque_fraction, bool) or not (0.0 < torque_fraction <= 1.0):
        raise TrajectoryConfigError(f"torque_fraction must be in (0, 1], got {torque_fraction!r}")
    limit *= float(torque_fraction)
    speed_limit = _positive("speed_limit_rad_s", speed_limit_rad_s, allow_none=True)
    accel_limit = _positive("accel_limit_rad_s2", accel_limit_rad_s2, allow_none=True)
    cond_max = float(kinematics.max_condition_a if max_condition_a is None else max_condition_a)
    trans_min = float(kinematics.min_transmission if min_transmission is None else min_transmission)
    q_lo, q_hi = params.joint_min_rad, params.joint_max_rad
    cartesian = getattr(reference, "sample_cartesian", None)
    full = getattr(reference, "sample_full", None) if cartesian is not None else None
    batched_dynamics = type(dynamics) is TruthDynamics
    nan3 = (math.nan,) * 3

    n = int(round(duration / dt)) + 1
    peak_qd = np.zeros(3)
    peak_qdd = np.zeros(3)
    peak_tau = np.zeros(3)
    sum_tau2 = np.zeros(3)
    peak_tau_t = 0.0
    peak_tau_best = 0.0
    peak_v = peak_a = 0.0
    min_trans, max_cond = math.inf, 0.0
    q_min = np.full(3, math.inf)
    q_max = np.full(3, -math.inf)
    z_min, z_max = math.inf, -math.inf
    # First failure of each check, keyed by (order, reason) -> (k, order, InfeasibleTrajectoryError
    # arguments); blocks run in time order, so the first one recorded stays. An exception the
    # sample-by-sample definition lets through (FK of q without a Cartesian reference, another
    # model's inverse dynamics) is a "crash" (k, order, exception), re-raised in its turn.
    events: dict[tuple[int, str], tuple[int, int, tuple]] = {}
    crash: tuple[int, int, BaseException] | None = None

    def record(k: int, order: int, *args: Any) -> None:
        events.setdefault((order, args[0]), (k, order, args))

    def first(mask: NDArray[np.bool_]) -> int | None:
        idx = np.flatnonzero(mask)
        return int(idx[0]) if idx.size else None

    def in_order() -> list[tuple[int, int, tuple]]:
        return sorted(events.values(), key=lambda e: e[:2])

    def finish_block() -> None:
        """Raise now what the sample-by-sample definition would have raised by this block."""
        pending = in_order()
        if crash is not None and (
            not raise_on_failure or not pending or pending[0][:2] > crash[:2]
        ):
            raise crash[2]
        if raise_on_failure and pending:
            raise InfeasibleTrajectoryError(*pending[0][2])

    for k0 in range(0, n, BLOCK_SAMPLES):
        k1 = min(n, k0 + BLOCK_SAMPLES)
        m = k1 - k0
        Q = np.full((m, 3), np.nan)
        QD = np.full((m, 3), np.nan)
        QDD = np.full((m, 3), np.nan)
        P = np.full((m, 3), np.nan)
        PD = np.full((m, 3), np.nan)
        PDD = np.full((m, 3), np.nan)
        sampled = np.zeros(m, dtype=bool)
        stop = m
        for j in range(m):
            t = (k0 + j) * dt
            try:
                if full is not None:
                    P[j], PD[j], PDD[j], Q[j], QD[j], QDD[j] = full(t)
                else:
                    if cartesian is not None:
                        P[j], PD[j], PDD[j] = cartesian(t)
                    Q[j], QD[j], QDD[j] = reference.sample(t)
            except InfeasibleTrajectoryError as exc:
                record(k0 + j, _SAMPLE, exc.reason, t, exc.point_m, exc.detail)
            except (UnreachableError, SingularityError) as exc:
                reason = "unreachable" if isinstance(exc, UnreachableError) else "near-singular"
                p_t = tuple(cartesian(t)[0]) if cartesian is not None else nan3
                record(k0 + j, _SAMPLE, reason, t, p_t, str(exc))
            else:
                sampled[j] = True
                continue
            if raise_on_failure:  # nothing after the first failing sample matters
                stop = j + 1
                break
        rows = slice(0, stop)
        Q, QD, QDD, P, PD, PDD, sampled = (a[rows] for a in (Q, QD, QDD, P, PD, PDD, sampled))

        def t_of(j: int, k0: int = k0) -> float:
            return (k0 + j) * dt

        geo = batch_geometry(kinematics.params, Q)
        if cartesian is None:
            broken = first(sampled & ~geo.ok)
            if broken is not None:
                try:
                    kinematics.forward(Q[broken])
                except (UnreachableError, SingularityError) as exc:
                    if crash is None:
                        crash = (k0 + broken, -1, exc)
                sampled[broken:] = False
            P = np.where(sampled[:, None], geo.p, np.nan)
        evaluated = sampled & geo.ok

        # peaks over the samples the definition reaches at each stage
        if np.any(sampled):
            if cartesian is not None:
                peak_v = max(peak_v, float(np.max(np.linalg.norm(PD[sampled], axis=1))))
                peak_a = max(peak_a, float(np.max(np.linalg.norm(PDD[sampled], axis=1))))
            z_min = min(z_min, float(np.min(P[sampled, 2])))
            z_max = max(z_max, float(np.max(P[sampled, 2])))
            q_min = np.minimum(q_min, np.min(Q[sampled], axis=0))
            q_max = np.maximum(q_max, np.max(Q[sampled], axis=0))

        # 2. joint range
        if check_joint_limits:
            outside = ~((q_lo <= Q) & (q_hi >= Q))
            j = first(sampled & np.any(outside, axis=1))
            if j is not None:
                i = int(np.argmax(outside[j]))
                record(
                    k0 + j,
                    _JOINT,
                    "joint-limit",
                    t_of(j),
                    P[j],
                    f"joint {i + 1} at {math.degrees(Q[j, i]):.2f} deg is outside "
                    f"[{math.degrees(q_lo):.1f}, {math.degrees(q_hi):.1f}] deg",
                    Q[j],
                )
        # 3. regularity
        j = first(sampled & ~geo.ok)
        if j is not None:
            try:
                kinematics.singularity_measures(Q[j])
                detail = "the chains cannot be closed"  # pragma: no cover - scalar disagrees
            except (UnreachableError, SingularityError) as exc:
                detail = str(exc)
            record(k0 + j, _ASSEMBLE, "near-singular", t_of(j), P[j], detail, Q[j])
        cond, trans = batch_measures(geo, kinematics.params)
        if np.any(evaluated):
            min_trans = min(min_trans, float(np.min(trans[evaluated])))
            max_cond = max(max_cond, float(np.max(cond[evaluated])))
        j = first(evaluated & (cond > cond_max))
        if j is not None:
            record(
                k0 + j,
                _COND,
                "near-singular",
                t_of(j),
                P[j],
                f"cond(A) = {cond[j]:.4g} > {cond_max:g}",
                Q[j],
            )
        j = first(evaluated & (trans < trans_min))
        if j is not None:
            record(
                k0 + j,
                _TRANS,
                "near-singular",
                t_of(j),
                P[j],
                f"transmission min |s.b|/(l L) = {trans[j]:.4g} < {trans_min:g}",
                Q[j],
            )
        # 4. joint rate and acceleration
        aqd, aqdd = np.abs(QD), np.abs(QDD)
        if np.any(evaluated):
            peak_qd = np.maximum(peak_qd, np.max(aqd[evaluated], axis=0))
            peak_qdd = np.maximum(peak_qdd, np.max(aqdd[evaluated], axis=0))
        if speed_limit is not None:
            j = first(evaluated & (np.max(aqd, axis=1) > speed_limit))
            if j is not None:
                i = _first_max(aqd[j])
                record(
                    k0 + j,
                    _SPEED,
                    "over-speed",
                    t_of(j),
                    P[j],
                    f"joint {i + 1} rate {QD[j, i]:+.4g} rad/s exceeds {speed_limit:g} rad/s",
                    Q[j],
                )
        if accel_limit is not None:
            j = first(evaluated & (np.max(aqdd, axis=1) > accel_limit))
            if j is not None:
                i = _first_max(aqdd[j])
                record(
                    k0 + j,
                    _ACCEL,
                    "over-acceleration",
                    t_of(j),
                    P[j],
                    f"joint {i + 1} acceleration {QDD[j, i]:+.4g} rad/s^2 exceeds "
                    f"{accel_limit:g} rad/s^2",
                    Q[j],
                )
        # 5. torque of the truth model
        tau = np.full((len(Q), 3), np.nan)
        if batched_dynamics and np.any(evaluated):
            same = _same_geometry(params, kinematics.params)
            tau = truth_inverse_dynamics_many(params, Q, QD, QDD, cond if same else None)
        for j in np.flatnonzero(evaluated & ~np.all(np.isfinite(tau), axis=1)):
            try:  # another model, or a row the closed form leaves to the scalar definition
                tau[j] = dynamics.inverse_dynamics(Q[j], QD[j], QDD[j])
            except Exception as exc:  # the definition lets it through: re-raised in order
                if crash is None:
                    crash = (k0 + int(j), _TORQUE, exc)
                break
        if np.any(evaluated):
            atau = np.abs(tau[evaluated])
            sum_tau2 += np.sum(tau[evaluated] ** 2, axis=0)
            row_max = np.max(atau, axis=1)
            best = _first_max(row_max)
            if row_max[best] > peak_tau_best * (1.0 + 1e-12):
                peak_tau_best = float(row_max[best])
                peak_tau_t = t_of(int(np.flatnonzero(evaluated)[best]))
            peak_tau = np.maximum(peak_tau, np.max(atau, axis=0))
            over = np.zeros(len(Q), dtype=bool)
            over[evaluated] = row_max > limit
            j = first(over)
            if j is not None:
                i = _first_max(np.abs(tau[j]))
                record(
                    k0 + j,
                    _TORQUE,
                    "over-torque",
                    t_of(j),
                    P[j],
                    f"joint {i + 1} needs {tau[j, i]:+.2f} N m (truth inverse dynamics), "
                    f"limit {limit:g} N m",
                    Q[j],
                )
        finish_block()

    violations: dict[str, str] = {}
    for _, _, args in in_order():
        violations.setdefault(args[0], str(InfeasibleTrajectoryError(*args)))

    return FeasibilityReport(
        duration_s=duration,
        dt_s=dt,
        n_samples=n,
        peak_joint_speed_rad_s=_v3(peak_qd),
        peak_joint_accel_rad_s2=_v3(peak_qdd),
        peak_torque_nm=_v3(peak_tau),
        rms_torque_nm=_v3(np.sqrt(sum_tau2 / n)),
        peak_torque_time_s=peak_tau_t,
        peak_platform_speed_m_s=peak_v,
        peak_platform_accel_m_s2=peak_a,
        min_transmission=min_trans,
        max_condition_a=max_cond,
        joint_min_rad=_v3(q_min),
        joint_max_rad=_v3(q_max),
        z_range_m=(z_min, z_max),
        torque_limit_nm=limit,
        speed_limit_rad_s=speed_limit,
        accel_limit_rad_s2=accel_limit,
        violations=tuple(violations.values()),
    )
