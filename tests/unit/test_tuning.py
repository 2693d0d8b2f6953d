"""Stability analysis: eq. 18 three ways, Routh against numpy.roots, loop margins against
docs/model.md and analytic loops, the sampled loop against the implementation, b0 sweeps."""

import math

import numpy as np
import pytest
import scipy.linalg
from scipy.signal import cont2discrete

from delta_ladrc.errors import ConfigError
from delta_ladrc.ladrc import Ladrc, LadrcParams
from delta_ladrc.pid import PidParams
from delta_ladrc.tuning import (
    _expm,
    analyse_ladrc,
    b0_mismatch_range,
    bandwidth_characteristic_polynomial,
    continuous_eso_gains,
    equivalent_feedback,
    ladrc_characteristic_polynomial,
    ladrc_discrete_closed_loop,
    loop_margins,
    loop_transfer_function,
    pid_characteristic_polynomial,
    routh_array,
    spectral_radius,
    stable_gain_range,
)

H = 1e-3


def continuous_state_matrix(w_c, w_o, b0, k0, a1, a2):
    """Plant [y, v] + continuous ESO [z1, z2, z3] + law, r = 0, written out here."""
    kp, kd = w_c**2, 2 * w_c
    b1, b2, b3 = 3 * w_o, 3 * w_o**2, w_o**3
    k = np.array([0, 0, -kp, -kd, -1.0]) / b0  # u = k . [y, v, z1, z2, z3]
    a = np.zeros((5, 5))
    a[0, 1] = 1
    a[1, :2] = [-a2, -a1]
    a[1] += k0 * k
    a[2] = [b1, 0, -b1, 1, 0]
    a[3] = [b2, 0, -b2, 0, 1]
    a[3] += b0 * k
    a[4] = [b3, 0, -b3, 0, 0]
    return a


def random_plants(rng, n):
    for _ in range(n):
        w_c = 10 ** rng.uniform(0, 3)
        w_o = w_c * 10 ** rng.uniform(-0.3, 1.3)
        b0 = 10 ** rng.uniform(-1, 1)
        k0 = b0 * 10 ** rng.uniform(-2, 2)
        a1 = rng.uniform(-2, 2) * w_c
        a2 = rng.uniform(-2, 2) * w_c**2
        yield w_c, w_o, b0, k0, a1, a2


# ----------------------------------------------------------------------------- eq. 18


def test_eq18_bandwidth_form_and_state_space_agree():
    rng = np.random.default_rng(1)
    for w_c, w_o, b0, k0, a1, a2 in random_plants(rng, 200):
        b1, b2, b3 = continuous_eso_gains(w_o)
        d18 = ladrc_characteristic_polynomial(w_c**2, 2 * w_c, b1, b2, b3, b0, k0, a1, a2)
        bw = bandwidth_characteristic_polynomial(w_c, w_o, k0 / b0, a1, a2)
        ss = np.poly(continuous_state_matrix(w_c, w_o, b0, k0, a1, a2))
        scale = np.abs(np.poly([-w_c] * 2 + [-w_o] * 3)) + np.abs(bw)
        np.testing.assert_allclose(d18 / b0, bw, rtol=0, atol=1e-12 * scale.max())
        assert np.all(np.abs(ss - bw) <= 1e-8 * scale)


@pytest.mark.parametrize('w_c, w_o', [(1.0, 3.0), (40.0, 200.0), (7.0, 70.0)])
def test_nominal_double_integrator_polynomial_is_wc_squared_wo_cubed(w_c, w_o):
    expected = np.poly([-w_c, -w_c, -w_o, -w_o, -w_o])
    np.testing.assert_allclose(
        bandwidth_characteristic_polynomial(w_c, w_o, 1.0), expected, rtol=1e-12
    )


def test_one_plus_c_p_numerator_is_eq18():
    rng = np.random.default_rng(2)
    for w_c, w_o, b0, k0, a1, a2 in random_plants(rng, 50):
        b1, b2, b3 = continuous_eso_gains(w_o)
        cn, cd = equivalent_feedback(w_c**2, 2 * w_c, b1, b2, b3, b0)
        lhs = np.polyadd(np.polymul(cn, [k0]), np.polymul(cd, [1.0, a1, a2]))
        d18 = ladrc_characteristic_polynomial(w_c**2, 2 * w_c, b1, b2, b3, b0, k0, a1, a2)
        np.testing.assert_allclose(lhs, d18, rtol=1e-11, atol=1e-12 * np.abs(d18).max())


