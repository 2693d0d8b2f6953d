"""delta_analysis.metrics: batched FK against the row-by-row FK, tracking metrics against
closed forms on the synthetic run (test_analysis_synthetic)."""

from __future__ import annotations

import contextlib
import math

import numpy as np
import pytest
import test_analysis_synthetic as syn

from delta_analysis.metrics import METRIC_KEYS, RunSeries, forward_many, tracking_metrics
from delta_sim.errors import DeltaSimError
from delta_sim.kinematics import DeltaKinematics
from delta_sim.params import default_robot_params


@pytest.fixture(scope="module")
def kin():
    return DeltaKinematics(default_robot_params())


def _row_by_row(kin, q):
    out = np.full((len(q), 3), np.nan)
    for k, row in enumerate(q):
        with contextlib.suppress(DeltaSimError):
            out[k] = kin.forward(row)
    return out


def test_forward_many_equals_row_by_row_fk(kin):
    q = np.random.default_rng(3).uniform(-0.3, 1.0, size=(500, 3))
    expected = _row_by_row(kin, q)
    assert np.all(np.isfinite(expected))
    np.testing.assert_allclose(forward_many(kin, q), expected, rtol=0, atol=1e-12)


def test_forward_many_nan_only_on_the_bad_rows(kin):
    q = np.random.default_rng(4).uniform(0.0, 0.8, size=(50, 3))
    q[7] = np.nan
    q[20] = [np.inf, 0.1, 0.2]
    q[33] = [0.0, 3.0, 0.0]  # the elbows are too far apart to close the chains
    with pytest.raises(DeltaSimError):
        kin.forward(q[33])
    out = forward_many(kin, q)
    bad = [7, 20, 33]
    assert np.all(np.isnan(out[bad]))
    good = np.setdiff1d(np.arange(50), bad)
    np.testing.assert_allclose(out[good], _row_by_row(kin, q[good]), rtol=0, atol=1e-12)
    assert np.all(np.isnan(forward_many(kin, np.full((4, 3), np.nan))))


def test_tracking_metrics_hand_values(kin):
    s = syn.cached_series()
    robot = default_robot_params().with_payload(syn.PAYLOAD_KG)
    kin = DeltaKinematics(robot)
    m = tracking_metrics(
        RunSeries(s["t"], s["q"], s["q_ref"], s["command"]), kin, syn.LIMIT_NM, syn.SETTLE
    )
    assert set(METRIC_KEYS) <= set(m)
    assert m["samples"] == 1001 and m["duration_s"] == pytest.approx(1.0, abs=1e-12)
    assert m["joint_rms_mrad"] == pytest.approx(syn.JOINT_RMS_MRAD, rel=1e-12)
    assert m["joint_max_mrad"] == pytest.approx(syn.JOINT_MAX_MRAD, rel=1e-12)
    assert m["per_joint"]["joint_rms_mrad"] == pytest.approx([0.0, 2.0, 0.0], abs=1e-12)
    assert m["torque_rms_nm"] == pytest.approx(syn.TORQUE_RMS_NM, rel=1e-12)
    assert m["torque_peak_nm"] == pytest.approx(syn.TORQUE_PEAK_NM, rel=1e-12)
    assert m["per_joint"]["torque_rms_nm"][0] == pytest.approx(
        50 * math.sqrt(500 / 1001), rel=1e-12
    )
    assert m["per_joint"]["torque_rms_nm"][1] == pytest.approx(
        70 * math.sqrt(501 / 1001), rel=1e-12
    )
    assert m["saturation_time_s"] == pytest.approx(syn.SATURATION_S, rel=1e-9)
    # Cartesian error: FK row by row here; to first order it is |column 2 of J| times 2 mrad
    w = s["t"] >= syn.SETTLE
    e = np.linalg.norm(_row_by_row(kin, s["q_ref"][w]) - _row_by_row(kin, s["q"][w]), axis=1)
    assert m["cartesian_rms_mm"] == pytest.approx(np.sqrt(np.mean(e**2)) * 1e3, rel=1e-9)
    assert m["cartesian_max_mm"] == pytest.approx(np.max(e) * 1e3, rel=1e-9)
    lin = np.array([np.linalg.norm(kin.jacobian(q)[:, 1]) * syn.OFFSET_RAD for q in s["q_ref"][w]])
    assert m["cartesian_rms_mm"] == pytest.approx(np.sqrt(np.mean(lin**2)) * 1e3, rel=1e-2)


def test_settling_window_moves_the_numbers(kin):
    s = syn.cached_series()
    m0 = tracking_metrics(
        RunSeries(s["t"], s["q"], s["q_ref"], s["command"]), kin, syn.LIMIT_NM, 0.0
    )
    assert m0["samples"] == syn.N
    # over the whole run joint3 is 80 N m on 300 of 2001 samples: 0.3 s still, RMS lower
    assert m0["saturation_time_s"] == pytest.approx(0.3, rel=1e-9)
    ms3 = (300 * 80.0**2 + 1701 * 20.0**2) / 2001
    assert m0["per_joint"]["torque_rms_nm"][2] == pytest.approx(math.sqrt(ms3), rel=1e-12)
