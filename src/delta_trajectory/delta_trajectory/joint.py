"""Joint-space reference of a Delta robot from a Cartesian sampler, with a smooth entry.

Joint reference (docs/model.md section 1, elbow-out branch)::

    q   = IK(p),  tan(q_i / 2) = (G_i + E_i) / (-F + sqrt(E_i^2 + F^2 - G_i^2))
    qd  = J^-1 pd              = B^-1 A pd
    qdd = J^-1 (pdd - Jdot qd)

Because A pd = B qd with A = [s_i^T] and B = diag(s_i . b_i), both inverses are per chain and
need no matrix solve: with beta_i = s_i . b_i,

    qd_i  = (s_i . pd) / beta_i
    qdd_i = (s_i . pdd + sdot_i . pd - betadot_i qd_i) / beta_i,
    sdot_i = pd - b_i qd_i,  betadot_i = sdot_i . b_i + s_i . bdot_i,

which is d/dt (s_i . pd = beta_i qd_i) solved for qdd_i, the same equation as
J^-1 (pdd - Jdot qd). The hot path is scalar ``math`` (about 10-20 us per sample), so a node can
clock it every 1 ms; it is a pure function of t (deterministic).

Entry (no step at t = 0). The robot starts at rest at the start point p_s (default: the
trajectory's point at t = 0; or FK of a given joint start pose q_s). The Cartesian reference
is, with tau = t / T_e and sigma the septic rest-to-rest profile (sigma, sigma', sigma'' and
sigma''' vanish at tau = 0 and at tau = 1, sigma(1) = 1)::

    t <= 0:          p_ref = p_s,                                pd_ref = 0, pdd_ref = 0
    0 < t < T_e:     p_ref = p_s + sigma(tau) (p(t) - p_s)
                     pd_ref  = sigma (pd(t)) + (sigma' / T_e) (p(t) - p_s)
                     pdd_ref = sigma pdd(t) + 2 (sigma' / T_e) pd(t)
                               + (sigma'' / T_e^2) (p(t) - p_s)
    t >= T_e:        p_ref = p(t)   (the trajectory itself, on its own clock)

so p_ref, pd_ref and pdd_ref are continuous at t = 0 and at t = T_e. For t <= 0 the joint
reference is exactly (q_s, 0, 0) (q_s = IK(p_s), or the given joint start pose), so q(0) = q_s,
qd(0) = 0, qdd(0) = 0: a controller initialised at rest at q_s starts with zero error. With
T_e = 0 there is no blend, which is only accepted when the trajectory itself starts at rest at
p_s (PointToPoint, Hold, AdeptCycle from its pick point).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from delta_sim.errors import SingularityError, UnreachableError
from delta_sim.kinematics import CHAIN_AZIMUTHS_RAD, DeltaKinematics
from delta_trajectory.cartesian import CartesianSampler, Flat9, profile_function
from delta_trajectory.errors import InfeasibleTrajectoryError, TrajectoryConfigError

__all__ = ["EntryBlend", "JointReference", "MAX_ENTRY_TIME_S"]

#: Upper bound of the entry time [s].
MAX_ENTRY_TIME_S = 60.0

#: |p(0) - p_s| [m], |pd(0)| [m/s] and |pdd(0)| [m/s^2] below which a trajectory "starts at
#: rest at the start point" (entry_time_s = 0 is then accepted).
_REST_TOL = (1e-9, 1e-9, 1e-6)


def _vec3(name: str, value: Any) -> tuple[float, float, float]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise TrajectoryConfigError(f"{name} must be 3 finite numbers, got {value!r}") from None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise TrajectoryConfigError(f"{name} must be 3 finite numbers, got {value!r}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


class EntryBlend(CartesianSampler):
    """Cartesian reference that leaves ``start_point_m`` at rest and blends onto ``sampler``.

    See the module docstring for the formula. This is itself a Cartesian sampler.

    Parameters
    ----------
    sampler : CartesianSampler
        The trajectory p(t), sampled on its own clock t.
    start_point_m : array_like, shape (3,)
        p_s [m], where the robot is at rest for t <= 0.
    entry_time_s : float
        T_e [s], in [0, 60]. 0 means no blend: accepted only if the trajectory is at rest at
        ``start_point_m`` at t = 0.
    profile : str
        Blend profile, 'septic' (default; continuous jerk too) or 'quintic'.

    Raises
    ------
    TrajectoryConfigError
        Naming ``entry_time_s``, ``start_point_m`` or ``profile``.
    """

    def __init__(
        self,
        sampler: CartesianSampler,
        start_point_m: Sequence[float],
        entry_time_s: float,
        profile: str = "septic",
    ) -> None:
        self.sampler = sampler
        self.start_point_m = _vec3("start_point_m", start_point_m)
        if isinstance(entry_time_s, bool) or not isinstance(entry_time_s, (int, float)):
            raise TrajectoryConfigError(
                f"entry_time_s must be a real number in [0, {MAX_ENTRY_TIME_S:g}], "
                f"got {entry_time_s!r}"
            )
        if not (0.0 <= entry_time_s <= MAX_ENTRY_TIME_S):
            raise TrajectoryConfigError(
                f"entry_time_s = {entry_time_s!r} is outside [0, {MAX_ENTRY_TIME_S:g}]"
            )
        self.entry_time_s = float(entry_time_s)
        self._sigma = profile_function(profile)
        self.profile = profile
        self.period_s = None
        self._rest: Flat9 = (*self.start_point_m, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        if self.entry_time_s == 0.0:
            f0 = sampler.sample_flat(0.0)
            dp = max(abs(f0[k] - self.start_point_m[k]) for k in range(3))
            dv = max(abs(v) for v in f0[3:6])
            da = max(abs(v) for v in f0[6:9])
            if dp > _REST_TOL[0] or dv > _REST_TOL[1] or da > _REST_TOL[2]:
                raise TrajectoryConfigError(
                    "entry_time_s = 0 needs the trajectory at rest at the start point at t = 0, "
                    f"but |p(0) - p_s| = {dp:.3g} m, |pd(0)| = {dv:.3g} m/s, |pdd(0)| = {da:.3g} "
                    "m/s^2: use entry_time_s in (0, 60]"
                )

    def sample_flat(self, t: float) -> Flat9:
        if t <= 0.0:
            return self._rest
        f = self.sampler.sample_flat(t)
        te = self.entry_time_s
        if t >= te:
            return f
        s, ds, dds = self._sigma(t / te)
        ds /= te
        dds /= te * te
        ps = self.start_point_m
        ex, ey, ez = f[0] - ps[0], f[1] - ps[1], f[2] - ps[2]
        return (
            ps[0] + s * ex,
            ps[1] + s * ey,
            ps[2] + s * ez,
            s * f[3] + ds * ex,
            s * f[4] + ds * ey,
            s * f[5] + ds * ez,
            s * f[6] + 2.0 * ds * f[3] + dds * ex,
            s * f[7] + 2.0 * ds * f[4] + dds * ey,
            s * f[8] + 2.0 * ds * f[5] + dds * ez,
        )


class JointReference:
    """Joint reference ``sample(t) -> (q, qd, qdd)`` from a Cartesian sampler with an entry.

    Parameters
    ----------
    sampler : CartesianSampler
        The Cartesian trajectory p(t).
    kinematics : DeltaKinematics
        The robot's kinematics; its geometry (a = R - r, L, l) is used by the scalar hot path,
        which is checked against ``kinematics`` at construction.
    entry_time_s : float, optional
        Blend time T_e from the start pose onto the trajectory [s], [0, 60]; default 1.0.
    start_joint_rad : array_like, shape (3,), optional
        Joint start pose q_s [rad] (elbow-out branch); p_s = FK(q_s).
    start_point_m : array_like, shape (3,), optional
        Cartesian start point p_s [m]. Default (neither given): the trajectory's point at t = 0.
    blend_profile : str, optional
        'septic' (default) or 'quintic'.

    Raises
    ------
    TrajectoryConfigError
        Both start arguments given, a start pose not on the elbow-out branch, a bad entry time.
    InfeasibleTrajectoryError
        The start point is unreachable (reason 'unreachable', t = 0).

    Notes
    -----
    ``sample(t)`` raises :class:`InfeasibleTrajectoryError` at an unreachable point and
    :class:`delta_sim.errors.SingularityError` exactly at a serial singularity; run
    :func:`delta_trajectory.feasibility.check_feasibility` before a run so that neither
    happens inside a control loop.
    """

    def __init__(
        self,
        sampler: CartesianSampler,
        kinematics: DeltaKinematics,
        entry_time_s: float = 1.0,
        start_joint_rad: Sequence[float] | None = None,
        start_point_m: Sequence[float] | None = None,
        blend_profile: str = "septic",
    ) -> None:
        self.sampler = sampler
        self.kinematics = kinematics
        self._a = kinematics.a
        self._L = kinematics.L
        self._l = kinematics.l
        self._k = kinematics.L * kinematics.L - kinematics.l * kinematics.l
        self._cs = tuple((math.cos(phi), math.sin(phi)) for phi in CHAIN_AZIMUTHS_RAD)
        self._sing_tol = 1e-12 * kinematics.L * kinematics.l
        if start_joint_rad is not None and start_point_m is not None:
            raise TrajectoryConfigError("give start_joint_rad or start_point_m, not both")
        q_given: tuple[float, float, float] | None = None
        if start_joint_rad is not None:
            q_given = _vec3("start_joint_rad", start_joint_rad)
            try:
                p_s = tuple(float(v) for v in kinematics.forward(np.array(q_given)))
            except (UnreachableError, SingularityError) as exc:
                raise TrajectoryConfigError(f"start_joint_rad {list(q_given)}: {exc}") from None
        elif start_point_m is not None:
            p_s = _vec3("start_point_m", start_point_m)
        else:
            p_s = tuple(sampler.sample_flat(0.0)[0:3])
        self.entry = EntryBlend(sampler, p_s, entry_time_s, blend_profile)
        self.entry_time_s = self.entry.entry_time_s
        q_s = self._joint_flat(0.0, (*p_s, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))[0:3]
        if q_given is not None:
            dq = max(abs(a - b) for a, b in zip(q_s, q_given))
            if dq > 1e-9:
                raise TrajectoryConfigError(
                    f"start_joint_rad {list(q_given)} is not on the elbow-out branch that the "
                    f"reference follows (IK(FK(q_s)) differs by {dq:.3g} rad)"
                )
            q_s = q_given
        self._self_check(p_s)
        #: q_s [rad], the reference for t <= 0.
        self.start_joint_rad = np.array(q_s)
        #: p_s [m], the Cartesian start point.
        self.start_point_m = np.array(p_s)
        self._rest9 = (*q_s, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    # ------------------------------------------------------------------------------------
    def _self_check(self, p_s: Sequence[float]) -> None:
        """Cross-check the scalar path against DeltaKinematics once (guards convention drift)."""
        kin = self.kinematics
        pd = (0.3, -0.2, 0.1)
        pdd = (1.0, 2.0, -3.0)
        q, qd, qdd = (
            np.array(v) for v in np.reshape(self._joint_flat(0.0, (*p_s, *pd, *pdd)), (3, 3))
        )
        q_ref = kin.inverse(np.array(p_s))
        J = kin.jacobian(q_ref)
        ok = (
            np.allclose(q, q_ref, atol=1e-10)
            and np.allclose(J @ qd, pd, atol=1e-9)
            and np.allclose(J @ qdd + kin.jdot_qd(q_ref, qd), pdd, atol=1e-8)
        )
        if not ok:  # pragma: no cover - only if delta_sim's conventions change
            raise RuntimeError(
                "JointReference's scalar kinematics disagree with DeltaKinematics at "
                f"p = {list(p_s)}: q {q} vs {q_ref}"
            )

    def _joint_flat(self, t: float, f: Flat9) -> Flat9:
        """(q, qd, qdd) of the Cartesian sample ``f`` (nine floats), chain by chain."""
        px, py, pz, vxw, vyw, vz, axw, ayw, az = f
        a, L = self._a, self._L
        out = [0.0] * 9
        F = 2.0 * L * pz
        zz = pz * pz + self._k
        for i, (c, s) in enumerate(self._cs):
            # Chain frame: x along u_i (from the joint axis), y along t_i, z up.
            x = px * c + py * s - a
            y = py * c - px * s
            E = -2.0 * L * x
            G = x * x + y * y + zz
            disc = E * E + F * F - G * G
            if not disc >= 0.0:
                raise InfeasibleTrajectoryError(
                    "unreachable",
                    t,
                    (px, py, pz),
                    f"chain {i + 1} cannot close (E^2 + F^2 - G^2 = {disc:.3e} < 0)",
                )
            # tan(th/2) = (-F - sqrt(disc)) / (G - E) = (G + E) / (-F + sqrt(disc)). The
            # second form has no cancellation when F < 0 (platform below the base), while the
            # first is 0/0 where G ~ E (it loses ~1e-13 rad there).
            root = math.sqrt(disc)
            if F < 0.0:
                th = 2.0 * math.atan2(G + E, root - F)
            else:
                th = 2.0 * math.atan2(-F - root, G - E)
            if th > math.pi:
                th -= 2.0 * math.pi
            elif th <= -math.pi:
                th += 2.0 * math.pi
            ct, st = math.cos(th), math.sin(th)
            # s_i = p + r u_i - E_i and b_i = dE_i/dtheta_i in the chain frame.
            sx, sy, sz = x - L * ct, y, pz + L * st
            bx, bz = -L * st, -L * ct
            beta = sx * bx + sz * bz
            if abs(beta) < self._sing_tol:
                raise SingularityError(
                    f"t = {t:.6f} s: chain {i + 1} arm and forearm aligned at p = {[px, py, pz]}"
                )
            vx = vxw * c + vyw * s
            vy = vyw * c - vxw * s
            ax = axw * c + ayw * s
            ay = ayw * c - axw * s
            qd = (sx * vx + sy * vy + sz * vz) / beta
            # sdot = pd - b qd; bdot = -L (cos th u - sin th e_z) qd.
            sdx, sdz = vx - bx * qd, vz - bz * qd
            bdx, bdz = -L * ct * qd, L * st * qd
            betad = sdx * bx + sdz * bz + sx * bdx + sz * bdz
            qdd = (sx * ax + sy * ay + sz * az + sdx * vx + vy * vy + sdz * vz - betad * qd) / beta
            out[i], out[3 + i], out[6 + i] = th, qd, qdd
        return tuple(out)  # type: ignore[return-value]

    # ------------------------------------------------------------------------------------
    def sample_flat(self, t: float) -> Flat9:
        """(q1, q2, q3, qd1, qd2, qd3, qdd1, qdd2, qdd3) at time ``t`` [s]: rad, rad/s, rad/s^2."""
        if t <= 0.0:
            return self._rest9
        return self._joint_flat(t, self.entry.sample_flat(t))

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint reference at time ``t`` [s].

        Returns
        -------
        q, qd, qdd : numpy.ndarray, shape (3,)
            Angles [rad], rates [rad/s], accelerations [rad/s^2]. For t <= 0: (q_s, 0, 0).

        Raises
        ------
        InfeasibleTrajectoryError
            If the Cartesian reference at ``t`` is unreachable (reason 'unreachable').
        """
        f = self.sample_flat(t)
        return np.array(f[0:3]), np.array(f[3:6]), np.array(f[6:9])

    def sample_cartesian(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The Cartesian reference (with the entry) at ``t`` [s]: p [m], pd [m/s], pdd [m/s^2]."""
        return self.entry.sample(t)

    def sample_full(
        self, t: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Cartesian and joint reference at ``t`` [s] from one evaluation.

        Returns
        -------
        p, pd, pdd, q, qd, qdd : numpy.ndarray, shape (3,)
            m, m/s, m/s^2, rad, rad/s, rad/s^2.
        """
        f = self.entry.sample_flat(t)
        g = self._rest9 if t <= 0.0 else self._joint_flat(t, f)
        return (
            np.array(f[0:3]),
            np.array(f[3:6]),
            np.array(f[6:9]),
            np.array(g[0:3]),
            np.array(g[3:6]),
            np.array(g[6:9]),
        )
