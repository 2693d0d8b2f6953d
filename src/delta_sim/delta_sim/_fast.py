"""Compiled kernel of the truth dynamics and of the plant's RK4 step (numba, scalar code).

Same equations as :class:`delta_sim.dynamics.TruthDynamics`, rearranged into a closed form that
needs one 3x3 adjugate for J and one for the solve. Summing the thin-rod terms over the chains
gives, with B = [b_i^T] (rows), beta_i = bdot_i thetad_i and a_P = Jdot thetad::

    M        = diag(I_a0 + m_elbow L^2 + m_f L^2 / 3) + (m_p + m_f) J^T J
               + (m_f / 6) (B J + J^T B^T)
    C thetad = (m_p + m_f) J^T a_P + (m_f / 6) (J^T sum_i beta_i + [b_i . a_P]_i)
    G_i      = -(m_arm l_cm + m_elbow L + m_f L / 2) g cos theta_i + (m_p + 3 m_f / 2) g J_zi

(b_i . beta_i = 0 since the elbow moves on a circle). The state derivative is
xdot = [thetad, M^-1 (sat(u) + d - C thetad - G - F)]; the RK4 step holds u over the control
period and takes ``substeps`` fixed steps, reading d at the stage times from a table; the
scratch arrays of its derivative evaluations are allocated once per step (``_deriv``,
``_accel`` and ``_terms`` take them; ``truth_accel`` and ``truth_terms`` allocate their own).
``triangle_table`` and ``step_table`` are the disturbance models' d at the stage times
(``delta_sim.disturbance``, ``torque_table``).

If the configuration cannot be assembled (circumradius > l) or is singular, the kernel returns
NaN; the caller turns that into an exception. Without numba the same functions run as plain
Python (slow, but correct).
"""

from __future__ import annotations

import math

import numpy as np

from delta_sim.params import RobotParams

try:  # numba is an optional accelerator; the numpy reference stays the definition
    from numba import njit as _njit

    HAVE_NUMBA = True

    def _jit(fn):
        return _njit(cache=True, fastmath=False, nogil=True)(fn)

except ImportError:  # pragma: no cover - exercised only without numba
    HAVE_NUMBA = False

    def _jit(fn):
        return fn


__all__ = [
    "pack_params",
    "truth_terms",
    "truth_accel",
    "truth_inverse_dynamics_rows",
    "rk4_step",
    "triangle_table",
    "step_table",
    "HAVE_NUMBA",
    "N_PARAMS",
]

# Layout of the packed parameter vector.
_R, _RP, _L, _LF = 0, 1, 2, 3
_IDIAG, _MPF, _MF6, _GARM, _GPLAT = 4, 5, 6, 7, 8
_FV, _FC, _VS, _TLIM = 9, 10, 11, 12
N_PARAMS = 13


def pack_params(params: RobotParams) -> np.ndarray:
    """Pack the scalars the kernel needs into a float64 vector, shape (N_PARAMS,)."""
    p = params
    L = p.upper_arm_length_m
    m_f = p.forearm_mass_kg
    g = p.gravity_m_s2
    v = np.zeros(N_PARAMS)
    v[_R] = p.base_radius_m
    v[_RP] = p.platform_radius_m
    v[_L] = L
    v[_LF] = p.forearm_length_m
    v[_IDIAG] = p.actuator_inertia_kgm2 + p.elbow_mass_kg * L * L + m_f * L * L / 3.0
    v[_MPF] = p.moving_mass_kg + m_f
    v[_MF6] = m_f / 6.0
    v[_GARM] = (p.upper_arm_mass_kg * p.upper_arm_com_m + p.elbow_mass_kg * L + 0.5 * m_f * L) * g
    v[_GPLAT] = (p.moving_mass_kg + 1.5 * m_f) * g
    v[_FV] = p.viscous_friction_nms_per_rad
    v[_FC] = p.coulomb_friction_nm
    v[_VS] = p.friction_smoothing_rad_s
    v[_TLIM] = p.torque_limit_nm
    return v


