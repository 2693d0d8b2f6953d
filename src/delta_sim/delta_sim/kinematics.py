"""Kinematics of the 3-DOF Delta robot (docs/model.md section 1).

Conventions: base plane z = 0, z up, platform below (p_z < 0); chain i at azimuth
phi_i = 0, 120, 240 deg with u_i = (cos phi_i, sin phi_i, 0), t_i = (-sin phi_i, cos phi_i, 0);
theta_i = 0 is a horizontal upper arm, theta_i > 0 points it down. Only a = R - r matters.

Closure of chain i::

    E_i = R u_i + L (cos theta_i u_i - sin theta_i e_z)          (elbow)
    |p + r u_i - E_i| = l                                          (forearm length)

Inverse (per chain, x_i = p.u_i - a, y_i = p.t_i, z = p_z)::

    E cos(theta) + F sin(theta) + G = 0,  E = -2 L x_i,  F = 2 L z,
    G = x_i^2 + y_i^2 + z^2 + L^2 - l^2,
    theta_i = 2 atan((-F - sqrt(E^2 + F^2 - G^2)) / (G - E))       (elbow-out branch)

Forward: the platform point p lies at distance l from the three centres C_i = E_i - r u_i;
with c their circumcentre, rho = |C_1 - c| and n the unit normal with n_z < 0,
p = c + sqrt(l^2 - rho^2) n.

Velocity: s_i = p + r u_i - E_i, b_i = dE_i/dtheta_i = -L (sin theta_i u_i + cos theta_i e_z),
A pdot = B thetad with A = [s_i^T], B = diag(s_i . b_i), J = A^-1 B, and
Jdot thetad = A^-1 (Bdot thetad - Adot pdot) with sdot_i = pdot - b_i thetad_i,
Bdot_ii = sdot_i . b_i + s_i . bdot_i, bdot_i = -L (cos theta_i u_i - sin theta_i e_z) thetad_i.

Singularities: det B = 0 (arm and forearm aligned, workspace boundary) and det A = 0 (the three
s_i coplanar). Guarded by cond(A) and the transmission measure min_i |s_i . b_i| / (l L).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from delta_sim.errors import SingularityError, UnreachableError
from delta_sim.params import RobotParams

__all__ = [
    "DeltaKinematics",
    "SingularityMeasures",
    "CHAIN_AZIMUTHS_RAD",
    "BatchGeometry",
    "batch_geometry",
    "batch_measures",
    "inverse_many",
    "forward_many",
    "singularity_measures_many",
]

CHAIN_AZIMUTHS_RAD = np.array([0.0, 2.0 * math.pi / 3.0, 4.0 * math.pi / 3.0])
_E_Z = np.array([0.0, 0.0, 1.0])


class SingularityMeasures(NamedTuple):
    """Distance-to-singularity measures of a joint configuration.

    Attributes
    ----------
    condition_a : float
        2-norm condition number of A = [s_i^T] (inf when det A = 0; >= 1).
    transmission : float
        min_i |s_i . b_i| / (l L) in [0, 1]; 0 when an arm and its forearm are aligned.
    """

    condition_a: float
    transmission: float


def _cross(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """a x b for 3-vectors (np.cross costs ~10x more on single vectors)."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def as_vec3(x: ArrayLike, name: str) -> NDArray[np.float64]:
    """``x`` as a float vector of shape (3,); ValueError naming ``name`` otherwise."""
    v = np.asarray(x, dtype=float)
    if v.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {v.shape}")
    return v


