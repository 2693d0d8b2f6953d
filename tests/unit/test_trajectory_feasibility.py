"""Feasibility check: peaks against an independent computation; each refusal reason."""

from __future__ import annotations

import numpy as np
import pytest

from delta_sim.dynamics import TruthDynamics
from delta_sim.errors import UnreachableError
from delta_sim.kinematics import DeltaKinematics
from delta_sim.params import default_robot_params
from delta_trajectory.cartesian import (
    AdeptCycle,
    AdeptCycleParams,
    Figure8Helix,
    Figure8HelixParams,
    PointToPoint,
    PointToPointParams,
)
from delta_trajectory.errors import InfeasibleTrajectoryError, TrajectoryConfigError
from delta_trajectory.feasibility import check_feasibility
from delta_trajectory.joint import JointReference


@pytest.fixture(scope="module")
def robot():
    params = default_robot_params()
    return params, DeltaKinematics(params), TruthDynamics(params)


def _independent(kin, dyn, p, pd, pdd):
    """q, qd, qdd, tau through delta_sim's numpy path (solve with J, Jdot) - not our scalar path."""
    q = kin.inverse(p)
    qd = kin.joint_velocity(q, pd)
    qdd = kin.joint_acceleration(q, qd, pdd)
    return q, qd, qdd, dyn.inverse_dynamics(q, qd, qdd)


def test_figure8_peaks_match_independent_computation(robot):
    params, kin, dyn = robot
    ref = JointReference(Figure8Helix(), kin, entry_time_s=1.0)
    rep = check_feasibility(ref, kin, dyn, duration_s=3.0, dt_s=1e-3)
    assert rep.feasible and rep.n_samples == 3001
    assert rep.torque_limit_nm == params.torque_limit_nm == 300.0
    # Independent sampling on a coarser grid over the same span.
    qd_pk, qdd_pk, tau_pk = np.zeros(3), np.zeros(3), np.zeros(3)
    for t in np.arange(0.0, 3.0, 0.004):
        _, qd, qdd, tau = _independent(kin, dyn, *ref.sample_cartesian(t))
        qd_pk = np.maximum(qd_pk, np.abs(qd))
        qdd_pk = np.maximum(qdd_pk, np.abs(qdd))
        tau_pk = np.maximum(tau_pk, np.abs(tau))
    for mine, other in (
        (rep.peak_joint_speed_rad_s, qd_pk),
        (rep.peak_joint_accel_rad_s2, qdd_pk),
        (rep.peak_torque_nm, tau_pk),
    ):
        assert np.all(np.array(mine) >= other - 1e-9)
        assert np.all(np.array(mine) <= other * 1.02)
    # docs/model.md: the figure-8 peaks ~1.8 m/s, ~17 m/s^2 and ~75 N m on this robot.
    assert 1.7 < rep.peak_platform_speed_m_s < 1.9
    assert 16.0 < rep.peak_platform_accel_m_s2 < 18.5
    assert 60.0 < max(rep.peak_torque_nm) < 90.0
    assert "feasible" in rep.summary()


def test_start_at_rest_needs_only_the_holding_torque(robot):
    _, kin, dyn = robot
    ref = JointReference(Figure8Helix(), kin, entry_time_s=1.0)
    rep = check_feasibility(ref, kin, dyn, duration_s=1e-3, dt_s=1e-3)
    q0 = ref.start_joint_rad
    g = dyn.gravity(q0) + dyn.friction(np.zeros(3))
    assert max(rep.peak_torque_nm) == pytest.approx(float(np.max(np.abs(g))), rel=1e-3)
    assert 10.0 < max(rep.peak_torque_nm) < 30.0  # docs/model.md: ~19 N m static holding


def test_over_torque_refused_with_time_point_reason(robot):
    params, kin, dyn = robot
    fast = AdeptCycle(AdeptCycleParams(cycle_time_s=0.45))
    ref = JointReference(fast, kin, entry_time_s=0.0)
    dt = 1e-3
    with pytest.raises(InfeasibleTrajectoryError) as exc:
        check_feasibility(ref, kin, dyn, duration_s=0.45, dt_s=dt)
    e = exc.value
    assert e.reason == "over-torque"
    msg = str(e)
    assert (
        "over-torque" in msg and f"t = {e.time_s:.4f} s" in msg and "N m" in msg and "p = (" in msg
    )
    # The point is the reference at that time, and it is the first sample over the limit.
    assert np.allclose(e.point_m, ref.sample_cartesian(e.time_s)[0])
    tau = _independent(kin, dyn, *ref.sample_cartesian(e.time_s))[3]
    assert np.max(np.abs(tau)) > params.torque_limit_nm
    for t in np.arange(0.0, e.time_s - dt / 2, dt):
        assert (
            np.max(np.abs(_independent(kin, dyn, *ref.sample_cartesian(t))[3]))
            <= params.torque_limit_nm
        )


def test_default_torque_limit_read_from_params(robot):
    params, kin, _ = robot
    weak = params.replace(torque_limit_nm=120.0)
    ref = JointReference(AdeptCycle(AdeptCycleParams(cycle_time_s=0.8)), kin, entry_time_s=0.0)
    # Feasible for the 300 N m robot, refused for the 120 N m one (the cycle peaks ~150 N m).
    rep = check_feasibility(ref, kin, TruthDynamics(params), duration_s=0.4, dt_s=2e-3)
    assert rep.feasible and 120.0 < max(rep.peak_torque_nm) < 300.0
    with pytest.raises(InfeasibleTrajectoryError, match="limit 120 N m"):
        check_feasibility(ref, kin, TruthDynamics(weak), duration_s=0.4, dt_s=2e-3)
    # torque_fraction leaves headroom for feedback.
    with pytest.raises(InfeasibleTrajectoryError, match="over-torque"):
        check_feasibility(ref, kin, TruthDynamics(params), 0.4, 2e-3, torque_fraction=0.3)


