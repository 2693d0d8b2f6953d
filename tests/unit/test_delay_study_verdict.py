"""The delay study reads a run's divergence from the bag's /plant/run_end, not a log, and from
the run's own plant's announcement, not another plant's on the same domain."""

from __future__ import annotations

from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from delta_bag import BagWriter
from delta_ros.run_end import RunEnd, build_run_end
from delta_studies.delay_study import verdict_in

RUN_END = ("/plant/run_end", "diagnostic_msgs/msg/DiagnosticStatus")
DIVERGED = RunEnd("failed", 1, 412, 0.412, "plant state became non-finite at t = 0.4120 s")


def state(k: int) -> bytes:
    msg = JointState(name=["joint1", "joint2", "joint3"], position=[0.3] * 3)
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 1_000_000, 1_000_000_000)
    return serialize_message(msg)


def test_the_verdict_comes_from_the_bag(tmp_path):
    with BagWriter(tmp_path / "bag") as bag:
        bag.add_topic(*RUN_END, [])
        bag.write(RUN_END[0], serialize_message(build_run_end(DIVERGED)), 412_000_000)
    assert "non-finite" in verdict_in(tmp_path / "bag")
    assert verdict_in(tmp_path / "nowhere") == ""
    assert verdict_in(None) == ""


def test_another_plants_later_announcement_is_not_the_runs_verdict(tmp_path):
    """The run's plant diverged at step 412; a second graph's plant, whose announcement came
    last, says it completed at t = 0.1 s, before this run's last state: it is not this run's."""
    other = RunEnd("completed", 0, 100, 0.1, "completed at t = 0.100 s")
    t0 = 1_000_000_000_000
    with BagWriter(tmp_path / "bag") as bag:
        bag.add_topic(*RUN_END, [])
        bag.add_topic("/joint_states", "sensor_msgs/msg/JointState", [])
        for k in range(413):
            bag.write("/joint_states", state(k), t0 + k * 1_000_000)
        bag.write(RUN_END[0], serialize_message(build_run_end(DIVERGED)), t0 + 413_000_000)
        bag.write(RUN_END[0], serialize_message(build_run_end(other)), t0 + 414_000_000)
    assert "non-finite" in verdict_in(tmp_path / "bag")
