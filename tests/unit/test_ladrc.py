"""LADRC joint controller: gains, law, loop order, tracking, disturbance rejection, limits,
faults, parameters and the shipped configuration."""

import math
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml

from delta_ladrc.errors import ConfigError, ObserverTooFastWarning
from delta_ladrc.ladrc import Ladrc, LadrcParams, b0_from_inertia, controller_gains, ladrc_law

B0 = 0.45
H = 1e-3
REPO = Path(__file__).resolve().parents[2]


# ----------------------------------------------------------------------------- helpers


class ReferenceLadrc:
    """Independent LADRC from the matrices of docs/model.md 5 (numpy, written for the tests).

    ``order='wrong'`` computes u from the previous estimate before the observer takes y(k);
    ``feed='raw'`` feeds the observer the unsaturated command (the windup pitfall).
    """

    def __init__(
        self, w_c, w_o, b0, h, limit=math.inf, rate=0.0, ff=True, order='correct', feed='applied'
    ):
        beta, zc = math.exp(-w_o * h), math.exp(-w_c * h)
        self.ad = np.array([[1, h, h * h / 2], [0, 1, h], [0, 0, 1]])
        self.bd = b0 * np.array([h * h / 2, h, 0])
        self.l = np.array(
            [1 - beta**3, 1.5 / h * (1 - beta) ** 2 * (1 + beta), (1 - beta) ** 3 / h**2]
        )
        self.kp, self.kd = (1 - zc) ** 2 / h**2, (1 - zc) * (3 + zc) / (2 * h)
        self.b0, self.h, self.limit, self.rate, self.ff = b0, h, limit, rate, ff
        self.order, self.feed = order, feed

    def reset(self, y, u0=0.0):
        self.z = np.array([y, 0.0, -self.b0 * u0])
        self.u = self.u_fb = u0

    def observe(self, y):
        p = self.ad @ self.z + self.bd * self.u_fb
        self.z = p + self.l * (y - p[0])

    def update(self, y, r, rd, rdd, dt):
        if self.order == 'correct':
            self.observe(y)
        z1, z2, z3 = self.z
        raw = (self.kp * (r - z1) + self.kd * (rd - z2) + (rdd if self.ff else 0.0) - z3) / self.b0
        if self.order == 'wrong':
            self.observe(y)
        u = raw
        if self.rate > 0:
            u = float(np.clip(u, self.u - self.rate * dt, self.u + self.rate * dt))
        u = float(np.clip(u, -self.limit, self.limit))
        self.u = u
        self.u_fb = u if self.feed == 'applied' else raw
        return u

    @property
    def observer_state(self):
        return tuple(self.z)


def run(
    controller,
    n,
    reference=lambda t: (0.0, 0.0, 0.0),
    disturbance=lambda t: 0.0,
    b=B0,
    y0=0.0,
    u0=0.0,
    h=H,
    glitch=None,
):
    """Double integrator ydd = b (u + d), simulated exactly (ZOH) at the sample instants."""
    y, v = y0, 0.0
    controller.reset(y0, u0)
    out = {k: np.zeros(n) for k in ('t', 'y', 'r', 'u', 'z3')}
    for k in range(n):
        t = k * h
        r, rd, rdd = reference(t)
        meas = y + (glitch(k) if glitch else 0.0)
        u = controller.update(meas, r, rd, rdd, h)
        out['t'][k], out['y'][k], out['r'][k], out['u'][k] = t, y, r, u
        out['z3'][k] = controller.observer_state[2]
        a = b * (u + disturbance(t))
        y, v = y + v * h + 0.5 * a * h * h, v + a * h
    return out


def ladrc(w_c=40.0, w_o=200.0, **kw):
    return Ladrc(LadrcParams(w_c, w_o, kw.pop('b0', B0), **kw))


# ----------------------------------------------------------------------------- gains and law


@pytest.mark.parametrize(
    'w_c, h', [(40.0, 1e-3), (10.0, 1e-3), (300.0, 1e-3), (900.0, 1e-3), (60.0, 5e-4), (5.0, 0.02)]
)
def test_exact_discrete_gains_place_the_double_integrator_poles_at_exp_minus_wc_h(w_c, h):
    """Perfect state knowledge, x(k+1) = A x + B b0 u, u = -(kp x1 + kd x2)/b0."""
    kp, kd = controller_gains(w_c, h, 'discrete')
    a = np.array([[1.0, h], [0.0, 1.0]])
    b = np.array([[h * h / 2], [h]])
    closed = a - b @ np.array([[kp, kd]])
    zc = math.exp(-w_c * h)
    np.testing.assert_allclose(np.poly(closed), [1.0, -2 * zc, zc * zc], rtol=0, atol=1e-9)


