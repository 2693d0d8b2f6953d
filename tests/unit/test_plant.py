"""Plant: RK4 against an independent integrator, convergence order, energy conservation,
saturation and hold, determinism, the disturbance sign, and the fast/reference agreement."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from delta_sim.disturbance import StepDisturbance, TriangleWave
from delta_sim.dynamics import TruthDynamics
from delta_sim.errors import ConfigError
from delta_sim.params import default_robot_params
from delta_sim.plant import Plant

P = default_robot_params()
FRICTIONLESS = P.replace(viscous_friction_nms_per_rad=0.0, coulomb_friction_nm=0.0)
PLANT = Plant(P)
KIN = PLANT.dynamics.kin


def _x0(p=(0.08, -0.05, -1.02), qd=(0.6, -0.9, 0.3)) -> np.ndarray:
    return np.concatenate([KIN.inverse(p), qd])


TAU = np.array([-30.0, -5.0, -20.0])


def test_fast_step_equals_reference_step() -> None:
    dist = TriangleWave([15.0, -8.0, 4.0], 1.5, [0.0, 1.0, 2.0])
    fast = Plant(P, disturbance=dist)
    ref = Plant(P, disturbance=dist, use_fast=False)
    x = _x0()
    for k in range(5):
        a, b = fast.step(0.01 * k, x, TAU), ref.step(0.01 * k, x, TAU)
        assert np.max(np.abs(a - b)) < 1e-12
        x = a
    assert fast.f(0.3, x, TAU) == pytest.approx(ref.f(0.3, x, TAU), abs=1e-11)


def test_step_matches_an_adaptive_high_order_integrator_of_f() -> None:
    dist = TriangleWave(10.0, 2.0)
    plant = Plant(P, disturbance=dist)
    x0 = _x0()
    sol = solve_ivp(
        plant.f, (0.05, 0.051), x0, method="DOP853", args=(TAU, None), rtol=1e-13, atol=1e-14
    )
    assert plant.step(0.05, x0, TAU) == pytest.approx(sol.y[:, -1], abs=1e-11)


def test_rk4_is_fourth_order() -> None:
    x0 = _x0(qd=(3.0, -4.0, 2.0))
    exact = Plant(P, control_period_s=0.01, substeps=400).step(0.0, x0, TAU)
    err = [
        np.max(np.abs(Plant(P, control_period_s=0.01, substeps=n).step(0.0, x0, TAU) - exact))
        for n in (1, 2, 4)
    ]
    ratios = [err[0] / err[1], err[1] / err[2]]
    assert all(12.0 < r < 20.0 for r in ratios), (err, ratios)


def _drift(params, seconds: float, x0: np.ndarray) -> float:
    """max |E(t) - E(0)| [J] over an unpowered run at 1 ms / 5 substeps."""
    plant = Plant(params, control_period_s=1e-3, substeps=5)
    e0 = plant.energy(x0)
    x, worst = x0, 0.0
    for k in range(int(round(seconds / 1e-3))):
        x = plant.step(k * 1e-3, x, np.zeros(3))
        worst = max(worst, abs(plant.energy(x) - e0))
    return worst


def test_energy_is_conserved_without_torque_and_friction(
    capsys: pytest.CaptureFixture[str],
) -> None:
    # Unpowered, the robot falls out of the workspace into a parallel singularity after about
    # 0.5 s at g = 9.81; so: 0.35 s at full gravity, and 1 s at g = 1 m/s^2 and at g = 0.
    x0 = _x0(p=(0.05, 0.02, -1.0), qd=(0.3, -0.2, 0.1))
    cases = [
        (FRICTIONLESS, 0.35, "g = 9.81, 0.35 s"),
        (FRICTIONLESS.replace(gravity_m_s2=1.0), 1.0, "g = 1.00, 1.00 s"),
        (FRICTIONLESS.replace(gravity_m_s2=0.0), 1.0, "g = 0.00, 1.00 s"),
    ]
    results = []
    for params, seconds, label in cases:
        results.append((label, _drift(params, seconds, x0)))
    with capsys.disabled():
        for label, worst in results:
            print(
                f"\n[energy] RK4 1 ms / 5 substeps, zero torque, no friction, {label}: "
                f"max |E - E0| = {worst:.2e} J"
            )
    for label, worst in results:
        assert worst < 1e-9, (label, worst)


def test_energy_balance_over_a_run_with_torque_and_friction() -> None:
    # E(T) - E(0) = integral of qd . (tau + d - F) dt; the integral by Simpson's rule on the
    # substep grid of a finer plant run
    dist = StepDisturbance([5.0, -5.0, 2.0], start_s=0.0)
    plant = Plant(P, control_period_s=1e-4, substeps=1, disturbance=dist)
    x = _x0()
    e0 = plant.energy(x)
    powers = []
    for k in range(2001):
        t = k * 1e-4
        qd = x[3:]
        powers.append(qd @ (plant.saturate(TAU) + dist.torque(t) - plant.dynamics.friction(qd)))
        if k < 2000:
            x = plant.step(t, x, TAU)
    h = 1e-4
    pw = np.array(powers)
    work = h / 3 * (pw[0] + pw[-1] + 4 * pw[1:-1:2].sum() + 2 * pw[2:-1:2].sum())
    assert plant.energy(x) - e0 == pytest.approx(work, rel=1e-7, abs=1e-8)


def test_torque_is_saturated_and_non_finite_commands_apply_zero() -> None:
    x = _x0()
    lim = P.torque_limit_nm
    a = PLANT.step(0.0, x, [5 * lim, -5 * lim, np.nan])
    b = PLANT.step(0.0, x, [lim, -lim, 0.0])
    assert np.array_equal(a, b)
    assert not np.array_equal(PLANT.step(0.0, x, [0.5 * lim, 0.0, 0.0]), b)
    assert PLANT.saturate([5 * lim, -5 * lim, np.inf]) == pytest.approx([lim, -lim, 0.0])


def test_step_is_pure_and_deterministic() -> None:
    dist = TriangleWave(12.0, 1.0, [0.0, 2.0, 4.0])
    x = _x0()
    x_copy = x.copy()
    one, two = Plant(P, disturbance=dist), Plant(P, disturbance=dist)
    a = one.step(0.25, x, TAU)
    one.step(0.7, a, -TAU)  # unrelated call in between
    assert np.array_equal(one.step(0.25, x, TAU), a)
    assert np.array_equal(two.step(0.25, x, TAU), a)
    assert np.array_equal(x, x_copy)


def test_disturbance_adds_to_the_torque() -> None:
    d = np.array([7.0, -3.0, 11.0])
    x = _x0()
    with_d = Plant(P, disturbance=StepDisturbance(d, start_s=0.0))
    assert with_d.step(0.0, x, TAU) == pytest.approx(PLANT.step(0.0, x, TAU + d), abs=1e-14)
    assert with_d.f(0.0, x, TAU) == pytest.approx(PLANT.f(0.0, x, TAU + d), abs=1e-12)


@pytest.mark.parametrize(
    "dist",
    [
        StepDisturbance([50.0, 0.0, -50.0], 0.6e-3),
        TriangleWave([40.0, -20.0, 10.0], 300.0, [0.0, 1.0, 2.0]),
    ],
)
def test_disturbance_is_read_at_the_rk4_stage_times(dist) -> None:
    # classical RK4 written out on f(t, x, u), which calls d(t) itself
    plant = Plant(P, control_period_s=1e-3, substeps=2, disturbance=dist)
    t0, h = 0.0, 0.5e-3
    y = _x0()
    x0 = y.copy()
    for j in range(2):
        t = t0 + j * h
        k1 = plant.f(t, y, TAU)
        k2 = plant.f(t + h / 2, y + h / 2 * k1, TAU)
        k3 = plant.f(t + h / 2, y + h / 2 * k2, TAU)
        k4 = plant.f(t + h, y + h * k3, TAU)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert plant.step(t0, x0, TAU) == pytest.approx(y, abs=1e-13)


def test_f_has_the_python_control_signature_and_other_params() -> None:
    x = _x0()
    xd = PLANT.f(0.0, x, TAU, None)
    assert xd[:3] == pytest.approx(x[3:])
    assert xd[3:] == pytest.approx(PLANT.dynamics.forward_dynamics(x[:3], x[3:], TAU), abs=1e-11)
    heavy = P.with_payload(3.0)
    assert PLANT.f(0.0, x, TAU, heavy)[3:] == pytest.approx(
        TruthDynamics(heavy).forward_dynamics(x[:3], x[3:], TAU), abs=1e-11
    )


def test_failed_step_returns_nan_and_says_why() -> None:
    x = np.array([0.0, math.pi, 0.0, 0.0, 0.0, 0.0])
    out = PLANT.step(0.0, x, TAU)
    assert out.shape == (6,) and np.all(np.isnan(out))
    assert "cannot be assembled" in PLANT.last_error
    assert np.all(np.isfinite(PLANT.step(0.0, _x0(), TAU)))
    assert PLANT.last_error is None


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [({"control_period_s": 0.0}, "control_period_s"), ({"substeps": 0}, "substeps")],
)
def test_bad_plant_settings_are_refused(kwargs: dict, name: str) -> None:
    with pytest.raises(ConfigError, match=name):
        Plant(P, **kwargs)
