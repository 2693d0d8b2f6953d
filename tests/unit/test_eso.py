"""The discrete ZOH current-form ESO: pole placement, model, scalar update, convergence."""

import math

import numpy as np
import pytest
from scipy.signal import cont2discrete

from delta_ladrc.errors import ConfigError
from delta_ladrc.eso import Eso, observer_error_matrix, observer_gains, observer_matrices

CASES = [(200.0, 1e-3), (50.0, 1e-3), (1000.0, 1e-3), (3000.0, 1e-3), (400.0, 2e-4), (20.0, 5e-3)]


def reference_gains(w_o, h):
    """L straight from docs/model.md 5, written independently of the module."""
    beta = math.exp(-w_o * h)
    return np.array([1 - beta**3, 1.5 / h * (1 - beta) ** 2 * (1 + beta), (1 - beta) ** 3 / h**2])


def reference_model(b0, h):
    ad = np.array([[1, h, h * h / 2], [0, 1, h], [0, 0, 1]], dtype=float)
    bd = b0 * np.array([h * h / 2, h, 0.0])
    return ad, bd


@pytest.mark.parametrize('w_o, h', CASES)
def test_error_matrix_characteristic_polynomial_is_triple_beta(w_o, h):
    m = observer_error_matrix(w_o, h)
    beta = math.exp(-w_o * h)
    expected = np.array([1.0, -3 * beta, 3 * beta**2, -(beta**3)])  # (z - beta)^3
    np.testing.assert_allclose(np.poly(m), expected, rtol=0, atol=1e-9)
    # and the same from matrices built here, so a wrong gain or model in the module shows
    ad, _ = reference_model(1.0, h)
    l_ref = reference_gains(w_o, h)
    m_ref = (np.eye(3) - np.outer(l_ref, [1, 0, 0])) @ ad
    np.testing.assert_allclose(np.poly(m_ref), expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(observer_gains(w_o, h), l_ref, rtol=1e-12)


def test_a_perturbed_gain_breaks_the_triple_pole():
    """The coefficient test is sharp: 1 % on l2 moves a coefficient far beyond 1e-9."""
    w_o, h = 200.0, 1e-3
    ad, _ = reference_model(1.0, h)
    gain = reference_gains(w_o, h) * np.array([1.0, 1.01, 1.0])
    beta = math.exp(-w_o * h)
    m = (np.eye(3) - np.outer(gain, [1, 0, 0])) @ ad
    assert np.max(np.abs(np.poly(m) - np.poly([beta] * 3))) > 1e-4


@pytest.mark.parametrize('b0, h', [(0.45, 1e-3), (2.0, 1e-4), (0.1, 0.01)])
def test_model_is_the_exact_zoh_of_the_extended_double_integrator(b0, h):
    a = np.array([[0, 1, 0], [0, 0, 1], [0, 0, 0]], dtype=float)
    b = np.array([[0.0], [b0], [0.0]])
    ad_ref, bd_ref, *_ = cont2discrete((a, b, np.eye(3), np.zeros((3, 1))), h, method='zoh')
    ad, bd, c = observer_matrices(b0, h)
    np.testing.assert_allclose(ad, ad_ref, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(bd, bd_ref.ravel(), rtol=1e-12, atol=1e-18)
    np.testing.assert_array_equal(c, [1.0, 0.0, 0.0])


def test_scalar_update_equals_the_matrix_current_form():
    w_o, b0, h = 250.0, 0.45, 1e-3
    ad, bd = reference_model(b0, h)
    gain = reference_gains(w_o, h)
    i_lc = np.eye(3) - np.outer(gain, [1, 0, 0])
    rng = np.random.default_rng(3)
    eso = Eso(w_o, b0, h)
    z = np.array([0.3, -1.0, 5.0])
    eso.reset(*z)
    for _ in range(500):
        y, u = rng.normal(0.3, 0.1), rng.normal(0.0, 50.0)
        z = i_lc @ (ad @ z + bd * u) + gain * y
        eso.update(y, u)
        np.testing.assert_allclose(eso.state, z, rtol=1e-10, atol=1e-10)


def test_predict_is_the_time_update_only():
    eso = Eso(200.0, 0.5, 1e-3)
    eso.reset(0.1, 2.0, -3.0)
    ad, bd = reference_model(0.5, 1e-3)
    expected = ad @ np.array([0.1, 2.0, -3.0]) + bd * 40.0
    eso.predict(40.0)
    np.testing.assert_allclose(eso.state, expected, rtol=1e-14)


def simulate_open_loop(w_o, b0, h, d_nm, k_on, n, seed=0):
    """Double integrator ydd = b0 (u + d), u random, simulated exactly (ZOH); z3 history."""
    rng = np.random.default_rng(seed)
    eso = Eso(w_o, b0, h)
    eso.reset(0.0)
    y = v = u_prev = 0.0
    z3 = np.zeros(n)
    for k in range(n):
        eso.update(y, u_prev)
        z3[k] = eso.z3
        u = rng.normal(0.0, 5.0)
        a = b0 * (u + (d_nm if k >= k_on else 0.0))
        y, v = y + v * h + 0.5 * a * h * h, v + a * h
        u_prev = u
    return z3


@pytest.mark.parametrize('w_o', [50.0, 100.0, 200.0, 400.0])
def test_z3_settles_to_the_injected_disturbance_in_about_7_5_over_w_o(w_o):
    """Triple pole: z3/f behaves like w_o^3/(s + w_o)^3, 2 % settling 7.5/w_o. Expect (6, 8]/w_o."""
    b0, h, d, k_on = 0.45, 1e-3, 10.0, 100
    n = k_on + int(40.0 / (w_o * h))
    z3 = simulate_open_loop(w_o, b0, h, d, k_on, n)
    rel = np.abs(z3 - b0 * d) / (b0 * d)
    last_out = np.nonzero(rel[k_on:] > 0.02)[0].max() + 1  # steps after onset
    t_settle = last_out * h
    assert 6.0 / w_o < t_settle <= 8.0 / w_o
    assert rel[-1] < 1e-9
    np.testing.assert_allclose(z3[:k_on], 0.0, atol=1e-9)  # exact model: no false estimate


def test_z3_clamp_bounds_the_estimate_only_beyond_the_limit():
    eso = Eso(200.0, 0.45, 1e-3, z3_limit=10.0)
    eso.reset(0.0, 0.0, 50.0)
    assert eso.z3 == 10.0
    eso.reset(0.0)
    eso.update(1.0, 0.0)  # huge innovation: l3 * 1 rad ~ 6e3 rad/s^2
    assert eso.z3 == 10.0
    free = Eso(200.0, 0.45, 1e-3)
    free.reset(0.0)
    free.update(1.0, 0.0)
    assert free.z3 > 5000.0
    small = Eso(200.0, 0.45, 1e-3, z3_limit=10.0)
    small.reset(0.0)
    small.update(1e-4, 0.0)  # within the bound: identical to the unclamped observer
    free.reset(0.0)
    free.update(1e-4, 0.0)
    assert small.state == free.state


def test_set_sample_time_equals_a_fresh_observer():
    a = Eso(300.0, 0.45, 1e-3)
    a.set_sample_time(2.5e-3)
    b = Eso(300.0, 0.45, 2.5e-3)
    assert a.gains == b.gains
    assert a.current_sample_time_s == 2.5e-3
    a.set_sample_time(1e-3)
    assert a.gains == Eso(300.0, 0.45, 1e-3).gains


@pytest.mark.parametrize(
    'kwargs, name',
    [
        (dict(observer_bandwidth_rad_s=0.0), 'observer_bandwidth_rad_s'),
        (dict(observer_bandwidth_rad_s=-5.0), 'observer_bandwidth_rad_s'),
        (dict(observer_bandwidth_rad_s=math.nan), 'observer_bandwidth_rad_s'),
        (dict(b0=0.0), 'b0'),
        (dict(b0=-0.4), 'b0'),
        (dict(sample_time_s=0.0), 'sample_time_s'),
        (dict(sample_time_s=math.inf), 'sample_time_s'),
        (dict(z3_limit=0.0), 'z3_limit'),
        (dict(z3_limit=math.nan), 'z3_limit'),
    ],
)
def test_eso_refuses_bad_parameters(kwargs, name):
    args = dict(observer_bandwidth_rad_s=200.0, b0=0.45, sample_time_s=1e-3) | kwargs
    with pytest.raises(ConfigError, match=name):
        Eso(**args)


def test_gain_helpers_refuse_bad_values():
    with pytest.raises(ConfigError, match='observer_bandwidth_rad_s'):
        observer_gains(0.0, 1e-3)
    with pytest.raises(ConfigError, match='sample_time_s'):
        observer_gains(100.0, -1e-3)
    with pytest.raises(ConfigError, match='b0'):
        observer_matrices(0.0, 1e-3)
    assert issubclass(ConfigError, ValueError)