def test_unreachable_refused_with_time_point_reason(robot):
    _, kin, dyn = robot
    # A figure-8 0.9 m wide leaves the workspace at z = -1.3 m. Every guard that trips on the way
    # out (joint range, singularity, the torque that blows up near it) is off here.
    wide = Figure8Helix(Figure8HelixParams(amplitude_x_m=0.9, centre_m=(0.0, 0.0, -1.3)))
    ref = JointReference(wide, kin, entry_time_s=0.5)
    with pytest.raises(InfeasibleTrajectoryError) as exc:
        check_feasibility(
            ref,
            kin,
            dyn,
            duration_s=1.0,
            dt_s=1e-3,
            check_joint_limits=False,
            max_condition_a=float("inf"),
            min_transmission=0.0,
            torque_limit_nm=1e12,
        )
    e = exc.value
    assert (
        e.reason == "unreachable" and "unreachable" in str(e) and f"t = {e.time_s:.4f} s" in str(e)
    )
    assert 0.0 < e.time_s < 1.0
    with pytest.raises(UnreachableError):
        kin.inverse(e.point_m)
    kin.inverse(ref.sample_cartesian(e.time_s - 1e-3)[0])  # the sample before still closes
    # With the default guards the same trajectory is refused earlier, on the way out.
    with pytest.raises(InfeasibleTrajectoryError) as exc2:
        check_feasibility(ref, kin, dyn, duration_s=1.0, dt_s=1e-3)
    assert exc2.value.reason in ("joint-limit", "near-singular")
    assert exc2.value.time_s < e.time_s


def test_near_singular_and_joint_limit(robot):
    params, kin, dyn = robot
    down = PointToPoint(
        PointToPointParams(start_m=(0, 0, -1.3), goal_m=(0, 0, -1.4605), duration_s=1.0)
    )
    ref = JointReference(down, kin, entry_time_s=0.0)
    with pytest.raises(InfeasibleTrajectoryError) as exc:
        check_feasibility(ref, kin, dyn, duration_s=1.0, dt_s=2e-3)
    assert exc.value.reason == "joint-limit" and "outside" in str(exc.value)
    q = kin.inverse(exc.value.point_m)
    assert np.max(q) > params.joint_max_rad
    with pytest.raises(InfeasibleTrajectoryError) as exc:
        check_feasibility(ref, kin, dyn, duration_s=1.0, dt_s=2e-3, check_joint_limits=False)
    e = exc.value
    assert e.reason == "near-singular" and "transmission" in str(e)
    assert kin.singularity_measures(kin.inverse(e.point_m)).transmission < kin.min_transmission
    prev = ref.sample_cartesian(e.time_s - 2e-3)[0]
    assert kin.singularity_measures(kin.inverse(prev)).transmission >= kin.min_transmission


def test_over_speed_and_over_acceleration(robot):
    _, kin, dyn = robot
    ref = JointReference(Figure8Helix(), kin, entry_time_s=1.0)
    with pytest.raises(InfeasibleTrajectoryError) as exc:
        check_feasibility(ref, kin, dyn, 3.0, 1e-3, speed_limit_rad_s=2.0)
    assert exc.value.reason == "over-speed" and "exceeds 2 rad/s" in str(exc.value)
    qd = ref.sample(exc.value.time_s)[1]
    assert (
        np.max(np.abs(qd)) > 2.0 and np.max(np.abs(ref.sample(exc.value.time_s - 1e-3)[1])) <= 2.0
    )
    with pytest.raises(InfeasibleTrajectoryError) as exc:
        check_feasibility(ref, kin, dyn, 3.0, 1e-3, accel_limit_rad_s2=10.0)
    assert exc.value.reason == "over-acceleration"


def test_collect_violations_without_raising(robot):
    _, kin, dyn = robot
    ref = JointReference(AdeptCycle(AdeptCycleParams(cycle_time_s=0.45)), kin, entry_time_s=0.0)
    rep = check_feasibility(
        ref, kin, dyn, 0.45, 2e-3, speed_limit_rad_s=3.0, raise_on_failure=False
    )
    assert not rep.feasible
    reasons = " ".join(rep.violations)
    assert "over-torque" in reasons and "over-speed" in reasons
    assert rep.torque_utilisation > 1.0
    assert "violation" in rep.summary()


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(duration_s=0.0), "duration_s"),
        (dict(dt_s=-1e-3), "dt_s"),
        (dict(torque_limit_nm=0.0), "torque_limit_nm"),
        (dict(torque_fraction=1.5), "torque_fraction"),
        (dict(speed_limit_rad_s=float("nan")), "speed_limit_rad_s"),
    ],
)
def test_bad_arguments_refused(robot, kwargs, name):
    _, kin, dyn = robot
    ref = JointReference(Figure8Helix(), kin)
    args = dict(duration_s=0.1, dt_s=1e-3)
    args.update(kwargs)
    with pytest.raises(TrajectoryConfigError, match=name):
        check_feasibility(ref, kin, dyn, **args)
