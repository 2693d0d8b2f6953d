"""delta_analysis.report.analyze_runs on the synthetic run: every number against its closed
form, the comparison ratios, the settling-window choice, JSON, Markdown and the figures."""

from __future__ import annotations

import json
import math
import struct

import numpy as np
import pytest
import test_analysis_synthetic as syn

from delta_analysis.disturbance import DISTURBANCE_KEYS
from delta_analysis.metrics import METRIC_KEYS
from delta_analysis.report import analyze_runs, format_markdown, format_table
from delta_analysis.runs import AnalysisError
from delta_sim.kinematics import DeltaKinematics


def _png_size(path):
    with open(path, "rb") as f:
        head = f.read(24)
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


@pytest.fixture(scope="module")
def analysed(tmp_path_factory):
    out = tmp_path_factory.mktemp("analysis")
    runs = [syn.synthetic_run("base"), syn.synthetic_run("double", offset_scale=2.0)]
    return analyze_runs(runs, out), out


def test_every_metric_matches_its_closed_form(analysed):
    result, _ = analysed
    m = result["runs"]["base"]
    assert set(METRIC_KEYS) | set(DISTURBANCE_KEYS) <= set(m)
    assert m["joint_rms_mrad"] == pytest.approx(syn.JOINT_RMS_MRAD, rel=1e-12)
    assert m["joint_max_mrad"] == pytest.approx(syn.JOINT_MAX_MRAD, rel=1e-12)
    assert m["torque_rms_nm"] == pytest.approx(syn.TORQUE_RMS_NM, rel=1e-12)
    assert m["torque_peak_nm"] == pytest.approx(syn.TORQUE_PEAK_NM, rel=1e-12)
    assert m["saturation_time_s"] == pytest.approx(syn.SATURATION_S, rel=1e-9)
    s = syn.cached_series()
    w = s["t"] >= syn.SETTLE
    kin = DeltaKinematics(syn.load_robot_params(syn.DEFAULT_ROBOT_YAML).with_payload(2.0))
    e = [np.linalg.norm(kin.forward(a) - kin.forward(b)) for a, b in zip(s["q_ref"][w], s["q"][w])]
    assert m["cartesian_rms_mm"] == pytest.approx(math.sqrt(np.mean(np.square(e))) * 1e3, rel=1e-9)
    # disturbance: the estimate is f_true/b0 + 3 N m exactly
    assert m["disturbance_estimate_vs_total_rms_nm"] == pytest.approx(syn.BIAS_NM, rel=1e-9)
    assert m["disturbance_estimate_vs_total_max_nm"] == pytest.approx(syn.BIAS_NM, rel=1e-9)
    assert m["disturbance_estimate_lag_ms"] == 0.0
    assert m["disturbance_estimate_vs_total_lagged_rms_nm"] == pytest.approx(syn.BIAS_NM, rel=1e-9)
    assert m["disturbance_injected_rms_nm"] == pytest.approx(
        math.sqrt(np.mean(s["disturbance"][w] ** 2)), rel=1e-12
    )
    assert m["disturbance_injected_rms_nm"] == pytest.approx(syn.D_AMP / math.sqrt(2), rel=2e-3)
    diff = s["estimate"][w] - s["disturbance"][w]
    assert m["disturbance_estimate_vs_injected_rms_nm"] == pytest.approx(
        math.sqrt(np.mean(diff**2)), rel=1e-9
    )
    assert m["disturbance_total_rms_nm"] == pytest.approx(
        math.sqrt(np.mean(s["total"][w] ** 2)), rel=1e-9
    )
    r = m["run"]
    assert r["settle_s"] == syn.SETTLE and "entry time" in r["settle_source"]
    assert r["torque_limit_nm"] == syn.LIMIT_NM and r["b0"] == pytest.approx(list(syn.B0))
    assert "loop_timing" not in m  # not a bag


