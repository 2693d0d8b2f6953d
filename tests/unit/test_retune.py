"""Runtime retuning of the cores: Ladrc, Eso, Pid and Plant switch parameters between two steps
and keep their state (given/expect numbers, and against a controller built fresh with the same
state), the stability prediction a change is checked against, and the change check itself."""

import math

import numpy as np
import pytest

from delta_ladrc.eso import Eso, observer_gains
from delta_ladrc.factory import build_controller, checked_change, resolve_controller_parameters
from delta_ladrc.ladrc import Ladrc, LadrcParams, controller_gains
from delta_ladrc.pid import Pid, PidParams
from delta_ladrc.tuning import nominal_loop_radius, pid_discrete_closed_loop, zoh_plant
from delta_sim.disturbance import NoDisturbance, TriangleWave
from delta_sim.params import load_robot_params
from delta_sim.plant import Plant

H = 1e-3
B0 = 0.45
INPUTS = [  # (y, r, rd, rdd) of four steps of a moving reference
    (0.100, 0.101, 0.20, 1.5),
    (0.1003, 0.1012, 0.21, 1.4),
    (0.1007, 0.1014, 0.22, 1.2),
    (0.1012, 0.1017, 0.23, 1.1),
]


# ----------------------------------------------------------------------------- LADRC


def ladrc_by_hand(z, u_prev, y, r, rd, rdd, w_c, w_o, b0, h=H):
    """One step of docs/model.md 5's discrete LADRC from the state z(k-1), u(k-1)."""
    beta = math.exp(-w_o * h)
    gain = np.array([1 - beta**3, 1.5 / h * (1 - beta) ** 2 * (1 + beta), (1 - beta) ** 3 / h**2])
    ad = np.array([[1, h, h * h / 2], [0, 1, h], [0, 0, 1]])
    bd = b0 * np.array([h * h / 2, h, 0.0])
    p = ad @ np.asarray(z) + bd * u_prev
    z_new = p + gain * (y - p[0])
    zc = math.exp(-w_c * h)
    kp, kd = (1 - zc) ** 2 / h**2, (1 - zc) * (3 + zc) / (2 * h)
    return (kp * (r - z_new[0]) + kd * (rd - z_new[1]) + rdd - z_new[2]) / b0, z_new


def test_ladrc_retune_keeps_the_observer_state_and_the_next_command_uses_the_new_gains():
    c = Ladrc(LadrcParams(40.0, 200.0, B0))
    c.reset(0.1)
    for y, r, rd, rdd in INPUTS[:3]:
        c.update(y, r, rd, rdd, H)
    z, u_prev = c.observer_state, c.command_nm
    c.retune(LadrcParams(60.0, 400.0, 0.5))
    assert c.observer_state == z, "z1, z2, z3 kept"
    assert c.command_nm == u_prev, "the last applied command (the observer's next input) kept"
    assert c.b0 == 0.5
    assert c.gains == controller_gains(60.0, H)
    assert c.observer.gains == observer_gains(400.0, H)
    y, r, rd, rdd = INPUTS[3]
    expected, z_new = ladrc_by_hand(z, u_prev, y, r, rd, rdd, 60.0, 400.0, 0.5)
    u = c.update(y, r, rd, rdd, H)
    assert u == pytest.approx(expected, rel=1e-12)
    np.testing.assert_allclose(c.observer_state, z_new, rtol=1e-12)


def test_ladrc_command_after_retune_equals_a_fresh_controller_with_the_same_state():
    old, new = LadrcParams(40.0, 200.0, B0), LadrcParams(55.0, 300.0, 0.4, torque_limit_nm=250.0)
    c = Ladrc(old)
    c.reset(0.1)
    for y, r, rd, rdd in INPUTS[:3]:
        c.update(y, r, rd, rdd, H)
    z, u_prev = c.observer_state, c.command_nm
    c.retune(new)
    fresh = Ladrc(new)
    fresh.reset(z[0], u_prev)  # initialised, last command u_prev
    fresh.observer.reset(*z)  # the same observer state
    for y, r, rd, rdd in INPUTS[3:] + INPUTS[:2]:
        assert c.update(y, r, rd, rdd, H) == fresh.update(y, r, rd, rdd, H)
        assert c.observer_state == fresh.observer_state


def test_ladrc_retune_to_the_same_parameters_changes_nothing():
    params = LadrcParams(40.0, 200.0, B0, rate_limit_nm_s=1e4)
    a, b = Ladrc(params), Ladrc(params)
    a.reset(0.1)
    b.reset(0.1)
    for k, (y, r, rd, rdd) in enumerate(INPUTS * 3):
        if k == 5:
            b.retune(LadrcParams(40.0, 200.0, B0, rate_limit_nm_s=1e4))
        assert a.update(y, r, rd, rdd, H) == b.update(y, r, rd, rdd, H)


