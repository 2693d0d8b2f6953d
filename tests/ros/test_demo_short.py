"""scripts/demo with a duration shorter than the metrics window (the figure-8 enters at 1 s):
both graphs run, recorded, and the analysis covers what there is and says so, with each run's
verdict first; no traceback, exit 0. Real node processes over real DDS (own ROS_DOMAIN_ID)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.ros


def test_a_demo_shorter_than_the_metrics_window_is_analysed(ros_env, tmp_path):
    out = tmp_path / "demo"
    done = subprocess.run(
        [sys.executable, "-m", "delta_bringup.demo", "--duration", "0.2", "--out", str(out)],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    printed = done.stdout + done.stderr
    assert done.returncode == 0, printed[-3000:]
    assert "Traceback" not in printed, printed[-3000:]
    for label in ("LADRC", "PID"):
        verdict = printed.index(f"[demo] {label}: the plant's verdict: completed")
        shortened = printed.index(f"[demo] {label}: metrics window shortened: the run ends at")
        assert verdict < shortened < printed.index("joint error RMS"), printed[-3000:]
    runs = json.loads((out / "analysis" / "metrics.json").read_text())["runs"]
    assert runs["LADRC"]["run"]["settle_s"] == 0.0 and runs["PID"]["run"]["window_shortened"]
    assert (out / "analysis" / "disturbance.png").is_file()
