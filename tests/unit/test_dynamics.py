"""Truth and lumped dynamics against independent computations: energy by bodies, finite
differences of M and V, Christoffel symbols, special cases, and the compiled kernel."""

from __future__ import annotations

import math

import numpy as np
import pytest

from delta_sim import _fast
from delta_sim.dynamics import LumpedDynamics, TruthDynamics
from delta_sim.params import default_robot_params

P = default_robot_params()
TRUTH = TruthDynamics(P)
LUMPED = LumpedDynamics(P)
KIN = TRUTH.kin
MODELS = {"truth": TRUTH, "lumped": LUMPED}


def _states(n: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        p = np.array([rng.uniform(-0.35, 0.35), rng.uniform(-0.35, 0.35), rng.uniform(-1.2, -0.9)])
        if KIN.is_reachable(p):
            out.append((KIN.inverse(p), rng.uniform(-4.0, 4.0, 3)))
    return out


STATES = _states(12, seed=3)


def _dM(model, th: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """dM[k] = dM/dtheta_k by central differences, shape (3, 3, 3)."""
    out = np.empty((3, 3, 3))
    for k in range(3):
        d = np.zeros(3)
        d[k] = eps
        out[k] = (model.mass_matrix(th + d) - model.mass_matrix(th - d)) / (2 * eps)
    return out


def _christoffel_c(model, th: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """C_ij = sum_k Gamma_ijk qd_k, Gamma_ijk = (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i)/2."""
    dM = _dM(model, th)  # dM[k, i, j]
    gamma = 0.5 * (
        np.einsum("kij->ijk", dM) + np.einsum("jik->ijk", dM) - np.einsum("ijk->ijk", dM)
    )
    return np.einsum("ijk,k->ij", gamma, qd)


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("k", range(len(STATES)))
def test_mass_matrix_is_symmetric_positive_definite(name: str, k: int) -> None:
    M = MODELS[name].mass_matrix(STATES[k][0])
    assert np.max(np.abs(M - M.T)) < 1e-12 * np.max(np.abs(M))
    assert np.min(np.linalg.eigvalsh(M)) > 0.5


@pytest.mark.parametrize("k", range(len(STATES)))
def test_truth_kinetic_energy_by_bodies_equals_quadratic_form(k: int) -> None:
    th, qd = STATES[k]
    assert TRUTH.kinetic_energy(th, qd) == pytest.approx(
        0.5 * qd @ TRUTH.mass_matrix(th) @ qd, rel=1e-12
    )


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("k", range(len(STATES)))
def test_coriolis_equals_christoffel_form_of_finite_difference_m(name: str, k: int) -> None:
    model = MODELS[name]
    th, qd = STATES[k]
    c_fd = _christoffel_c(model, th, qd) @ qd
    scale = max(1.0, np.max(np.abs(c_fd)))
    assert np.max(np.abs(model.coriolis_qd(th, qd) - c_fd)) < 1e-7 * scale


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("k", range(len(STATES)))
def test_mdot_minus_2c_is_skew_symmetric(name: str, k: int) -> None:
    model = MODELS[name]
    th, qd = STATES[k]
    mdot = np.einsum("kij,k->ij", _dM(model, th), qd)  # finite-difference Mdot
    # the model's own C matrix (sum of bodies K^T Kdot) ...
    C = model.coriolis_matrix(th, qd)
    N = mdot - 2.0 * C
    scale = np.max(np.abs(mdot)) + 1.0
    assert np.max(np.abs(N + N.T)) < 1e-7 * scale
    assert C @ qd == pytest.approx(model.coriolis_qd(th, qd), abs=1e-10 * scale)
    # ... and the matrix built from Christoffel symbols of finite-difference M
    Cc = _christoffel_c(model, th, qd)
    Nc = mdot - 2.0 * Cc
    assert np.max(np.abs(Nc + Nc.T)) < 1e-7 * scale
    assert Cc @ qd == pytest.approx(model.coriolis_qd(th, qd), abs=1e-7 * scale)
    # the two C matrices differ in general but agree on qd (C is not unique)


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("k", range(len(STATES)))
def test_gravity_is_the_gradient_of_the_potential(name: str, k: int) -> None:
    model = MODELS[name]
    th = STATES[k][0]
    eps = 1e-6
    grad = np.empty(3)
    for i in range(3):
        d = np.zeros(3)
        d[i] = eps
        grad[i] = (model.potential_energy(th + d) - model.potential_energy(th - d)) / (2 * eps)
    assert model.gravity(th) == pytest.approx(grad, abs=1e-7)


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("k", range(0, len(STATES), 3))
def test_power_balance_de_dt_equals_qd_dot_tau_minus_friction(name: str, k: int) -> None:
    model = MODELS[name]
    th, qd = STATES[k]
    tau_plus_d = np.array([40.0, -25.0, 60.0])
    qdd = model.forward_dynamics(th, qd, tau_plus_d)
    eps = 1e-6
    # E along the true motion: x(+-eps) from a Taylor step of the dynamics (2nd order)
    e_plus = model.energy(th + eps * qd + 0.5 * eps**2 * qdd, qd + eps * qdd)
    e_minus = model.energy(th - eps * qd + 0.5 * eps**2 * qdd, qd - eps * qdd)
    dedt = (e_plus - e_minus) / (2 * eps)
    power = qd @ (tau_plus_d - model.friction(qd))
    assert dedt == pytest.approx(power, rel=1e-6, abs=1e-6)


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("k", range(len(STATES)))
def test_forward_inverts_inverse_dynamics(name: str, k: int) -> None:
    model = MODELS[name]
    th, qd = STATES[k]
    qdd = np.random.default_rng(k).uniform(-50, 50, 3)
    tau = model.inverse_dynamics(th, qd, qdd)
    assert model.forward_dynamics(th, qd, tau) == pytest.approx(qdd, abs=1e-10)


def test_friction_is_viscous_plus_smooth_coulomb() -> None:
    qd = np.array([-1.0, 1e-4, 2.0])
    expected = P.viscous_friction_nms_per_rad * qd + P.coulomb_friction_nm * np.tanh(
        qd / P.friction_smoothing_rad_s
    )
    assert TRUTH.friction(qd) == pytest.approx(expected, rel=1e-14)
    assert TRUTH.friction(np.array([10.0, 0.0, -10.0]))[0] == pytest.approx(
        10 * P.viscous_friction_nms_per_rad + P.coulomb_friction_nm, rel=1e-12
    )


def test_truth_equals_lumped_when_forearms_are_massless() -> None:
    p0 = P.replace(forearm_mass_kg=0.0, payload_mass_kg=1.5)
    truth, lumped = TruthDynamics(p0), LumpedDynamics(p0, forearm_split=0.3)
    for th, qd in STATES[:4]:
        assert truth.mass_matrix(th) == pytest.approx(lumped.mass_matrix(th), rel=1e-12)
        assert truth.coriolis_qd(th, qd) == pytest.approx(
            lumped.coriolis_qd(th, qd), rel=1e-9, abs=1e-9
        )
        assert truth.gravity(th) == pytest.approx(lumped.gravity(th), rel=1e-12)


def test_lumped_gravity_with_half_split_equals_truth_gravity() -> None:
    half = LumpedDynamics(P, forearm_split=0.5)
    for th, _ in STATES[:4]:
        assert half.gravity(th) == pytest.approx(TRUTH.gravity(th), rel=1e-12)


def test_payload_adds_to_the_platform_mass() -> None:
    th = KIN.inverse([0.1, 0.05, -1.0])
    J = KIN.jacobian(th)
    heavy = TruthDynamics(P.with_payload(2.0))
    assert heavy.mass_matrix(th) - TRUTH.mass_matrix(th) == pytest.approx(2.0 * J.T @ J, abs=1e-12)
    assert heavy.gravity(th) - TRUTH.gravity(th) == pytest.approx(
        2.0 * P.gravity_m_s2 * J[2], abs=1e-12
    )


def test_reference_numbers_inertia_and_holding_torque() -> None:
    diag = []
    for z in np.linspace(-1.2, -0.9, 7):
        for x, y in ((0.0, 0.0), (0.15, 0.0), (0.0, -0.15)):
            diag.extend(np.diag(TRUTH.mass_matrix(KIN.inverse([x, y, z]))))
    assert min(diag) > 1.75 and max(diag) < 2.5, (min(diag), max(diag))
    th = KIN.inverse([0.0, 0.0, -1.0])
    hold = TRUTH.inverse_dynamics(th, np.zeros(3), np.zeros(3)) - TRUTH.friction(np.zeros(3))
    # gravity pulls the arms down (theta up): the motors push back with about 19 N m
    assert np.all(hold < 0.0)
    assert np.abs(hold) == pytest.approx(np.full(3, 19.0), rel=0.05)


# --- compiled kernel ------------------------------------------------------------------------


@pytest.mark.parametrize("with_payload", [0.0, 3.0])
def test_fast_kernel_equals_numpy_reference(with_payload: float) -> None:
    params = P.with_payload(with_payload)
    ref = TruthDynamics(params)
    pv = _fast.pack_params(params)
    rng = np.random.default_rng(11)
    for th, qd in _states(30, seed=5):
        tq = rng.uniform(-200, 200, 3)
        out = np.empty(3)
        assert _fast.truth_accel(th, qd, tq, pv, out)
        expected = ref.forward_dynamics(th, qd, tq)
        assert np.max(np.abs(out - expected)) <= 1e-12 * max(1.0, np.max(np.abs(expected)))


def test_fast_kernel_reports_an_unassemblable_configuration() -> None:
    out = np.empty(3)
    ok = _fast.truth_accel(
        np.array([0.0, math.pi, 0.0]), np.zeros(3), np.zeros(3), _fast.pack_params(P), out
    )
    assert not ok


# --- model error of the nominal model -------------------------------------------------------


def _fast_stroke(n: int = 401) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """305 mm straight stroke in 0.2 s at z = -1.0 m, quintic time law (rest to rest)."""
    stroke, duration, z = 0.305, 0.2, -1.0
    t = np.linspace(0.0, duration, n)
    s = t / duration
    pos = 10 * s**3 - 15 * s**4 + 6 * s**5
    vel = (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
    acc = (60 * s - 180 * s**2 + 120 * s**3) / duration**2
    q, qd, qdd = (np.empty((n, 3)) for _ in range(3))
    start = np.array([-stroke / 2, 0.0, z])
    direction = np.array([1.0, 0.0, 0.0])
    for k in range(n):
        p = start + stroke * pos[k] * direction
        q[k] = KIN.inverse(p)
        qd[k] = KIN.joint_velocity(q[k], stroke * vel[k] * direction)
        qdd[k] = KIN.joint_acceleration(q[k], qd[k], stroke * acc[k] * direction)
    return q, qd, qdd


def test_lumped_versus_truth_torque_gap_on_a_fast_stroke(
    capsys: pytest.CaptureFixture[str],
) -> None:
    q, qd, qdd = _fast_stroke()
    frictionless = P.replace(viscous_friction_nms_per_rad=0.0, coulomb_friction_nm=0.0)
    truth = TruthDynamics(frictionless)
    rows = []
    for split in (2.0 / 3.0, 0.5):
        lumped = LumpedDynamics(frictionless, forearm_split=split)
        tt = np.array([truth.inverse_dynamics(*x) for x in zip(q, qd, qdd)])
        tl = np.array([lumped.inverse_dynamics(*x) for x in zip(q, qd, qdd)])
        gap = math.sqrt(np.mean((tl - tt) ** 2)) / math.sqrt(np.mean(tt**2))
        rows.append((split, gap, np.max(np.abs(tt)), np.max(np.abs(tl - tt))))
    with capsys.disabled():
        for split, gap, peak, worst in rows:
            print(
                f"\n[lumped vs truth] 305 mm / 0.2 s stroke, rho_f = {split:.3f}: "
                f"rms torque gap {100 * gap:.2f} % of rms truth torque, "
                f"peak truth torque {peak:.1f} N m, max |gap| {worst:.2f} N m"
            )
    gap_23 = rows[0][1]
    assert 0.005 < gap_23 < 0.05  # docs/model.md: about 2 % rms
    assert 150.0 < rows[0][2] < 320.0  # docs/model.md: peaks near 230 N m
