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
from delta_sim.kinematics import BatchGeometry, DeltaKinematics, batch_geometry, batch_measures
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
    checks = _Checks(
        reference,
        kinematics,
        dynamics,
        dt,
        torque_limit_nm=limit * float(torque_fraction),
        speed_limit=_positive("speed_limit_rad_s", speed_limit_rad_s, allow_none=True),
        accel_limit=_positive("accel_limit_rad_s2", accel_limit_rad_s2, allow_none=True),
        cond_max=float(kinematics.max_condition_a if max_condition_a is None else max_condition_a),
        trans_min=float(
            kinematics.min_transmission if min_transmission is None else min_transmission
        ),
        check_joint_limits=check_joint_limits,
        raise_on_failure=raise_on_failure,
    )
    n = int(round(duration / dt)) + 1
    for k0 in range(0, n, BLOCK_SAMPLES):
        block = checks.sample(k0, min(n, k0 + BLOCK_SAMPLES) - k0)  # 1. reachable
        checks.joint_range(block)  # 2.
        checks.regularity(block)  # 3.
        checks.rates(block)  # 4.
        checks.torque(block)  # 5.
        checks.finish_block()
    return checks.report(duration, n)


@dataclass
class _Block:
    """One block of samples k0 .. k0 + len - 1 and what the checks share about them."""

    k0: int
    Q: NDArray[np.float64]
    QD: NDArray[np.float64]
    QDD: NDArray[np.float64]
    P: NDArray[np.float64]
    sampled: NDArray[np.bool_]  # the definition reaches the checks of these samples
    geo: BatchGeometry
    evaluated: NDArray[np.bool_]  # sampled and assembled (FK closes)
    cond: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))


