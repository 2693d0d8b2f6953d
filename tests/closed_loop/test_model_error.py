"""LADRC under model error on the figure-8, against what the tuning analysis predicts.

The controllers are designed on the nominal model (scenario payload 2 kg, b0 = 1/M_ii of the
lumped model at the start pose). Cases: the true payload doubled (+100 %), and the b0 given to
the controllers scaled by 0.5 (-50 %) and 2 (+100 %). For the single-joint model each case is a
gain ratio g = k0 / b0 with k0 = (M^-1)_ii of the truth model along the run; the tuning analysis
(:func:`delta_ladrc.tuning.b0_mismatch_range`, the sampled loop at h = 1 ms, no input delay as
in the offline and lockstep loops) gives the stable range of g, (0.171, 4.97) for w_c = 40,
w_o = 200 rad/s. All three cases stay inside it and the runs are stable; a control case with b0
x 0.15 (g ~ 7-8, outside) is predicted unstable and the run indeed locks into saturation.

"Stable" is asserted as: no fault, no divergence, no saturation, error bounded (bounds about
twice the measured values, noted next to each) and not growing (the RMS over the second half of
the window within 10 % of the first half).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from delta_bringup.scenario import ModelError
from delta_ladrc.tuning import analyse_ladrc, b0_mismatch_range
from delta_sim.dynamics import TruthDynamics
from delta_sim.kinematics import DeltaKinematics
from delta_sim.plant_setup import JOINTS, build_plant

SETTLE_S = 1.0

# (case, model error, Cartesian RMS bound mm, max bound mm)   measured: RMS, max; g range
CASES = [
    ("payload +100 %", ModelError(payload_scale=2.0), 1.5, 3.0),  # 0.781, 1.575; g 0.88-1.04
    ("b0 -50 %", ModelError(b0_scale=0.5), 1.5, 2.5),  # 0.775, 1.231; g 2.06-2.39
    ("b0 +100 %", ModelError(b0_scale=2.0), 4.5, 8.0),  # 2.345, 4.168; g 0.51-0.60
]


def _blocks(run):
    return [run.parameters[f"/{j}/controller"] for j in JOINTS]


def _gain_ratio_range(run) -> tuple[float, float]:
    """min and max over the window and the joints of (M^-1)_ii(q) / b0_i."""
    dyn = TruthDynamics(build_plant(run.parameters["/plant"]).robot)
    b0 = np.array([b["b0"] for b in _blocks(run)])
    r = run.result
    qs = r.q[r.t >= SETTLE_S - 1e-12][::20]
    g = np.array([np.diag(np.linalg.inv(dyn.mass_matrix(q))) for q in qs]) / b0
    return float(g.min()), float(g.max())


def _halves_rms_mm(run) -> tuple[float, float]:
    kin = DeltaKinematics(build_plant(run.parameters["/plant"]).robot)
    r = run.result
    e = np.linalg.norm(kin.forward_batch(r.q_ref) - kin.forward_batch(r.q), axis=1)
    mid = 0.5 * (SETTLE_S + r.t[-1])
    first = e[(r.t >= SETTLE_S - 1e-12) & (r.t < mid)]
    second = e[r.t >= mid]
    return 1e3 * math.sqrt(np.mean(first**2)), 1e3 * math.sqrt(np.mean(second**2))


@pytest.fixture(scope="module")
def predicted(offline_run):
    block = _blocks(offline_run("figure8", "ladrc"))[0]
    return b0_mismatch_range(
        block["controller_bandwidth_rad_s"],
        block["observer_bandwidth_rad_s"],
        sample_time_s=block["control_period_s"],
        gains=block["gains"],
        delay_samples=0,
    )


def test_model_error_is_applied(offline_run):
    nominal = offline_run("figure8", "ladrc")
    b0 = np.array([b["b0"] for b in _blocks(nominal)])
    heavy = offline_run("figure8", "ladrc", model_error=CASES[0][1])
    assert build_plant(nominal.parameters["/plant"]).robot.payload_mass_kg == 2.0
    assert build_plant(heavy.parameters["/plant"]).robot.payload_mass_kg == 4.0
    assert np.array_equal([b["b0"] for b in _blocks(heavy)], b0)  # designed on the nominal
    for scale in (0.5, 2.0):
        run = offline_run("figure8", "ladrc", model_error=ModelError(b0_scale=scale))
        assert np.allclose([b["b0"] for b in _blocks(run)], scale * b0, rtol=1e-12)


@pytest.mark.parametrize("case, error, rms_mm, max_mm", CASES, ids=[c[0] for c in CASES])
def test_ladrc_stays_stable_as_predicted(offline_run, predicted, case, error, rms_mm, max_mm):
    run = offline_run("figure8", "ladrc", model_error=error)
    g_lo, g_hi = _gain_ratio_range(run)
    block = _blocks(run)[0]
    worst = g_lo if abs(math.log(g_lo)) > abs(math.log(g_hi)) else g_hi
    analysis = analyse_ladrc(
        block["controller_bandwidth_rad_s"],
        block["observer_bandwidth_rad_s"],
        block["b0"],
        k0=worst * block["b0"],
        sample_time_s=block["control_period_s"],
        gains=block["gains"],
    )
    first, second = _halves_rms_mm(run)
    m = run.metrics
    print(
        f"\n{case}: g in [{g_lo:.3f}, {g_hi:.3f}], predicted stable range "
        f"({predicted.low:.3f}, {predicted.high:.3f}); at g = {worst:.3f}: phase margin "
        f"{analysis.margins.phase_margin_deg:.1f} deg, "
        f"sampled radius {analysis.discrete_radius:.5f}; "
        f"Cartesian RMS {m['cartesian_rms_mm']:.3f} mm, max {m['cartesian_max_mm']:.3f} mm; "
        f"halves {first:.3f} / {second:.3f} mm"
    )
    # the tuning tool's verdict for this ratio
    assert predicted.low < g_lo and g_hi < predicted.high
    assert analysis.stable
    # and the nonlinear, coupled run agrees
    assert run.result.faults == [] and not m["diverged"]
    assert m["saturation_time_s"] == 0.0
    assert m["cartesian_rms_mm"] < rms_mm
    assert m["cartesian_max_mm"] < max_mm
    assert second == pytest.approx(first, rel=0.1)  # measured: equal to 0.1 %


def test_outside_the_predicted_range_the_loop_locks_into_saturation(offline_run, predicted):
    """Control case: b0 x 0.15 puts g ~ 6.8-7.9 beyond the predicted upper edge 4.97."""
    run = offline_run("figure8", "ladrc", model_error=ModelError(b0_scale=0.15))
    g_lo, _ = _gain_ratio_range(run)
    block = _blocks(run)[0]
    assert g_lo > predicted.high
    assert not analyse_ladrc(
        block["controller_bandwidth_rad_s"],
        block["observer_bandwidth_rad_s"],
        block["b0"],
        k0=g_lo * block["b0"],
        sample_time_s=block["control_period_s"],
        gains=block["gains"],
    ).stable
    m = run.metrics
    window = run.result.t[-1] - SETTLE_S
    # measured: saturated 3.84 s of the 4 s window, torque RMS 283 N m (limit 300 N m),
    # against 0 s and 42 N m nominal
    assert m["saturation_time_s"] > 0.5 * window
    assert m["torque_rms_nm"] > 200.0
