"""Joint reference: IK against FK, qd/qdd against DeltaKinematics and finite differences, entry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from delta_sim.kinematics import DeltaKinematics
from delta_sim.params import default_robot_params
from delta_trajectory.cartesian import (
    AdeptCycle,
    AdeptCycleParams,
    Circle,
    CircleParams,
    Figure8Helix,
    Hold,
    HoldParams,
    PointToPoint,
    PointToPointParams,
)
from delta_trajectory.errors import InfeasibleTrajectoryError, TrajectoryConfigError
from delta_trajectory.joint import EntryBlend, JointReference


@pytest.fixture(scope="module")
def kin() -> DeltaKinematics:
    return DeltaKinematics(default_robot_params())


SAMPLERS = {
    "figure8": Figure8Helix,
    "circle": lambda: Circle(
        CircleParams(radius_m=0.2, period_s=0.8, centre_m=(0.05, 0.02, -1.05))
    ),
    "adept": lambda: AdeptCycle(AdeptCycleParams(direction_deg=60.0, cycle_time_s=0.7)),
    "p2p": lambda: PointToPoint(
        PointToPointParams(
            start_m=(-0.2, 0.1, -0.95), goal_m=(0.2, -0.1, -1.15), duration_s=0.6, start_time_s=0.3
        )
    ),
}


@pytest.mark.parametrize("name", sorted(SAMPLERS))
def test_ik_of_cartesian_samples_against_fk_and_kinematics(kin, name):
    """q from the scalar path: FK(q) = p, q = DeltaKinematics.inverse(p), J qd = pd,
    J qdd + Jdot qd = pdd (numpy implementation in delta_sim)."""
    sampler = SAMPLERS[name]()
    ref = JointReference(sampler, kin, entry_time_s=0.5)
    worst = np.zeros(4)
    for t in np.arange(0.0, 2.0, 0.0173):
        p, pd, pdd, q, qd, qdd = ref.sample_full(t)
        J = kin.jacobian(q)
        worst = np.maximum(
            worst,
            [
                np.max(np.abs(kin.forward(q) - p)),
                np.max(np.abs(kin.inverse(p) - q)),
                np.max(np.abs(J @ qd - pd)),
                np.max(np.abs(J @ qdd + kin.jdot_qd(q, qd) - pdd)),
            ],
        )
    assert worst[0] < 1e-12 and worst[1] < 1e-12, worst  # m, rad
    assert worst[2] < 1e-12, worst  # m/s
    assert worst[3] < 1e-10, worst  # m/s^2


@pytest.mark.parametrize("name", sorted(SAMPLERS))
def test_joint_derivatives_against_finite_differences_of_q(kin, name):
    ref = JointReference(SAMPLERS[name](), kin, entry_time_s=0.5)
    h = 1e-6
    err_v = err_a = 0.0
    scale_v = scale_a = 1.0
    # Covers the rest (t < 0), the entry (0 < t < 0.5) and the trajectory.
    for t in np.arange(-0.1, 2.0, 0.0119) + 3.1e-5:
        q_m, qd_m, _ = ref.sample(t - h)
        q_p, qd_p, _ = ref.sample(t + h)
        _, qd, qdd = ref.sample(t)
        err_v = max(err_v, float(np.max(np.abs((q_p - q_m) / (2 * h) - qd))))
        err_a = max(err_a, float(np.max(np.abs((qd_p - qd_m) / (2 * h) - qdd))))
        scale_v = max(scale_v, float(np.max(np.abs(qd))))
        scale_a = max(scale_a, float(np.max(np.abs(qdd))))
    assert err_v < 1e-7 * scale_v, (err_v, scale_v)
    assert err_a < 1e-6 * scale_a, (err_a, scale_a)


def test_entry_no_step_at_zero_figure8(kin):
    """Figure-8 moves at 1.8 m/s at its t = 0: the reference still starts at rest."""
    f8 = Figure8Helix()
    assert np.linalg.norm(f8.sample(0.0)[1]) > 1.0
    ref = JointReference(f8, kin, entry_time_s=1.0)
    q_s = kin.inverse(f8.point(0.0))
    for t in (-5.0, -1e-3, 0.0):
        q, qd, qdd = ref.sample(t)
        assert np.array_equal(q, ref.start_joint_rad)
        assert not qd.any() and not qdd.any()
    assert ref.start_joint_rad == pytest.approx(q_s, abs=1e-13)
    # Right after 0 the septic blend keeps qd ~ t^3 and qdd ~ t^2 small (no step).
    q, qd, qdd = ref.sample(1e-4)
    assert np.max(np.abs(q - q_s)) < 1e-9
    assert np.max(np.abs(qd)) < 1e-7
    assert np.max(np.abs(qdd)) < 1e-3


@pytest.mark.parametrize("name", sorted(SAMPLERS))
def test_entry_continuity_at_entry_end(kin, name):
    """q, qd, qdd are continuous across t = T_e, and equal the bare trajectory after it."""
    sampler = SAMPLERS[name]()
    te = 0.537
    ref = JointReference(sampler, kin, entry_time_s=te, start_point_m=(0.03, -0.04, -1.02))
    eps = 1e-9
    lo = np.concatenate(ref.sample(te - eps))
    hi = np.concatenate(ref.sample(te + eps))
    at = np.concatenate(ref.sample(te))
    # Jumps would be >~ 1e-2 (the start point is 3-5 cm from the path); slopes times 2 eps are
    # ~1e-6.
    assert np.max(np.abs(hi - lo)) < 1e-5
    bare = JointReference(sampler, kin, entry_time_s=0.0 if name in ("adept", "p2p") else 1e-3)
    for t in (te, te + 0.1, 1.3):
        assert np.allclose(
            np.concatenate(ref.sample(t)), np.concatenate(bare.sample(t)), atol=1e-12, rtol=0
        )
    assert np.allclose(at, np.concatenate(bare.sample(te)), atol=1e-12, rtol=0)
    # And at t = 0 the reference is at rest at the given start point.
    p, pd, pdd = ref.sample_cartesian(0.0)
    assert p == pytest.approx([0.03, -0.04, -1.02]) and not pd.any() and not pdd.any()


def test_entry_cartesian_blend_derivatives_near_boundaries():
    """The blend's pd and pdd match finite differences right next to 0 and T_e."""
    blend = EntryBlend(Figure8Helix(), (0.05, 0.05, -1.0), entry_time_s=0.4)
    h = 1e-7
    for t in (2e-6, 0.01, 0.2, 0.4 - 2e-6, 0.4 + 2e-6):
        p_m, v_m, _ = blend.sample(t - h)
        p_p, v_p, _ = blend.sample(t + h)
        _, v, a = blend.sample(t)
        assert np.allclose((p_p - p_m) / (2 * h), v, atol=1e-6)
        assert np.allclose((v_p - v_m) / (2 * h), a, atol=1e-4)