def test_ladrc_retune_refuses_another_sample_time_or_type_and_changes_nothing():
    c = Ladrc(LadrcParams(40.0, 200.0, B0))
    with pytest.raises(ValueError, match="sample_time_s cannot change"):
        c.retune(LadrcParams(40.0, 200.0, B0, sample_time_s=2e-3))
    with pytest.raises(ValueError, match="LadrcParams"):
        c.retune(PidParams(1.0))
    assert c.params == LadrcParams(40.0, 200.0, B0)
    assert c.observer.gains == observer_gains(200.0, H)


def test_eso_retune_keeps_the_state_and_recomputes_the_gains_for_the_current_step():
    eso = Eso(200.0, B0, H, z3_limit=1e3)
    eso.reset(0.2, 0.1, 5000.0)  # z3 beyond the bound is clamped by reset
    eso.set_sample_time(2e-3)
    before = eso.state
    eso.retune(300.0, 0.5, z3_limit=100.0)
    assert eso.state == before, "kept exactly, even beyond the new bound"
    assert eso.gains == observer_gains(300.0, 2e-3)
    assert (eso.observer_bandwidth_rad_s, eso.b0, eso.z3_limit) == (300.0, 0.5, 100.0)
    eso.update(0.2, 0.0)
    assert eso.z3 == 100.0, "the next update applies the new bound"
    with pytest.raises(ValueError, match="observer_bandwidth_rad_s"):
        eso.retune(-1.0, 0.5)


# ----------------------------------------------------------------------------- PID


def test_pid_retune_keeps_integrator_and_derivative_states_given_expect():
    old = PidParams.matched(40.0, B0, velocity_feedforward=True, acceleration_feedforward=True)
    new = PidParams(
        kp_nm_rad=9000.0,
        ki_nm_rad_s=2e5,
        kd_nm_s_rad=300.0,
        derivative_filter_time_s=2e-3,
        nominal_inertia_kg_m2=2.0,
        acceleration_feedforward=True,
        velocity_feedforward=True,
    )
    c = Pid(old)
    c.reset(0.1)
    for y, r, rd, rdd in INPUTS[:3]:
        u_last = c.update(y, r, rd, rdd, H)
    y2, r2, _, rdd2 = INPUTS[2]
    i_state = c.integral_nm
    # the filtered derivative D of the last step, from the unsaturated law u = kp e + I + D + ff
    d_state = u_last - old.kp_nm_rad * (r2 - y2) - i_state - old.nominal_inertia_kg_m2 * rdd2
    c.retune(new)
    assert c.integral_nm == i_state and c.command_nm == u_last
    y, r, rd, rdd = INPUTS[3]
    e = r - y
    i_new = i_state + new.ki_nm_rad_s * H * e
    d_new = (2e-3 * d_state + new.kd_nm_s_rad * (rd * H - (y - y2))) / (2e-3 + H)
    expected = new.kp_nm_rad * e + i_new + d_new + 2.0 * rdd
    assert c.update(y, r, rd, rdd, H) == pytest.approx(expected, rel=1e-12, abs=1e-9)


def test_pid_retune_right_after_reset_equals_a_fresh_controller():
    old = PidParams.matched(40.0, B0)
    new = PidParams.matched(60.0, 0.5, rate_limit_nm_s=5e4, torque_limit_nm=200.0)
    a, b = Pid(old), Pid(new)
    a.reset(0.1, 3.0)
    a.retune(new)
    b.reset(0.1, 3.0)
    for y, r, rd, rdd in INPUTS * 2:
        assert a.update(y, r, rd, rdd, H) == b.update(y, r, rd, rdd, H)
    with pytest.raises(ValueError, match="PidParams"):
        a.retune(LadrcParams(40.0, 200.0, B0))


# ----------------------------------------------------------------------------- plant


def test_plant_retune_equals_a_plant_built_with_the_new_model():
    robot = load_robot_params()
    heavy = robot.with_payload(robot.payload_mass_kg + 2.0)
    wave = TriangleWave([20.0, -10.0, 5.0], 2.0)
    plant = Plant(robot, disturbance=NoDisturbance())
    x = np.array([0.3, 0.4, 0.5, 0.1, -0.2, 0.3])
    tau = np.array([40.0, 50.0, 60.0])
    before = plant.step(0.5, x, tau)
    plant.retune(params=heavy, disturbance=wave)
    np.testing.assert_array_equal(
        plant.step(0.5, x, tau), Plant(heavy, disturbance=wave).step(0.5, x, tau)
    )
    assert not np.array_equal(plant.step(0.5, x, tau), before)
    plant.retune()  # nothing given: nothing changes
    np.testing.assert_array_equal(
        plant.step(0.5, x, tau), Plant(heavy, disturbance=wave).step(0.5, x, tau)
    )
    plant.retune(disturbance=NoDisturbance())
    np.testing.assert_array_equal(
        plant.step(0.5, x, tau), Plant(heavy, disturbance=NoDisturbance()).step(0.5, x, tau)
    )
    with pytest.raises(TypeError):
        plant.retune(params="heavy")


