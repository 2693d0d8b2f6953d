"""scripts/studies (library delta_studies.studies): quick versions of the three studies.

- divergence_verdict on synthetic runs whose answer is known;
- the noise-torque prediction (impulse-response sum) against a discrete Lyapunov solution;
- the modal reading of the coupled loop: the 18-state linearised three-joint sampled loop has
  exactly the eigenvalues of the three single-joint loops with g = eig(M^-1 B0^-1);
- sweep: error falls and noise torque rises with w_c at a fixed w_o/w_c, the noise torque
  agrees with the linear prediction;
- Monte Carlo: the uncertainty reaches the true plant only, reproducible with a seed, different
  with another, independent of the number of processes;
- stability: settings the tuning tool calls unstable (continuous Routh and sampled) diverge in
  simulation, clearly stable ones do not; the documented per-joint miss (b0 x 0.25) is a
  coupling effect the modal ratio predicts;
- the command line writes its PNG, JSON and Markdown files.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.linalg import matrix_balance, solve_discrete_lyapunov
from scipy.optimize import linear_sum_assignment

import delta_studies.studies as ds
from delta_ladrc.eso import observer_update_matrices
from delta_ladrc.ladrc import controller_gains
from delta_ladrc.tuning import ladrc_discrete_closed_loop, linear_noise_torque_rms, zoh_plant
from delta_sim.closed_loop import ClosedLoopResult
from delta_sim.dynamics import LumpedDynamics, TruthDynamics
from delta_sim.params import load_robot_params
from delta_sim.plant_setup import JOINTS
from delta_studies import cases as dc
from delta_studies import robustness as rob
from delta_studies import stability as stab
from delta_studies import sweep as swp

H = 1e-3
SHORT_S = 2.5  # entry time 1 s + 1.5 s of tracking: enough for the trends below
STAB_S = 3.0


def _synthetic(error: np.ndarray, command: np.ndarray, t: np.ndarray) -> ClosedLoopResult:
    n = len(t)
    q_ref = np.zeros((n, 3))
    zeros = np.zeros((n, 3))
    return ClosedLoopResult(
        t=t,
        q=q_ref - error,
        qd=zeros,
        measured=q_ref - error,
        q_ref=q_ref,
        qd_ref=zeros,
        qdd_ref=zeros,
        command=command,
        disturbance=zeros,
        observer=np.full((n, 3, 3), np.nan),
    )


def test_divergence_verdict_on_known_signals():
    t = np.arange(5001) * H
    wave = np.sin(2 * np.pi * 3 * t)[:, None] * np.ones(3)
    quiet = np.zeros((len(t), 3))
    cases = {
        "bounded": (1e-3 * wave, quiet),
        "error grows": (1e-3 * np.exp(1.2 * (t - 1.0))[:, None] * wave, quiet),  # x120 over 4 s
        "error large": (0.1 * wave, quiet),  # 70 mrad RMS, not growing
        "saturation locked": (1e-3 * wave, 300.0 * np.sign(wave)),
    }
    for expected, (error, command) in cases.items():
        diverged, reason, ind = dc.divergence_verdict(_synthetic(error, command, t), 300.0, 1.0)
        assert reason == expected, (expected, ind)
        assert diverged == (expected != "bounded")
    error = 1e-3 * wave
    error[-10:] = np.nan
    assert dc.divergence_verdict(_synthetic(error, quiet, t), 300.0, 1.0)[1] == "non-finite state"
    # saturated 40 % of the last second only: not locked
    command = np.where(t[:, None] > 4.6, 300.0, 0.0) * np.ones(3)
    assert dc.divergence_verdict(_synthetic(1e-3 * wave, command, t), 300.0, 1.0)[1] == "bounded"


@pytest.mark.parametrize("wc, wo, g", [(40.0, 200.0, 1.0), (80.0, 800.0, 1.0), (40.0, 120.0, 2.5)])
def test_linear_noise_torque_equals_the_lyapunov_solution(wc, wo, g):
    b0, sigma = 0.39, 20e-6
    # closed loop of the tuning tool on s(k) = [y, ydot, z(k-1), u(k-1)]; the noise enters
    # where y(k) enters the observer: z(k) = ... + L (y(k) + n(k)), u(k) = -K z(k)
    a = ladrc_discrete_closed_loop(wc, wo, b0, g * b0, 0.0, 0.0, H, "discrete", 0)
    kp, kd = controller_gains(wc, H, "discrete")
    _, _, l_obs = observer_update_matrices(wo, b0, H)
    _, gam = zoh_plant(g * b0, 0.0, 0.0, H)
    k_law = np.array([kp, kd, 1.0]) / b0
    d = -float(k_law @ l_obs)
    b = np.concatenate([gam * d, l_obs, [d]])
    c = a[5, :]  # u(k) = c s(k) + d n(k)
    # balance the units (rad, rad/s^2, N m) before the Kronecker solve: A = T A_b T^-1
    a_bal, t = matrix_balance(a, permute=False)
    t_inv = np.linalg.inv(t)
    p = t @ solve_discrete_lyapunov(a_bal, np.outer(t_inv @ b, t_inv @ b)) @ t.T
    expected = sigma * math.sqrt(d * d + c @ p @ c)
    got = linear_noise_torque_rms(wc, wo, b0, g * b0, H, sigma)
    assert got == pytest.approx(expected, rel=1e-9)
    assert got > sigma * abs(d)  # more than the direct feed-through alone


def _coupled_loop(wc: float, wo: float, gain: np.ndarray) -> np.ndarray:
    """18-state sampled loop of three LADRC joints (b0 = 1, so v = u) on y'' = G v."""
    kp, kd = controller_gains(wc, H, "discrete")
    m, n, l_obs = observer_update_matrices(wo, 1.0, H)
    phi, gam = zoh_plant(1.0, 0.0, 0.0, H)
    k_law = np.array([kp, kd, 1.0])
    # state: x_i (2) for i = 0..2, then z_i(k-1) (3), then u_i(k-1) (1)
    size = 18
    xi = lambda i: slice(2 * i, 2 * i + 2)  # noqa: E731 - index map of the state layout
    zi = lambda i: slice(6 + 3 * i, 9 + 3 * i)  # noqa: E731 - index map of the state layout
    ui = lambda i: 15 + i  # noqa: E731 - index map of the state layout
    z_rows = np.zeros((3, 3, size))
    for i in range(3):
        z_rows[i][:, zi(i)] = m
        z_rows[i][:, ui(i)] = n
        z_rows[i][:, 2 * i] += l_obs  # y_i(k)
    u_rows = np.array([-k_law @ z_rows[i] for i in range(3)])
    a = np.zeros((size, size))
    for i in range(3):
        a[xi(i), xi(i)] += phi
        for j in range(3):
            a[xi(i), :] += gain[i, j] * np.outer(gam, u_rows[j])
        a[zi(i), :] = z_rows[i]
        a[ui(i), :] = u_rows[i]
    return a


def test_modal_gains_decide_the_coupled_linear_loop():
    """The claim behind the modal prediction, checked on the real mass matrix at the start pose."""
    case = dc.StudyCase(duration_s=0.001, b0_scale=0.25)  # one sample: the start pose
    parameters = dc.case_parameters(case)
    robot = dc.true_robot(case, parameters)
    q0 = np.array(parameters["/plant"]["initial_positions_rad"])
    mass = TruthDynamics(robot).mass_matrix(q0)
    b0 = np.array([parameters[f"/{j}/controller"]["b0"] for j in JOINTS])
    gain = np.linalg.inv(mass) / b0[None, :]
    coupled = np.linalg.eigvals(_coupled_loop(40.0, 200.0, gain))
    modal_g = np.linalg.eigvals(gain).real
    single = np.concatenate(
        [
            np.linalg.eigvals(
                ladrc_discrete_closed_loop(40.0, 200.0, 1.0, g, 0.0, 0.0, H, "discrete", 0)
            )
            for g in modal_g
        ]
    )
    distance = np.abs(coupled[:, None] - single[None, :])
    rows, cols = linear_sum_assignment(distance)  # one-to-one, multiplicities included
    assert distance[rows, cols].max() < 1e-9  # measured ~1e-14
    assert np.abs(coupled).max() > 1.0  # this case is modally unstable
    # and gain_ratio_along_reference reports exactly these ratios at the start pose
    g = stab.gain_ratio_along_reference(case)
    assert g["g_modal_min"] == pytest.approx(modal_g.min(), rel=1e-12)
    assert g["g_modal_max"] == pytest.approx(modal_g.max(), rel=1e-12)
    # symmetric pose: M = a I + c (11^T - I), eigenvalues a + 2c (vertical mode) and a - c
    a_, c_ = mass[0, 0], mass[0, 1]
    assert np.allclose(mass, a_ * np.eye(3) + c_ * (np.ones((3, 3)) - np.eye(3)), rtol=1e-12)
    assert g["g_modal_max"] == pytest.approx(1.0 / (a_ + 2 * c_) / b0[0], rel=1e-12)
    assert g["g_min"] == pytest.approx(1.0 / a_ / b0[0], rel=1e-12)
    # b0 is 1/M_ii of the nominal lumped model, scaled: held g = M_lumped,ii / M_truth,ii / 0.25
    lumped = LumpedDynamics(load_robot_params().with_payload(2.0)).mass_matrix(q0)
    assert g["g_max"] == pytest.approx(lumped[0, 0] / a_ / 0.25, rel=1e-9)
    # the vertical mode is the light one: per joint the loop looks stable, modally it is not
    assert g["g_max"] < 4.97 < g["g_modal_max"]


@pytest.fixture(scope="module")
def sweep():
    return swp.bandwidth_sweep(swp.SweepConfig((20.0, 40.0, 80.0), (5.0,), duration_s=SHORT_S))


def test_sweep_error_falls_and_noise_torque_rises_with_bandwidth(sweep):
    rows = sorted(sweep["rows"], key=lambda r: r["w_c_rad_s"])
    err = [r["cartesian_rms_mm"] for r in rows]
    noise = [r["noise_torque_rms_nm"] for r in rows]
    print(
        "\nsweep w_c 20/40/80, w_o = 5 w_c: Cartesian RMS "
        + ", ".join(f"{e:.4g}" for e in err)
        + " mm; noise torque "
        + ", ".join(f"{n:.4g}" for n in noise)
        + " N m; linear "
        + ", ".join(f"{r['noise_torque_linear_nm']:.4g}" for r in rows)
    )
    assert all(not r["diverged"] for r in rows)
    # measured on 5 s: 3.83, 0.607, 0.088 mm; noise torque 0.164, 0.921, 5.11 N m
    assert err[0] > 3.0 * err[1] > 9.0 * err[2]
    assert noise[2] > 3.0 * noise[1] > 9.0 * noise[0]
    for r in rows:
        # the nonlinear coupled robot against the single-joint linear loop (measured 1-3 %)
        assert r["noise_torque_rms_nm"] == pytest.approx(r["noise_torque_linear_nm"], rel=0.1)
        # 20 urad of noise costs command, not tracking (measured < 1 %)
        assert r["cartesian_rms_mm"] == pytest.approx(r["cartesian_rms_clean_mm"], rel=0.05)
    assert [r["shipped"] for r in rows] == [False, True, False]


def test_monte_carlo_uncertainty_reaches_the_true_plant_only():
    base = dc.case_parameters(dc.StudyCase())
    robot0 = dc.true_robot(dc.StudyCase(), base)
    case = dc.StudyCase(
        "pid", payload_kg=4.0, viscous_friction_scale=1.5, coulomb_friction_scale=0.5, b0_scale=2.0
    )
    parameters = dc.case_parameters(case)
    robot = dc.true_robot(case, parameters)
    assert robot.payload_mass_kg == 4.0 and robot0.payload_mass_kg == 2.0
    assert robot.viscous_friction_nms_per_rad == pytest.approx(
        1.5 * robot0.viscous_friction_nms_per_rad
    )
    assert robot.coulomb_friction_nm == pytest.approx(0.5 * robot0.coulomb_friction_nm)
    for j in JOINTS:  # designed on the nominal model (2 kg), b0 scaled
        assert parameters[f"/{j}/controller"]["b0"] == pytest.approx(
            2.0 * base[f"/{j}/controller"]["b0"], rel=1e-12
        )
        assert parameters[f"/{j}/controller"]["controller_type"] == "pid"


def test_monte_carlo_draws_follow_the_stated_distributions():
    draws = rob.MonteCarloConfig(runs=4000, seed=3).draws()
    payload = np.array([d["payload_kg"] for d in draws])
    b0 = np.log(np.array([d["b0_scale"] for d in draws]))
    visc = np.array([d["viscous_scale"] for d in draws])
    assert payload.min() >= 0.0 and payload.max() <= 4.0
    assert payload.mean() == pytest.approx(2.0, abs=0.1)
    assert math.log(0.5) <= b0.min() and b0.max() <= math.log(2.0)
    assert np.median(b0) == pytest.approx(0.0, abs=0.06)  # log-uniform about 1
    assert np.std(b0) == pytest.approx(2 * math.log(2) / math.sqrt(12), rel=0.05)
    assert visc.min() >= 0.5 and visc.max() <= 1.5


def test_monte_carlo_is_reproducible_and_seed_dependent():
    config = rob.MonteCarloConfig(runs=3, seed=11, controllers=("ladrc",), duration_s=SHORT_S)
    first = rob.monte_carlo(config, processes=2)
    again = rob.monte_carlo(config, processes=1)
    other = rob.monte_carlo(
        rob.MonteCarloConfig(runs=3, seed=12, controllers=("ladrc",), duration_s=SHORT_S),
        processes=2,
    )
    key = "cartesian_rms_mm"
    a = [r[key] for r in first["runs"]["ladrc"]]
    assert a == [r[key] for r in again["runs"]["ladrc"]]  # bit-identical
    assert first["draws"] == again["draws"]
    assert first["statistics"] == again["statistics"]
    b = [r[key] for r in other["runs"]["ladrc"]]
    assert all(x != y for x, y in zip(first["draws"], other["draws"]))
    assert all(abs(x - y) > 1e-6 * x for x, y in zip(a, b))
    assert first["statistics"]["ladrc"]["runs"] == 3
    assert first["statistics"]["ladrc"]["median"] == sorted(a)[1]


STABLE = (0.5, 1.0, 2.0)
UNSTABLE = (0.1, 12.0)


@pytest.fixture(scope="module")
def stability():
    config = stab.StabilityConfig(
        designs=((40.0, 200.0),), b0_scales=(*UNSTABLE, *STABLE, 0.25), duration_s=STAB_S
    )
    return {r["b0_scale"]: r for r in stab.stability_study(config)["rows"]}


@pytest.mark.parametrize("scale", UNSTABLE)
def test_predicted_unstable_settings_diverge(stability, scale):
    r = stability[scale]
    # Routh on the continuous polynomial and the sampled loop agree, per joint and modally
    assert (r["predicted"], r["predicted_continuous"]) == ("unstable", "unstable")
    assert r["predicted_modal"] == "unstable"
    assert max(r["radius_at_g_modal_min"], r["radius_at_g_modal_max"]) > 1.0
    assert r["diverged"], r["verdict"]
    # b0 x 0.1: high-frequency oscillation capped by the limit (saturated 98 % of the last
    # second, measured); b0 x 12: slow oscillation, 300 mm RMS at the platform
    assert r["last_saturated_fraction"] > 0.5


@pytest.mark.parametrize("scale", STABLE)
def test_predicted_stable_settings_stay_bounded(stability, scale):
    r = stability[scale]
    assert (r["predicted"], r["predicted_continuous"], r["predicted_modal"]) == ("stable",) * 3
    assert not r["diverged"] and r["verdict"] == "bounded"
    assert r["saturation_time_s"] == 0.0
    assert r["cartesian_rms_mm"] < 6.0  # measured (5 s): 0.80, 0.61, 2.53 mm
    assert r["growth"] < 2.0


def test_per_joint_miss_is_the_light_vertical_mode(stability):
    """b0 x 0.25: 1/M_ii says stable, the modal ratio reaches past the sampled upper edge, and
    the simulation locks into saturation (the one kind of disagreement of the full study)."""
    r = stability[0.25]
    low, high = r["sampled_range"]
    assert r["predicted"] == "stable" and r["g_max"] < high < r["g_modal_max"]
    assert r["predicted_modal"] == "straddles"
    assert r["diverged"] and r["verdict"] == "saturation locked"


def test_command_line_writes_figures_and_summaries(tmp_path):
    out = tmp_path / "studies"
    assert ds.main(["montecarlo", "--quick", "--runs", "2", "--seed", "5", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["montecarlo"]["statistics"]["pid"]["runs"] == 2
    assert summary["montecarlo"]["config"]["seed"] == 5
    assert (out / "montecarlo.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = (out / "summary.md").read_text()
    assert "## 2. Monte Carlo robustness" in md and "| ladrc |" in md
    (out / "montecarlo.png").unlink()
    assert ds.main(["--replot", "--out", str(out)]) == 0
    assert (out / "montecarlo.png").is_file()
    assert ds.main(["--replot", "--out", str(tmp_path / "missing")]) == 2
    with pytest.raises(SystemExit) as stop:
        ds.main(["sweep", "--processes", "0"])
    assert stop.value.code == 2
