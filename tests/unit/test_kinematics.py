"""DeltaKinematics against independent computations: closure constraints, finite differences
of FK, closed-form special cases, and the error paths."""

from __future__ import annotations

import math

import numpy as np
import pytest

from delta_sim.errors import SingularityError, UnreachableError
from delta_sim.kinematics import DeltaKinematics
from delta_sim.params import default_robot_params

P = default_robot_params()
KIN = DeltaKinematics(P)
A = P.base_radius_m - P.platform_radius_m
L, LF = P.upper_arm_length_m, P.forearm_length_m


def random_reachable_points(n: int, seed: int = 1) -> np.ndarray:
    """n points drawn in a cylinder around the workspace, kept when IK is within limits."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        r = 0.55 * math.sqrt(rng.uniform())
        phi = rng.uniform(0, 2 * math.pi)
        p = np.array([r * math.cos(phi), r * math.sin(phi), rng.uniform(-1.3, -0.75)])
        if KIN.is_reachable(p):
            out.append(p)
    return np.array(out)


POINTS = random_reachable_points(600)


def closure_residual(theta: np.ndarray, p: np.ndarray) -> np.ndarray:
    """| |P_i - E_i| - l | per chain, written out directly from the geometry."""
    res = []
    for i in range(3):
        phi = 2 * math.pi * i / 3
        u = np.array([math.cos(phi), math.sin(phi), 0.0])
        elbow = P.base_radius_m * u + L * (
            math.cos(theta[i]) * u - math.sin(theta[i]) * np.array([0, 0, 1.0])
        )
        res.append(abs(np.linalg.norm(p + P.platform_radius_m * u - elbow) - LF))
    return np.array(res)


def test_home_position_matches_closed_form_and_reference() -> None:
    p = KIN.forward(np.zeros(3))
    # theta = 0: centres on a circle of radius a + L at z = 0
    z_closed = -math.sqrt(LF**2 - (A + L) ** 2)
    assert p == pytest.approx([0.0, 0.0, z_closed], abs=1e-12)
    assert p[2] == pytest.approx(-0.850, abs=1e-3)


def test_fk_ik_round_trip_on_600_random_points() -> None:
    assert len(POINTS) >= 500
    err = max(np.linalg.norm(KIN.forward(KIN.inverse(p)) - p) for p in POINTS)
    assert err < 1e-9, err


def test_ik_satisfies_the_closure_constraints() -> None:
    worst = max(closure_residual(KIN.inverse(p), p).max() for p in POINTS[:200])
    assert worst < 1e-12


def test_ik_picks_the_elbow_out_branch() -> None:
    # elbow-out: each elbow lies farther from the vertical axis than its base joint would
    # have with the other root of the half-angle quadratic
    for p in POINTS[:100]:
        th = KIN.inverse(p)
        elbows = KIN.elbows(th)
        for i in range(3):
            x = float(KIN.u[i] @ p) - A
            E, F = -2 * L * x, 2 * L * p[2]
            G = x * x + float(KIN.t[i] @ p) ** 2 + p[2] ** 2 + L * L - LF * LF
            other = 2 * math.atan2(-F + math.sqrt(E * E + F * F - G * G), G - E)
            radial_other = P.base_radius_m + L * math.cos(other)
            assert float(KIN.u[i] @ elbows[i]) > radial_other - 1e-12


def test_fk_of_random_joint_angles_round_trips_through_ik() -> None:
    rng = np.random.default_rng(7)
    done = 0
    for _ in range(300):
        th = rng.uniform(-0.5, 1.2, 3)
        p = KIN.forward(th)
        assert closure_residual(th, p).max() < 1e-12
        assert KIN.inverse(p) == pytest.approx(th, abs=1e-9)
        done += 1
    assert done == 300


def test_batch_versions_equal_single_point_versions() -> None:
    th = KIN.inverse_batch(POINTS[:50])
    assert th == pytest.approx(np.array([KIN.inverse(p) for p in POINTS[:50]]), abs=1e-14)
    assert KIN.forward_batch(th) == pytest.approx(POINTS[:50], abs=1e-12)


def _fd_jacobian(theta: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    J = np.empty((3, 3))
    for k in range(3):
        d = np.zeros(3)
        d[k] = eps
        J[:, k] = (KIN.forward(theta + d) - KIN.forward(theta - d)) / (2 * eps)
    return J


@pytest.mark.parametrize("idx", range(0, 600, 60))
def test_jacobian_matches_central_differences_of_fk(idx: int) -> None:
    th = KIN.inverse(POINTS[idx])
    assert KIN.jacobian(th) == pytest.approx(_fd_jacobian(th), abs=1e-9)


@pytest.mark.parametrize("idx", range(5, 600, 60))
def test_jdot_qd_matches_differences_of_fk(idx: int) -> None:
    rng = np.random.default_rng(idx)
    th = KIN.inverse(POINTS[idx])
    qd = rng.uniform(-3, 3, 3)
    eps = 1e-5
    # along theta(t) = theta + qd t (thetadd = 0): pdd = Jdot qd = second difference of FK
    pdd = (KIN.forward(th + eps * qd) - 2 * KIN.forward(th) + KIN.forward(th - eps * qd)) / eps**2
    assert KIN.jdot_qd(th, qd) == pytest.approx(pdd, rel=1e-5, abs=1e-5)
    # and the matrix form against the first difference of J
    e2 = 1e-6
    jd_fd = (KIN.jacobian(th + e2 * qd) - KIN.jacobian(th - e2 * qd)) / (2 * e2)
    assert KIN.jacobian_dot(th, qd) == pytest.approx(jd_fd, abs=1e-8)
    assert KIN.jacobian_dot(th, qd) @ qd == pytest.approx(KIN.jdot_qd(th, qd), abs=1e-12)


def test_joint_velocity_and_acceleration_invert_the_jacobian() -> None:
    th = KIN.inverse([0.12, -0.08, -1.05])
    pd = np.array([1.5, -0.7, 0.9])
    qd = KIN.joint_velocity(th, pd)
    assert KIN.jacobian(th) @ qd == pytest.approx(pd, abs=1e-12)
    pdd = np.array([10.0, 20.0, -5.0])
    qdd = KIN.joint_acceleration(th, qd, pdd)
    assert KIN.jacobian(th) @ qdd + KIN.jdot_qd(th, qd) == pytest.approx(pdd, abs=1e-10)


def test_singularity_measures_in_the_workspace_match_reference() -> None:
    for z in (-0.9, -1.0, -1.1, -1.2):
        th = KIN.inverse([0.0, 0.0, z])
        m = KIN.singularity_measures(th)
        assert 1.8 < m.condition_a < 2.6
        assert 0.8 < m.transmission <= 1.0
        # on the axis cond(A) = cond(J) since B is a multiple of I (REFERENCE: 2-2.5)
        assert m.condition_a == pytest.approx(np.linalg.cond(KIN.jacobian(th)), rel=1e-9)
        KIN.check_regular(th)


def test_workspace_boundary_is_a_serial_singularity() -> None:
    # on the axis, the boundary is where arm and forearm line up: |(a, 0, z)| = L + l
    z_edge = -math.sqrt((L + LF) ** 2 - A**2)
    with pytest.raises(UnreachableError):
        KIN.inverse([0.0, 0.0, z_edge - 1e-6])
    th = KIN.inverse([0.0, 0.0, z_edge + 1e-6])
    assert KIN.singularity_measures(th).transmission < 1e-2
    with pytest.raises(SingularityError, match="chain 1 arm and forearm nearly aligned"):
        KIN.check_regular(th)


def test_check_regular_reports_the_condition_number() -> None:
    strict = DeltaKinematics(P, max_condition_a=1.5)
    with pytest.raises(SingularityError, match=r"cond\(A\) = 2\.0\d* > 1\.5"):
        strict.check_regular(KIN.inverse([0.0, 0.0, -1.0]))


@pytest.mark.parametrize(
    ("point", "words"),
    [
        ([0.0, 0.0, -2.0], "chain 1 .*too far"),
        ([0.0, 0.0, -0.1], "chain 1 .*too close"),
        ([1.2, 0.0, -1.0], "chain 2 .*too far"),
    ],
)
def test_unreachable_point_names_chain_and_reason(point: list[float], words: str) -> None:
    with pytest.raises(UnreachableError, match=words):
        KIN.inverse(point)
    assert not KIN.is_reachable(point)


def test_joint_limit_violation_is_reported_when_asked() -> None:
    p = [0.0, 0.0, -1.45]  # reachable, but needs arms beyond +80 deg
    th = KIN.inverse(p)
    assert np.all(th > P.joint_max_rad)
    with pytest.raises(UnreachableError, match="joint 1 .*outside the joint range"):
        KIN.inverse(p, check_limits=True)
    assert not KIN.is_reachable(p)


def test_fk_of_an_unassemblable_configuration_raises() -> None:
    with pytest.raises(UnreachableError, match="cannot be assembled"):
        KIN.forward([0.0, math.pi, 0.0])