def test_quasi_continuous_gains_are_the_bandwidth_formulas_and_not_exact():
    assert controller_gains(40.0, H, 'quasi_continuous') == (1600.0, 80.0)
    kp, kd = controller_gains(40.0, H, 'quasi_continuous')
    a = np.array([[1.0, H], [0.0, 1.0]])
    b = np.array([[H * H / 2], [H]])
    zc = math.exp(-40.0 * H)
    err = np.max(np.abs(np.poly(a - b @ np.array([[kp, kd]])) - [1, -2 * zc, zc * zc]))
    assert err > 1e-6  # the exact test above is discriminating
    with pytest.raises(ConfigError, match='gains'):
        controller_gains(40.0, H, 'tustin')


def test_law_formula_with_and_without_acceleration_feedforward():
    args = (0.1, 0.5, 2.0, 1.0, 1.5, 7.0, 100.0, 20.0, 0.5)
    on = ladrc_law(*args, acceleration_feedforward=True)
    off = ladrc_law(*args, acceleration_feedforward=False)
    assert on == pytest.approx((100 * 0.9 + 20 * 1.0 + 7.0 - 2.0) / 0.5, rel=1e-15)
    assert on - off == pytest.approx(7.0 / 0.5, rel=1e-15)


def test_b0_from_inertia():
    assert b0_from_inertia(2.0) == 0.5
    assert b0_from_inertia(1.8) == pytest.approx(1 / 1.8)
    for bad in (0.0, -2.0, math.nan, math.inf):
        with pytest.raises(ConfigError, match='inertia_kg_m2'):
            b0_from_inertia(bad)


# ----------------------------------------------------------------------------- loop order


def scenario_reference(t):
    w = 2 * math.pi
    return 0.3 * math.sin(w * t), 0.3 * w * math.cos(w * t), -0.3 * w * w * math.sin(w * t)


def scenario_disturbance(t):
    return 40.0 if t > 0.25 else 0.0


