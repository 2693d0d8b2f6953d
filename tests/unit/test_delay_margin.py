"""Delay margin of the sampled joint loop (``delta_ladrc.tuning.nominal_delay_margin``), checked
against direct simulation with the controller classes themselves.

Independent computation: ``simulate_joint_loop`` runs the real ``Ladrc`` / ``Pid`` on the exact
ZOH plant with a queue of commands (a command of step k applied at step k + d); no closed-loop
matrix is involved. At the margin d the loop must decay, at d + 1 it must grow. The PID
matrix with delay is checked step by step against the Pid class the same way.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import cont2discrete

from delta_ladrc.errors import ConfigError
from delta_ladrc.ladrc import Ladrc, LadrcParams
from delta_ladrc.pid import Pid, PidParams
from delta_ladrc.tune import main as tune_main
from delta_ladrc.tuning import (
    delay_margin,
    nominal_delay_margin,
    pid_discrete_closed_loop,
    simulate_joint_loop,
    spectral_radius,
)

H = 1e-3
K0 = 0.45


def ladrc(w_c: float, w_o: float, b0: float = K0) -> Ladrc:
    return Ladrc(
        LadrcParams(
            w_c, w_o, b0, sample_time_s=H, torque_limit_nm=math.inf, z3_limit_factor=math.inf
        )
    )


def pid_params(w_c: float) -> PidParams:
    return PidParams.matched(w_c, K0, torque_limit_nm=math.inf)


def grows(controller, delay: int, steps: int) -> float:
    """Peak |y| over the last 2000 steps divided by the peak over the 2000 steps around the
    middle of a run from y0 = 10 mrad at rest: > 1 grows, < 1 decays (0: it had decayed
    below 1e-30 rad by the middle, where the ratio would compare round-off)."""
    out = simulate_joint_loop(
        controller, K0, 0.0, 0.0, H, steps, lambda t: (0.0, 0.0, 0.0), y0=0.01,
        delay_samples=delay,
    )  # fmt: skip
    y = np.abs(out["y"])
    mid = steps // 2
    middle = y[mid - 1000 : mid + 1000].max()
    return 0.0 if middle < 1e-30 else float(y[-2000:].max() / middle)


CASES = [
    ("ladrc", (40.0, 200.0), 40000),
    ("ladrc", (40.0, 120.0), 40000),
    ("ladrc", (80.0, 400.0), 40000),
    ("ladrc", (20.0, 200.0), 40000),
    ("pid", (40.0,), 80000),
    ("pid", (20.0,), 80000),
]


@pytest.mark.parametrize("kind, tuning, steps", CASES)
def test_delay_margin_is_where_the_simulated_loop_starts_to_grow(kind, tuning, steps):
    if kind == "ladrc":
        params = LadrcParams(*tuning, K0, sample_time_s=H)
        make = lambda: ladrc(*tuning)  # noqa: E731 - a fresh controller per run
    else:
        params = pid_params(*tuning)
        make = lambda: Pid(params)  # noqa: E731 - a fresh controller per run
    margin = nominal_delay_margin(params, K0, H)
    assert 1 <= margin < 50  # a real margin, found before the search limit
    assert grows(make(), margin, steps) < 1.0
    assert grows(make(), margin + 1, steps) > 1.0
    assert grows(make(), 0, steps) < 1.0


def test_more_observer_bandwidth_or_more_b0_error_costs_delay_margin():
    """Known directions: a faster observer tolerates less delay; a true gain above the design
    b0 (k0/b0 = 2) tolerates less than the nominal one."""
    nominal = nominal_delay_margin(LadrcParams(40.0, 200.0, K0, sample_time_s=H), K0, H)
    fast = nominal_delay_margin(LadrcParams(40.0, 450.0, K0, sample_time_s=H), K0, H)
    high_gain = nominal_delay_margin(LadrcParams(40.0, 200.0, K0, sample_time_s=H), 2 * K0, H)
    assert fast < nominal
    assert high_gain < nominal


@pytest.mark.parametrize("delay", [0, 1, 3])
def test_pid_matrix_with_delay_reproduces_the_pid_class(delay):
    """Plant 0.6/(s^2 + 2 s + 50) discretised by scipy; the Pid class with a queue of commands
    follows X(k+1) = A X(k) from the same initial state."""
    k0, a1, a2 = 0.6, 2.0, 50.0
    ad, bd, *_ = cont2discrete(
        (np.array([[0, 1], [-a2, -a1]]), np.array([[0], [k0]]), np.eye(2), np.zeros((2, 1))),
        H,
        method="zoh",
    )
    params = pid_params(30.0)
    c = Pid(params)
    y0 = 0.02
    c.reset(y0, 0.0)
    x = np.array([y0, 0.0])
    queue = [0.0] * delay
    a = pid_discrete_closed_loop(
        params.kp_nm_rad, params.ki_nm_rad_s, params.kd_nm_s_rad,
        params.derivative_filter_time_s, k0, a1, a2, H, delay,
    )  # fmt: skip
    assert a.shape == (5 + delay, 5 + delay)
    big_x = np.array([y0, 0.0, c.integral_nm, 0.0, y0] + [0.0] * delay)
    for _ in range(300):
        u = c.update(float(x[0]), 0.0, 0.0, 0.0, H)
        queue.append(u)
        x = ad @ x + bd[:, 0] * queue.pop(0)
        big_x = a @ big_x
        np.testing.assert_allclose(big_x[:2], x, rtol=1e-9, atol=1e-12)
        if delay:
            assert big_x[5] == pytest.approx(u, rel=1e-9, abs=1e-9)


def test_pid_matrix_without_delay_is_unchanged():
    p = pid_params(40.0)
    args = (p.kp_nm_rad, p.ki_nm_rad_s, p.kd_nm_s_rad, p.derivative_filter_time_s, K0, 0, 0, H)
    assert np.array_equal(pid_discrete_closed_loop(*args), pid_discrete_closed_loop(*args, 0))
    assert spectral_radius(pid_discrete_closed_loop(*args)) < 1.0


def test_delay_margin_search_rules():
    assert delay_margin(lambda d: d < 4) == 3
    assert delay_margin(lambda d: False) == -1
    assert delay_margin(lambda d: True, max_samples=10) == 10
    assert delay_margin(lambda d: d != 2) == 1  # the first unstable delay ends the margin
    with pytest.raises(ConfigError, match="max_samples"):
        delay_margin(lambda d: True, max_samples=-1)


def test_tune_reports_the_delay_margin(capsys):
    assert tune_main(["--wc", "40", "--wo", "200", "--b0", "0.45"]) == 0
    out = capsys.readouterr().out
    margin = nominal_delay_margin(LadrcParams(40.0, 200.0, 0.45, sample_time_s=H), 0.45, H)
    assert f"Delay margin of the sampled loop (input delay it tolerates, k0/b0 as given): " \
        f"{margin} sample(s) = {margin:g} ms; unstable at {margin + 1}" in out  # fmt: skip