class _Checks:
    """The checks of :func:`check_feasibility`, one method each, over blocks of samples in time
    order; the first failure of each check and the peaks are kept across blocks.

    First failures are keyed by (order, reason) -> (k, order, InfeasibleTrajectoryError
    arguments); blocks run in time order, so the first one recorded stays. An exception the
    sample-by-sample definition lets through (FK of q without a Cartesian reference, another
    model's inverse dynamics) is a "crash" (k, order, exception), re-raised in its turn.
    """

    def __init__(
        self,
        reference: JointReferenceLike,
        kinematics: DeltaKinematics,
        dynamics: _Dynamics,
        dt: float,
        *,
        torque_limit_nm: float,
        speed_limit: float | None,
        accel_limit: float | None,
        cond_max: float,
        trans_min: float,
        check_joint_limits: bool,
        raise_on_failure: bool,
    ) -> None:
        self.reference, self.kinematics, self.dynamics, self.dt = (
            reference,
            kinematics,
            dynamics,
            dt,
        )
        self.limit, self.speed_limit, self.accel_limit = torque_limit_nm, speed_limit, accel_limit
        self.cond_max, self.trans_min = cond_max, trans_min
        self.check_joint_limits, self.raise_on_failure = check_joint_limits, raise_on_failure
        self.cartesian = getattr(reference, "sample_cartesian", None)
        self.full = getattr(reference, "sample_full", None) if self.cartesian is not None else None
        self.batched_dynamics = type(dynamics) is TruthDynamics
        self.events: dict[tuple[int, str], tuple[int, int, tuple]] = {}
        self.crash: tuple[int, int, BaseException] | None = None
        self.peak_qd = np.zeros(3)
        self.peak_qdd = np.zeros(3)
        self.peak_tau = np.zeros(3)
        self.sum_tau2 = np.zeros(3)
        self.peak_tau_t = 0.0
        self.peak_tau_best = 0.0
        self.peak_v = self.peak_a = 0.0
        self.min_trans, self.max_cond = math.inf, 0.0
        self.q_min = np.full(3, math.inf)
        self.q_max = np.full(3, -math.inf)
        self.z_min, self.z_max = math.inf, -math.inf

    def record(self, k: int, order: int, *args: Any) -> None:
        self.events.setdefault((order, args[0]), (k, order, args))

    def in_order(self) -> list[tuple[int, int, tuple]]:
        return sorted(self.events.values(), key=lambda e: e[:2])

    def t_of(self, block: _Block, j: int) -> float:
        return (block.k0 + j) * self.dt

    def finish_block(self) -> None:
        """Raise now what the sample-by-sample definition would have raised by this block."""
        pending = self.in_order()
        crash = self.crash
        if crash is not None and (
            not self.raise_on_failure or not pending or pending[0][:2] > crash[:2]
        ):
            raise crash[2]
        if self.raise_on_failure and pending:
            raise InfeasibleTrajectoryError(*pending[0][2])

    def sample(self, k0: int, m: int) -> _Block:
        """1. Sample the reference at t_k (failures: its own reason, 'unreachable' or
        'near-singular'), then assemble the block's geometry and the sampled peaks."""
        cartesian, full, nan3 = self.cartesian, self.full, (math.nan,) * 3
        Q = np.full((m, 3), np.nan)
        QD = np.full((m, 3), np.nan)
        QDD = np.full((m, 3), np.nan)
        P = np.full((m, 3), np.nan)
        PD = np.full((m, 3), np.nan)
        PDD = np.full((m, 3), np.nan)
        sampled = np.zeros(m, dtype=bool)
        stop = m
        for j in range(m):
            t = (k0 + j) * self.dt
            try:
                if full is not None:
                    P[j], PD[j], PDD[j], Q[j], QD[j], QDD[j] = full(t)
                else:
                    if cartesian is not None:
                        P[j], PD[j], PDD[j] = cartesian(t)
                    Q[j], QD[j], QDD[j] = self.reference.sample(t)
            except InfeasibleTrajectoryError as exc:
                self.record(k0 + j, _SAMPLE, exc.reason, t, exc.point_m, exc.detail)
            except (UnreachableError, SingularityError) as exc:
                reason = "unreachable" if isinstance(exc, UnreachableError) else "near-singular"
                p_t = tuple(cartesian(t)[0]) if cartesian is not None else nan3
                self.record(k0 + j, _SAMPLE, reason, t, p_t, str(exc))
            else:
                sampled[j] = True
                continue
            if self.raise_on_failure:  # nothing after the first failing sample matters
                stop = j + 1
                break
        rows = slice(0, stop)
        Q, QD, QDD, P, PD, PDD, sampled = (a[rows] for a in (Q, QD, QDD, P, PD, PDD, sampled))
        geo = batch_geometry(self.kinematics.params, Q)
        if cartesian is None:
            broken = _first(sampled & ~geo.ok)
            if broken is not None:
                try:
                    self.kinematics.forward(Q[broken])
                except (UnreachableError, SingularityError) as exc:
                    if self.crash is None:
                        self.crash = (k0 + broken, -1, exc)
                sampled[broken:] = False
            P = np.where(sampled[:, None], geo.p, np.nan)
        # peaks over the samples the definition reaches at each stage
        if np.any(sampled):
            if cartesian is not None:
                self.peak_v = max(self.peak_v, float(np.max(np.linalg.norm(PD[sampled], axis=1))))
                self.peak_a = max(self.peak_a, float(np.max(np.linalg.norm(PDD[sampled], axis=1))))
            self.z_min = min(self.z_min, float(np.min(P[sampled, 2])))
            self.z_max = max(self.z_max, float(np.max(P[sampled, 2])))
            self.q_min = np.minimum(self.q_min, np.min(Q[sampled], axis=0))
            self.q_max = np.maximum(self.q_max, np.max(Q[sampled], axis=0))
        return _Block(k0, Q, QD, QDD, P, sampled, geo, sampled & geo.ok)

    def joint_range(self, b: _Block) -> None:
        """2. Within [joint_min_rad, joint_max_rad] ('joint-limit')."""
        if not self.check_joint_limits:
            return
        q_lo, q_hi = self.dynamics.params.joint_min_rad, self.dynamics.params.joint_max_rad
        outside = ~((q_lo <= b.Q) & (q_hi >= b.Q))
        j = _first(b.sampled & np.any(outside, axis=1))
        if j is not None:
            i = int(np.argmax(outside[j]))
            self.record(
                b.k0 + j,
                _JOINT,
                "joint-limit",
                self.t_of(b, j),
                b.P[j],
                f"joint {i + 1} at {math.degrees(b.Q[j, i]):.2f} deg is outside "
                f"[{math.degrees(q_lo):.1f}, {math.degrees(q_hi):.1f}] deg",
                b.Q[j],
            )

    def regularity(self, b: _Block) -> None:
        """3. Assembled, cond(A) <= max and transmission >= min ('near-singular')."""
        kinematics = self.kinematics
        j = _first(b.sampled & ~b.geo.ok)
        if j is not None:
            try:
                kinematics.singularity_measures(b.Q[j])
                detail = "the chains cannot be closed"  # pragma: no cover - scalar disagrees
            except (UnreachableError, SingularityError) as exc:
                detail = str(exc)
            self.record(
                b.k0 + j, _ASSEMBLE, "near-singular", self.t_of(b, j), b.P[j], detail, b.Q[j]
            )
        cond, trans = batch_measures(b.geo, kinematics.params)
        b.cond = cond
        evaluated = b.evaluated
        if np.any(evaluated):
            self.min_trans = min(self.min_trans, float(np.min(trans[evaluated])))
            self.max_cond = max(self.max_cond, float(np.max(cond[evaluated])))
        j = _first(evaluated & (cond > self.cond_max))
        if j is not None:
            self.record(
                b.k0 + j,
                _COND,
                "near-singular",
                self.t_of(b, j),
                b.P[j],
                f"cond(A) = {cond[j]:.4g} > {self.cond_max:g}",
                b.Q[j],
            )
        j = _first(evaluated & (trans < self.trans_min))
        if j is not None:
            self.record(
                b.k0 + j,
                _TRANS,
                "near-singular",
                self.t_of(b, j),
                b.P[j],
                f"transmission min |s.b|/(l L) = {trans[j]:.4g} < {self.trans_min:g}",
                b.Q[j],
            )

    def rates(self, b: _Block) -> None:
        """4. |qd_i| <= speed limit ('over-speed'), |qdd_i| <= acceleration limit
        ('over-acceleration'), when given."""
        aqd, aqdd = np.abs(b.QD), np.abs(b.QDD)
        evaluated = b.evaluated
        if np.any(evaluated):
            self.peak_qd = np.maximum(self.peak_qd, np.max(aqd[evaluated], axis=0))
            self.peak_qdd = np.maximum(self.peak_qdd, np.max(aqdd[evaluated], axis=0))
        if self.speed_limit is not None:
            j = _first(evaluated & (np.max(aqd, axis=1) > self.speed_limit))
            if j is not None:
                i = _first_max(aqd[j])
                self.record(
                    b.k0 + j,
                    _SPEED,
                    "over-speed",
                    self.t_of(b, j),
                    b.P[j],
                    f"joint {i + 1} rate {b.QD[j, i]:+.4g} rad/s exceeds "
                    f"{self.speed_limit:g} rad/s",
                    b.Q[j],
                )
        if self.accel_limit is not None:
            j = _first(evaluated & (np.max(aqdd, axis=1) > self.accel_limit))
            if j is not None:
                i = _first_max(aqdd[j])
                self.record(
                    b.k0 + j,
                    _ACCEL,
                    "over-acceleration",
                    self.t_of(b, j),
                    b.P[j],
                    f"joint {i + 1} acceleration {b.QDD[j, i]:+.4g} rad/s^2 exceeds "
                    f"{self.accel_limit:g} rad/s^2",
                    b.Q[j],
                )

    def torque(self, b: _Block) -> None:
        """5. |tau_i| <= the torque limit, tau of the truth model's inverse dynamics
        ('over-torque')."""
        params, evaluated, Q = self.dynamics.params, b.evaluated, b.Q
        tau = np.full((len(Q), 3), np.nan)
        if self.batched_dynamics and np.any(evaluated):
            same = _same_geometry(params, self.kinematics.params)
            tau = truth_inverse_dynamics_many(params, Q, b.QD, b.QDD, b.cond if same else None)
        for j in np.flatnonzero(evaluated & ~np.all(np.isfinite(tau), axis=1)):
            try:  # another model, or a row the closed form leaves to the scalar definition
                tau[j] = self.dynamics.inverse_dynamics(Q[j], b.QD[j], b.QDD[j])
            except Exception as exc:  # the definition lets it through: re-raised in order
                if self.crash is None:
                    self.crash = (b.k0 + int(j), _TORQUE, exc)
                break
        if not np.any(evaluated):
            return
        atau = np.abs(tau[evaluated])
        self.sum_tau2 += np.sum(tau[evaluated] ** 2, axis=0)
        row_max = np.max(atau, axis=1)
        best = _first_max(row_max)
        if row_max[best] > self.peak_tau_best * (1.0 + 1e-12):
            self.peak_tau_best = float(row_max[best])
            self.peak_tau_t = self.t_of(b, int(np.flatnonzero(evaluated)[best]))
        self.peak_tau = np.maximum(self.peak_tau, np.max(atau, axis=0))
        over = np.zeros(len(Q), dtype=bool)
        over[evaluated] = row_max > self.limit
        j = _first(over)
        if j is not None:
            i = _first_max(np.abs(tau[j]))
            self.record(
                b.k0 + j,
                _TORQUE,
                "over-torque",
                self.t_of(b, j),
                b.P[j],
                f"joint {i + 1} needs {tau[j, i]:+.2f} N m (truth inverse dynamics), "
                f"limit {self.limit:g} N m",
                Q[j],
            )

    def report(self, duration: float, n: int) -> FeasibilityReport:
        violations: dict[str, str] = {}
        for _, _, args in self.in_order():
            violations.setdefault(args[0], str(InfeasibleTrajectoryError(*args)))
        return FeasibilityReport(
            duration_s=duration,
            dt_s=self.dt,
            n_samples=n,
            peak_joint_speed_rad_s=_v3(self.peak_qd),
            peak_joint_accel_rad_s2=_v3(self.peak_qdd),
            peak_torque_nm=_v3(self.peak_tau),
            rms_torque_nm=_v3(np.sqrt(self.sum_tau2 / n)),
            peak_torque_time_s=self.peak_tau_t,
            peak_platform_speed_m_s=self.peak_v,
            peak_platform_accel_m_s2=self.peak_a,
            min_transmission=self.min_trans,
            max_condition_a=self.max_cond,
            joint_min_rad=_v3(self.q_min),
            joint_max_rad=_v3(self.q_max),
            z_range_m=(self.z_min, self.z_max),
            torque_limit_nm=self.limit,
            speed_limit_rad_s=self.speed_limit,
            accel_limit_rad_s2=self.accel_limit,
            violations=tuple(violations.values()),
        )


def _first(mask: NDArray[np.bool_]) -> int | None:
    idx = np.flatnonzero(mask)
    return int(idx[0]) if idx.size else None
