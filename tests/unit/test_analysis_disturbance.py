"""delta_analysis.disturbance: the true total disturbance against inverse dynamics and an
analytic holding case; the estimate numbers against constructed estimates with a known bias and
delay; the lag of a triple-pole observer filter against its 3 / w_o group delay."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from delta_analysis.disturbance import (
    DISTURBANCE_KEYS,
    disturbance_metrics,
    estimate_lag_steps,
    total_disturbance_torque,
)
from delta_sim.dynamics import TruthDynamics
from delta_sim.params import default_robot_params

B0 = np.array([0.5, 0.45, 0.55])


@pytest.fixture(scope="module")
def dyn():
    return TruthDynamics(default_robot_params().with_payload(2.0))


def _states(n, seed):
    rng = np.random.default_rng(seed)
    return (
        rng.uniform(0.1, 0.7, (n, 3)),
        rng.uniform(-2.0, 2.0, (n, 3)),
        rng.uniform(-80.0, 80.0, (n, 3)),
        rng.uniform(-15.0, 15.0, (n, 3)),
    )


@pytest.mark.parametrize("use_fast", [True, False])
def test_total_satisfies_inverse_dynamics(dyn, use_fast):
    q, qd, u, d = _states(40, 1)
    total = total_disturbance_torque(dyn, q, qd, u, d, B0, use_fast=use_fast)
    for k in range(len(q)):
        # qdd = f + b0 u with f = b0 * total: inverse dynamics must give back u + d
        qdd = B0 * (total[k] + u[k])
        np.testing.assert_allclose(
            dyn.inverse_dynamics(q[k], qd[k], qdd), u[k] + d[k], rtol=0, atol=1e-9
        )


def test_fast_and_reference_paths_agree(dyn):
    q, qd, u, d = _states(200, 2)
    fast = total_disturbance_torque(dyn, q, qd, u, d, B0, use_fast=True)
    slow = total_disturbance_torque(dyn, q, qd, u, d, B0, use_fast=False)
    np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-9)


def test_holding_torque_at_rest_leaves_minus_the_holding_torque(dyn):
    # at rest with u = G(q) (no friction at qd = 0) and no disturbance, qdd = 0: f/b0 = -u
    q = np.array([[0.3, 0.4, 0.5], [0.1, 0.6, 0.2]])
    qd = np.zeros_like(q)
    u = np.array([dyn.gravity(row) + dyn.friction(np.zeros(3)) for row in q])
    total = total_disturbance_torque(dyn, q, qd, u, np.zeros_like(q), B0)
    np.testing.assert_allclose(total, -u, rtol=0, atol=1e-9)
    assert np.all(np.abs(u) > 5.0)  # a real holding torque, not a trivial zero


def test_injected_disturbance_enters_as_m_inverse_d(dyn):
    q, qd, u, _ = _states(5, 3)
    d = np.tile([7.0, -4.0, 2.0], (5, 1))
    with_d = total_disturbance_torque(dyn, q, qd, u, d, B0)
    without = total_disturbance_torque(dyn, q, qd, u, np.zeros_like(d), B0)
    for k in range(5):
        expected = np.linalg.solve(dyn.mass_matrix(q[k]), d[k]) / B0
        np.testing.assert_allclose(with_d[k] - without[k], expected, rtol=0, atol=1e-9)


def test_non_finite_rows_give_nan_and_unrecorded_disturbance_counts_as_zero(dyn):
    q, qd, u, d = _states(4, 4)
    q[1, 0] = np.nan
    d[2] = np.nan
    total = total_disturbance_torque(dyn, q, qd, u, d, B0)
    assert np.all(np.isnan(total[1])) and np.all(np.isfinite(total[[0, 2, 3]]))
    zero = total_disturbance_torque(dyn, q[2:3], qd[2:3], u[2:3], np.zeros((1, 3)), B0)
    np.testing.assert_array_equal(total[2], zero[0])


def _waves(n=3001, h=1e-3):
    t = np.arange(n) * h
    total = 20.0 + 10.0 * np.sin(2 * np.pi * 2.0 * t[:, None] + np.array([0.0, 1.0, 2.0]))
    injected = 5.0 * np.sign(np.sin(2 * np.pi * 1.5 * t))[:, None] * np.ones(3)
    return t, total, injected


def test_metrics_of_a_biased_delayed_estimate():
    t, total, injected = _waves()
    lag, bias = 7, np.array([0.5, -1.0, 2.0])
    estimate = np.full_like(total, np.nan)
    estimate[lag:] = total[:-lag] + bias
    m = disturbance_metrics(t, estimate, injected, total, settle_s=0.5)
    w = t >= 0.5
    assert set(DISTURBANCE_KEYS) <= set(m)
    assert m["disturbance_estimate_lag_ms"] == pytest.approx(7.0, abs=1e-9)
    assert m["disturbance_estimate_vs_total_lagged_rms_nm"] == pytest.approx(
        math.sqrt(np.mean(bias**2)), rel=1e-12
    )
    assert m["per_joint"]["disturbance_estimate_vs_total_lagged_rms_nm"] == pytest.approx(
        np.abs(bias), rel=1e-12
    )
    diff = estimate[w] - total[w]
    assert m["disturbance_estimate_vs_total_rms_nm"] == pytest.approx(
        math.sqrt(np.mean(diff**2)), rel=1e-12
    )
    assert m["disturbance_estimate_vs_total_max_nm"] == pytest.approx(np.max(np.abs(diff)))
    diff = estimate[w] - injected[w]
    assert m["disturbance_estimate_vs_injected_rms_nm"] == pytest.approx(
        math.sqrt(np.mean(diff**2)), rel=1e-12
    )
    assert m["disturbance_injected_rms_nm"] == pytest.approx(5.0, rel=1e-12)
    assert m["disturbance_total_rms_nm"] == pytest.approx(
        math.sqrt(np.mean(total[w] ** 2)), rel=1e-12
    )


def test_estimate_equal_to_total_plus_constant_gravity():
    # (a) measures the distance to the injected torque only: a 20 N m "gravity" in the total
    # makes it 20 N m although the estimate is perfect, and (b) is 0
    t, _, injected = _waves()
    total = injected + 20.0
    m = disturbance_metrics(t, total.copy(), injected, total, settle_s=0.0)
    assert m["disturbance_estimate_vs_injected_rms_nm"] == pytest.approx(20.0, rel=1e-12)
    assert m["disturbance_estimate_vs_total_rms_nm"] == 0.0
    assert m["disturbance_estimate_lag_ms"] == 0.0


def test_without_estimate_only_the_injected_numbers():
    t, total, injected = _waves()
    m = disturbance_metrics(t, None, injected, None, settle_s=1.0)
    assert m["disturbance_injected_rms_nm"] == pytest.approx(5.0, rel=1e-12)
    for key in DISTURBANCE_KEYS[1:]:
        assert math.isnan(m[key]), key


@pytest.mark.parametrize("w_o", [100.0, 200.0, 400.0])
def test_lag_of_a_triple_pole_observer_is_three_over_w_o(w_o):
    # z3 = w_o^3 / (s + w_o)^3 f: group delay 3/w_o at low frequency (15 ms at 200 rad/s)
    h = 1e-3
    t = np.arange(6001) * h
    f = 10.0 * np.sin(2 * np.pi * 0.5 * t) + 4.0 * np.sin(2 * np.pi * 0.8 * t + 1.0)
    filt = signal.lti([w_o**3], np.poly([-w_o] * 3))
    _, z, _ = signal.lsim(filt, f, t)
    lag, rms, _ = estimate_lag_steps(
        np.tile(z[:, None], 3), np.tile(f[:, None], 3), start=1000, max_lag=100
    )
    assert abs(lag * h - 3.0 / w_o) <= 1.0e-3
    assert rms < 0.02 * 10.0
