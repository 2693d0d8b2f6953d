"""PID baseline: matched pole placement, discretisation, derivative on measurement, anti-windup,
limits, faults and parameters."""

import math

import numpy as np
import pytest
from scipy.signal import lfilter

from delta_ladrc.errors import ConfigError
from delta_ladrc.pid import Pid, PidParams

B0 = 0.45
H = 1e-3


def run(
    controller,
    n,
    reference=lambda t: (0.0, 0.0, 0.0),
    disturbance=lambda t: 0.0,
    b=B0,
    y0=0.0,
    u0=0.0,
):
    """Double integrator ydd = b (u + d), exact ZOH."""
    y, v = y0, 0.0
    controller.reset(y0, u0)
    ys, us = np.zeros(n), np.zeros(n)
    for k in range(n):
        r, rd, rdd = reference(k * H)
        u = controller.update(y, r, rd, rdd, H)
        ys[k], us[k] = y, u
        a = b * (u + disturbance(k * H))
        y, v = y + v * H + 0.5 * a * H * H, v + a * H
    return ys, us


@pytest.mark.parametrize('w_c, b0', [(40.0, 0.45), (10.0, 2.0), (150.0, 0.3)])
def test_matched_gains_without_filter_put_the_nominal_poles_at_minus_wc(w_c, b0):
    p = PidParams.matched(w_c, b0, derivative_filter_time_s=0.0)
    j_n = 1 / b0
    assert (p.kd_nm_s_rad, p.kp_nm_rad, p.ki_nm_rad_s) == pytest.approx(
        (3 * j_n * w_c, 3 * j_n * w_c**2, j_n * w_c**3), rel=1e-15
    )
    # nominal loop J_n ydd = u, u = kp e + ki int(e) - kd ydot, r = 0; state [y, v, int(e)]
    a = np.array(
        [
            [0.0, 1.0, 0.0],
            [-b0 * p.kp_nm_rad, -b0 * p.kd_nm_s_rad, b0 * p.ki_nm_rad_s],
            [-1.0, 0.0, 0.0],
        ]
    )
    np.testing.assert_allclose(np.poly(a), np.poly([-w_c] * 3), rtol=1e-9)


@pytest.mark.parametrize('w_c, n_filter', [(40.0, 10.0), (40.0, 4.0), (100.0, 20.0)])
def test_matched_gains_with_filter_keep_the_triple_pole(w_c, n_filter):
    tf = 1.0 / (n_filter * w_c)
    p = PidParams.matched(w_c, B0, derivative_filter_time_s=tf)
    kp, ki, kd = p.kp_nm_rad, p.ki_nm_rad_s, p.kd_nm_s_rad
    # state [y, v, int(e), xf], xf = y/(Tf s + 1), D = -(kd/Tf)(y - xf) = -kd s/(Tf s + 1) y
    a = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [-B0 * (kp + kd / tf), 0.0, B0 * ki, B0 * kd / tf],
            [-1.0, 0.0, 0.0, 0.0],
            [1.0 / tf, 0.0, 0.0, -1.0 / tf],
        ]
    )
    expected = np.poly([-w_c, -w_c, -w_c, -(1.0 / tf - 3.0 * w_c)])
    np.testing.assert_allclose(np.poly(a), expected, rtol=1e-9)
    # without the re-placement the same filter moves the poles: the test is sharp
    q = PidParams.matched(w_c, B0, derivative_filter_time_s=0.0)
    a[1, 0] = -B0 * (q.kp_nm_rad + q.kd_nm_s_rad / tf)
    a[1, 2] = B0 * q.ki_nm_rad_s
    a[1, 3] = B0 * q.kd_nm_s_rad / tf
    assert np.max(np.abs(np.poly(a) / expected - 1)) > 1e-3


def test_matched_default_filter_is_a_tenth_of_the_period_of_wc():
    p = PidParams.matched(40.0, B0)
    assert p.derivative_filter_time_s == pytest.approx(1 / 400.0)
    assert p.nominal_inertia_kg_m2 == pytest.approx(1 / B0)
    assert p.acceleration_feedforward is False


def test_discretisation_equals_an_independent_linear_filter():
    """Unsaturated: u = kp e + (u0 + ki h cumsum e) + D, D = backward-Euler filtered -kd dy."""
    p = PidParams(
        kp_nm_rad=500.0,
        ki_nm_rad_s=3000.0,
        kd_nm_s_rad=40.0,
        derivative_filter_time_s=3e-3,
        torque_limit_nm=math.inf,
    )
    rng = np.random.default_rng(11)
    n = 400
    y = np.cumsum(rng.normal(0, 1e-3, n)) + 0.1
    r = 0.1 + 0.05 * np.sin(np.arange(n) * 0.03)
    c = Pid(p)
    y0, u0 = 0.1, 12.0
    c.reset(y0, u0)
    u = np.array([c.update(y[k], r[k], 0.0, 0.0, H) for k in range(n)])
    e = r - y
    dy = np.diff(np.concatenate([[y0], y]))
    tf = p.derivative_filter_time_s
    d = lfilter([-p.kd_nm_s_rad / (tf + H)], [1.0, -tf / (tf + H)], dy)
    expected = p.kp_nm_rad * e + u0 + p.ki_nm_rad_s * H * np.cumsum(e) + d
    np.testing.assert_allclose(u, expected, rtol=1e-10, atol=1e-9)


