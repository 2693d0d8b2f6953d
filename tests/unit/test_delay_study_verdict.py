"""The delay study reads a run's divergence from the bag's /plant/run_end, not a log."""

from __future__ import annotations

from rclpy.serialization import serialize_message

from delta_bag import BagWriter
from delta_ros.run_end import RunEnd, build_run_end
from delta_studies.delay_study import _verdict_in


def test_the_verdict_comes_from_the_bag(tmp_path):
    end = RunEnd("failed", 1, 412, 0.412, "plant state became non-finite at t = 0.4120 s")
    with BagWriter(tmp_path / "bag") as bag:
        bag.add_topic("/plant/run_end", "diagnostic_msgs/msg/DiagnosticStatus", [])
        bag.write("/plant/run_end", serialize_message(build_run_end(end)), 412_000_000)
    assert "non-finite" in _verdict_in(tmp_path / "bag")
    assert _verdict_in(tmp_path / "nowhere") == ""
    assert _verdict_in(None) == ""