@_jit
def truth_terms(th, qd, pv, M, cqd, grav, fric):  # pragma: no cover - compiled
    """The closed form's M (3, 3), C thetad, G and F (3,) each into the arrays given; returns
    False where the configuration cannot be assembled or A is singular (then they are garbage).

    th, qd: (3,) joint angles [rad], rates [rad/s]; pv: packed parameters (:func:`pack_params`).
    """
    return _terms(th, qd, pv, M, cqd, grav, fric, np.empty((5, 3, 3)), np.empty((4, 3)))


@_jit
def _terms(th, qd, pv, M, cqd, grav, fric, mats, vecs):  # pragma: no cover - compiled
    """:func:`truth_terms` with its scratch arrays given: ``mats`` (5, 3, 3), ``vecs`` (4, 3),
    every element written before it is read (a caller allocates them once, not per call)."""
    # pv layout: see pack_params (_R, _RP, _L, _LF, _IDIAG, _MPF, _MF6, _GARM, _GPLAT, ...)
    R = pv[0]
    rp = pv[1]
    L = pv[2]
    lf = pv[3]
    a = R - rp
    ux0 = 1.0
    uy0 = 0.0
    ux1 = -0.5
    uy1 = 0.8660254037844386
    ux2 = -0.5
    uy2 = -0.8660254037844386
    c0 = math.cos(th[0])
    s0 = math.sin(th[0])
    c1 = math.cos(th[1])
    s1 = math.sin(th[1])
    c2 = math.cos(th[2])
    s2 = math.sin(th[2])
    # sphere centres C_i = (a + L cos) u_i - L sin e_z
    r0 = a + L * c0
    r1 = a + L * c1
    r2 = a + L * c2
    C0x = r0 * ux0
    C0y = r0 * uy0
    C0z = -L * s0
    C1x = r1 * ux1
    C1y = r1 * uy1
    C1z = -L * s1
    C2x = r2 * ux2
    C2y = r2 * uy2
    C2z = -L * s2
    # circumcentre
    ax = C0x - C2x
    ay = C0y - C2y
    az = C0z - C2z
    bx = C1x - C2x
    by = C1y - C2y
    bz = C1z - C2z
    nx = ay * bz - az * by
    ny = az * bx - ax * bz
    nz = ax * by - ay * bx
    n2 = nx * nx + ny * ny + nz * nz
    if not n2 > 1e-24:
        return False
    aa = ax * ax + ay * ay + az * az
    bb = bx * bx + by * by + bz * bz
    wx = aa * bx - bb * ax
    wy = aa * by - bb * ay
    wz = aa * bz - bb * az
    ox = (wy * nz - wz * ny) / (2.0 * n2)
    oy = (wz * nx - wx * nz) / (2.0 * n2)
    oz = (wx * ny - wy * nx) / (2.0 * n2)
    h2 = lf * lf - (ox * ox + oy * oy + oz * oz)
    if not h2 >= 0.0:
        return False
    nn = math.sqrt(n2)
    sg = -1.0 if nz > 0.0 else 1.0
    hs = math.sqrt(h2) * sg / nn
    px = C2x + ox + hs * nx
    py = C2y + oy + hs * ny
    pz = C2z + oz + hs * nz
    # s_i = p - C_i, b_i = -L (s u_i + c e_z)
    S = mats[0]
    S[0, 0] = px - C0x
    S[0, 1] = py - C0y
    S[0, 2] = pz - C0z
    S[1, 0] = px - C1x
    S[1, 1] = py - C1y
    S[1, 2] = pz - C1z
    S[2, 0] = px - C2x
    S[2, 1] = py - C2y
    S[2, 2] = pz - C2z
    Bm = mats[1]
    Bm[0, 0] = -L * s0 * ux0
    Bm[0, 1] = -L * s0 * uy0
    Bm[0, 2] = -L * c0
    Bm[1, 0] = -L * s1 * ux1
    Bm[1, 1] = -L * s1 * uy1
    Bm[1, 2] = -L * c1
    Bm[2, 0] = -L * s2 * ux2
    Bm[2, 1] = -L * s2 * uy2
    Bm[2, 2] = -L * c2
    # beta_i = bdot_i thetad_i = -L (c u_i - s e_z) thetad_i^2
    q0 = qd[0] * qd[0]
    q1 = qd[1] * qd[1]
    q2 = qd[2] * qd[2]
    Bt = mats[2]
    Bt[0, 0] = -L * c0 * ux0 * q0
    Bt[0, 1] = -L * c0 * uy0 * q0
    Bt[0, 2] = L * s0 * q0
    Bt[1, 0] = -L * c1 * ux1 * q1
    Bt[1, 1] = -L * c1 * uy1 * q1
    Bt[1, 2] = L * s1 * q1
    Bt[2, 0] = -L * c2 * ux2 * q2
    Bt[2, 1] = -L * c2 * uy2 * q2
    Bt[2, 2] = L * s2 * q2
    # A^-1 = adj(A)/det(A), columns are cross products of rows
    Ai = mats[3]
    Ai[0, 0] = S[1, 1] * S[2, 2] - S[1, 2] * S[2, 1]
    Ai[1, 0] = S[1, 2] * S[2, 0] - S[1, 0] * S[2, 2]
    Ai[2, 0] = S[1, 0] * S[2, 1] - S[1, 1] * S[2, 0]
    Ai[0, 1] = S[2, 1] * S[0, 2] - S[2, 2] * S[0, 1]
    Ai[1, 1] = S[2, 2] * S[0, 0] - S[2, 0] * S[0, 2]
    Ai[2, 1] = S[2, 0] * S[0, 1] - S[2, 1] * S[0, 0]
    Ai[0, 2] = S[0, 1] * S[1, 2] - S[0, 2] * S[1, 1]
    Ai[1, 2] = S[0, 2] * S[1, 0] - S[0, 0] * S[1, 2]
    Ai[2, 2] = S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]
    det = S[0, 0] * Ai[0, 0] + S[0, 1] * Ai[1, 0] + S[0, 2] * Ai[2, 0]
    if det == 0.0 or not math.isfinite(det):
        return False
    inv = 1.0 / det
    sb = vecs[0]
    for i in range(3):
        sb[i] = S[i, 0] * Bm[i, 0] + S[i, 1] * Bm[i, 1] + S[i, 2] * Bm[i, 2]
    J = mats[4]
    for r in range(3):
        for c in range(3):
            J[r, c] = Ai[r, c] * inv * sb[c]
    # platform velocity, Bdot thetad - Adot pdot, a_P = Jdot thetad
    pd = vecs[1]
    for r in range(3):
        pd[r] = J[r, 0] * qd[0] + J[r, 1] * qd[1] + J[r, 2] * qd[2]
    rhs = vecs[2]
    for i in range(3):
        # sdot_i = pd - b_i qd_i ; Bdot_ii qd_i = (sdot_i . b_i + s_i . bdot_i) qd_i
        sdx = pd[0] - Bm[i, 0] * qd[i]
        sdy = pd[1] - Bm[i, 1] * qd[i]
        sdz = pd[2] - Bm[i, 2] * qd[i]
        bd = (sdx * Bm[i, 0] + sdy * Bm[i, 1] + sdz * Bm[i, 2]) * qd[i]
        bd += S[i, 0] * Bt[i, 0] + S[i, 1] * Bt[i, 1] + S[i, 2] * Bt[i, 2]
        rhs[i] = bd - (sdx * pd[0] + sdy * pd[1] + sdz * pd[2])
    ap = vecs[3]
    for r in range(3):
        ap[r] = (Ai[r, 0] * rhs[0] + Ai[r, 1] * rhs[1] + Ai[r, 2] * rhs[2]) * inv
    mpf = pv[5]
    mf6 = pv[6]
    # M
    for r in range(3):
        for c in range(r, 3):
            jtj = J[0, r] * J[0, c] + J[1, r] * J[1, c] + J[2, r] * J[2, c]
            bj_rc = Bm[r, 0] * J[0, c] + Bm[r, 1] * J[1, c] + Bm[r, 2] * J[2, c]
            bj_cr = Bm[c, 0] * J[0, r] + Bm[c, 1] * J[1, r] + Bm[c, 2] * J[2, r]
            v = mpf * jtj + mf6 * (bj_rc + bj_cr)
            if r == c:
                v += pv[4]
            M[r, c] = v
            M[c, r] = v
    # C qd, G, F
    btx = Bt[0, 0] + Bt[1, 0] + Bt[2, 0]
    bty = Bt[0, 1] + Bt[1, 1] + Bt[2, 1]
    btz = Bt[0, 2] + Bt[1, 2] + Bt[2, 2]
    cs = (c0, c1, c2)
    for i in range(3):
        jta = J[0, i] * ap[0] + J[1, i] * ap[1] + J[2, i] * ap[2]
        jtb = J[0, i] * btx + J[1, i] * bty + J[2, i] * btz
        ba = Bm[i, 0] * ap[0] + Bm[i, 1] * ap[1] + Bm[i, 2] * ap[2]
        cqd[i] = mpf * jta + mf6 * (jtb + ba)
        grav[i] = -pv[7] * cs[i] + pv[8] * J[2, i]
        fric[i] = pv[9] * qd[i] + pv[10] * math.tanh(qd[i] / pv[11])
    return True