def _unreachable_chain(
    p: NDArray[np.float64],
    x: NDArray[np.float64],
    y: NDArray[np.float64],
    disc: NDArray[np.float64],
    i: int,
    L: float,
    forearm: float,
) -> str:
    """Why chain ``i`` cannot reach ``p`` [m]: too far from or too close to its elbow circle."""
    # The elbow moves on a circle of radius L about the joint axis; the platform joint, seen
    # from chain i's axis point, is at distance dist.
    z = p[2]
    dist = math.sqrt(x[i] ** 2 + y[i] ** 2 + z**2)
    why = (
        f"too far: the platform joint is {dist:.4f} m from the joint axis and the "
        f"forearm (l = {forearm} m) cannot reach the elbow circle (L = {L} m)"
        if dist > L
        else f"too close: the platform joint is {dist:.4f} m from the joint axis, "
        f"and the forearm (l = {forearm} m) is too long to meet the elbow circle "
        f"(L = {L} m)"
    )
    others = [str(j + 1) for j in range(i + 1, 3) if disc[j] < 0.0]
    also = f"; chain(s) {', '.join(others)} cannot reach it either" if others else ""
    return (
        f"point {np.round(p, 6).tolist()} m is unreachable for chain {i + 1} "
        f"(azimuth {math.degrees(CHAIN_AZIMUTHS_RAD[i]):.0f} deg): {why} "
        f"(E^2 + F^2 - G^2 = {disc[i]:.3e} < 0){also}"
    )


def _check_joint_limits(
    params: RobotParams, theta: NDArray[np.float64], p: NDArray[np.float64]
) -> None:
    """UnreachableError naming the first joint of ``theta`` [rad] outside the joint range."""
    lo, hi = params.joint_min_rad, params.joint_max_rad
    for i in range(3):
        if not lo <= theta[i] <= hi:
            raise UnreachableError(
                f"point {np.round(p, 6).tolist()} m needs joint {i + 1} at "
                f"{math.degrees(theta[i]):.2f} deg, outside the joint range "
                f"[{math.degrees(lo):.1f}, {math.degrees(hi):.1f}] deg"
            )


