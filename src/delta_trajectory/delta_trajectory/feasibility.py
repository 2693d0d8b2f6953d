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
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from delta_sim.errors import SingularityError, UnreachableError
from delta_sim.kinematics import DeltaKinematics

from delta_trajectory.errors import InfeasibleTrajectoryError, TrajectoryConfigError

__all__ = ["FeasibilityReport", "check_feasibility", "JointReferenceLike"]


class JointReferenceLike(Protocol):
    """Anything with ``sample(t) -> (q, qd, qdd)``; a ``sample_cartesian(t)`` is used if present."""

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
    violations: tuple[str, ...] = field(default=())  # messages of failing samples (first per reason)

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
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
        math.isfinite(value) and value > 0
    ):
        raise TrajectoryConfigError(f"{name} must be a real number in (0, inf), got {value!r}")
    return float(value)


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
        Inverse dynamics for the torque (use the truth model); ``dynamics.params`` gives the
        default torque limit and the joint range.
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
    limit = _positive("torque_limit_nm", params.torque_limit_nm if torque_limit_nm is None else torque_limit_nm)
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

    n = int(round(duration / dt)) + 1
    peak_qd = np.zeros(3)
    peak_qdd = np.zeros(3)
    peak_tau = np.zeros(3)
    sum_tau2 = np.zeros(3)
    peak_tau_t = 0.0
    peak_v = peak_a = 0.0
    min_trans, max_cond = math.inf, 0.0
    q_min = np.full(3, math.inf)
    q_max = np.full(3, -math.inf)
    z_min, z_max = math.inf, -math.inf
    violations: dict[str, str] = {}

    def fail(reason: str, t: float, p: Any, detail: str, q: Any = None) -> None:
        err = InfeasibleTrajectoryError(reason, t, p, detail, q)
        if raise_on_failure:
            raise err
        violations.setdefault(reason, str(err))

    for k in range(n):
        t = k * dt
        if cartesian is not None:
            p, pd, pdd = cartesian(t)
        try:
            q, qd, qdd = reference.sample(t)
        except InfeasibleTrajectoryError as exc:
            fail(exc.reason, t, exc.point_m, exc.detail)
            continue
        except (UnreachableError, SingularityError) as exc:
            reason = "unreachable" if isinstance(exc, UnreachableError) else "near-singular"
            fail(reason, t, p if cartesian is not None else (math.nan,) * 3, str(exc))
            continue
        if cartesian is None:
            p = kinematics.forward(q)
            pd = pdd = None
        if pd is not None:
            peak_v = max(peak_v, float(np.linalg.norm(pd)))
            peak_a = max(peak_a, float(np.linalg.norm(pdd)))
        z_min, z_max = min(z_min, float(p[2])), max(z_max, float(p[2]))
        np.minimum(q_min, q, out=q_min)
        np.maximum(q_max, q, out=q_max)
        if check_joint_limits:
            out = [i for i in range(3) if not q_lo <= q[i] <= q_hi]
            if out:
                i = out[0]
                fail(
                    "joint-limit",
                    t,
                    p,
                    f"joint {i + 1} at {math.degrees(q[i]):.2f} deg is outside "
                    f"[{math.degrees(q_lo):.1f}, {math.degrees(q_hi):.1f}] deg",
                    q,
                )
        try:
            meas = kinematics.singularity_measures(q)
        except (UnreachableError, SingularityError) as exc:
            fail("near-singular", t, p, str(exc), q)
            continue
        min_trans = min(min_trans, meas.transmission)
        max_cond = max(max_cond, meas.condition_a)
        if meas.condition_a > cond_max:
            fail("near-singular", t, p, f"cond(A) = {meas.condition_a:.4g} > {cond_max:g}", q)
        if meas.transmission < trans_min:
            fail(
                "near-singular",
                t,
                p,
                f"transmission min |s.b|/(l L) = {meas.transmission:.4g} < {trans_min:g}",
                q,
            )
        aqd, aqdd = np.abs(qd), np.abs(qdd)
        np.maximum(peak_qd, aqd, out=peak_qd)
        np.maximum(peak_qdd, aqdd, out=peak_qdd)
        if speed_limit is not None and aqd.max() > speed_limit:
            i = int(np.argmax(aqd))
            fail("over-speed", t, p, f"joint {i + 1} rate {qd[i]:+.4g} rad/s exceeds {speed_limit:g} rad/s", q)
        if accel_limit is not None and aqdd.max() > accel_limit:
            i = int(np.argmax(aqdd))
            fail(
                "over-acceleration",
                t,
                p,
                f"joint {i + 1} acceleration {qdd[i]:+.4g} rad/s^2 exceeds {accel_limit:g} rad/s^2",
                q,
            )
        tau = dynamics.inverse_dynamics(q, qd, qdd)
        atau = np.abs(tau)
        sum_tau2 += tau * tau
        if atau.max() > peak_tau.max():
            peak_tau_t = t
        np.maximum(peak_tau, atau, out=peak_tau)
        if atau.max() > limit:
            i = int(np.argmax(atau))
            fail(
                "over-torque",
                t,
                p,
                f"joint {i + 1} needs {tau[i]:+.2f} N m (truth inverse dynamics), limit {limit:g} N m",
                q,
            )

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
