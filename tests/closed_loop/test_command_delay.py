"""``command_delay_steps`` of the offline loop: the model of a link that delays each command by n
samples, checked against a second implementation and against the analytic sampled loop.

Second implementation: the same loop with no delay option, the plant wrapped so that it applies
the command it was handed n calls earlier (0 N m before). Analytic: on the ZOH double integrator
k0/s^2 with LADRC, the offline loop with n samples of delay follows X(k+1) = A_n X(k) of
``delta_ladrc.tuning.ladrc_discrete_closed_loop(..., delay_samples=n)``, an independent
derivation (state-space matrices instead of a queue of commands).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from delta_ladrc.ladrc import Ladrc, LadrcParams
from delta_ladrc.tuning import ladrc_discrete_closed_loop, zoh_plant
from delta_sim.closed_loop import run_closed_loop
from delta_sim.errors import ConfigError
from delta_sim.kinematics import DeltaKinematics
from delta_sim.params import default_robot_params
from delta_sim.plant import Plant
from delta_trajectory.cartesian import Circle
from delta_trajectory.joint import JointReference

H = 1e-3


class DelayedPlant:
    """A plant whose input reaches it ``n`` calls late (0 N m before the first arrives)."""

    def __init__(self, plant: Plant, n: int) -> None:
        self.plant = plant
        self.control_period_s = plant.control_period_s
        self.disturbance = plant.disturbance
        self.queue = [np.zeros(3)] * n

    def step(self, t: float, x: np.ndarray, tau_cmd: np.ndarray) -> np.ndarray:
        self.queue.append(np.array(tau_cmd))
        return self.plant.step(t, x, self.queue.pop(0))


def ladrc_trio() -> list[Ladrc]:
    return [Ladrc(LadrcParams(40.0, 200.0, 0.45, sample_time_s=H)) for _ in range(3)]


@pytest.mark.parametrize("n", [0, 1, 3, 7])
def test_delay_equals_a_plant_that_receives_commands_late(n):
    params = default_robot_params().with_payload(2.0)
    reference = JointReference(Circle(), DeltaKinematics(params), entry_time_s=0.1)
    plant = Plant(params, control_period_s=H, substeps=5)
    delayed = run_closed_loop(plant, ladrc_trio(), reference, 0.3, command_delay_steps=n)
    second = run_closed_loop(DelayedPlant(plant, n), ladrc_trio(), reference, 0.3)
    assert np.array_equal(delayed.q, second.q)
    assert np.array_equal(delayed.command, second.command)
    if n:  # the delay changes the run (else this test would pass with the option ignored)
        plain = run_closed_loop(plant, ladrc_trio(), reference, 0.3)
        assert np.max(np.abs(plain.q - delayed.q)) > 1e-6


class DoubleIntegrator:
    """Three decoupled ZOH double integrators k0/s^2, exact (the state-space model's plant)."""

    def __init__(self, k0: float) -> None:
        self.phi, self.gam = zoh_plant(k0, 0.0, 0.0, H)
        self.control_period_s = H
        self.disturbance = None

    def step(self, t: float, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        q = self.phi[0, 0] * x[:3] + self.phi[0, 1] * x[3:] + self.gam[0] * tau
        qd = self.phi[1, 0] * x[:3] + self.phi[1, 1] * x[3:] + self.gam[1] * tau
        return np.concatenate([q, qd])


class Hold:
    def sample(self, t):
        return np.zeros(3), np.zeros(3), np.zeros(3)


@pytest.mark.parametrize("n", [1, 2, 5])
def test_delay_follows_the_delayed_state_space_loop(n):
    """Zero reference, start off it at rest: the offline loop's y(k) equals the first entry of
    A_n^k X(0), X(0) = [y0, 0, z(-1) = (y0, 0, 0), u(-1..-n) = 0]."""
    k0 = b0 = 0.45
    w_c, w_o = 40.0, 200.0
    y0 = 0.01
    steps = 300
    controllers = [
        Ladrc(
            LadrcParams(
                w_c, w_o, b0, sample_time_s=H, torque_limit_nm=math.inf, z3_limit_factor=math.inf
            )
        )
        for _ in range(3)
    ]
    x0 = np.array([y0, y0, y0, 0.0, 0.0, 0.0])
    result = run_closed_loop(
        DoubleIntegrator(k0), controllers, Hold(), steps * H, x0=x0, command_delay_steps=n
    )
    a = ladrc_discrete_closed_loop(w_c, w_o, b0, k0, 0.0, 0.0, H, "discrete", n)
    state = np.array([y0, 0.0, y0, 0.0, 0.0] + [0.0] * n)
    expected = []
    for _ in range(steps + 1):
        expected.append(state[0])
        state = a @ state
    np.testing.assert_allclose(result.q[:, 0], expected, rtol=1e-9, atol=1e-13)
    # and not the undelayed loop's response (else the option could be ignored and pass)
    undelayed = ladrc_discrete_closed_loop(w_c, w_o, b0, k0, 0.0, 0.0, H, "discrete", 0)
    state = np.array([y0, 0.0, y0, 0.0, 0.0, 0.0])
    plain = []
    for _ in range(steps + 1):
        plain.append(state[0])
        state = undelayed @ state
    assert np.max(np.abs(result.q[:, 0] - plain)) > 1e-5


@pytest.mark.parametrize("bad", [-1, 1.5, True, "2"])
def test_bad_delay_is_refused_by_name(bad):
    with pytest.raises(ConfigError, match="command_delay_steps"):
        run_closed_loop(DoubleIntegrator(0.45), ladrc_trio(), Hold(), 0.01, command_delay_steps=bad)