def test_given_joint_start_pose(kin):
    q_start = np.array([0.2, 0.35, 0.5])
    ref = JointReference(Circle(), kin, entry_time_s=0.8, start_joint_rad=q_start)
    q0, qd0, qdd0 = ref.sample(0.0)
    assert np.array_equal(q0, q_start)
    assert not qd0.any() and not qdd0.any()
    assert ref.start_point_m == pytest.approx(kin.forward(q_start), abs=1e-15)
    # Continuous at 0+ from the given pose.
    q, qd, _ = ref.sample(1e-5)
    assert np.max(np.abs(q - q_start)) < 1e-9 and np.max(np.abs(qd)) < 1e-6
    # After the entry it is on the circle.
    q, _, _ = ref.sample(1.0)
    assert kin.forward(q) == pytest.approx(Circle().point(1.0), abs=1e-12)


def test_bad_starts_refused(kin):
    with pytest.raises(TrajectoryConfigError, match="not both"):
        JointReference(Circle(), kin, start_joint_rad=(0.3, 0.3, 0.3), start_point_m=(0, 0, -1))
    # (2, 2, 2) rad assembles, but on the other branch: IK(FK(q)) = 1.425 rad.
    with pytest.raises(TrajectoryConfigError, match="elbow-out"):
        JointReference(Circle(), kin, start_joint_rad=(2.0, 2.0, 2.0))
    with pytest.raises(TrajectoryConfigError, match="start_joint_rad"):
        JointReference(Circle(), kin, start_joint_rad=(0.3, float("nan"), 0.3))
    with pytest.raises(InfeasibleTrajectoryError) as exc:
        JointReference(Hold(HoldParams(point_m=(0.0, 0.0, -2.0))), kin, entry_time_s=0.0)
    assert exc.value.reason == "unreachable" and exc.value.time_s == 0.0
    assert "t = 0.0000 s" in str(exc.value) and "-2.0000" in str(exc.value)


def test_entry_time_zero_only_for_trajectories_starting_at_rest(kin):
    with pytest.raises(TrajectoryConfigError, match="entry_time_s = 0"):
        JointReference(Figure8Helix(), kin, entry_time_s=0.0)
    with pytest.raises(TrajectoryConfigError, match="entry_time_s = 0"):
        JointReference(AdeptCycle(), kin, entry_time_s=0.0, start_point_m=(0, 0, -1.0))
    for bad in (-0.1, 61.0, float("nan"), True):
        with pytest.raises(TrajectoryConfigError, match="entry_time_s"):
            JointReference(Circle(), kin, entry_time_s=bad)
    ref = JointReference(AdeptCycle(), kin, entry_time_s=0.0)
    assert ref.start_point_m == pytest.approx(AdeptCycle().pick_point_m)
    q, qd, qdd = ref.sample(0.0)
    assert not qd.any() and not qdd.any()


def test_deterministic_and_consistent(kin):
    ref_a = JointReference(Figure8Helix(), kin, entry_time_s=1.0)
    ref_b = JointReference(Figure8Helix(), kin, entry_time_s=1.0)
    for k in (0, 1, 517, 999, 1000, 1001, 2345):
        t = k * 1e-3
        fa, fb = ref_a.sample_flat(t), ref_b.sample_flat(t)
        assert fa == fb and fa == ref_a.sample_flat(t)
        p, pd, pdd, q, qd, qdd = ref_a.sample_full(t)
        assert np.array_equal(np.concatenate([q, qd, qdd]), np.array(fa))
        assert np.array_equal(
            np.concatenate([p, pd, pdd]), np.concatenate(ref_a.sample_cartesian(t))
        )


def test_unreachable_sample_raises_with_time_and_point(kin):
    ref = JointReference(Hold(HoldParams(point_m=(0.0, 0.0, -1.0))), kin, entry_time_s=0.0)
    far = JointReference(
        PointToPoint(PointToPointParams(start_m=(0, 0, -1.0), goal_m=(0, 0, -1.9), duration_s=1.0)),
        kin,
        entry_time_s=0.0,
    )
    assert ref.sample(3.0)[0] == pytest.approx(kin.inverse([0, 0, -1.0]))
    with pytest.raises(InfeasibleTrajectoryError) as exc:
        far.sample(0.9)
    assert exc.value.reason == "unreachable" and exc.value.time_s == 0.9
    assert not kin.is_reachable(exc.value.point_m, check_singularity=False)
    assert math.isclose(exc.value.point_m[2], far.sample_cartesian(0.9)[0][2])