class DeltaKinematics:
    """Inverse, forward and differential kinematics of a Delta robot.

    Parameters
    ----------
    params : RobotParams
        Geometry (R, r, L, l) and joint limits are used.
    max_condition_a : float, optional
        :meth:`check_regular` rejects cond(A) above this (default 20).
    min_transmission : float, optional
        :meth:`check_regular` rejects min |s_i . b_i| / (l L) below this (default 0.05).
    """

    def __init__(
        self,
        params: RobotParams,
        max_condition_a: float = 20.0,
        min_transmission: float = 0.05,
    ) -> None:
        if not max_condition_a > 1.0:
            raise ValueError(f"max_condition_a must be in (1, inf), got {max_condition_a!r}")
        if not 0.0 <= min_transmission < 1.0:
            raise ValueError(f"min_transmission must be in [0, 1), got {min_transmission!r}")
        self.params = params
        self.max_condition_a = float(max_condition_a)
        self.min_transmission = float(min_transmission)
        self.R = params.base_radius_m
        self.r = params.platform_radius_m
        self.a = params.radius_difference_m
        self.L = params.upper_arm_length_m
        self.l = params.forearm_length_m
        phi = CHAIN_AZIMUTHS_RAD
        #: (3, 3) rows u_i
        self.u = np.stack([np.cos(phi), np.sin(phi), np.zeros(3)], axis=1)
        #: (3, 3) rows t_i
        self.t = np.stack([-np.sin(phi), np.cos(phi), np.zeros(3)], axis=1)
        self._last_state: tuple | None = None

    # ---------------------------------------------------------------------------------
    # inverse kinematics
    # ---------------------------------------------------------------------------------
    def inverse(self, p: ArrayLike, check_limits: bool = False) -> NDArray[np.float64]:
        """Joint angles of the elbow-out branch for platform position ``p``.

        Parameters
        ----------
        p : array_like, shape (3,)
            Platform centre [m] in the base frame.
        check_limits : bool, optional
            Also raise if a joint falls outside [joint_min_rad, joint_max_rad].

        Returns
        -------
        theta : ndarray, shape (3,)
            Joint angles [rad], in (-pi, pi].

        Raises
        ------
        UnreachableError
            Naming the chain: the forearm cannot reach (E^2 + F^2 - G^2 < 0), or (with
            ``check_limits``) the joint limit that is exceeded.
        """
        p = as_vec3(p, "p")
        if not np.all(np.isfinite(p)):
            raise UnreachableError(f"platform position {p.tolist()} is not finite")
        x = self.u @ p - self.a
        y = self.t @ p
        z = p[2]
        L, forearm = self.L, self.l
        E = -2.0 * L * x
        F = np.full(3, 2.0 * L * z)
        G = x * x + y * y + z * z + L * L - forearm * forearm
        disc = E * E + F * F - G * G
        theta = np.empty(3)
        for i in range(3):
            if disc[i] < 0.0:
                raise UnreachableError(_unreachable_chain(p, x, y, disc, i, L, forearm))
            half = math.atan2(-F[i] - math.sqrt(disc[i]), G[i] - E[i])
            th = 2.0 * half
            if th > math.pi:
                th -= 2.0 * math.pi
            elif th <= -math.pi:
                th += 2.0 * math.pi
            theta[i] = th
        if check_limits:
            _check_joint_limits(self.params, theta, p)
        return theta

    def inverse_batch(self, points: ArrayLike) -> NDArray[np.float64]:
        """Vectorised :meth:`inverse` (no limit check): :func:`inverse_many` of this robot."""
        return inverse_many(self, points)

    # ---------------------------------------------------------------------------------
    # forward kinematics
    # ---------------------------------------------------------------------------------
    def elbows(self, theta: ArrayLike) -> NDArray[np.float64]:
        """Elbow points E_i [m], shape (3, 3) (row i = chain i)."""
        th = as_vec3(theta, "theta")
        c = np.cos(th)[:, None]
        s = np.sin(th)[:, None]
        return self.R * self.u + self.L * (c * self.u - s * _E_Z)

    def forward(self, theta: ArrayLike) -> NDArray[np.float64]:
        """Platform position for joint angles ``theta`` (circumcentre form).

        Parameters
        ----------
        theta : array_like, shape (3,)
            Joint angles [rad].

        Returns
        -------
        p : ndarray, shape (3,)
            Platform centre [m], the assembly below the sphere centres.

        Raises
        ------
        UnreachableError
            If the chains cannot be closed (circumradius > l).
        SingularityError
            If the three sphere centres are collinear.
        """
        th = as_vec3(theta, "theta")
        if not np.all(np.isfinite(th)):
            raise UnreachableError(f"joint angles {th.tolist()} are not finite")
        C = self.elbows(th) - self.r * self.u
        a = C[0] - C[2]
        b = C[1] - C[2]
        axb = _cross(a, b)
        n2 = float(axb @ axb)
        if n2 < 1e-24:
            raise SingularityError(
                f"joint angles {th.tolist()} rad put the three sphere centres on a line"
            )
        offset = _cross((a @ a) * b - (b @ b) * a, axb) / (2.0 * n2)
        c = C[2] + offset
        rho2 = float(offset @ offset)
        h2 = self.l * self.l - rho2
        if h2 < 0.0:
            raise UnreachableError(
                f"joint angles {th.tolist()} rad cannot be assembled: the elbows are "
                f"{math.sqrt(rho2):.4f} m from their circumcentre, more than l = {self.l} m"
            )
        n = axb / math.sqrt(n2)
        if n[2] > 0.0:
            n = -n
        return c + math.sqrt(h2) * n

    def forward_batch(self, thetas: ArrayLike) -> NDArray[np.float64]:
        """Vectorised :meth:`forward`: :func:`forward_many` of this robot."""
        return forward_many(self, thetas)

    # ---------------------------------------------------------------------------------
    # differential kinematics
    # ---------------------------------------------------------------------------------
    def _regular_state(self, th: NDArray[np.float64]):
        state = self._state(th)
        if state[4] is None:
            raise SingularityError(
                f"theta = {np.round(th, 6).tolist()} rad is a parallel singularity: det A = 0"
            )
        return state

    def _state(self, th: NDArray[np.float64]):
        """(p, S = rows s_i, Bv = rows b_i, sb = s_i . b_i, J) at ``th``.

        Memoised for the last configuration: one dynamics evaluation asks for J, Jdot and p
        at the same theta several times. The entries are read-only arrays.
        """
        key = th.tobytes()
        hit = self._last_state
        if hit is not None and hit[0] == key:
            return hit[1]
        p = self.forward(th)
        c = np.cos(th)[:, None]
        s = np.sin(th)[:, None]
        Epts = self.R * self.u + self.L * (c * self.u - s * _E_Z)
        S = p + self.r * self.u - Epts  # rows s_i
        Bv = -self.L * (s * self.u + c * _E_Z)  # rows b_i
        sb = np.einsum("ij,ij->i", S, Bv)
        try:
            J = np.linalg.solve(S, np.diag(sb))
        except np.linalg.LinAlgError:
            J = None  # det A = 0: reported by the callers that need J
        for arr in (p, S, Bv, sb, J):
            if arr is not None:
                arr.flags.writeable = False
        value = (p, S, Bv, sb, J)
        self._last_state = (key, value)
        return value

    def jacobian(self, theta: ArrayLike) -> NDArray[np.float64]:
        """J = A^-1 B with pdot = J thetad.

        Parameters
        ----------
        theta : array_like, shape (3,)
            Joint angles [rad].

        Returns
        -------
        J : ndarray, shape (3, 3)
            [m/rad]; column i is dp/dtheta_i.
        """
        _, _, _, _, J = self._regular_state(as_vec3(theta, "theta"))
        return J.copy()

    def jdot_qd(self, theta: ArrayLike, thetad: ArrayLike) -> NDArray[np.float64]:
        """Jdot thetad, the velocity-product part of the platform acceleration.

        Parameters
        ----------
        theta : array_like, shape (3,)
            Joint angles [rad].
        thetad : array_like, shape (3,)
            Joint rates [rad/s].

        Returns
        -------
        ndarray, shape (3,)
            [m/s^2]; pdd = J thetadd + Jdot thetad.
        """
        qd = as_vec3(thetad, "thetad")
        S, J, Sdot, bdot_diag = self._rate_terms(theta, qd)
        return np.linalg.solve(S, bdot_diag * qd - Sdot @ (J @ qd))

    def jacobian_dot(self, theta: ArrayLike, thetad: ArrayLike) -> NDArray[np.float64]:
        """Jdot = A^-1 (Bdot - Adot J), the time derivative of J along thetad.

        Parameters
        ----------
        theta : array_like, shape (3,)
            Joint angles [rad].
        thetad : array_like, shape (3,)
            Joint rates [rad/s].

        Returns
        -------
        ndarray, shape (3, 3)
            [m/(rad s)]; ``jacobian_dot(theta, thetad) @ thetad == jdot_qd(theta, thetad)``.
        """
        S, J, Sdot, bdot_diag = self._rate_terms(theta, as_vec3(thetad, "thetad"))
        return np.linalg.solve(S, np.diag(bdot_diag) - Sdot @ J)

    def _rate_terms(self, theta: ArrayLike, qd: NDArray[np.float64]):
        """(S, J, Sdot, diag of Bdot) at ``theta`` moving at ``qd``: Adot = Sdot (rows
        sdot_i = pdot - bdot_i), and Jdot = S^-1 (diag(Bdot) - Sdot J)."""
        th = as_vec3(theta, "theta")
        _, S, Bv, _, J = self._regular_state(th)
        c = np.cos(th)[:, None]
        s = np.sin(th)[:, None]
        Bdotv = -self.L * (c * self.u - s * _E_Z) * qd[:, None]  # rows bdot_i
        Sdot = J @ qd - Bv * qd[:, None]
        bdot_diag = np.einsum("ij,ij->i", Sdot, Bv) + np.einsum("ij,ij->i", S, Bdotv)
        return S, J, Sdot, bdot_diag

    def platform_velocity(self, theta: ArrayLike, thetad: ArrayLike) -> NDArray[np.float64]:
        """pdot = J thetad [m/s], shape (3,)."""
        return self.jacobian(theta) @ as_vec3(thetad, "thetad")

    def joint_velocity(self, theta: ArrayLike, pdot: ArrayLike) -> NDArray[np.float64]:
        """thetad = B^-1 A pdot [rad/s] for a platform velocity ``pdot`` [m/s], shape (3,).

        Raises
        ------
        SingularityError
            If an arm and its forearm are aligned (B singular).
        """
        th = as_vec3(theta, "theta")
        _, S, _, sb, _ = self._state(th)
        if np.any(np.abs(sb) < 1e-12 * self.l * self.L):
            raise SingularityError(f"B is singular at theta = {th.tolist()} rad")
        return (S @ as_vec3(pdot, "pdot")) / sb

    def joint_acceleration(
        self, theta: ArrayLike, thetad: ArrayLike, pdd: ArrayLike
    ) -> NDArray[np.float64]:
        """thetadd = J^-1 (pdd - Jdot thetad) [rad/s^2] for a platform acceleration [m/s^2]."""
        th = as_vec3(theta, "theta")
        J = self.jacobian(th)
        return np.linalg.solve(J, as_vec3(pdd, "pdd") - self.jdot_qd(th, thetad))

    # ---------------------------------------------------------------------------------
    # singularities and workspace
    # ---------------------------------------------------------------------------------
    def singularity_measures(self, theta: ArrayLike) -> SingularityMeasures:
        """cond(A) and min_i |s_i . b_i| / (l L) at ``theta`` [rad].

        Raises
        ------
        UnreachableError, SingularityError
            If ``theta`` cannot be assembled (see :meth:`forward`).
        """
        th = as_vec3(theta, "theta")
        _, S, _, sb, _ = self._state(th)
        cond = float(np.linalg.cond(S))
        if not math.isfinite(cond):
            cond = math.inf
        return SingularityMeasures(cond, float(np.min(np.abs(sb))) / (self.l * self.L))

    def check_regular(self, theta: ArrayLike) -> SingularityMeasures:
        """Raise unless ``theta`` is at a safe distance from both kinds of singularity.

        Returns
        -------
        SingularityMeasures
            The measures, when they pass.

        Raises
        ------
        SingularityError
            Naming the measure, its value and the threshold (and the chain for B).
        """
        th = as_vec3(theta, "theta")
        meas = self.singularity_measures(th)
        if meas.condition_a > self.max_condition_a:
            raise SingularityError(
                f"theta = {np.round(th, 6).tolist()} rad is near a parallel (det A = 0) "
                f"singularity: cond(A) = {meas.condition_a:.4g} > {self.max_condition_a:g}"
            )
        if meas.transmission < self.min_transmission:
            sb = self._state(th)[3]
            i = int(np.argmin(np.abs(sb)))
            raise SingularityError(
                f"theta = {np.round(th, 6).tolist()} rad is near a serial (det B = 0) "
                f"singularity: chain {i + 1} arm and forearm nearly aligned, "
                f"|s.b|/(l L) = {meas.transmission:.4g} < {self.min_transmission:g}"
            )
        return meas

    def is_reachable(self, p: ArrayLike, check_singularity: bool = True) -> bool:
        """True when ``p`` [m] has an IK solution within the joint limits (and, by default,
        passes :meth:`check_regular`)."""
        try:
            th = self.inverse(p, check_limits=True)
            if check_singularity:
                self.check_regular(th)
        except (UnreachableError, SingularityError):
            return False
        return True