def test_derivative_acts_on_the_measurement_no_kick_on_a_reference_step():
    c = Pid(PidParams.matched(40.0, B0, torque_limit_nm=math.inf))
    c.reset(0.0)
    u = c.update(0.0, 0.1, 0.0, 0.0, H)
    p = c.params
    assert u == pytest.approx(p.kp_nm_rad * 0.1 + p.ki_nm_rad_s * H * 0.1, rel=1e-12)
    c2 = Pid(p)
    c2.reset(0.0)
    u_meas = c2.update(-0.1, 0.0, 0.0, 0.0, H)  # same error from a measurement step
    kick = -p.kd_nm_s_rad * (-0.1) / (p.derivative_filter_time_s + H)
    assert u_meas == pytest.approx(u + kick, rel=1e-12)


def test_integral_action_rejects_a_constant_disturbance():
    ys, _ = run(
        Pid(PidParams.matched(40.0, B0)), 3000, disturbance=lambda t: 20.0 if t >= 0.2 else 0.0
    )
    assert np.max(np.abs(ys)) > 1e-3
    assert np.max(np.abs(ys[-200:])) < 1e-7


class NoAntiWindupPid(Pid):
    """Test-only variant: integrates unconditionally (the pitfall the production code avoids)."""

    __slots__ = ()

    def update(
        self, position_rad, ref_position_rad, ref_velocity_rad_s, ref_acceleration_rad_s2, dt_s
    ):
        e = ref_position_rad - position_rad
        d = (self._tf * self._d - self._kd * (position_rad - self._y_prev)) / (self._tf + dt_s)
        self._i += self._ki * dt_s * e
        self._d, self._y_prev = d, position_rad
        self._u = self._limit_command(self._kp * e + self._i + d, self._u, dt_s)
        return self._u


def test_conditional_integration_prevents_windup():
    """1 rad step with 300 N m: 242 saturated steps. Measured overshoot with conditional
    integration 37 % (the unsaturated loop's own overshoot, from the PI zero at -w_c/3, is
    25 %); integrating through the saturation: 3600 %."""
    p = PidParams.matched(40.0, B0)
    step = lambda t: (1.0, 0.0, 0.0)  # noqa: E731 - one-line reference signal for run()
    ys, us = run(Pid(p), 3000, step)
    ys_wind, _ = run(NoAntiWindupPid(p), 3000, step)
    assert np.sum(np.abs(us) >= 300.0) > 100
    assert np.max(np.abs(us)) <= 300.0
    over, over_wind = np.max(ys) - 1.0, np.max(ys_wind) - 1.0
    assert over < 0.45
    assert over_wind > 10 * over
    assert abs(ys[-1] - 1.0) < 1e-4


def test_rate_limit_and_torque_limit():
    rng = np.random.default_rng(5)
    c = Pid(PidParams.matched(40.0, B0, torque_limit_nm=100.0, rate_limit_nm_s=3e4))
    c.reset(0.0)
    u_prev = 0.0
    for _ in range(3000):
        u = c.update(rng.uniform(-1, 1), rng.uniform(-1, 1), 0.0, 0.0, H)
        assert abs(u) <= 100.0
        assert abs(u - u_prev) <= 3e4 * H * (1 + 1e-12)
        u_prev = u


def test_acceleration_feedforward_is_off_by_default_and_adds_jn_rddot_when_on():
    off = Pid(PidParams.matched(40.0, B0))
    on = Pid(PidParams.matched(40.0, B0, acceleration_feedforward=True))
    for c in (off, on):
        c.reset(0.0)
    u_off = off.update(0.0, 0.0, 0.0, 50.0, H)
    u_on = on.update(0.0, 0.0, 0.0, 50.0, H)
    assert u_off == 0.0
    assert u_on == pytest.approx(50.0 / B0, rel=1e-12)


def test_bumpless_reset_and_hold():
    ys, us = run(
        Pid(PidParams.matched(40.0, B0)),
        1000,
        lambda t: (0.2, 0.0, 0.0),
        lambda t: -19.0,
        y0=0.2,
        u0=19.0,
    )
    assert np.max(np.abs(ys - 0.2)) < 1e-12
    np.testing.assert_allclose(us, 19.0, rtol=1e-12)