@_jit
def truth_accel(th, qd, tq, pv, out):  # pragma: no cover - compiled
    """thetadd = M^-1 (tq - C thetad - G - F) into ``out`` (3,); returns False on failure.

    th, qd, tq: (3,) joint angles [rad], rates [rad/s], total torque tau + d [N m];
    pv: packed parameters (see :func:`pack_params`).
    """
    return _accel(
        th,
        qd,
        tq,
        pv,
        out,
        np.empty((3, 3)),
        np.empty((4, 3)),
        np.empty((5, 3, 3)),
        np.empty((4, 3)),
    )


@_jit
def _accel(th, qd, tq, pv, out, M, terms, mats, vecs):  # pragma: no cover - compiled
    """:func:`truth_accel` with its scratch arrays given: ``M`` (3, 3), ``terms`` (4, 3) and
    those of :func:`_terms`."""
    cqd = terms[0]
    grav = terms[1]
    fric = terms[2]
    if not _terms(th, qd, pv, M, cqd, grav, fric, mats, vecs):
        return False
    # right-hand side tq - C qd - G - F
    f = terms[3]
    for i in range(3):
        f[i] = tq[i] - cqd[i] - grav[i] - fric[i]
    # solve M x = f (symmetric 3x3, adjugate)
    m00 = M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1]
    m01 = M[0, 2] * M[2, 1] - M[0, 1] * M[2, 2]
    m02 = M[0, 1] * M[1, 2] - M[0, 2] * M[1, 1]
    m11 = M[0, 0] * M[2, 2] - M[0, 2] * M[2, 0]
    m12 = M[0, 2] * M[1, 0] - M[0, 0] * M[1, 2]
    m22 = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
    dm = M[0, 0] * m00 + M[0, 1] * m01 + M[0, 2] * m02
    if not dm > 0.0:
        return False
    idm = 1.0 / dm
    out[0] = (m00 * f[0] + m01 * f[1] + m02 * f[2]) * idm
    out[1] = (m01 * f[0] + m11 * f[1] + m12 * f[2]) * idm
    out[2] = (m02 * f[0] + m12 * f[1] + m22 * f[2]) * idm
    return math.isfinite(out[0]) and math.isfinite(out[1]) and math.isfinite(out[2])