def test_comparison_ratios(analysed):
    result, _ = analysed
    assert result["baseline"] == "base" and result["order"] == ["base", "double"]
    ratio = result["comparison"]["double"]
    assert ratio["joint_rms_mrad"] == pytest.approx(2.0, rel=1e-12)
    assert ratio["joint_max_mrad"] == pytest.approx(2.0, rel=1e-12)
    assert ratio["cartesian_rms_mm"] == pytest.approx(2.0, rel=2e-3)  # FK nearly linear
    assert ratio["torque_rms_nm"] == pytest.approx(1.0, rel=1e-12)
    assert ratio["saturation_time_s"] == pytest.approx(1.0, rel=1e-12)


def test_json_file_holds_the_returned_numbers(analysed):
    result, out = analysed
    on_disk = json.loads((out / "metrics.json").read_text())
    assert on_disk == result
    # no inf/NaN in JSON: the PID-like keys of a run without estimate are strings
    assert json.dumps(on_disk, allow_nan=False)


def test_figures_are_written_and_readable(analysed):
    result, out = analysed
    assert set(result["figures"]) == {
        "path",
        "joints",
        "cartesian_error",
        "torques",
        "disturbance",
        "robot",
    }
    for name, file in result["figures"].items():
        path = out / file
        assert path.stat().st_size > 30_000, name
        width, height = _png_size(path)
        assert 1000 <= width <= 1600 and 800 <= height <= 1200, (name, width, height)


def test_table_and_markdown(analysed):
    result, out = analysed
    table = format_table(result)
    row = next(line for line in table.splitlines() if line.startswith("joint error RMS"))
    cells = row.split()[-3:]
    assert [float(c) for c in cells] == pytest.approx(
        [syn.JOINT_RMS_MRAD, 2 * syn.JOINT_RMS_MRAD, 2.0], rel=1e-3
    )
    assert "ratio = run / baseline (base)" in table
    assert "(b) est - true total RMS" in table
    md = (out / "report.md").read_text()
    assert md == format_markdown(result)
    for file in result["figures"].values():
        assert f"]({file})" in md
    assert "| joint error RMS [mrad] | 1.155 | 2.309 | 2 |" in md
    assert "TOTAL disturbance" in md


def test_default_settle_without_entry_time_and_given_settle(tmp_path):
    run = syn.synthetic_run("bare", with_estimate=False)
    run = run.__class__(
        **{
            **run.__dict__,
            "info": run.info.__class__(
                **{
                    **run.info.__dict__,
                    "entry_time_s": None,
                    "entry_source": "no trajectory parameters",
                }
            ),
        }
    )
    result = analyze_runs([run], tmp_path / "a", figures=False)
    r = result["runs"]["bare"]
    assert r["run"]["settle_s"] == 1.0 and r["run"]["settle_source"].startswith("default 1")
    assert r["disturbance_estimate_vs_total_rms_nm"] == "nan"
    assert result["figures"] == {} and not list((tmp_path / "a").glob("*.png"))
    given = analyze_runs([run], tmp_path / "b", settle_s=0.0, figures=False)
    assert given["runs"]["bare"]["run"]["settle_source"] == "given"
    assert given["runs"]["bare"]["samples"] == syn.N
    with pytest.raises(AnalysisError, match="empty"):
        analyze_runs([run], tmp_path / "c", settle_s=5.0, figures=False)


def test_disturbance_figure_skipped_without_disturbance_or_estimate(tmp_path):
    run = syn.synthetic_run("plain", with_estimate=False)
    run = run.__class__(**{**run.__dict__, "disturbance": np.zeros_like(run.disturbance)})
    result = analyze_runs([run], tmp_path)
    assert "disturbance" not in result["figures"] and "path" in result["figures"]


def test_labels_made_unique_and_baseline_checked(tmp_path):
    runs = [
        syn.synthetic_run("same", with_estimate=False),
        syn.synthetic_run("same", with_estimate=False),
    ]
    result = analyze_runs(runs, tmp_path, figures=False, baseline=None)
    assert result["order"] == ["same", "same#2"]
    with pytest.raises(AnalysisError, match="baseline"):
        analyze_runs(runs, tmp_path, figures=False, baseline="other")
    with pytest.raises(AnalysisError, match="no run"):
        analyze_runs([], tmp_path)