def test_controller_equals_an_independent_matrix_implementation():
    """Same closed loop (tracking, disturbance, b mismatch, saturation and rate limit)."""
    kw = dict(torque_limit_nm=60.0, rate_limit_nm_s=2e4, z3_limit_factor=math.inf)
    ours = run(ladrc(**kw), 800, scenario_reference, scenario_disturbance, b=0.6)
    ref = run(
        ReferenceLadrc(40.0, 200.0, B0, H, limit=60.0, rate=2e4),
        800,
        scenario_reference,
        scenario_disturbance,
        b=0.6,
    )
    assert np.sum(np.abs(ours['u']) >= 60.0) > 10  # the limits were exercised
    np.testing.assert_allclose(ours['u'], ref['u'], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(ours['z3'], ref['z3'], rtol=1e-9, atol=1e-7)
    wrong = run(
        ReferenceLadrc(40.0, 200.0, B0, H, limit=60.0, rate=2e4, order='wrong'),
        800,
        scenario_reference,
        scenario_disturbance,
        b=0.6,
    )
    assert np.max(np.abs(wrong['u'] - ours['u'])) > 1.0  # the comparison would catch the swap


def test_wrong_order_degrades_disturbance_rejection():
    """Law on the estimate before it has seen y(k): a sample of lag in the loop.

    Measured: peak error after a 20 N m step 1.650 mrad (right order) vs 1.768 mrad (wrong).
    """
    dist = lambda t: 20.0 if t >= 0.2 else 0.0  # noqa: E731 - one-line disturbance signal
    right = run(ReferenceLadrc(40.0, 200.0, B0, H), 1500, disturbance=dist)
    wrong = run(ReferenceLadrc(40.0, 200.0, B0, H, order='wrong'), 1500, disturbance=dist)
    ours = run(ladrc(torque_limit_nm=math.inf), 1500, disturbance=dist)
    peak_right, peak_wrong = np.max(np.abs(right['y'])), np.max(np.abs(wrong['y']))
    assert np.max(np.abs(ours['y'])) == pytest.approx(peak_right, rel=1e-9)
    assert peak_wrong > 1.05 * peak_right
    assert np.sum(np.abs(wrong['y'])) > 1.03 * np.sum(np.abs(right['y']))


# ----------------------------------------------------------------------------- behaviour


def test_disturbance_estimate_and_rejection_in_closed_loop():
    """Constant 20 N m from t = 0.2 s: z3/b0 within 2 % of it by 8/w_o, error then -> 0."""
    w_o = 200.0
    out = run(ladrc(w_o=w_o), 1500, disturbance=lambda t: 20.0 if t >= 0.2 else 0.0)
    k_on = 200
    k_8 = k_on + 1 + int(math.ceil(8.0 / w_o / H))
    est = out['z3'] / B0
    assert np.all(np.abs(est[k_8:] - 20.0) <= 0.02 * 20.0)
    assert np.abs(est[k_on + int(6.0 / w_o / H)] - 20.0) > 0.02 * 20.0  # not settled at 6/w_o
    assert np.max(np.abs(out['y'][-100:])) < 1e-9
    assert np.max(np.abs(out['y'])) < 2e-3


@pytest.mark.parametrize('ff', [True, False])
def test_position_ramp_is_tracked_with_zero_steady_error(ff):
    """r = 0.5 t: rddot = 0, so feedforward changes nothing; the law's kd rdot does the work."""
    out = run(ladrc(acceleration_feedforward=ff), 1000, lambda t: (0.5 * t, 0.5, 0.0))
    assert np.max(np.abs(out['r'][-200:] - out['y'][-200:])) < 1e-9


def test_constant_acceleration_reference_error_with_and_without_feedforward():
    """r = a t^2 / 2: with rddot fed forward the error vanishes; without it the estimate of the
    (zero) total disturbance cannot help and e_ss = a / kp exactly."""
    a = 10.0
    ref = lambda t: (0.5 * a * t * t, a * t, a)  # noqa: E731 - one-line reference signal
    on = run(ladrc(acceleration_feedforward=True), 1000, ref)
    off = run(ladrc(acceleration_feedforward=False), 1000, ref)
    kp = LadrcParams(40.0, 200.0, B0).kp
    e_on = on['r'] - on['y']
    e_off = off['r'] - off['y']
    assert np.max(np.abs(e_on[-200:])) < 1e-9
    np.testing.assert_allclose(e_off[-200:], a / kp, rtol=1e-6)  # 6.5 mrad
    assert a / kp > 6e-3


def test_bumpless_start_holds_against_gravity():
    """Holding torque 19 N m: reset with it, the joint does not move; reset with 0 it sags."""
    gravity = lambda t: -19.0  # noqa: E731 - one-line disturbance signal for run()
    c = ladrc()
    c.reset(0.2, 19.0)
    assert c.observer_state == (0.2, 0.0, -B0 * 19.0)
    assert c.update(0.2, 0.2, 0.0, 0.0, H) == 19.0
    held = run(ladrc(), 1000, lambda t: (0.2, 0.0, 0.0), gravity, y0=0.2, u0=19.0)
    assert np.max(np.abs(held['y'] - 0.2)) < 1e-12
    np.testing.assert_allclose(held['u'], 19.0, rtol=1e-12)
    sag = run(ladrc(), 1000, lambda t: (0.2, 0.0, 0.0), gravity, y0=0.2, u0=0.0)
    assert np.max(np.abs(sag['y'] - 0.2)) > 1e-3


def test_update_without_reset_starts_from_the_first_measurement():
    c = ladrc()
    u = c.update(0.3, 0.35, 0.0, 0.0, H)
    kp = LadrcParams(40.0, 200.0, B0).kp
    assert c.observer_state == (0.3, 0.0, 0.0)
    assert u == pytest.approx(kp * 0.05 / B0, rel=1e-12)


# ----------------------------------------------------------------------------- limits


def test_command_never_exceeds_the_torque_limit_or_the_rate_limit():
    rng = np.random.default_rng(7)
    c = ladrc(torque_limit_nm=150.0, rate_limit_nm_s=5e4)
    c.reset(0.0)
    y, v, u_prev = 0.0, 0.0, 0.0
    for _ in range(5000):
        u = c.update(y, rng.uniform(-3, 3), rng.uniform(-50, 50), rng.uniform(-1e4, 1e4), H)
        assert abs(u) <= 150.0
        assert abs(u - u_prev) <= 5e4 * H * (1 + 1e-12)
        a = B0 * (u + rng.uniform(-400, 400))
        y, v = y + v * H + 0.5 * a * H * H, v + a * H
        u_prev = u


def test_observer_fed_the_applied_input_does_not_wind_up():
    """1 rad step, 300 N m limit: ~120 saturated steps. Fed the applied torque the observer
    stays exact (z3 = 0 = the true total disturbance) and there is no overshoot; fed the
    unsaturated command it attributes the missing torque to f and the loop winds up
    (measured overshoot ~24 rad)."""
    step = lambda t: (1.0, 0.0, 0.0)  # noqa: E731 - one-line reference signal for run()
    ours = run(ladrc(z3_limit_factor=math.inf), 1500, step)
    raw = run(ReferenceLadrc(40.0, 200.0, B0, H, limit=300.0, feed='raw'), 1500, step)
    assert np.sum(np.abs(ours['u']) >= 300.0) > 100
    assert np.max(ours['y']) - 1.0 < 1e-6
    assert np.max(np.abs(ours['z3'])) < 1e-6
    assert abs(ours['y'][-1] - 1.0) < 1e-9
    assert np.max(raw['y']) - 1.0 > 1.0
    assert np.max(np.abs(raw['z3'])) > 1e3


def test_rate_limited_command_is_what_the_observer_sees():
    ours = run(ladrc(rate_limit_nm_s=2e4, z3_limit_factor=math.inf), 600, lambda t: (0.2, 0.0, 0.0))
    steps = np.abs(np.diff(ours['u']))
    assert np.max(steps) == pytest.approx(2e4 * H, rel=1e-12)  # the rate limit acted
    assert np.max(np.abs(ours['z3'])) < 1e-6  # and the estimate stayed exact


def test_z3_keeps_tracking_a_disturbance_during_long_saturation():
    """The chosen treatment: no freeze. A 50 N m disturbance arriving while the command is
    saturated is estimated within 2 % by 8/w_o, still during saturation."""
    out = run(ladrc(), 400, lambda t: (1.0, 0.0, 0.0), lambda t: 50.0 if t >= 0.02 else 0.0)
    k = 20 + 1 + int(math.ceil(8.0 / 200.0 / H))
    assert np.all(np.abs(out['u'][: k + 1]) == 300.0)
    assert abs(out['z3'][k] / B0 - 50.0) <= 0.02 * 50.0


def test_z3_clamp_bounds_an_impact_beyond_authority_and_changes_nothing_else():
    """2000 N m for 20 ms (beyond the 300 N m actuator): |z3| <= 2 b0 u_max and the clamp is
    reached, yet the joint trajectory equals the unclamped one (u is saturated while they
    differ). Within authority (250 N m) the clamp never acts: identical to the last bit."""
    impact = lambda t: 2000.0 if 0.2 <= t < 0.22 else 0.0  # noqa: E731 - one-line disturbance
    clamped = run(ladrc(z3_limit_factor=2.0), 2000, disturbance=impact)
    tight = run(ladrc(z3_limit_factor=1.0), 2000, disturbance=impact)
    free = run(ladrc(z3_limit_factor=math.inf), 2000, disturbance=impact)
    bound = 2.0 * B0 * 300.0
    assert np.max(np.abs(clamped['z3'])) == pytest.approx(bound, rel=1e-12)
    assert np.max(np.abs(free['z3'])) > 2.5 * bound
    np.testing.assert_allclose(clamped['y'], free['y'], rtol=0, atol=1e-9)
    np.testing.assert_allclose(tight['y'], free['y'], rtol=0, atol=1e-9)
    within = lambda t: 250.0 if 0.2 <= t < 0.5 else 0.0  # noqa: E731 - one-line disturbance
    a = run(ladrc(z3_limit_factor=2.0), 1000, disturbance=within)
    b = run(ladrc(z3_limit_factor=math.inf), 1000, disturbance=within)
    np.testing.assert_array_equal(a['u'], b['u'])


# ----------------------------------------------------------------------------- faults and dt


def test_non_finite_measurement_holds_the_command_and_predicts_the_observer():
    c = ladrc()
    c.reset(0.0)
    u1 = c.update(0.0, 0.1, 0.0, 0.0, H)
    z_before = np.array(c.observer_state)
    assert c.update(math.nan, 0.1, 0.0, 0.0, H) == u1
    assert c.fault == 'non-finite measurement'
    ad = np.array([[1, H, H * H / 2], [0, 1, H], [0, 0, 1]])
    bd = B0 * np.array([H * H / 2, H, 0])
    np.testing.assert_allclose(c.observer_state, ad @ z_before + bd * u1, rtol=1e-14)
    assert c.update(math.inf, 0.1, 0.0, 0.0, H) == u1
    assert c.fault_count == 2
    u3 = c.update(0.0, 0.1, 0.0, 0.0, H)
    assert c.fault is None and math.isfinite(u3)


@pytest.mark.parametrize(
    'bad', [(0.0, math.nan, 0.0, 0.0), (0.0, 0.1, math.inf, 0.0), (0.0, 0.1, 0.0, -math.inf)]
)
def test_non_finite_reference_holds_the_command(bad):
    c = ladrc()
    c.reset(0.0)
    u1 = c.update(0.0, 0.1, 0.0, 0.0, H)
    assert c.update(*bad, H) == u1
    assert c.fault == 'non-finite reference'


@pytest.mark.parametrize('dt', [0.0, -1e-3, math.nan, math.inf])
def test_invalid_dt_holds_everything(dt):
    c = ladrc()
    c.reset(0.0)
    u1 = c.update(0.0, 0.1, 0.0, 0.0, H)
    state = c.observer_state
    assert c.update(0.0, 0.1, 0.0, 0.0, dt) == u1
    assert c.observer_state == state
    assert c.fault == 'invalid dt'


def test_update_never_raises_on_garbage():
    c = ladrc()
    c.reset(0.0)
    u1 = c.update(0.0, 0.1, 0.0, 0.0, H)
    for args in [
        (None, 0.1, 0.0, 0.0, H),
        ('x', 0.1, 0.0, 0.0, H),
        (0.0, None, 0.0, 0.0, H),
        (0.0, 0.1, 0.0, 0.0, None),
        (1e308, 0.1, 0.0, 0.0, H),
    ]:
        assert c.update(*args) == u1
        assert c.fault is not None
    c2 = ladrc()
    c2.reset(math.nan)
    assert c2.fault is not None
    assert c2.update(math.nan, 0.0, 0.0, 0.0, H) == 0.0
    assert math.isfinite(c2.update(0.1, 0.0, 0.0, 0.0, H))


def test_dt_change_recomputes_the_discretisation():
    """dt = 2 h throughout: identical to a controller built for 2 h; within 1e-9 relative of h
    the configured matrices are kept."""
    a = ladrc()
    b = Ladrc(LadrcParams(40.0, 200.0, B0, sample_time_s=2 * H))
    ref = ReferenceLadrc(40.0, 200.0, B0, 2 * H, limit=300.0)
    for c in (a, b, ref):
        c.reset(0.0)
    for k in range(200):
        y = 0.01 * math.sin(0.05 * k)
        ua, ub, ur = (c.update(y, 0.02, 0.0, 0.0, 2 * H) for c in (a, b, ref))
        assert ua == ub
        assert ua == pytest.approx(ur, rel=1e-9, abs=1e-9)
    assert a.dt_mismatch_count == 200 and b.dt_mismatch_count == 0
    c = ladrc()
    c.reset(0.0)
    c.update(0.0, 0.1, 0.0, 0.0, H * (1 + 1e-10))
    assert c.dt_mismatch_count == 0
    assert c.gains == controller_gains(40.0, H)
    c.update(0.0, 0.1, 0.0, 0.0, H * (1 + 1e-6))
    assert c.dt_mismatch_count == 1
    assert c.gains == controller_gains(40.0, H * (1 + 1e-6))


# ----------------------------------------------------------------------------- parameters

GOOD = dict(controller_bandwidth_rad_s=40.0, observer_bandwidth_rad_s=200.0, b0=B0)


@pytest.mark.parametrize(
    'field, value',
    [
        ('controller_bandwidth_rad_s', 0.0),
        ('controller_bandwidth_rad_s', -40.0),
        ('controller_bandwidth_rad_s', math.nan),
        ('controller_bandwidth_rad_s', math.inf),
        ('controller_bandwidth_rad_s', '40'),
        ('observer_bandwidth_rad_s', 0.0),
        ('observer_bandwidth_rad_s', -1.0),
        ('b0', 0.0),
        ('b0', -0.45),
        ('b0', math.nan),
        ('sample_time_s', 0.0),
        ('sample_time_s', -1e-3),
        ('gains', 'exact'),
        ('acceleration_feedforward', 'yes'),
        ('torque_limit_nm', 0.0),
        ('torque_limit_nm', -300.0),
        ('torque_limit_nm', math.nan),
        ('rate_limit_nm_s', -1.0),
        ('z3_limit_factor', 0.5),
        ('z3_limit_factor', math.nan),
    ],
)
def test_parameters_refused_with_the_field_named(field, value):
    with pytest.raises(ConfigError, match=field):
        LadrcParams(**(GOOD | {field: value}))


@pytest.mark.parametrize('w_c', [1000.0, 1500.0])
def test_quasi_continuous_gains_refused_when_wc_h_reaches_one(w_c):
    with pytest.raises(ConfigError, match='controller_bandwidth_rad_s.*w_c h < 1'):
        LadrcParams(w_c, 3 * w_c, B0, gains='quasi_continuous')
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', ObserverTooFastWarning)
        LadrcParams(w_c, 3 * w_c, B0, gains='discrete')  # exact gains have no such limit
    LadrcParams(999.0, 100.0, B0, gains='quasi_continuous')


def test_observer_too_fast_for_the_sample_time_warns():
    with pytest.warns(ObserverTooFastWarning, match='observer_bandwidth_rad_s'):
        LadrcParams(100.0, 600.0, B0)
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        LadrcParams(100.0, 500.0, B0)  # w_o h = 0.5 exactly: no warning


def test_parameters_are_frozen_and_the_controller_wants_them():
    p = LadrcParams(**GOOD)
    with pytest.raises(AttributeError):
        p.b0 = 1.0
    with pytest.raises(ConfigError, match='params'):
        Ladrc(GOOD)
    assert p.z3_limit == pytest.approx(2.0 * B0 * 300.0)
    assert Ladrc(p).b0 == B0


# ----------------------------------------------------------------------------- configuration


def test_shipped_controllers_yaml_builds_every_joint_and_is_robust():
    from delta_ladrc.factory import build_controller
    from delta_ladrc.tuning import analyse_ladrc

    blocks = yaml.safe_load((REPO / 'config' / 'controllers.yaml').read_text())
    assert set(blocks) == {'/joint1/controller', '/joint2/controller', '/joint3/controller'}
    checked = set()
    for i in (1, 2, 3):
        values = dict(blocks[f'/joint{i}/controller']['ros__parameters'])
        assert values['joint'] == f'joint{i}'
        assert values['b0'] == 0.0  # resolved by the bring-up from the nominal model
        with warnings.catch_warnings():
            warnings.simplefilter('error')
            ctrl = build_controller(values | {'b0': B0})
            pid = build_controller(values | {'b0': B0, 'controller_type': 'pid'})
        assert isinstance(ctrl, Ladrc) and type(pid).__name__ == 'Pid'
        p = ctrl.params
        assert p.observer_bandwidth_rad_s * p.sample_time_s <= 0.5
        if p in checked:
            continue
        checked.add(p)
        # M_ii in 1.8-2.4 kg m^2 around a nominal b0: stable with one sample of delay
        for ratio in (0.75, 1.0, 1.35):
            a = analyse_ladrc(
                p.controller_bandwidth_rad_s,
                p.observer_bandwidth_rad_s,
                p.b0,
                k0=ratio * p.b0,
                sample_time_s=p.sample_time_s,
                gains=p.gains,
                delay_samples=1,
            )
            assert a.stable and a.margins.phase_margin_deg > 35.0


def test_numpy_numbers_are_accepted_and_stored_as_plain_floats():
    p = LadrcParams(np.int64(40), np.float32(200.0), np.float64(B0))
    assert all(
        type(v) is float for v in (p.controller_bandwidth_rad_s, p.observer_bandwidth_rad_s, p.b0)
    )
    assert p.kp == LadrcParams(40.0, 200.0, B0).kp
    with pytest.raises(ConfigError, match='controller_bandwidth_rad_s'):
        LadrcParams(True, 200.0, B0)