@_jit
def truth_inverse_dynamics_rows(th, qd, qdd, pv, out):  # pragma: no cover - compiled
    """tau = M thetadd + C thetad + G + F for each row of th, qd, qdd (n, 3) into ``out``
    (n, 3); NaN rows where :func:`truth_terms` fails."""
    M = np.empty((3, 3))
    cqd = np.empty(3)
    grav = np.empty(3)
    fric = np.empty(3)
    mats = np.empty((5, 3, 3))
    vecs = np.empty((4, 3))
    for k in range(th.shape[0]):
        if not _terms(th[k], qd[k], pv, M, cqd, grav, fric, mats, vecs):
            for i in range(3):
                out[k, i] = np.nan
            continue
        for i in range(3):
            out[k, i] = (
                M[i, 0] * qdd[k, 0]
                + M[i, 1] * qdd[k, 1]
                + M[i, 2] * qdd[k, 2]
                + cqd[i]
                + grav[i]
                + fric[i]
            )


@_jit
def _deriv(x, tau, d, pv, k, scratch, M, terms, mats, vecs):  # pragma: no cover - compiled
    """xdot at ``x`` into ``k`` (6,); ``scratch`` (2, 3) and the rest: :func:`_accel`'s."""
    th = x[0:3]
    qd = x[3:6]
    tq = scratch[0]
    for i in range(3):
        tq[i] = tau[i] + d[i]
    acc = scratch[1]
    ok = _accel(th, qd, tq, pv, acc, M, terms, mats, vecs)
    for i in range(3):
        k[i] = qd[i]
        k[3 + i] = acc[i]
    return ok