def test_faults_hold_the_command_and_never_raise():
    c = Pid(PidParams.matched(40.0, B0))
    c.reset(0.0)
    u1 = c.update(0.0, 0.1, 0.0, 0.0, H)
    i1 = c.integral_nm
    for args, why in [
        ((math.nan, 0.1, 0.0, 0.0, H), 'non-finite measurement'),
        ((0.0, math.inf, 0.0, 0.0, H), 'non-finite reference'),
        ((0.0, 0.1, 0.0, math.nan, H), 'non-finite reference'),
        ((0.0, 0.1, 0.0, 0.0, 0.0), 'invalid dt'),
        ((0.0, 0.1, 0.0, 0.0, math.nan), 'invalid dt'),
        ((None, 0.1, 0.0, 0.0, H), 'invalid input'),
    ]:
        assert c.update(*args) == u1
        assert c.fault == why
        assert c.integral_nm == i1
    assert c.fault_count == 6
    c.update(0.0, 0.1, 0.0, 0.0, H)
    assert c.fault is None
    fresh = Pid(PidParams.matched(40.0, B0, torque_limit_nm=math.inf))
    u = fresh.update(0.05, 0.1, 0.0, 0.0, H)  # no reset: starts from the first measurement
    assert u == pytest.approx(
        fresh.params.kp_nm_rad * 0.05 + fresh.params.ki_nm_rad_s * H * 0.05, rel=1e-12
    )


@pytest.mark.parametrize(
    'field, value',
    [
        ('kp_nm_rad', 0.0),
        ('kp_nm_rad', -1.0),
        ('kp_nm_rad', math.nan),
        ('kp_nm_rad', math.inf),
        ('ki_nm_rad_s', -1.0),
        ('kd_nm_s_rad', -1.0),
        ('derivative_filter_time_s', -1e-3),
        ('torque_limit_nm', 0.0),
        ('torque_limit_nm', math.nan),
        ('rate_limit_nm_s', -5.0),
        ('acceleration_feedforward', 1),
        ('nominal_inertia_kg_m2', -1.0),
    ],
)
def test_pid_parameters_refused_with_the_field_named(field, value):
    with pytest.raises(ConfigError, match=field):
        PidParams(**({'kp_nm_rad': 100.0} | {field: value}))


def test_feedforward_needs_the_nominal_inertia():
    with pytest.raises(ConfigError, match='nominal_inertia_kg_m2'):
        PidParams(kp_nm_rad=100.0, acceleration_feedforward=True)


@pytest.mark.parametrize(
    'kwargs, field',
    [
        (dict(controller_bandwidth_rad_s=0.0), 'controller_bandwidth_rad_s'),
        (dict(controller_bandwidth_rad_s=-3.0), 'controller_bandwidth_rad_s'),
        (dict(b0=0.0), 'b0'),
        (dict(b0=-0.45), 'b0'),
        (dict(derivative_filter_time_s=1 / 120.0), 'derivative_filter_time_s'),
        (dict(derivative_filter_time_s=-1.0), 'derivative_filter_time_s'),
    ],
)
def test_matched_refuses_bad_values(kwargs, field):
    args = dict(controller_bandwidth_rad_s=40.0, b0=B0) | kwargs
    with pytest.raises(ConfigError, match=field):
        PidParams.matched(**args)


def test_velocity_feedforward_discretisation_and_tracking():
    """D on (rdot - ydot): equals the lfilter form with input rdot h - dy; tracks a 1 Hz sine
    ~15x better than derivative on the measurement (measured 15.75 -> 1.08 mrad rms), and with
    acceleration feedforward too 0.05 mrad."""
    p = PidParams(
        kp_nm_rad=500.0,
        ki_nm_rad_s=3000.0,
        kd_nm_s_rad=40.0,
        derivative_filter_time_s=3e-3,
        torque_limit_nm=math.inf,
        velocity_feedforward=True,
    )
    rng = np.random.default_rng(12)
    n = 300
    y = np.cumsum(rng.normal(0, 1e-3, n))
    r = 0.05 * np.sin(np.arange(n) * 0.02)
    rd = rng.normal(0, 0.5, n)
    c = Pid(p)
    c.reset(0.0)
    u = np.array([c.update(y[k], r[k], rd[k], 0.0, H) for k in range(n)])
    tf = p.derivative_filter_time_s
    x = rd * H - np.diff(np.concatenate([[0.0], y]))
    d = lfilter([p.kd_nm_s_rad / (tf + H)], [1.0, -tf / (tf + H)], x)
    e = r - y
    np.testing.assert_allclose(
        u, p.kp_nm_rad * e + p.ki_nm_rad_s * H * np.cumsum(e) + d, rtol=1e-10, atol=1e-9
    )
    w = 2 * math.pi

    def sine(t):
        return (
            0.3 * math.sin(w * t),
            0.3 * w * math.cos(w * t),
            -0.3 * w * w * math.sin(w * t),
        )

    ref = np.array([sine(k * H)[0] for k in range(3000)])
    rms = {}
    for vff, aff in [(False, False), (True, False), (True, True)]:
        ys, _ = run(
            Pid(
                PidParams.matched(40.0, B0, velocity_feedforward=vff, acceleration_feedforward=aff)
            ),
            3000,
            sine,
        )
        rms[vff, aff] = np.sqrt(np.mean((ref - ys)[1000:] ** 2))
    assert rms[False, False] > 0.015
    assert rms[True, False] < rms[False, False] / 10
    assert rms[True, True] < 1e-4
    with pytest.raises(ConfigError, match='velocity_feedforward'):
        PidParams(kp_nm_rad=1.0, velocity_feedforward='on')