# ----------------------------------------------------------------------------- Routh


def verdict_by_roots(coeffs):
    roots = np.roots(coeffs)
    return float(np.max(roots.real)), float(np.max(np.abs(roots)))


def test_routh_verdict_agrees_with_numpy_roots_on_ladrc_loops():
    rng = np.random.default_rng(20)
    counts = {True: 0, False: 0}
    skipped = 0
    for w_c, w_o, b0, k0, a1, a2 in random_plants(rng, 1500):
        coeffs = bandwidth_characteristic_polynomial(w_c, w_o, k0 / b0, a1, a2)
        re_max, mag = verdict_by_roots(coeffs)
        if abs(re_max) <= 1e-7 * mag:  # on the boundary to round-off: no verdict to compare
            skipped += 1
            continue
        result = routh_array(coeffs)
        assert result.stable == (re_max < 0), (w_c, w_o, b0, k0, a1, a2)
        if not (result.zero_first_column or result.zero_row):
            assert result.rhp_roots == int(np.sum(np.roots(coeffs).real > 0))
        counts[result.stable] += 1
    assert counts[True] >= 300 and counts[False] >= 300
    assert skipped < 15


def test_routh_verdict_agrees_with_numpy_roots_on_random_polynomials():
    rng = np.random.default_rng(21)
    counts = {True: 0, False: 0}
    for _ in range(1500):
        degree = int(rng.integers(1, 9))
        if rng.random() < 0.5:  # from random left/right roots, so stable cases are common
            re = -np.abs(rng.normal(1, 1, degree)) * (1 if rng.random() < 0.6 else -1)
            roots = re + 1j * rng.normal(0, 2, degree) * (rng.random(degree) < 0.5)
            roots = np.concatenate([roots, np.conj(roots[roots.imag != 0])])
            coeffs = np.real(np.poly(roots)) * rng.uniform(0.1, 10)
        else:
            coeffs = rng.normal(0, 1, degree + 1) + np.where(rng.random(degree + 1) < 0.7, 2, 0)
        re_max, mag = verdict_by_roots(coeffs)
        if abs(re_max) <= 1e-7 * mag:
            continue
        result = routh_array(coeffs)
        assert result.stable == (re_max < 0), coeffs
        counts[result.stable] += 1
    assert counts[True] >= 300 and counts[False] >= 300


def test_routh_table_entries_are_the_papers_eq20():
    w_c, w_o, b0, k0, a1, a2 = 40.0, 200.0, 0.45, 0.6, 3.0, 20.0
    b1, b2, b3 = continuous_eso_gains(w_o)
    d = ladrc_characteristic_polynomial(w_c**2, 2 * w_c, b1, b2, b3, b0, k0, a1, a2)
    d0, d1, d2, d3, d4, d5 = d
    b31 = (d1 * d2 - d0 * d3) / d1
    b32 = (d1 * d4 - d0 * d5) / d1
    b41 = (b31 * d3 - d1 * b32) / b31
    b51 = (b41 * b32 - b31 * d5) / b41
    t = routh_array(d).table
    np.testing.assert_allclose(t[0], [d0, d2, d4], rtol=1e-14)
    np.testing.assert_allclose(t[1], [d1, d3, d5], rtol=1e-14)
    np.testing.assert_allclose(t[2, :2], [b31, b32], rtol=1e-12)
    np.testing.assert_allclose(t[3, :2], [b41, d5], rtol=1e-12)
    np.testing.assert_allclose([t[4, 0], t[5, 0]], [b51, d5], rtol=1e-12)


