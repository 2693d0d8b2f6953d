"""The evaluation bench's own metrics (delta_analysis.grading) against independent computations:
closed forms of synthetic signals (a sine's RMS, a first-order decay's crossing time)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from delta_analysis.grading import (
    decimate,
    disturbance_rejection,
    realtime_timing,
    step_recovery,
)

H = 1e-3


def test_rejection_ratio_of_a_sine_deviation_under_a_square_disturbance() -> None:
    t = np.arange(0.0, 3.0, H)
    base = np.column_stack([0.1 * np.sin(2 * np.pi * t + k) for k in range(3)])
    amplitude = 2e-3  # rad
    deviation = amplitude * np.sin(2 * np.pi * 2.0 * t)[:, None] * np.ones(3)
    d = 15.0 * np.sign(np.sin(2 * np.pi * 1.5 * t + 0.1))[:, None] * np.ones(3)
    out = disturbance_rejection(t, base + deviation, base, d, window_s=1.0)
    # over whole periods: rms of A sin = A / sqrt(2); rms of a +-D square wave = D
    assert out["deviation_rms_mrad"] == pytest.approx(amplitude / math.sqrt(2) * 1e3, rel=1e-3)
    assert out["disturbance_rms_nm"] == pytest.approx(15.0, rel=1e-9)
    assert out["rejection_mrad_per_nm"] == pytest.approx(
        amplitude / math.sqrt(2) * 1e3 / 15.0, rel=1e-3
    )


def test_rejection_uses_only_the_window() -> None:
    t = np.arange(0.0, 2.0, H)
    q = np.zeros((len(t), 3))
    dist = q.copy()
    dist[t < 1.0] = 1.0  # a deviation before the window only
    d = np.ones_like(q)
    assert disturbance_rejection(t, dist, q, d, window_s=1.0)["deviation_rms_mrad"] == 0.0
    assert disturbance_rejection(t, dist, q, d, window_s=0.0)["deviation_rms_mrad"] > 0.0


def test_rejection_without_a_disturbance_is_nan_and_shapes_are_checked() -> None:
    t = np.arange(0.0, 1.0, H)
    q = np.zeros((len(t), 3))
    assert math.isnan(disturbance_rejection(t, q, q, q)["rejection_mrad_per_nm"])
    with pytest.raises(ValueError, match="shapes"):
        disturbance_rejection(t, q[:, :2], q[:, :2], q[:, :2])


def test_rejection_of_a_diverged_run_is_infinite() -> None:
    t = np.arange(0.0, 1.0, H)
    q = np.zeros((len(t), 3))
    bad = q.copy()
    bad[-1, 0] = np.nan
    assert disturbance_rejection(t, bad, q, np.ones_like(q))["rejection_mrad_per_nm"] == math.inf


def _first_order(t0=1.0, peak=3e-3, tau=0.05, offset=(1e-3, -2e-3, 0.5e-3), end=2.5):
    """e_i = offset_i before t0, offset_i + peak_i exp(-(t - t0) / tau) after (joint 2 half)."""
    t = np.arange(0.0, end, H)
    scale = np.array([1.0, 0.5, 0.25])
    e = np.tile(np.asarray(offset), (len(t), 1))
    after = t >= t0 - 1e-12
    e[after] += peak * scale * np.exp(-(t[after, None] - t0) / tau)
    return t, e


def test_step_recovery_of_a_first_order_decay_matches_its_closed_form() -> None:
    t0, peak, tau, band = 1.0, 3e-3, 0.05, 0.5e-3
    t, e = _first_order(t0, peak, tau)
    out = step_recovery(t, e, t0, band, pre_window_s=0.2)
    # the largest deviation is joint 1's, peak exp(-s / tau): within the band from
    # s = tau ln(peak / band) on, to within one sample
    assert out["recovery_time_s"] == pytest.approx(tau * math.log(peak / band), abs=H)
    assert out["peak_deviation_mrad"] == pytest.approx(peak * 1e3)
    assert out["peak_time_s"] == pytest.approx(0.0)
    assert out["pre_step_error_mrad"] == pytest.approx([1.0, -2.0, 0.5])
    assert out["final_deviation_mrad"] == pytest.approx(peak * math.exp(-1.5 / tau) * 1e3)


def test_step_recovery_never_left_the_band_and_never_came_back() -> None:
    t, e = _first_order(peak=0.1e-3)
    assert step_recovery(t, e, 1.0, 0.5e-3)["recovery_time_s"] == 0.0
    t = np.arange(0.0, 2.5, H)
    e = np.where(t[:, None] >= 1.0, 5e-3, 0.0) * np.ones(3)  # a new steady offset: P control
    out = step_recovery(t, e, 1.0, 0.5e-3)
    assert out["recovery_time_s"] == math.inf
    assert out["final_deviation_mrad"] == pytest.approx(5.0)


def test_step_recovery_refuses_samples_that_miss_the_pre_step_window() -> None:
    t = np.arange(1.0, 2.0, H)
    with pytest.raises(ValueError, match="do not cover"):
        step_recovery(t, np.zeros((len(t), 3)), 1.0, 0.5e-3)
    with pytest.raises(ValueError, match="must be > 0"):
        step_recovery(t, np.zeros((len(t), 3)), 1.5, 0.0)


def test_realtime_timing_reads_the_plant_summary_and_marks_what_is_missing() -> None:
    log = {"command_age_p50_us": 310.0, "command_age_p99_us": 905.5, "deadline_miss_rate": 0.01}
    out = realtime_timing(log)
    assert out["command_age_p50_us"] == 310.0
    assert out["deadline_miss_rate"] == 0.01
    assert math.isnan(out["command_age_max_us"])
    assert all(math.isnan(v) for v in realtime_timing(None).values())


def test_decimate() -> None:
    assert decimate(np.arange(10), 3).tolist() == [0, 3, 6, 9]
    with pytest.raises(ValueError):
        decimate(np.arange(3), 0)


def test_the_host_floor_of_a_realtime_run_is_read_from_its_run_directory(tmp_path):
    import json

    from delta_studies.bench_runs import host_floor

    floor = {"miss_rate": 0.074, "rtt_median_us": 398.5, "period_us": 1000.0}
    (tmp_path / "host.json").write_text(
        json.dumps({"floor": floor, "steal_fraction_during_run": 0.0037})
    )
    assert host_floor(tmp_path) == {
        "floor_miss_rate": 0.074,
        "floor_rtt_median_us": 398.5,
        "steal_fraction": 0.0037,
    }
    (tmp_path / "host.json").write_text(json.dumps({"floor": None}))
    assert host_floor(tmp_path)["floor_miss_rate"] is None
    assert host_floor(tmp_path / "missing") == {
        "floor_miss_rate": None,
        "floor_rtt_median_us": None,
        "steal_fraction": None,
    }
