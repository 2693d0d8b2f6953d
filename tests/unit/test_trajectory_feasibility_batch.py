"""Batched feasibility check: delta_sim's batched truth inverse dynamics (the plant's closed
form, delta_sim.dynamics.truth_inverse_dynamics_many) and batched singularity measures
(delta_sim.kinematics) against delta_sim's single-point models, and the blocked check against
a plain sample-by-sample loop (the definition in the feasibility module's docstring)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from delta_sim.dynamics import LumpedDynamics, TruthDynamics, truth_inverse_dynamics_many
from delta_sim.errors import SingularityError, UnreachableError
from delta_sim.kinematics import DeltaKinematics, singularity_measures_many
from delta_sim.params import default_robot_params
from delta_trajectory import feasibility
from delta_trajectory.cartesian import (
    AdeptCycle,
    AdeptCycleParams,
    Figure8Helix,
    Figure8HelixParams,
    PointToPoint,
    PointToPointParams,
)
from delta_trajectory.errors import InfeasibleTrajectoryError
from delta_trajectory.feasibility import check_feasibility
from delta_trajectory.joint import JointReference


@pytest.fixture(scope="module")
def robot():
    params = default_robot_params().with_payload(2.0)
    return params, DeltaKinematics(params), TruthDynamics(params)


def _random_states(kin: DeltaKinematics, n: int, seed: int = 7):
    rng = np.random.default_rng(seed)
    points = np.column_stack(
        [rng.uniform(-0.3, 0.3, n), rng.uniform(-0.3, 0.3, n), rng.uniform(-1.25, -0.85, n)]
    )
    q = kin.inverse_batch(points)
    return q, rng.normal(0.0, 3.0, (n, 3)), rng.normal(0.0, 50.0, (n, 3))


def test_closed_form_matches_truth_model(robot):
    params, kin, dyn = robot
    q, qd, qdd = _random_states(kin, 200)
    batch = truth_inverse_dynamics_many(params, q, qd, qdd)
    scalar = np.array([dyn.inverse_dynamics(*row) for row in zip(q, qd, qdd)])
    scale = np.linalg.norm(scalar, axis=1, keepdims=True)
    assert np.max(np.abs(batch - scalar) / scale) < 1e-9
    # Each term on its own: rest (gravity + friction at zero speed), then pure velocity terms.
    zero = np.zeros_like(q)
    static = np.array([dyn.gravity(row) + dyn.friction(np.zeros(3)) for row in q])
    np.testing.assert_allclose(
        truth_inverse_dynamics_many(params, q, zero, zero), static, rtol=1e-9, atol=1e-9
    )
    cor = np.array(
        [dyn.coriolis_qd(a, b) + dyn.gravity(a) + dyn.friction(b) for a, b in zip(q, qd)]
    )
    np.testing.assert_allclose(
        truth_inverse_dynamics_many(params, q, qd, zero),
        cor,
        rtol=1e-9,
        atol=1e-9 * np.max(np.abs(cor)),
    )


def test_closed_form_flags_what_cannot_be_assembled(robot):
    params, _, _ = robot
    short = params.replace(forearm_length_m=0.5)  # horizontal arms: elbows 0.625 m apart
    kin = DeltaKinematics(short)
    q = np.array([[1.0, 1.0, 1.0], [0.0, 0.0, 0.0], [math.nan, 1.0, 1.0]])
    qd = qdd = np.ones((3, 3))
    with pytest.raises(UnreachableError):
        kin.forward(q[1])
    tau = truth_inverse_dynamics_many(short, q, qd, qdd)
    assert np.allclose(
        tau[0], TruthDynamics(short).inverse_dynamics(q[0], qd[0], qdd[0]), rtol=1e-9
    )
    assert np.all(np.isnan(tau[1:]))
    cond, trans = singularity_measures_many(kin, q)
    assert np.isfinite(cond[0]) and np.all(np.isnan(cond[1:])) and np.all(np.isnan(trans[1:]))
    with pytest.raises(ValueError, match="shape"):
        truth_inverse_dynamics_many(params, q[:, :2], qd, qdd)


def test_batched_measures_match_scalar(robot):
    _, kin, _ = robot
    q, _, _ = _random_states(kin, 100, seed=3)
    down = kin.inverse(np.array([0.0, 0.0, -1.4604]))  # near the stretched-arm boundary
    q = np.vstack([q, down])
    cond, trans = singularity_measures_many(kin, q)
    for k in range(len(q)):
        m = kin.singularity_measures(q[k])
        assert cond[k] == pytest.approx(m.condition_a, rel=1e-9)
        assert trans[k] == pytest.approx(m.transmission, rel=1e-9, abs=1e-15)
    assert trans[-1] < 0.05 < np.min(trans[:-1])  # only the boundary sample is below 0.05


# ------------------------------------------------------------------------------------------
def _scalar_check(ref, kin, dyn, duration, dt, limit=None, speed=None, accel=None, joints=True):
    """The sample-by-sample definition (no raising): peaks and first failure per reason."""
    params = dyn.params
    limit = params.torque_limit_nm if limit is None else limit
    out = dict(
        qd=np.zeros(3),
        qdd=np.zeros(3),
        tau=np.zeros(3),
        tau2=np.zeros(3),
        t_tau=0.0,
        cond=0.0,
        trans=math.inf,
        v=0.0,
    )
    first: dict[str, InfeasibleTrajectoryError] = {}

    def fail(reason, t, p, detail, q=None):
        first.setdefault(reason, InfeasibleTrajectoryError(reason, t, p, detail, q))

    n = int(round(duration / dt)) + 1
    for k in range(n):
        t = k * dt
        p, pd, _ = ref.sample_cartesian(t)
        try:
            q, qd, qdd = ref.sample(t)
        except InfeasibleTrajectoryError as exc:
            fail(exc.reason, t, exc.point_m, exc.detail)
            continue
        out["v"] = max(out["v"], float(np.linalg.norm(pd)))
        if joints and not np.all((q >= params.joint_min_rad) & (q <= params.joint_max_rad)):
            fail("joint-limit", t, p, "", q)
        try:
            m = kin.singularity_measures(q)
        except (UnreachableError, SingularityError) as exc:
            fail("near-singular", t, p, str(exc), q)
            continue
        out["cond"], out["trans"] = (
            max(out["cond"], m.condition_a),
            min(out["trans"], m.transmission),
        )
        if m.condition_a > kin.max_condition_a or m.transmission < kin.min_transmission:
            fail("near-singular", t, p, "", q)
        out["qd"] = np.maximum(out["qd"], np.abs(qd))
        out["qdd"] = np.maximum(out["qdd"], np.abs(qdd))
        if speed is not None and np.max(np.abs(qd)) > speed:
            fail("over-speed", t, p, "", q)
        if accel is not None and np.max(np.abs(qdd)) > accel:
            fail("over-acceleration", t, p, "", q)
        tau = dyn.inverse_dynamics(q, qd, qdd)
        if np.max(np.abs(tau)) > np.max(out["tau"]) * (1 + 1e-12):
            out["t_tau"] = t
        out["tau"] = np.maximum(out["tau"], np.abs(tau))
        out["tau2"] += tau * tau
        if np.max(np.abs(tau)) > limit:
            fail("over-torque", t, p, "", q)
    out["rms"] = np.sqrt(out["tau2"] / n)
    return out, first


def _assert_report_matches(rep, out, first):
    np.testing.assert_allclose(rep.peak_joint_speed_rad_s, out["qd"], rtol=1e-12)
    np.testing.assert_allclose(rep.peak_joint_accel_rad_s2, out["qdd"], rtol=1e-12)
    np.testing.assert_allclose(rep.peak_torque_nm, out["tau"], rtol=1e-9)
    np.testing.assert_allclose(rep.rms_torque_nm, out["rms"], rtol=1e-9)
    assert rep.peak_torque_time_s == pytest.approx(out["t_tau"], abs=1e-12)
    assert rep.max_condition_a == pytest.approx(out["cond"], rel=1e-9)
    assert rep.min_transmission == pytest.approx(out["trans"], rel=1e-9)
    assert rep.peak_platform_speed_m_s == pytest.approx(out["v"], rel=1e-12)
    # Same reasons, in the same order, at the same times and points.
    got = [v.split(")")[0].split("(")[1] for v in rep.violations]
    assert got == list(first)
    for text, err in zip(rep.violations, first.values()):
        assert f"t = {err.time_s:.4f} s" in text


@pytest.mark.parametrize("block", [feasibility.BLOCK_SAMPLES, 97])
def test_blocked_check_equals_sample_by_sample(robot, monkeypatch, block):
    _, kin, dyn = robot
    monkeypatch.setattr(feasibility, "BLOCK_SAMPLES", block)
    ref = JointReference(Figure8Helix(), kin, entry_time_s=1.0)
    rep = check_feasibility(ref, kin, dyn, 2.5, 2e-3)
    out, first = _scalar_check(ref, kin, dyn, 2.5, 2e-3)
    assert rep.feasible and not first
    _assert_report_matches(rep, out, first)
    # A reference that leaves the workspace: every reason, first of each, in order.
    wide = JointReference(
        Figure8Helix(Figure8HelixParams(amplitude_x_m=0.9, centre_m=(0, 0, -1.3))),
        kin,
        entry_time_s=0.5,
    )
    rep = check_feasibility(
        wide,
        kin,
        dyn,
        1.0,
        2e-3,
        speed_limit_rad_s=2.0,
        accel_limit_rad_s2=30.0,
        raise_on_failure=False,
    )
    out, first = _scalar_check(wide, kin, dyn, 1.0, 2e-3, speed=2.0, accel=30.0)
    assert {"unreachable", "joint-limit", "over-speed", "over-torque"} <= set(first)
    _assert_report_matches(rep, out, first)
    # Straight down to the stretched-arm boundary, joint range not checked: near-singular.
    down = JointReference(
        PointToPoint(
            PointToPointParams(start_m=(0, 0, -1.3), goal_m=(0, 0, -1.4605), duration_s=1.0)
        ),
        kin,
        entry_time_s=0.0,
    )
    rep = check_feasibility(
        down, kin, dyn, 1.0, 2e-3, check_joint_limits=False, raise_on_failure=False
    )
    out, first = _scalar_check(down, kin, dyn, 1.0, 2e-3, joints=False)
    assert "near-singular" in first
    _assert_report_matches(rep, out, first)


def test_first_failure_across_blocks(robot, monkeypatch):
    """Raising: the earliest failing sample wins even when a later block fails first-in-order."""
    params, kin, dyn = robot
    monkeypatch.setattr(feasibility, "BLOCK_SAMPLES", 50)
    ref = JointReference(AdeptCycle(AdeptCycleParams(cycle_time_s=0.45)), kin, entry_time_s=0.0)
    rep = check_feasibility(
        ref, kin, dyn, 0.45, 1e-3, speed_limit_rad_s=3.0, raise_on_failure=False
    )
    times = {
        v.split(")")[0].split("(")[1]: float(v.split("t = ")[1].split(" s")[0])
        for v in rep.violations
    }
    assert times["over-speed"] > 0.05 > times["over-torque"]  # different blocks
    with pytest.raises(InfeasibleTrajectoryError) as exc:
        check_feasibility(ref, kin, dyn, 0.45, 1e-3, speed_limit_rad_s=3.0)
    assert exc.value.reason == "over-torque" and exc.value.time_s == pytest.approx(
        times["over-torque"]
    )
    # The message names the joint: q2 = q3 on this path, the tie goes to the first joint.
    q = np.array(exc.value.joint_rad)
    tau = dyn.inverse_dynamics(*ref.sample(exc.value.time_s))
    i = int(np.argmax(np.abs(tau) >= np.max(np.abs(tau)) * (1 - 1e-9)))
    assert f"joint {i + 1} needs" in str(exc.value)
    assert np.allclose(q, ref.sample(exc.value.time_s)[0])


def test_other_dynamics_evaluated_sample_by_sample(robot):
    params, kin, _ = robot
    lumped = LumpedDynamics(params)
    ref = JointReference(Figure8Helix(), kin, entry_time_s=1.0)
    rep = check_feasibility(ref, kin, lumped, 1.5, 5e-3)
    out, _ = _scalar_check(ref, kin, lumped, 1.5, 5e-3)
    np.testing.assert_allclose(rep.peak_torque_nm, out["tau"], rtol=1e-12)
    truth = check_feasibility(ref, kin, TruthDynamics(params), 1.5, 5e-3)
    assert not np.allclose(rep.peak_torque_nm, truth.peak_torque_nm, rtol=1e-3)