# --------------------------------------------------------------------------- batched
# The same kinematics for n configurations at once (numpy over rows), cross-checked against
# the single-point methods above in tests/unit/test_trajectory_feasibility_batch.py.

_U_ROWS = np.stack([np.cos(CHAIN_AZIMUTHS_RAD), np.sin(CHAIN_AZIMUTHS_RAD), np.zeros(3)], axis=1)


@dataclass(frozen=True)
class BatchGeometry:
    """Batched kinematic terms of n joint configurations (rows where ``ok`` is False: garbage).

    ok (n,): FK closes (finite angles, sphere centres not collinear, circumradius <= l);
    p (n, 3) platform point [m]; S (n, 3, 3) rows s_i = p + r u_i - E_i [m]; Bv (n, 3, 3) rows
    b_i = dE_i/dtheta_i [m/rad]; sb (n, 3) s_i . b_i [m^2/rad]; cos, sin (n, 3) of theta.
    """

    ok: NDArray[np.bool_]
    p: NDArray[np.float64]
    S: NDArray[np.float64]
    Bv: NDArray[np.float64]
    sb: NDArray[np.float64]
    cos: NDArray[np.float64]
    sin: NDArray[np.float64]


def batch_geometry(params: RobotParams, theta: NDArray[np.float64]) -> BatchGeometry:
    """FK (circumcentre form of :meth:`DeltaKinematics.forward`) and the velocity terms of n
    joint configurations ``theta`` (n, 3) [rad] at once."""
    R, r = params.base_radius_m, params.platform_radius_m
    L, forearm = params.upper_arm_length_m, params.forearm_length_m
    finite = np.all(np.isfinite(theta), axis=1)
    th = np.where(finite[:, None], theta, 0.0)
    c, s = np.cos(th), np.sin(th)
    E = R * _U_ROWS + L * (c[:, :, None] * _U_ROWS - s[:, :, None] * _E_Z)  # (n, 3, 3) elbows
    C = E - r * _U_ROWS
    a = C[:, 0] - C[:, 2]
    b = C[:, 1] - C[:, 2]
    axb = np.cross(a, b)
    n2 = np.einsum("ij,ij->i", axb, axb)
    spread = n2 >= 1e-24
    n2s = np.where(spread, n2, 1.0)
    aa = np.einsum("ij,ij->i", a, a)[:, None]
    bb = np.einsum("ij,ij->i", b, b)[:, None]
    offset = np.cross(aa * b - bb * a, axb) / (2.0 * n2s[:, None])
    h2 = forearm * forearm - np.einsum("ij,ij->i", offset, offset)
    ok = finite & spread & (h2 >= 0.0)
    nvec = axb / np.sqrt(n2s)[:, None]
    nvec = np.where(nvec[:, 2:3] > 0.0, -nvec, nvec)
    p = C[:, 2] + offset + np.sqrt(np.where(ok, h2, 0.0))[:, None] * nvec
    S = p[:, None, :] + r * _U_ROWS - E
    Bv = -L * (s[:, :, None] * _U_ROWS + c[:, :, None] * _E_Z)
    sb = np.einsum("nij,nij->ni", S, Bv)
    return BatchGeometry(ok, p, S, Bv, sb, c, s)