@pytest.mark.parametrize(
    'coeffs, stable, rhp, zero_first, zero_row',
    [
        ([1, 2, 3, 4], True, 0, False, False),  # s^1 row: (2*3 - 4)/2 = 1
        ([1, 1, 1, 1], False, 0, False, True),  # (s + 1)(s^2 + 1): roots on j axis
        ([1, 1, 2, 2, 3], False, 2, True, False),  # zero first-column entry, 2 RHP
        ([1, 2, 2, 4, 11, 10], False, 2, True, False),  # textbook epsilon case
        ([1, 0, 3, 0, 2], False, 0, False, True),  # (s^2 + 1)(s^2 + 2)
        ([1, 3, 2, 0], False, 0, False, True),  # root at the origin: aux. a s
        ([-1, -3, -2], True, 0, False, False),  # -(s + 1)(s + 2)
        ([1, -1, 2], False, 2, False, False),
        ([0, 0, 1, 5], True, 0, False, False),  # leading zeros dropped
    ],
)
def test_routh_special_cases(coeffs, stable, rhp, zero_first, zero_row):
    r = routh_array(coeffs)
    assert (r.stable, r.rhp_roots, r.zero_first_column, r.zero_row) == (
        stable,
        rhp,
        zero_first,
        zero_row,
    )
    assert r.stable == (np.max(np.roots(coeffs).real) < -1e-12)


def test_routh_first_example_entry_and_refusals():
    assert routh_array([1, 2, 3, 4]).table[2, 0] == 1.0
    for bad in ([0, 0], [1, math.nan], []):
        with pytest.raises(ConfigError, match='coefficients'):
            routh_array(bad)
    assert 's^3:' in routh_array([1, 2, 3, 4]).format()


# ----------------------------------------------------------------------------- margins


@pytest.mark.parametrize(
    'ratio, pm, ms, crossover', [(3, 36, 1.76, 1.96), (5, 41, 1.62, 2.74), (10, 49, 1.47, 4.49)]
)
@pytest.mark.parametrize('w_c', [1.0, 40.0])
def test_nominal_margins_match_reference(ratio, pm, ms, crossover, w_c):
    m = loop_margins(*loop_transfer_function(w_c, ratio * w_c, 0.45, 0.45))
    assert abs(m.phase_margin_deg - pm) <= 1.0
    assert abs(m.peak_sensitivity - ms) <= 0.02
    assert abs(m.crossover_rad_s / w_c - crossover) <= 0.01
    assert len(m.crossovers_rad_s) == 1
    # conditionally stable: a lower and an upper gain margin
    assert 0.0 < m.lower_gain_margin < 1.0 < m.upper_gain_margin < math.inf
    assert m.lower_gain_margin_rad_s < m.crossover_rad_s < m.upper_gain_margin_rad_s


@pytest.mark.parametrize('ratio', [3, 5, 10])
def test_gain_margins_are_the_routh_stable_range_of_k0_over_b0(ratio):
    m = loop_margins(*loop_transfer_function(1.0, ratio, 1.0, 1.0))
    rng = b0_mismatch_range(1.0, ratio)
    assert rng.nominal_stable
    assert rng.low == pytest.approx(m.lower_gain_margin, rel=1e-5)
    assert rng.high == pytest.approx(m.upper_gain_margin, rel=1e-5)
    for g, ok in [
        (0.98 * rng.low, False),
        (1.02 * rng.low, True),
        (0.98 * rng.high, True),
        (1.02 * rng.high, False),
    ]:
        roots = np.roots(bandwidth_characteristic_polynomial(1.0, ratio, g))
        assert (np.max(roots.real) < 0) == ok


def test_margins_of_analytic_loops():
    # L = 1/(s (s + 1)): crossover w^2 = (sqrt(5) - 1)/2, PM = 90 - atan(w), no gain margins
    m = loop_margins([1.0], [1.0, 1.0, 0.0])
    w = math.sqrt((math.sqrt(5) - 1) / 2)
    assert m.crossover_rad_s == pytest.approx(w, rel=1e-9)
    assert m.phase_margin_deg == pytest.approx(90 - math.degrees(math.atan(w)), abs=1e-7)
    assert m.upper_gain_margin == math.inf and m.lower_gain_margin == 0.0
    # L = 4/(s + 1)^3: -180 deg at sqrt(3) where |L| = 1/2, so GM = 2
    m = loop_margins([4.0], np.poly([-1, -1, -1]))
    assert m.upper_gain_margin == pytest.approx(2.0, rel=1e-9)
    assert m.upper_gain_margin_rad_s == pytest.approx(math.sqrt(3), rel=1e-9)
    wc = math.sqrt(4 ** (2 / 3) - 1)
    assert m.crossover_rad_s == pytest.approx(wc, rel=1e-9)
    assert m.phase_margin_deg == pytest.approx(180 - 3 * math.degrees(math.atan(wc)), abs=1e-7)
    w = np.logspace(-2, 2, 400001)
    brute = np.max(np.abs(1 / (1 + 4 / (1j * w + 1) ** 3)))
    assert m.peak_sensitivity == pytest.approx(brute, rel=1e-6)


