"""The offline loop's step semantics, with stand-in controllers that record what they are given.

Contract (CONTRACTS.md, closed_loop.py): step k, t_k = k h: measure y_k = Q(q(t_k) + n_k),
sample the reference at t_k, joint i's command u_k,i comes from y_k,i and r_k,i only, the plant
holds u_k over [t_k, t_k+1); the controllers are reset from the first measurement. The ROS
lockstep graph implements the same steps, so these tests pin what it must reproduce.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from delta_sim.closed_loop import SensorModel, run_closed_loop
from delta_sim.disturbance import TriangleWave
from delta_sim.kinematics import DeltaKinematics
from delta_sim.params import default_robot_params
from delta_sim.plant import Plant
from delta_trajectory.cartesian import Circle
from delta_trajectory.joint import JointReference

H = 2e-3  # s, a non-default period: t_k = k h must follow it
STEPS = 60


class RecordingController:
    """Stand-in joint controller: a PD law plus a term in the call count (so a command used one
    step late, or computed from the wrong sample, changes the trajectory)."""

    def __init__(self, joint: int, fault_at: int | None = None) -> None:
        self.joint = joint
        self.resets: list[tuple[float, float]] = []
        self.calls: list[tuple[float, float, float, float, float]] = []
        self.fault: str | None = None
        self._fault_at = fault_at

    def reset(self, position_rad: float, command_nm: float = 0.0) -> None:
        self.resets.append((position_rad, command_nm))

    def law(self, k: int, y: float, r: float, rd: float, rdd: float) -> float:
        return 4000.0 * (r - y) + 30.0 * rd + 2.0 * rdd + 25.0 * math.sin(0.7 * k + self.joint)

    def update(
        self,
        position_rad: float,
        ref_position_rad: float,
        ref_velocity_rad_s: float,
        ref_acceleration_rad_s2: float,
        dt_s: float,
    ) -> float:
        k = len(self.calls)
        self.calls.append(
            (position_rad, ref_position_rad, ref_velocity_rad_s, ref_acceleration_rad_s2, dt_s)
        )
        self.fault = "stand-in fault" if k == self._fault_at else None
        return self.law(
            k, position_rad, ref_position_rad, ref_velocity_rad_s, ref_acceleration_rad_s2
        )


class RecordingReference:
    """Wraps a JointReference and records the times it is sampled at."""

    def __init__(self, reference: JointReference) -> None:
        self.reference = reference
        self.times: list[float] = []

    def sample(self, t: float):
        self.times.append(t)
        return self.reference.sample(t)


@pytest.fixture(scope="module")
def setup():
    params = default_robot_params().with_payload(2.0)
    kin = DeltaKinematics(params)
    reference = JointReference(Circle(), kin, entry_time_s=0.05)
    disturbance = TriangleWave(
        amplitude_nm=[15.0, 10.0, 5.0], frequency_hz=5.0, phase_rad=[0.0, 1.0, 2.0]
    )
    plant = Plant(params, control_period_s=H, substeps=5, disturbance=disturbance)
    sensor = SensorModel(noise_std_rad=2e-4, quantization_rad=1e-4, seed=11)
    x0 = np.concatenate([reference.start_joint_rad + [1e-3, -2e-3, 0.5e-3], [0.1, 0.0, -0.1]])
    controllers = [RecordingController(i, fault_at=(7 if i == 1 else None)) for i in range(3)]
    recorded = RecordingReference(reference)
    result = run_closed_loop(plant, controllers, recorded, STEPS * H, x0=x0, sensor=sensor)
    return dict(
        params=params,
        reference=reference,
        plant=plant,
        sensor=sensor,
        x0=x0,
        controllers=controllers,
        recorded=recorded,
        result=result,
    )


def test_matches_hand_rolled_loop(setup):
    """The same steps written out with Plant.step, numpy's generator and a quantizer by hand."""
    s = setup
    plant, reference, result = s["plant"], s["reference"], s["result"]
    rng = np.random.default_rng(11)
    x = s["x0"].copy()
    q, y_all, u_all = [], [], []
    for k in range(STEPS + 1):
        t = k * H
        y = np.round((x[:3] + rng.normal(0.0, 2e-4, size=3)) / 1e-4) * 1e-4
        r, rd, rdd = reference.sample(t)
        u = np.array([RecordingController(i).law(k, y[i], r[i], rd[i], rdd[i]) for i in range(3)])
        q.append(x[:3].copy())
        y_all.append(y)
        u_all.append(u)
        if k < STEPS:
            x = plant.step(t, x, u)
    assert np.array_equal(result.t, np.arange(STEPS + 1) * H)
    assert np.array_equal(result.measured, np.array(y_all))
    assert np.array_equal(result.command, np.array(u_all))
    assert np.array_equal(result.q, np.array(q))
    # the quantizer was on: every measurement is a multiple of its step
    assert np.allclose(result.measured / 1e-4, np.round(result.measured / 1e-4), atol=1e-6)


def test_command_k_from_measurement_k_and_reference_at_t_k(setup):
    s = setup
    result, controllers = s["result"], s["controllers"]
    assert s["recorded"].times == [k * H for k in range(STEPS + 1)]
    for i, c in enumerate(controllers):
        calls = np.array(c.calls)
        assert calls.shape == (STEPS + 1, 5)
        assert np.array_equal(calls[:, 0], result.measured[:, i])  # y_k, not q_k or y_k-1
        assert np.array_equal(calls[:, 1], result.q_ref[:, i])
        assert np.array_equal(calls[:, 2], result.qd_ref[:, i])
        assert np.array_equal(calls[:, 3], result.qdd_ref[:, i])
        assert np.all(calls[:, 4] == H)
        assert np.array_equal(
            result.command[:, i], [c.law(k, *calls[k, :4]) for k in range(STEPS + 1)]
        )
    # measurement noise makes y_0 differ from q_0: the reset must take the measurement
    assert not np.array_equal(result.measured[0], result.q[0])


def test_controllers_reset_once_from_the_first_measurement(setup):
    s = setup
    for i, c in enumerate(s["controllers"]):
        assert c.resets == [(s["result"].measured[0, i], 0.0)]


def test_plant_holds_command_k_over_the_period(setup):
    s = setup
    plant, result = s["plant"], s["result"]
    x = np.column_stack([result.q, result.qd])
    for k in range(STEPS):
        assert np.array_equal(plant.step(k * H, x[k], result.command[k]), x[k + 1])
    # ...and not the previous command (the stand-in's commands differ step to step)
    k = STEPS // 2
    assert not np.allclose(plant.step(k * H, x[k], result.command[k - 1]), x[k + 1], atol=1e-12)


def test_disturbance_faults_and_observer_recorded(setup):
    s = setup
    result, plant = s["result"], s["plant"]
    assert np.array_equal(
        result.disturbance, np.array([plant.disturbance.torque(k * H) for k in range(STEPS + 1)])
    )
    assert result.faults == [f"t={7 * H:.4f} s joint2: stand-in fault"]
    assert np.all(np.isnan(result.observer))  # the stand-ins expose no observer_state
    assert np.array_equal(result.joint_error, result.q_ref - result.q)