def as_rows(name: str, x: ArrayLike) -> NDArray[np.float64]:
    """``x`` as a float array of shape (n, 3); ValueError naming ``name`` otherwise."""
    v = np.asarray(x, dtype=float)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n, 3), got {v.shape}")
    return v


def batch_measures(
    geo: BatchGeometry, params: RobotParams
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """cond(A) (inf where not finite) and min_i |s_i . b_i| / (l L), NaN where not ``ok``.

    cond(A) is the ratio of the extreme singular values, as ``numpy.linalg.cond``.
    """
    n = len(geo.ok)
    cond = np.full(n, np.nan)
    trans = np.full(n, np.nan)
    if np.any(geo.ok):
        sv = np.linalg.svd(geo.S[geo.ok], compute_uv=False)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = sv[:, 0] / sv[:, -1]
        cond[geo.ok] = np.where(np.isfinite(ratio), ratio, np.inf)
        ll = params.forearm_length_m * params.upper_arm_length_m
        trans[geo.ok] = np.min(np.abs(geo.sb[geo.ok]), axis=1) / ll
    return cond, trans


def inverse_many(kinematics: DeltaKinematics, points: ArrayLike) -> NDArray[np.float64]:
    """Batched :meth:`DeltaKinematics.inverse` (no limit check).

    Parameters
    ----------
    kinematics : DeltaKinematics
        Its geometry is used.
    points : array_like, shape (n, 3)
        Platform positions [m].

    Returns
    -------
    theta : ndarray, shape (n, 3)
        Joint angles [rad].

    Raises
    ------
    UnreachableError
        Naming the first unreachable row and chain.
    """
    P = np.asarray(points, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3:
        raise ValueError(f"points must have shape (n, 3), got {P.shape}")
    x = P @ kinematics.u.T - kinematics.a
    y = P @ kinematics.t.T
    z = P[:, 2:3]
    L, forearm = kinematics.L, kinematics.l
    E = -2.0 * L * x
    F = 2.0 * L * z
    G = x * x + y * y + z * z + L * L - forearm * forearm
    disc = E * E + F * F - G * G
    bad = ~(disc >= 0.0)
    if np.any(bad):
        k, i = map(int, np.argwhere(bad)[0])
        raise UnreachableError(
            f"point {k} = {np.round(P[k], 6).tolist()} m is unreachable for chain {i + 1} "
            f"(E^2 + F^2 - G^2 = {disc[k, i]:.3e} < 0)"
        )
    th = 2.0 * np.arctan2(-F - np.sqrt(disc), G - E)
    return np.where(
        th > math.pi, th - 2.0 * math.pi, np.where(th <= -math.pi, th + 2.0 * math.pi, th)
    )


def forward_many(kinematics: DeltaKinematics, thetas: ArrayLike) -> NDArray[np.float64]:
    """Batched :meth:`DeltaKinematics.forward`.

    Parameters
    ----------
    kinematics : DeltaKinematics
        Its geometry is used.
    thetas : array_like, shape (n, 3)
        Joint angles [rad].

    Returns
    -------
    p : ndarray, shape (n, 3)
        Platform positions [m].

    Raises
    ------
    UnreachableError, SingularityError
        As :meth:`DeltaKinematics.forward`, naming the first bad row.
    """
    T = np.asarray(thetas, dtype=float)
    if T.ndim != 2 or T.shape[1] != 3:
        raise ValueError(f"thetas must have shape (n, 3), got {T.shape}")
    R, r, L, u = kinematics.R, kinematics.r, kinematics.L, kinematics.u
    c = np.cos(T)[:, :, None]
    s = np.sin(T)[:, :, None]
    C = R * u + L * (c * u - s * _E_Z) - r * u  # (n,3,3)
    a = C[:, 0] - C[:, 2]
    b = C[:, 1] - C[:, 2]
    axb = np.cross(a, b)
    n2 = np.einsum("ij,ij->i", axb, axb)
    if np.any(n2 < 1e-24):
        k = int(np.argmax(n2 < 1e-24))
        raise SingularityError(f"row {k}: the three sphere centres are on a line")
    aa = np.einsum("ij,ij->i", a, a)[:, None]
    bb = np.einsum("ij,ij->i", b, b)[:, None]
    offset = np.cross(aa * b - bb * a, axb) / (2.0 * n2[:, None])
    h2 = kinematics.l * kinematics.l - np.einsum("ij,ij->i", offset, offset)
    if np.any(~(h2 >= 0.0)):
        k = int(np.argmax(~(h2 >= 0.0)))
        raise UnreachableError(f"row {k}: joint angles {T[k].tolist()} cannot be assembled")
    n = axb / np.sqrt(n2)[:, None]
    n = np.where(n[:, 2:3] > 0.0, -n, n)
    return C[:, 2] + offset + np.sqrt(h2)[:, None] * n


def singularity_measures_many(
    kinematics: DeltaKinematics, theta: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Batched :meth:`DeltaKinematics.singularity_measures`.

    Parameters
    ----------
    kinematics : DeltaKinematics
        Its geometry is used.
    theta : array_like, shape (n, 3)
        Joint angles [rad].

    Returns
    -------
    condition_a, transmission : ndarray, shape (n,)
        cond(A) [-] (inf for a singular A) and min_i |s_i . b_i| / (l L) [-]; NaN in rows that
        cannot be assembled (where the scalar method raises).
    """
    th = as_rows("theta", theta)
    return batch_measures(batch_geometry(kinematics.params, th), kinematics.params)