# ----------------------------------------------------------------------------- sampled loop


@pytest.mark.parametrize(
    'w_c, w_o, h', [(40.0, 200.0, 1e-3), (100.0, 300.0, 1e-3), (20.0, 200.0, 5e-4)]
)
def test_nominal_sampled_loop_eigenvalues_are_zc_twice_and_beta_three_times(w_c, w_o, h):
    a = ladrc_discrete_closed_loop(w_c, w_o, 0.45, 0.45, 0.0, 0.0, h)
    zc, beta = math.exp(-w_c * h), math.exp(-w_o * h)
    np.testing.assert_allclose(np.poly(a), np.poly([zc, zc, beta, beta, beta, 0.0]), atol=1e-9)


@pytest.mark.parametrize('delay', [0, 1, 2])
@pytest.mark.parametrize('gains', ['discrete', 'quasi_continuous'])
def test_sampled_loop_matrix_reproduces_the_controller_implementation(delay, gains):
    """Plant 0.6/(s^2 + 2 s + 50) with b0 = 0.45; the Ladrc class on an exact ZOH plant (built
    here with scipy) follows X(k+1) = A X(k) from the same initial state."""
    w_c, w_o, b0, k0, a1, a2 = 30.0, 150.0, 0.45, 0.6, 2.0, 50.0
    ad, bd, *_ = cont2discrete(
        (np.array([[0, 1], [-a2, -a1]]), np.array([[0], [k0]]), np.eye(2), np.zeros((2, 1))),
        H,
        method='zoh',
    )
    y0, v0, u0 = 0.1, -0.5, 5.0
    c = Ladrc(
        LadrcParams(w_c, w_o, b0, gains=gains, torque_limit_nm=math.inf, z3_limit_factor=math.inf)
    )
    c.reset(y0, u0)
    x = np.array([y0, v0])
    queue = [u0] * delay
    a = ladrc_discrete_closed_loop(w_c, w_o, b0, k0, a1, a2, H, gains, delay)
    big_x = np.array([y0, v0, y0, 0.0, -b0 * u0] + [u0] * max(delay, 1))
    for _ in range(400):
        u = c.update(float(x[0]), 0.0, 0.0, 0.0, H)
        queue.append(u)
        x = ad @ x + bd[:, 0] * queue.pop(0)
        big_x = a @ big_x
        np.testing.assert_allclose(big_x[:2], x, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(big_x[2:5], c.observer_state, rtol=1e-9, atol=1e-9)
        assert big_x[5] == pytest.approx(u, rel=1e-9, abs=1e-9)


def test_small_matrix_exponential_matches_scipy():
    rng = np.random.default_rng(4)
    for scale in (1e-4, 0.1, 1.0, 30.0):
        m = rng.normal(0, scale, (3, 3))
        np.testing.assert_allclose(_expm(m), scipy.linalg.expm(m), rtol=1e-11, atol=1e-13)
    m = np.array([[0.0, 1.0, 0.0], [-50.0, -2.0, 0.6], [0.0, 0.0, 0.0]]) * 1e-3
    np.testing.assert_allclose(_expm(m), scipy.linalg.expm(m), rtol=1e-14, atol=1e-17)


def largest_stable_wo_h(ratio, g, delay, gains, upper=3.0):
    """First instability of the sampled loop in w_o h (h = 1 ms), scanned then bisected."""

    def ok(woh):
        return (
            spectral_radius(
                ladrc_discrete_closed_loop(
                    woh / H / ratio, woh / H, 1.0, g, 0.0, 0.0, H, gains, delay
                )
            )
            < 1.0
        )

    grid = np.arange(0.01, upper + 1e-9, 0.01)
    for lo, hi in zip(grid[:-1], grid[1:]):
        if not ok(hi):
            for _ in range(30):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if ok(mid) else (lo, mid)
            return 0.5 * (lo + hi)
    return math.inf


@pytest.mark.parametrize(
    'ratio, g, delay, expected',
    [
        (3, 2.0, 0, 1.44),
        (5, 2.0, 0, 1.95),
        (10, 2.0, 0, math.inf),
        (3, 1.0, 1, 0.85),
        (5, 1.0, 1, 1.15),
        (10, 1.0, 1, 1.78),
        (5, 1.0, 0, math.inf),
        (10, 1.0, 0, math.inf),
    ],
)
def test_sampled_stability_limits_match_reference_with_quasi_continuous_gains(
    ratio, g, delay, expected
):
    """docs/model.md 5's table (largest stable w_o h; > 3 shown as inf) is reproduced with the
    quasi-continuous gains; the exact discrete gains do at least as well."""
    found = largest_stable_wo_h(ratio, g, delay, 'quasi_continuous')
    if math.isinf(expected):
        assert math.isinf(found)
    else:
        assert abs(found - expected) <= 0.01
        assert largest_stable_wo_h(ratio, g, delay, 'discrete') >= found


def test_sampled_gain_range_tends_to_the_continuous_one_for_small_h():
    cont = b0_mismatch_range(40.0, 200.0)
    fine = b0_mismatch_range(40.0, 200.0, sample_time_s=1e-5)
    coarse = b0_mismatch_range(40.0, 200.0, sample_time_s=1e-3, delay_samples=1)
    assert fine.low == pytest.approx(cont.low, rel=0.01)
    assert fine.high == pytest.approx(cont.high, rel=0.01)
    assert coarse.high < 0.7 * cont.high  # a sample of delay costs upper gain margin


def test_stable_gain_range_edges_and_limits():
    r = stable_gain_range(lambda g: 0.3 < g < 7.0)
    assert r.low == pytest.approx(0.3, rel=1e-5) and r.high == pytest.approx(7.0, rel=1e-5)
    assert stable_gain_range(lambda g: g > 0).high == math.inf
    assert stable_gain_range(lambda g: g > 0).low == 0.0
    off = stable_gain_range(lambda g: 5.0 < g < 50.0)
    assert not off.nominal_stable and off.low == pytest.approx(5.0, rel=1e-5)
    assert math.isnan(stable_gain_range(lambda g: False).low)


# ----------------------------------------------------------------------------- PID, analysis


@pytest.mark.parametrize('tf', [0.0, 1 / 400.0])
def test_pid_polynomial_has_the_matched_triple_pole(tf):
    p = PidParams.matched(40.0, 0.45, derivative_filter_time_s=tf)
    poly = pid_characteristic_polynomial(
        p.kp_nm_rad, p.ki_nm_rad_s, p.kd_nm_s_rad, p.derivative_filter_time_s, 0.45
    )
    roots = [-40.0] * 3 + ([] if tf == 0 else [-(1 / tf - 120.0)])
    np.testing.assert_allclose(poly / poly[0], np.poly(roots), rtol=1e-9)


def test_analyse_ladrc_verdicts():
    good = analyse_ladrc(40.0, 200.0, 0.45, delay_samples=1)
    assert good.stable and good.continuous_stable and good.discrete_stable
    assert good.discrete_radius > good.discrete_radius_no_delay
    assert good.discrete_radius_no_delay == pytest.approx(math.exp(-0.04), abs=1e-6)
    too_much_gain = analyse_ladrc(40.0, 200.0, 0.45, k0=9 * 0.45)
    assert not too_much_gain.continuous_stable and not too_much_gain.stable
    sampled_only = analyse_ladrc(300.0, 1500.0, 0.45, delay_samples=1)
    assert sampled_only.continuous_stable and not sampled_only.discrete_stable
    assert not sampled_only.stable


@pytest.mark.parametrize(
    'kwargs, name',
    [
        (dict(controller_bandwidth_rad_s=0.0), 'controller_bandwidth_rad_s'),
        (dict(observer_bandwidth_rad_s=-1.0), 'observer_bandwidth_rad_s'),
        (dict(b0=0.0), 'b0'),
        (dict(k0=math.nan), 'k0'),
        (dict(a1=math.inf), 'a1'),
        (dict(sample_time_s=0.0), 'sample_time_s'),
        (dict(gains='zoh'), 'gains'),
        (dict(delay_samples=-1), 'delay_samples'),
        (dict(delay_samples=1.5), 'delay_samples'),
    ],
)
def test_analysis_refuses_bad_arguments(kwargs, name):
    args = dict(controller_bandwidth_rad_s=40.0, observer_bandwidth_rad_s=200.0, b0=0.45) | kwargs
    with pytest.raises(ConfigError, match=name):
        analyse_ladrc(**args)
