"""Runtime parameter changes in the analysis: read from a bag's /parameter_applied, marked on
the figures, and the metrics split into segments before and after (closed forms of the
synthetic run)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import test_analysis_synthetic as syn

from delta_analysis.report import analyze_runs, format_markdown, format_table
from delta_analysis.runs import UNNAMED_CLIENT, ParameterChange, load_bag_run

CHANGE_STEP = 1500
OFFSET_AFTER = 0.5e-3  # rad: joint2's offset after the change (2e-3 before)


def changed_series():
    s = syn.cached_series()
    s["q"][CHANGE_STEP:, 1] = s["q_ref"][CHANGE_STEP:, 1] + OFFSET_AFTER
    return s


def test_segment_metrics_before_and_after_a_change(tmp_path):
    s = changed_series()
    run = syn.synthetic_run("changed")
    change = ParameterChange(
        CHANGE_STEP * syn.H, CHANGE_STEP, "/joint1/controller", {"observer_bandwidth_rad_s": 500.0}
    )
    run = dataclasses.replace(run, q=s["q"], parameter_changes=(change,))
    result = analyze_runs([run], tmp_path)
    m = result["runs"]["changed"]
    assert m["parameter_changes"] == [change.to_dict()]
    assert change.to_dict()["step"] == 1500
    before, after = m["segments"]
    assert (before["from_s"], before["to_s"]) == (syn.SETTLE, 1.5)
    assert (after["from_s"], after["to_s"]) == (1.5, pytest.approx(2.0))
    assert before["changed"] == [] and after["changed"] == [
        "/joint1/controller observer_bandwidth_rad_s = 500"
    ]
    # one joint off by a constant: the RMS over the three joints is offset / sqrt(3)
    assert before["joint_rms_mrad"] == pytest.approx(2.0 / math.sqrt(3.0), rel=1e-12)
    assert after["joint_rms_mrad"] == pytest.approx(0.5 / math.sqrt(3.0), rel=1e-12)
    assert before["joint_max_mrad"] == pytest.approx(2.0, rel=1e-12)
    assert before["disturbance_estimate_vs_total_rms_nm"] == pytest.approx(syn.BIAS_NM, rel=1e-9)
    # the whole-window numbers are the usual ones
    n_before, n_after = 500, 501
    whole = math.sqrt((n_before * 4.0 + n_after * 0.25) / (3 * (n_before + n_after)))
    assert m["joint_rms_mrad"] == pytest.approx(whole, rel=1e-12)
    assert "parameter_changes" in result["figures"]
    assert (tmp_path / "parameter_changes.png").stat().st_size > 10_000
    table = format_table(result)
    assert "t = 1.500 s (step 1500): /joint1/controller observer_bandwidth_rad_s = 500" in table
    assert "metrics per segment" in table and "t in [1, 1.5) s" in table
    markdown = format_markdown(result)
    assert "## Parameter changes" in markdown and "| joint error RMS [mrad] |" in markdown


def test_changes_are_read_from_the_bag_at_their_step(tmp_path):
    applied = (
        (CHANGE_STEP, "/joint1/controller", {"observer_bandwidth_rad_s": 500.0}),
        (1800, "/plant", {"disturbance_amplitude_nm": [1.0, 2.0, 3.0], "payload_kg": 3.0}),
    )
    bag = syn.write_bag(tmp_path / "bag", changed_series(), applied=applied)
    run = load_bag_run(bag, params_dir=syn.write_params(tmp_path / "params"))
    # no schedule holds them and no parameter client is in the bag: set by an unnamed client
    assert run.parameter_changes == (
        ParameterChange(
            1.5, 1500, "/joint1/controller", {"observer_bandwidth_rad_s": 500.0}, UNNAMED_CLIENT
        ),
        ParameterChange(
            1.8,
            1800,
            "/plant",
            {"disturbance_amplitude_nm": [1.0, 2.0, 3.0], "payload_kg": 3.0},
            UNNAMED_CLIENT,
        ),
    )
    result = analyze_runs([run], tmp_path / "out", figures=False)
    segments = result["runs"][run.label]["segments"]
    assert [(g["from_s"], g["to_s"]) for g in segments] == [(1.0, 1.5), (1.5, 1.8), (1.8, 2.0)]
    assert segments[1]["joint_rms_mrad"] == pytest.approx(0.5 / math.sqrt(3.0), rel=1e-12)
    notes = result["runs"][run.label]["run"]["notes"]
    assert any("payload_kg changed at runtime" in n for n in notes)


def test_a_run_without_changes_has_no_segments(tmp_path):
    result = analyze_runs([syn.synthetic_run("plain")], tmp_path, figures=False)
    assert "segments" not in result["runs"]["plain"]
    assert "parameter changes" not in format_table(result)
    assert np.isfinite(result["runs"]["plain"]["joint_rms_mrad"])