@_jit
def rk4_step(x, tau_cmd, dist, period, substeps, pv, x_out):  # pragma: no cover - compiled
    """One control period of fixed-step RK4 under the held, saturated torque.

    x: (6,) state [theta, thetad]; tau_cmd: (3,) commanded torque [N m], saturated here
    (non-finite components apply 0);
    dist: (2 substeps + 1, 3) disturbance torque at t + k h/2, h = period / substeps;
    pv: packed parameters; x_out: (6,) result. Returns False if the state went non-finite
    or through a configuration the kernel cannot evaluate.
    """
    lim = pv[12]
    tau = np.empty(3)
    for i in range(3):
        v = tau_cmd[i]
        if not math.isfinite(v):  # a broken command drives nothing
            v = 0.0
        elif v > lim:
            v = lim
        elif v < -lim:
            v = -lim
        tau[i] = v
    h = period / substeps
    y = x.copy()
    k1 = np.empty(6)
    k2 = np.empty(6)
    k3 = np.empty(6)
    k4 = np.empty(6)
    tmp = np.empty(6)
    # the derivatives' scratch, allocated once per step (not once per evaluation)
    sc = np.empty((2, 3))
    M = np.empty((3, 3))
    terms = np.empty((4, 3))
    mats = np.empty((5, 3, 3))
    vecs = np.empty((4, 3))
    for j in range(substeps):
        ok = _deriv(y, tau, dist[2 * j], pv, k1, sc, M, terms, mats, vecs)
        for n in range(6):
            tmp[n] = y[n] + 0.5 * h * k1[n]
        ok = ok and _deriv(tmp, tau, dist[2 * j + 1], pv, k2, sc, M, terms, mats, vecs)
        for n in range(6):
            tmp[n] = y[n] + 0.5 * h * k2[n]
        ok = ok and _deriv(tmp, tau, dist[2 * j + 1], pv, k3, sc, M, terms, mats, vecs)
        for n in range(6):
            tmp[n] = y[n] + h * k3[n]
        ok = ok and _deriv(tmp, tau, dist[2 * j + 2], pv, k4, sc, M, terms, mats, vecs)
        if not ok:
            for n in range(6):
                x_out[n] = np.nan
            return False
        for n in range(6):
            y[n] = y[n] + (h / 6.0) * (k1[n] + 2.0 * k2[n] + 2.0 * k3[n] + k4[n])
    for n in range(6):
        x_out[n] = y[n]
    return True


@_jit
def triangle_table(t, offsets, freq, phase_turns, amp, out):  # pragma: no cover - compiled
    """d_i = A_i (1 - 4 |frac(f t_k + phase_i / (2 pi) + 1/4) - 1/2|) at t_k = t + offsets[k]
    into ``out`` (n, 3): :meth:`delta_sim.disturbance.TriangleWave.torque_many` of those times,
    the same operations in the same order (so the same bits).

    offsets: (n,) [s]; freq [Hz]; phase_turns: (3,) phase_i / (2 pi); amp: (3,) A_i [N m].
    """
    for k in range(offsets.shape[0]):
        ft = freq * (t + offsets[k])
        for i in range(3):
            x = ft + phase_turns[i] + 0.25
            frac = x - np.floor(x)
            out[k, i] = amp[i] * (1.0 - 4.0 * abs(frac - 0.5))


@_jit
def step_table(t, offsets, start, amp, out):  # pragma: no cover - compiled
    """d_i = A_i where t + offsets[k] >= start, else 0, into ``out`` (n, 3):
    :meth:`delta_sim.disturbance.StepDisturbance.torque_many` of those times."""
    for k in range(offsets.shape[0]):
        on = t + offsets[k] >= start
        for i in range(3):
            out[k, i] = amp[i] if on else 0.0
