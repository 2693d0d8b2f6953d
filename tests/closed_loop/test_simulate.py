"""scripts/simulate: the side-by-side table and the JSON, on a shortened disturbed figure-8."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest
import yaml

import delta_bringup.simulate as delta_simulate
from delta_analysis.metrics import METRIC_KEYS

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def short_scenario(tmp_path_factory) -> Path:
    doc = yaml.safe_load((REPO / "config" / "scenarios" / "figure8_triangle.yaml").read_text())
    doc["scenario"].update(name="f8t_short", duration_s=1.5)
    path = tmp_path_factory.mktemp("scenario") / "f8t_short.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


@pytest.fixture(scope="module")
def cli_run(short_scenario, tmp_path_factory):
    out = tmp_path_factory.mktemp("out") / "result.json"
    proc = subprocess.run(
        [str(REPO / "scripts" / "simulate"), "--scenario", str(short_scenario), "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"),
    )
    return proc, out


def test_table_and_json(cli_run):
    proc, out = cli_run
    assert proc.returncode == 0, proc.stderr
    data = json.loads(out.read_text())
    assert data["scenario"] == "f8t_short" and data["settle_s"] == 1.0
    for c in ("ladrc", "pid"):
        assert set(METRIC_KEYS) <= set(data[c])
        assert data[c]["samples"] == 501  # t = 1.000 .. 1.500 s at 1 ms
        assert data[c]["faults"] == 0
    ratio = data["ladrc"]["cartesian_rms_mm"] / data["pid"]["cartesian_rms_mm"]
    assert data["ratio_ladrc_over_pid"]["cartesian_rms_mm"] == pytest.approx(ratio, rel=1e-12)
    # LADRC ahead of the configured PID, plain (measured 0.03) or with feedforward (0.75 here)
    assert 0.0 < ratio < 1.0
    text = proc.stdout
    assert "metrics over t >= 1 s (the trajectory's entry time, the blend from rest)" in text
    header = next(line for line in text.splitlines() if "LADRC" in line and "PID" in line)
    assert header.index("LADRC") < header.index("PID")
    for label in (
        "joint error RMS [mrad]",
        "Cartesian error max [mm]",
        "torque peak [N m]",
        "saturation time [s]",
        "LADRC / PID Cartesian RMS",
    ):
        assert label in text
    row = next(line for line in text.splitlines() if line.startswith("Cartesian error RMS [mm]"))
    lad, pid = (float(v) for v in row.split()[-2:])
    assert lad == pytest.approx(data["ladrc"]["cartesian_rms_mm"], rel=1e-3)
    assert pid == pytest.approx(data["pid"]["cartesian_rms_mm"], rel=1e-3)


def test_settle_and_controller_options(short_scenario, tmp_path, capsys):
    out = tmp_path / "ladrc.json"
    assert (
        delta_simulate.main(
            [
                "--scenario",
                str(short_scenario),
                "--controllers",
                "ladrc",
                "--settle",
                "0.5",
                "--json",
                str(out),
            ]
        )
        == 0
    )
    data = json.loads(out.read_text())
    assert "pid" not in data and data["settle_s"] == 0.5
    assert data["ladrc"]["samples"] == 1001
    assert "t >= 0.5 s (given)" in capsys.readouterr().out


@pytest.mark.parametrize(
    "args, message",
    [
        (["--controllers", "ladrc,mpc"], "--controllers"),
        (["--settle", "-1"], "--settle"),
    ],
)
def test_bad_arguments_exit_2(short_scenario, capsys, args, message):
    with pytest.raises(SystemExit) as exc:
        delta_simulate.main(["--scenario", str(short_scenario), *args])
    assert exc.value.code == 2 and message in capsys.readouterr().err


def test_refusals_name_the_problem(short_scenario, tmp_path, capsys):
    assert delta_simulate.main(["--scenario", str(tmp_path / "missing.yaml")]) == 2
    assert "scenario file not found" in capsys.readouterr().err
    assert delta_simulate.main(["--scenario", str(short_scenario), "--settle", "2"]) == 2
    assert "leaves no samples" in capsys.readouterr().err
