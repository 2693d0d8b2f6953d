"""The paper's claim as numbers: LADRC against the matched PID under the triangular disturbance.

Same plant (truth model, 2 kg payload), same reference, same torque limit (300 N m), same sample
time (1 ms), same bandwidth w_c = 40 rad/s (PID: three poles at -w_c on J_n = 1/b0; LADRC:
w_o = 200 rad/s), same b0. Disturbance d: triangle, 15 N m, 1.5 Hz, phases 120 deg apart
(config/scenarios/*_triangle.yaml). Metrics after the entry blend (t >= 1 s).

Three questions, answered separately (PID variants: tests/closed_loop/conftest.py):

1. Total error under the disturbance against the paper's plain PID (derivative on the
   measurement, no reference feedforward). LADRC's Cartesian RMS error is a small fraction of
   PID's, but mostly because that PID lags the moving reference, e ~ qd / w_c: its error hardly
   changes when the disturbance is switched on.
2. The same against a PID with LADRC's reference feedforward (rdot in the derivative, J_n rddot
   added): the lag is gone, and what is left is the structure of the feedback. LADRC's error
   is then ~0.6-0.7 of PID's, close to the ratio 3 w_c / w_o derived below, not a small
   fraction.
3. The disturbance's own effect: the deviation q_disturbed - q_undisturbed of each controller,
   which removes the tracking lag. For w << w_c the disturbance-to-angle transfers are, with
   k0 the joint's true input gain ((M^-1)_ii of the truth model),

       PID:    k0 s / (s + w_c)^3                        -> k0 s / w_c^3
       LADRC:  ESO residual f - z3 ~ (3 s / w_o) f, then the loop (s + w_c)^2
                                                         -> 3 k0 s / (w_o w_c^2)

   so their ratio is 3 w_c / w_o = 0.6 here: at matched bandwidth, LADRC with w_o = 5 w_c
   rejects this slow disturbance only ~1.7 times better than PID with integral action. The
   slope of the triangle is a square wave of height 4 A f, so the deviation's RMS is close to
   4 A f times the low-frequency gain (the transient after each slope reversal lasts ~3/w_c,
   short against the 1/3 s half period).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from delta_sim.dynamics import TruthDynamics
from delta_sim.kinematics import DeltaKinematics
from delta_sim.plant_setup import JOINTS, build_plant

SETTLE_S = 1.0


def _deviation(disturbed, nominal):
    """Joint RMS [mrad] and Cartesian RMS [mm] of the disturbed run minus the undisturbed one."""
    robot = build_plant(nominal.parameters["/plant"]).robot
    kin = DeltaKinematics(robot)
    a, b = disturbed.result, nominal.result
    w = a.t >= SETTLE_S - 1e-12
    dq = a.q[w] - b.q[w]
    dp = np.linalg.norm(kin.forward_batch(a.q[w]) - kin.forward_batch(b.q[w]), axis=1)
    return 1e3 * math.sqrt(np.mean(dq**2)), 1e3 * math.sqrt(np.mean(dp**2))


def _true_input_gain(run) -> float:
    """Mean over the window and the joints of (M^-1)_ii of the truth model [rad/s^2 per N m]."""
    dyn = TruthDynamics(build_plant(run.parameters["/plant"]).robot)
    r = run.result
    qs = r.q[r.t >= SETTLE_S - 1e-12][::10]
    return float(np.mean([np.diag(np.linalg.inv(dyn.mass_matrix(q))) for q in qs]))


@pytest.mark.parametrize("traj", ["figure8", "circle"])
def test_ladrc_error_is_a_fraction_of_plain_pid_under_disturbance(offline_run, traj):
    lad = offline_run(f"{traj}_triangle", "ladrc").metrics
    pid = offline_run(f"{traj}_triangle", "pid:plain").metrics
    lad0 = offline_run(traj, "ladrc").metrics
    pid0 = offline_run(traj, "pid:plain").metrics
    ratio = lad["cartesian_rms_mm"] / pid["cartesian_rms_mm"]
    # measured: figure8 0.0274 (0.607 mm / 22.16 mm), circle 0.0395 (0.450 mm / 11.38 mm)
    assert ratio < 0.08
    assert lad["cartesian_max_mm"] / pid["cartesian_max_mm"] < 0.1  # 0.039, 0.053
    # same actuator budget: neither saturates, the torques are alike (PID / LADRC 1.02-1.13)
    assert lad["saturation_time_s"] == pid["saturation_time_s"] == 0.0
    assert 0.9 < pid["torque_rms_nm"] / lad["torque_rms_nm"] < 1.25
    # PID's error is tracking lag: the disturbance changes it by < 1 % (measured +0.04 %, +0.4 %)
    assert pid["cartesian_rms_mm"] / pid0["cartesian_rms_mm"] == pytest.approx(1.0, abs=0.02)
    # and the undisturbed ratio is as small (measured 0.0189, 0.0136)
    assert lad0["cartesian_rms_mm"] / pid0["cartesian_rms_mm"] < 0.05


@pytest.mark.parametrize("traj", ["figure8", "circle"])
def test_against_pid_with_the_same_feedforward(offline_run, traj):
    lad = offline_run(f"{traj}_triangle", "ladrc")
    pid = offline_run(f"{traj}_triangle", "pid:feedforward")
    block = lad.parameters[f"/{JOINTS[0]}/controller"]
    theory = 3.0 * block["controller_bandwidth_rad_s"] / block["observer_bandwidth_rad_s"]
    ratio = lad.metrics["cartesian_rms_mm"] / pid.metrics["cartesian_rms_mm"]
    # measured: figure8 0.670 (0.607 / 0.907 mm), circle 0.613 (0.450 / 0.733 mm); theory 0.6
    assert ratio == pytest.approx(theory, abs=0.15)
    # undisturbed (coupling and the pose-dependent inertia are the only "disturbance"):
    # measured 0.740 (0.420 / 0.568 mm), 0.605 (0.154 / 0.255 mm)
    lad0 = offline_run(traj, "ladrc").metrics["cartesian_rms_mm"]
    pid0 = offline_run(traj, "pid:feedforward").metrics["cartesian_rms_mm"]
    assert lad0 / pid0 == pytest.approx(theory, abs=0.2)
    assert lad0 < pid0
    # at the LADRC's level of torque (measured RMS 43.24 vs 43.22 N m, 28.44 vs 28.42 N m)
    assert pid.metrics["torque_rms_nm"] == pytest.approx(lad.metrics["torque_rms_nm"], rel=0.02)


@pytest.mark.parametrize("traj", ["figure8", "circle"])
def test_disturbance_effect_alone(offline_run, traj):
    lad = offline_run(f"{traj}_triangle", "ladrc")
    pid = offline_run(f"{traj}_triangle", "pid:plain")
    lad_q, lad_p = _deviation(lad, offline_run(traj, "ladrc"))
    pid_q, pid_p = _deviation(pid, offline_run(traj, "pid:plain"))
    # The effect isolates the feedback: the feedforward PID has the same loop and the same
    # effect (measured 0.6623 vs 0.6621 mrad), however different its tracking error.
    ff_q, _ = _deviation(
        offline_run(f"{traj}_triangle", "pid:feedforward"), offline_run(traj, "pid:feedforward")
    )
    assert ff_q == pytest.approx(pid_q, rel=0.01)
    block = lad.parameters[f"/{JOINTS[0]}/controller"]
    w_c, w_o = block["controller_bandwidth_rad_s"], block["observer_bandwidth_rad_s"]
    dist = lad.parameters["/plant"]
    slope = 4.0 * dist["disturbance_amplitude_nm"][0] * dist["disturbance_frequency_hz"]
    k0 = _true_input_gain(offline_run(traj, "ladrc"))
    predicted_pid = slope * k0 / w_c**3
    predicted_lad = 3.0 * slope * k0 / (w_o * w_c**2)
    print(
        f"\n{traj}: disturbance effect joint RMS LADRC {lad_q:.4f} mrad, PID {pid_q:.4f} mrad "
        f"(low-frequency predictions {1e3 * predicted_lad:.4f}, {1e3 * predicted_pid:.4f}); "
        f"Cartesian RMS LADRC {lad_p:.4f} mm, PID {pid_p:.4f} mm; ratio {lad_q / pid_q:.3f} "
        f"(3 w_c / w_o = {3 * w_c / w_o:.3f})"
    )
    # The ratio of the effects against the low-frequency theory 3 w_c / w_o = 0.600;
    # measured 0.619 joint, 0.616 Cartesian, on both trajectories.
    assert lad_q / pid_q == pytest.approx(3.0 * w_c / w_o, abs=0.08)
    assert lad_p / pid_p == pytest.approx(3.0 * w_c / w_o, abs=0.08)
    # Magnitudes against the prediction (checks that the disturbance reaches the plant in N m):
    # measured / predicted = PID 1.09 (figure8), 1.08 (circle); LADRC 1.12, 1.12 (see the print).
    assert 0.8 < pid_q / (1e3 * predicted_pid) < 1.4
    assert 0.8 < lad_q / (1e3 * predicted_lad) < 1.4
    # In millimetres: LADRC 0.41 / 0.40 mm, PID 0.66 / 0.65 mm (figure8 / circle).
    assert 0.2 < lad_p < 0.7
