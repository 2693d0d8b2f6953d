"""Joint-space rigid-body dynamics of the Delta robot (docs/model.md section 2).

Both models have the form (CONTRACTS.md sign convention)::

    M(theta) thetadd + C(theta, thetad) thetad + G(theta) + F(thetad) = tau + d

with F(thetad) = F_v thetad + F_c tanh(thetad / v_s) per joint, tau the motor torque and d the
external disturbance torque.  ``forward_dynamics`` takes the total generalised torque tau + d.

Truth model (:class:`TruthDynamics`), exact for thin-rod forearms: the platform only
translates, so both bars of a parallelogram move like one rod from the elbow E_i to the
platform joint P_i, with kinetic energy m_f/6 (|v_E|^2 + v_E.v_P + |v_P|^2) and potential
m_f g (z_E + z_P)/2.  With v_E = b_i thetad_i, v_P = J thetad, K_c,i = (b_i e_i^T + J)/2 and
K_w,i = b_i e_i^T - J::

    M = diag(I_a0 + m_elbow L^2) + m_p J^T J + sum_i [m_f K_c,i^T K_c,i + (m_f/12) K_w,i^T K_w,i]
    C thetad = m_p J^T (Jdot thetad)
               + sum_i [m_f K_c,i^T (Kdot_c,i thetad) + (m_f/12) K_w,i^T (Kdot_w,i thetad)]
    G_i = -(m_arm l_cm + m_elbow L + m_f L/2) g cos theta_i + (m_p + 3 m_f/2) g (J^T e_z)_i

where I_a0 = N^2 J_motor + I_arm,cm + m_arm l_cm^2 and m_p = m_platform + m_payload.

Lumped model (:class:`LumpedDynamics`, Codourey/Tsai), used as the nominal model: a fraction
rho_f of each forearm's mass sits at the elbow, the rest at the platform::

    m_el = m_elbow + rho_f m_f,  m_eq = m_p + 3 (1 - rho_f) m_f,  I_a = I_a0 + m_el L^2
    M = I_a I_3 + m_eq J^T J,  C thetad = m_eq J^T (Jdot thetad)
    G_i = -(m_arm l_cm + m_el L) g cos theta_i + m_eq g (J^T e_z)_i

These are the clear numpy reference implementations; :mod:`delta_sim._fast` holds the compiled
kernel of the truth model that the plant integrates, cross-checked against this module.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from delta_sim import _fast
from delta_sim.kinematics import (
    DeltaKinematics,
    as_rows,
    as_vec3,
    batch_geometry,
    batch_measures,
)
from delta_sim.params import RobotParams

__all__ = ["TruthDynamics", "LumpedDynamics", "friction_torque", "truth_inverse_dynamics_many"]

_E_Z = np.array([0.0, 0.0, 1.0])


def friction_torque(params: RobotParams, thetad: ArrayLike) -> NDArray[np.float64]:
    """F(thetad) = F_v thetad + F_c tanh(thetad / v_s) [N m], shape (3,) (or thetad's shape)."""
    qd = np.asarray(thetad, dtype=float)
    return params.viscous_friction_nms_per_rad * qd + params.coulomb_friction_nm * np.tanh(
        qd / params.friction_smoothing_rad_s
    )


class _DynamicsBase:
    """Shared parts: kinematics, friction, inverse and forward dynamics."""

    def __init__(self, params: RobotParams) -> None:
        self.params = params
        self.kin = DeltaKinematics(params)
        self.g = params.gravity_m_s2

    # subclasses provide mass_matrix, coriolis_qd, gravity, energy

    def mass_matrix(self, theta: ArrayLike) -> NDArray[np.float64]:  # pragma: no cover
        raise NotImplementedError

    def coriolis_qd(
        self, theta: ArrayLike, thetad: ArrayLike
    ) -> NDArray[np.float64]:  # pragma: no cover
        raise NotImplementedError

    def gravity(self, theta: ArrayLike) -> NDArray[np.float64]:  # pragma: no cover
        raise NotImplementedError

    def friction(self, thetad: ArrayLike) -> NDArray[np.float64]:
        """Joint friction F(thetad) [N m], shape (3,)."""
        return friction_torque(self.params, as_vec3(thetad, "thetad"))

    def inverse_dynamics(
        self, theta: ArrayLike, thetad: ArrayLike, thetadd: ArrayLike
    ) -> NDArray[np.float64]:
        """tau + d = M thetadd + C thetad + G + F [N m], shape (3,).

        Parameters
        ----------
        theta, thetad, thetadd : array_like, shape (3,)
            Joint angles [rad], rates [rad/s], accelerations [rad/s^2].
        """
        th = as_vec3(theta, "theta")
        qd = as_vec3(thetad, "thetad")
        qdd = as_vec3(thetadd, "thetadd")
        return (
            self.mass_matrix(th) @ qdd
            + self.coriolis_qd(th, qd)
            + self.gravity(th)
            + self.friction(qd)
        )

    def forward_dynamics(
        self, theta: ArrayLike, thetad: ArrayLike, tau: ArrayLike
    ) -> NDArray[np.float64]:
        """thetadd = M^-1 (tau - C thetad - G - F) [rad/s^2], shape (3,).

        Parameters
        ----------
        theta, thetad : array_like, shape (3,)
            Joint angles [rad] and rates [rad/s].
        tau : array_like, shape (3,)
            Total generalised joint torque, motor torque plus disturbance (tau + d) [N m].
        """
        th = as_vec3(theta, "theta")
        qd = as_vec3(thetad, "thetad")
        rhs = as_vec3(tau, "tau") - self.coriolis_qd(th, qd) - self.gravity(th) - self.friction(qd)
        return np.linalg.solve(self.mass_matrix(th), rhs)

    def kinetic_energy(self, theta: ArrayLike, thetad: ArrayLike) -> float:  # pragma: no cover
        raise NotImplementedError

    def potential_energy(self, theta: ArrayLike) -> float:  # pragma: no cover
        raise NotImplementedError

    def energy(self, theta: ArrayLike, thetad: ArrayLike) -> float:
        """Total mechanical energy T + V [J] (V = 0 at theta = 0 arms, z = 0 platform)."""
        return self.kinetic_energy(theta, thetad) + self.potential_energy(theta)


class TruthDynamics(_DynamicsBase):
    """Exact rigid-body model with thin-rod forearms (the plant's truth).

    Parameters
    ----------
    params : RobotParams
        Robot parameters; ``payload_mass_kg`` is added to the platform.
    """

    def __init__(self, params: RobotParams) -> None:
        super().__init__(params)
        p = params
        self.m_f = p.forearm_mass_kg
        self.m_p = p.moving_mass_kg
        self.L = p.upper_arm_length_m
        self.diag_inertia = p.actuator_inertia_kgm2 + p.elbow_mass_kg * self.L**2
        self.arm_moment = p.upper_arm_mass_kg * p.upper_arm_com_m + p.elbow_mass_kg * self.L
        self.gravity_arm = (self.arm_moment + 0.5 * self.m_f * self.L) * self.g
        self.gravity_platform = (self.m_p + 1.5 * self.m_f) * self.g

    def _b(self, th: NDArray[np.float64]) -> NDArray[np.float64]:
        """Rows b_i = dE_i/dtheta_i [m/rad]."""
        u = self.kin.u
        return -self.L * (np.sin(th)[:, None] * u + np.cos(th)[:, None] * _E_Z)

    def _bdot_qd(self, th: NDArray[np.float64], qd: NDArray[np.float64]) -> NDArray[np.float64]:
        """Rows bdot_i thetad_i = elbow centripetal acceleration [m/s^2]."""
        u = self.kin.u
        return -self.L * (np.cos(th)[:, None] * u - np.sin(th)[:, None] * _E_Z) * (qd**2)[:, None]

    def mass_matrix(self, theta: ArrayLike) -> NDArray[np.float64]:
        """Joint-space inertia M(theta) [kg m^2], shape (3, 3), symmetric positive definite."""
        th = as_vec3(theta, "theta")
        J = self.kin.jacobian(th)
        b = self._b(th)
        M = np.diag(np.full(3, self.diag_inertia)) + self.m_p * (J.T @ J)
        # K_c,i = (b_i e_i^T + J)/2 (rod centre), K_w,i = b_i e_i^T - J (rod end-to-end)
        for i in range(3):
            be = np.zeros((3, 3))
            be[:, i] = b[i]
            Kc = 0.5 * (be + J)
            Kw = be - J
            M += self.m_f * (Kc.T @ Kc) + (self.m_f / 12.0) * (Kw.T @ Kw)
        return M

    def coriolis_qd(self, theta: ArrayLike, thetad: ArrayLike) -> NDArray[np.float64]:
        """Velocity-product torque C(theta, thetad) thetad [N m], shape (3,)."""
        th = as_vec3(theta, "theta")
        qd = as_vec3(thetad, "thetad")
        J = self.kin.jacobian(th)
        a_p = self.kin.jdot_qd(th, qd)
        b = self._b(th)
        beta = self._bdot_qd(th, qd)
        out = self.m_p * (J.T @ a_p)
        for i in range(3):
            be = np.zeros((3, 3))
            be[:, i] = b[i]
            Kc = 0.5 * (be + J)
            Kw = be - J
            kc_dot_qd = 0.5 * (beta[i] + a_p)  # Kdot_c,i thetad
            kw_dot_qd = beta[i] - a_p  # Kdot_w,i thetad
            out += self.m_f * (Kc.T @ kc_dot_qd) + (self.m_f / 12.0) * (Kw.T @ kw_dot_qd)
        return out

    def coriolis_matrix(self, theta: ArrayLike, thetad: ArrayLike) -> NDArray[np.float64]:
        """C(theta, thetad) [kg m^2/s], shape (3, 3), in the sum-of-bodies form K^T Kdot.

        With M = sum_b m_b K_b^T K_b this C makes Mdot - 2 C skew-symmetric and
        ``C @ thetad == coriolis_qd(theta, thetad)``.
        """
        th = as_vec3(theta, "theta")
        qd = as_vec3(thetad, "thetad")
        J = self.kin.jacobian(th)
        Jd = self.kin.jacobian_dot(th, qd)
        b = self._b(th)
        # bdot_i = dE_i/dtheta_i differentiated in time: -L (cos u_i - sin e_z) thetad_i
        bd = -self.L * (np.cos(th)[:, None] * self.kin.u - np.sin(th)[:, None] * _E_Z) * qd[:, None]
        C = self.m_p * (J.T @ Jd)
        for i in range(3):
            be = np.zeros((3, 3))
            be[:, i] = b[i]
            bde = np.zeros((3, 3))
            bde[:, i] = bd[i]
            Kc, Kcd = 0.5 * (be + J), 0.5 * (bde + Jd)
            Kw, Kwd = be - J, bde - Jd
            C += self.m_f * (Kc.T @ Kcd) + (self.m_f / 12.0) * (Kw.T @ Kwd)
        return C

    def gravity(self, theta: ArrayLike) -> NDArray[np.float64]:
        """Gravity torque G(theta) = dV/dtheta [N m], shape (3,)."""
        th = as_vec3(theta, "theta")
        J = self.kin.jacobian(th)
        return -self.gravity_arm * np.cos(th) + self.gravity_platform * J[2, :]

    def kinetic_energy(self, theta: ArrayLike, thetad: ArrayLike) -> float:
        """T [J], summed body by body from the elbow and platform velocities."""
        th = as_vec3(theta, "theta")
        qd = as_vec3(thetad, "thetad")
        v_p = self.kin.jacobian(th) @ qd
        v_e = self._b(th) * qd[:, None]
        t_arms = 0.5 * self.params.actuator_inertia_kgm2 * float(qd @ qd)
        t_elbows = 0.5 * self.params.elbow_mass_kg * float(np.sum(v_e * v_e))
        t_rods = (self.m_f / 6.0) * float(np.sum(v_e * v_e) + np.sum(v_e @ v_p) + 3.0 * (v_p @ v_p))
        t_platform = 0.5 * self.m_p * float(v_p @ v_p)
        return t_arms + t_elbows + t_rods + t_platform

    def potential_energy(self, theta: ArrayLike) -> float:
        """V [J], summed body by body from the heights of the arm, elbow and platform."""
        th = as_vec3(theta, "theta")
        p = self.params
        z_p = float(self.kin.forward(th)[2])
        z_e = -self.L * np.sin(th)
        z_cm = -p.upper_arm_com_m * np.sin(th)
        v = p.upper_arm_mass_kg * np.sum(z_cm) + p.elbow_mass_kg * np.sum(z_e)
        v += self.m_f * np.sum(0.5 * (z_e + z_p)) + self.m_p * z_p
        return float(self.g * v)


class LumpedDynamics(_DynamicsBase):
    """Lumped-mass model: forearm mass split rho_f at the elbow, 1 - rho_f at the platform.

    Parameters
    ----------
    params : RobotParams
        Robot parameters (payload included in the platform mass).
    forearm_split : float, optional
        rho_f in [0, 1]; 2/3 (Codourey, default) or 1/2 (Tsai).
    """

    def __init__(self, params: RobotParams, forearm_split: float = 2.0 / 3.0) -> None:
        if not 0.0 <= forearm_split <= 1.0:
            raise ValueError(f"forearm_split must be in [0, 1], got {forearm_split!r}")
        super().__init__(params)
        p = params
        self.forearm_split = float(forearm_split)
        self.L = p.upper_arm_length_m
        self.m_el = p.elbow_mass_kg + forearm_split * p.forearm_mass_kg
        self.m_eq = p.moving_mass_kg + 3.0 * (1.0 - forearm_split) * p.forearm_mass_kg
        self.arm_inertia = p.actuator_inertia_kgm2 + self.m_el * self.L**2
        self.gravity_arm = (p.upper_arm_mass_kg * p.upper_arm_com_m + self.m_el * self.L) * self.g

    def mass_matrix(self, theta: ArrayLike) -> NDArray[np.float64]:
        """M = I_a I_3 + m_eq J^T J [kg m^2], shape (3, 3)."""
        J = self.kin.jacobian(as_vec3(theta, "theta"))
        return self.arm_inertia * np.eye(3) + self.m_eq * (J.T @ J)

    def coriolis_matrix(self, theta: ArrayLike, thetad: ArrayLike) -> NDArray[np.float64]:
        """C = m_eq J^T Jdot [kg m^2/s], shape (3, 3); Mdot - 2 C is skew-symmetric."""
        th = as_vec3(theta, "theta")
        return self.m_eq * (self.kin.jacobian(th).T @ self.kin.jacobian_dot(th, thetad))

    def coriolis_qd(self, theta: ArrayLike, thetad: ArrayLike) -> NDArray[np.float64]:
        """C thetad = m_eq J^T Jdot thetad [N m], shape (3,)."""
        th = as_vec3(theta, "theta")
        qd = as_vec3(thetad, "thetad")
        return self.m_eq * (self.kin.jacobian(th).T @ self.kin.jdot_qd(th, qd))

    def gravity(self, theta: ArrayLike) -> NDArray[np.float64]:
        """G_i = -(m_arm l_cm + m_el L) g cos theta_i + m_eq g J_zi [N m], shape (3,)."""
        th = as_vec3(theta, "theta")
        J = self.kin.jacobian(th)
        return -self.gravity_arm * np.cos(th) + self.m_eq * self.g * J[2, :]

    def kinetic_energy(self, theta: ArrayLike, thetad: ArrayLike) -> float:
        """T = 1/2 thetad^T M thetad [J]."""
        qd = as_vec3(thetad, "thetad")
        return 0.5 * float(qd @ self.mass_matrix(theta) @ qd)

    def potential_energy(self, theta: ArrayLike) -> float:
        """V [J] of the lumped masses."""
        th = as_vec3(theta, "theta")
        p = self.params
        z_p = float(self.kin.forward(th)[2])
        arm = -(p.upper_arm_mass_kg * p.upper_arm_com_m + self.m_el * self.L) * np.sum(np.sin(th))
        return float(self.g * (arm + self.m_eq * z_p))


#: cond(A) above which the batched inverse dynamics leaves a row NaN (A^-1 is meaningless).
COND_INVERTIBLE = 1e12


def truth_inverse_dynamics_many(
    params: RobotParams,
    theta: ArrayLike,
    thetad: ArrayLike,
    thetadd: ArrayLike,
    condition_a: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Batched truth-model inverse dynamics, tau = M qdd + C qd + G + F (friction included).

    The model of :meth:`TruthDynamics.inverse_dynamics`, evaluated for n samples at once by the
    closed form the plant integrates (``delta_sim._fast.truth_terms``: the same M, C qd, G and F
    as its forward dynamics), one compiled loop over the rows.

    Parameters
    ----------
    params : RobotParams
        Robot parameters (payload included in the platform mass).
    theta, thetad, thetadd : array_like, shape (n, 3)
        Joint angles [rad], rates [rad/s], accelerations [rad/s^2].
    condition_a : array_like, shape (n,), optional
        cond(A) of each row if already known (``delta_sim.kinematics.batch_measures``);
        computed otherwise.

    Returns
    -------
    tau : ndarray, shape (n, 3)
        Joint torques [N m]; NaN rows where the configuration cannot be assembled or A is
        numerically singular (cond(A) > 1e12), where the scalar model raises or is meaningless.
    """
    th = as_rows("theta", theta)
    qd = as_rows("thetad", thetad)
    qdd = as_rows("thetadd", thetadd)
    if not th.shape == qd.shape == qdd.shape:
        raise ValueError(
            f"theta, thetad, thetadd shapes differ: {th.shape}, {qd.shape}, {qdd.shape}"
        )
    if condition_a is None:
        condition_a = batch_measures(batch_geometry(params, th), params)[0]
    cond = np.asarray(condition_a, dtype=float)
    tau = np.full(th.shape, np.nan)
    ok = np.all(np.isfinite(th), axis=1) & (cond <= COND_INVERTIBLE)
    if np.any(ok):
        rows = np.empty((int(np.count_nonzero(ok)), 3))
        _fast.truth_inverse_dynamics_rows(
            np.ascontiguousarray(th[ok]),
            np.ascontiguousarray(qd[ok]),
            np.ascontiguousarray(qdd[ok]),
            _fast.pack_params(params),
            rows,
        )
        tau[ok] = rows
    return tau
