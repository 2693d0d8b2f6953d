"""scripts/studies frontier (library delta_studies.frontier) on a tiny grid, offline:

- the noise torque of the held-reference run is the sensor's alone: PID with and without
  feedforward give the same command bit for bit (the held reference has rdot = rddot = 0), and
  LADRC's equals the single-joint linear loop's response to the sensor (an independent
  computation: impulse-response sum, no robot) within a few per cent;
- error falls and noise torque rises with w_c;
- the frontiers are non-dominated sets of the stable tunings, the ratios are read off them,
  the model errors reach the re-run tunings, and the command line writes and redraws its
  files.
"""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

from delta_ladrc.tuning import linear_noise_torque_rms
from delta_studies import cases as dc
from delta_studies import frontier as fr
from delta_studies import studies as ds

CONFIG = fr.FrontierConfig(
    controller_bandwidths_rad_s=(20.0, 40.0),
    observer_ratios=(5.0,),
    filter_pole_ratios=(7.0,),
    duration_s=2.5,  # entry 1 s + 1.5 s
    noise_duration_s=2.5,
)


@pytest.fixture(scope="module")
def study():
    return fr.frontier_study(CONFIG, processes=2, graph_count=0, say=lambda _: None)


def _rows(rows, family):
    return sorted((r for r in rows if r["family"] == family), key=lambda r: r["w_c_rad_s"])


def test_the_grid_holds_the_shipped_tunings(study):
    labels = [fr.row_tuning(r).label for r in study["rows"]]
    assert len(labels) == 6 == len(set(labels))
    assert study["shipped"]["ladrc"]["tuning"] == "ladrc w_c 40 w_o/w_c 5"
    assert study["shipped"]["pid"]["tuning"] == "pid w_c 40 p/w_c 7"


def test_noise_torque_is_the_sensors_alone(study):
    pid, plain = _rows(study["rows"], "pid"), _rows(study["rows"], "pid_plain")
    for a, b in zip(pid, plain):
        # same feedback, the feedforward sees a held reference: the same command to the bit
        assert a["noise_torque_nm"] == b["noise_torque_nm"]
        assert b["error_mm"] > 10.0 * a["error_mm"], "but plain PID lags the figure-8"
    b0 = dc.nominal_b0()
    sigma = math.hypot(CONFIG.noise_std_rad, CONFIG.quantization_rad / math.sqrt(12.0))
    for r in _rows(study["rows"], "ladrc"):
        linear = linear_noise_torque_rms(r["w_c_rad_s"], r["w_o_rad_s"], b0, b0, 1e-3, sigma)
        # measured: 0.3 % at w_c 20, 1.6 % at w_c 40 (the truth model's 1/M_ii is not b0)
        assert r["noise_torque_nm"] == pytest.approx(linear, rel=0.05)


def test_error_falls_and_noise_torque_rises_with_bandwidth(study):
    for family in fr.FAMILIES:
        low, high = _rows(study["rows"], family)
        assert high["noise_torque_nm"] > 2.5 * low["noise_torque_nm"], family
        assert high["error_mm"] < 0.5 * low["error_mm"], family
    # plain PID at w_c 20 lags by over 50 mrad RMS ("error large"), which is not instability
    slow_plain = _rows(study["rows"], "pid_plain")[0]
    assert slow_plain["verdict"] == "error large" and slow_plain["stable"]


def test_frontiers_and_the_ratios_read_off_them(study):
    for family, front in study["fronts"].items():
        stable = [r for r in study["rows"] if r["family"] == family and r["stable"]]
        for r in stable:  # every stable tuning is on the frontier or dominated by a point of it
            assert r in front or any(
                f["noise_torque_nm"] <= r["noise_torque_nm"] and f["error_mm"] <= r["error_mm"]
                for f in front
            )
    # two tunings per family, each trading error for noise torque: both on the frontier
    assert all(len(front) == 2 for front in study["fronts"].values())
    n = study["comparisons"]["ladrc/pid"]["equal_noise"]
    lo, hi = n["range"]
    assert lo == pytest.approx(_rows(study["rows"], "pid")[0]["noise_torque_nm"])
    assert hi == pytest.approx(_rows(study["rows"], "ladrc")[1]["noise_torque_nm"])
    assert 0.1 < n["min"] <= n["median"] <= n["max"] < 1.0  # LADRC ahead across the range
    assert any(line.startswith("frontier_ratio=") for line in fr.headline(study))


def test_model_errors_reach_the_re_run_tunings(study):
    nominal = {fr.row_tuning(r).label: r for r in study["rows"]}
    payload = study["model_errors"]["payload+100%"]["rows"]
    b0 = study["model_errors"]["b0-50%"]["rows"]
    assert [fr.row_tuning(r).label for r in payload] == [fr.row_tuning(r).label for r in b0]
    for r in payload:  # twice the payload: more inertia to move, a larger error
        before = nominal[fr.row_tuning(r).label]["error_mm"]
        # (plain PID's error is its lag behind the reference, which the payload hardly changes)
        assert r["error_mm"] > (1.0 if r["family"] == "pid_plain" else 1.2) * before
    for r in b0:  # half the b0: twice the gains in N m, more noise in the command
        assert r["noise_torque_nm"] > 1.8 * nominal[fr.row_tuning(r).label]["noise_torque_nm"]


def test_outputs_and_replot(study, tmp_path, capsys):
    paths = fr.write_outputs(study, tmp_path)
    assert (tmp_path / "frontier.png").stat().st_size > 10_000
    text = (tmp_path / "frontier.md").read_text()
    assert "frontier_ratio=" in text and "**(shipped)**" in text
    data = json.loads((tmp_path / "frontier.json").read_text())
    assert len(data["rows"]) == 6 and set(paths) == {"figure", "markdown", "json"}
    (tmp_path / "frontier.png").unlink()
    assert ds.main(["frontier", "--replot", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "frontier.png").is_file()
    assert "frontier.png" in capsys.readouterr().out


def test_the_noise_only_run_must_hold_the_start_pose():
    fr.check_held_pose(CONFIG)  # 'hold': the workspace centre, where the figure-8 starts
    with pytest.raises(fr.StudyError, match="must hold the start pose"):
        fr.check_held_pose(dataclasses.replace(CONFIG, noise_trajectory="circle"))