# ----------------------------------------------------------------------------- prediction


@pytest.mark.parametrize("tf", [0.0, 2.5e-3])
@pytest.mark.parametrize("vff", [False, True])
def test_pid_sampled_loop_matrix_reproduces_the_controller_implementation(tf, vff):
    """Plant 0.6/(s^2 + 2 s + 50); the Pid class on the exact ZOH plant, zero reference,
    follows X(k+1) = A X(k) (the velocity feedforward acts on rdot = 0: the same loop)."""
    k0, a1, a2 = 0.6, 2.0, 50.0
    params = PidParams.matched(
        30.0, k0, derivative_filter_time_s=tf, velocity_feedforward=vff, torque_limit_nm=math.inf
    )
    c = Pid(params)
    y0, v0, u0 = 0.1, -0.5, 5.0
    c.reset(y0, u0)
    phi, gam = zoh_plant(k0, a1, a2, H)
    a = pid_discrete_closed_loop(
        params.kp_nm_rad, params.ki_nm_rad_s, params.kd_nm_s_rad, tf, k0, a1, a2, H
    )
    x, big = np.array([y0, v0]), np.array([y0, v0, u0, 0.0, y0])
    for _ in range(300):
        u = c.update(float(x[0]), 0.0, 0.0, 0.0, H)
        x = phi @ x + gam * u
        big = a @ big
        np.testing.assert_allclose(big[:2], x, rtol=1e-9, atol=1e-12)
        assert big[2] == pytest.approx(c.integral_nm, rel=1e-9, abs=1e-9)


def test_nominal_loop_radius_of_ladrc_is_its_slowest_designed_pole_and_sees_b0_error():
    radius = nominal_loop_radius(LadrcParams(40.0, 200.0, B0), B0, H)
    assert radius == pytest.approx(math.exp(-40.0 * H), abs=1e-4)  # {z_c, z_c, beta x3, 0}
    # README: stable for k0/b0 in 0.17-4.97 (w_c 40, w_o 200, h 1 ms)
    assert nominal_loop_radius(LadrcParams(40.0, 200.0, B0 / 4.5), B0, H) < 1.0
    assert nominal_loop_radius(LadrcParams(40.0, 200.0, B0 / 5.5), B0, H) > 1.0
    assert nominal_loop_radius(LadrcParams(40.0, 200.0, B0 / 0.2), B0, H) < 1.0
    assert nominal_loop_radius(LadrcParams(40.0, 200.0, B0 / 0.15), B0, H) > 1.0


def test_nominal_loop_radius_of_matched_pid():
    assert nominal_loop_radius(PidParams.matched(40.0, B0), B0, H) < 1.0
    assert nominal_loop_radius(PidParams.matched(800.0, B0), B0, H) > 1.0
    with pytest.raises(ValueError, match="LadrcParams or PidParams"):
        nominal_loop_radius(object(), B0, H)


def values(**changes):
    return resolve_controller_parameters({"b0": B0, "nominal_plant_gain": B0, **changes})


def test_checked_change_accepts_a_stable_change_and_returns_the_new_core_parameters():
    params = checked_change(values(observer_bandwidth_rad_s=400.0), B0)
    assert params == build_controller(values(observer_bandwidth_rad_s=400.0)).params
    assert params.observer_bandwidth_rad_s == 400.0


@pytest.mark.parametrize(
    "change, words",
    [
        ({"b0": B0 / 10}, "predicted unstable: with w_c = 40 rad/s, w_o = 200 rad/s, b0 = 0.045"),
        ({"controller_type": "pid", "controller_bandwidth_rad_s": 800.0}, "predicted unstable"),
        ({"b0": 0.0}, "'b0' must be > 0"),
        ({"gains": "fast"}, "must be one of"),
        ({"observer_bandwidth_rad_s": -1.0}, "out of range"),
        ({"gains": "quasi_continuous", "controller_bandwidth_rad_s": 1500.0}, "w_c h < 1"),
    ],
)
def test_checked_change_refuses_with_a_one_line_reason(change, words):
    with pytest.raises(ValueError) as caught:
        checked_change({**values(), **change}, B0)
    assert words in str(caught.value)
    assert "\n" not in str(caught.value)


def test_checked_change_without_a_nominal_plant_checks_validity_only():
    assert checked_change(values(b0=B0 / 10), None).b0 == pytest.approx(B0 / 10)
