"""``ros2 bag play BAG --clock [HZ]`` through the ``ros2`` stand-in, as rosbag2 (Jazzy) does it:
/clock at HZ per second of wall time (default 40), each message the player's time, and a bag's
own /clock not replayed (rosbag2 adds /clock to the topics it excludes when --clock is given).

A small bag is written with BagWriter (3 s of log time, a /joint_states every 2 ms; one variant
with its own /clock at every message, 500 Hz); the stand-in plays it to a probe on the test's
domain that subscribes to /clock best effort (what rosbag2's ClockQoS offers; the replay's
reliable /clock matches it too) and to /joint_states. Measured over the playback: /clock
messages per second of wall time, from the span of their values (bag time / rate), and their
spacing in bag time (rate / HZ). Without the HZ applied, the replay sent a /clock before every
later log time: 500 per second.
"""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
STANDIN = REPO / "scripts" / "standin" / "ros2"
T0_NS = 5_000_000_000
STEP_NS = 2_000_000
STEPS = 1501  # 3.000 s of log time
STANDIN_MARK = "The Delta LADRC project's stand-in for ros2"


def _real_ros2_on_path() -> bool:
    for d in os.environ.get("PATH", "").split(os.pathsep):
        exe = Path(d) / "ros2"
        if exe.is_file() and STANDIN_MARK not in exe.read_text(errors="replace"):
            return True
    return False


pytestmark = [
    pytest.mark.ros,
    pytest.mark.slow,
    pytest.mark.skipif(_real_ros2_on_path(), reason="a real ros2 on PATH: the stand-in gives way"),
]


def _bag(path: Path, with_clock: bool) -> Path:
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from delta_bag import BagWriter, QosProfile

    with BagWriter(path) as bag:
        if with_clock:
            bag.add_topic("/clock", "rosgraph_msgs/msg/Clock", [QosProfile(history="unknown")])
        bag.add_topic("/joint_states", "sensor_msgs/msg/JointState", [QosProfile()])
        for k in range(STEPS):
            t = T0_NS + k * STEP_NS
            sec, nsec = divmod(t, 10**9)
            if with_clock:
                clock = Clock()
                clock.clock.sec, clock.clock.nanosec = sec, nsec
                bag.write("/clock", serialize_message(clock), t)
            js = JointState(name=["joint1"], position=[float(k)])
            js.header.stamp.sec, js.header.stamp.nanosec = sec, nsec
            bag.write("/joint_states", serialize_message(js), t)
    return path


def _play(nodes, ros_env, bag: Path, *args: str) -> tuple[list[int], int, str]:
    """Play ``bag`` through the stand-in with ``args``; (/clock values [ns] in arrival order,
    /joint_states received, the player's log)."""
    from probe import Probe
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    clock_ns: list[int] = []
    lock = threading.Lock()

    def on_clock(msg) -> None:
        with lock:
            clock_ns.append(msg.clock.sec * 1_000_000_000 + msg.clock.nanosec)

    with Probe(int(ros_env["ROS_DOMAIN_ID"]), name="clock_probe") as probe:
        best_effort = QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT
        )
        probe.node.create_subscription(Clock, "/clock", on_clock, best_effort)
        probe.subscribe("/joint_states", JointState)
        # the probe and the player discover each other before the first message (the
        # replay's --wait-for-subscribers, which rosbag2 lacks: the stand-in only, see pytestmark)
        wait = ["--wait-for-subscribers", "60", "--delay", "0.5"]
        player = nodes.start(
            "play", "", "", command=[str(STANDIN), "bag", "play", str(bag), *wait, *args]
        )
        assert player.popen.wait(120) == 0, player.log_tail(40)
        probe.wait_for(
            lambda: len(probe.received("/joint_states")) >= STEPS, 30.0, "every /joint_states"
        )
        time.sleep(0.5)
        with lock:
            values = list(clock_ns)
        states = len(probe.received("/joint_states"))
    return values, states, player.log_tail(40)


def _measured(values: list[int], rate: float) -> tuple[float, float, int]:
    """(/clock messages per second of wall time, median spacing [s of bag time], count) over
    the playback: the values after the start time and up to the bag's last log time."""
    last_ns = T0_NS + (STEPS - 1) * STEP_NS
    playing = np.array([v for v in values if T0_NS < v <= last_ns], dtype=np.int64)
    assert playing.size > 10, f"{playing.size} /clock messages during the playback: {values[:20]}"
    assert np.all(np.diff(playing) >= 0), "the playback time went back"
    span_wall_s = (int(playing[-1]) - int(playing[0])) * 1e-9 / rate
    # the span received must be most of the playback's (3 s / rate), or the rate says little
    assert span_wall_s > 0.8 * (last_ns - T0_NS) * 1e-9 / rate, span_wall_s
    per_second = (playing.size - 1) / span_wall_s
    return per_second, float(np.median(np.diff(playing))) * 1e-9, int(playing.size)


def test_bag_play_clock_hz_publishes_clock_at_hz_of_the_playback_time(nodes, ros_env, tmp_path):
    bag = _bag(tmp_path / "states", with_clock=False)
    values, states, log = _play(nodes, ros_env, bag, "--clock", "25")
    assert states == STEPS, log
    per_second, spacing_s, count = _measured(values, rate=1.0)
    # 25 Hz: 75 messages over the 3 s; 10 % either way (a 500 Hz /clock, the stand-in's before,
    # or rosbag2's default 40 Hz would be far outside)
    assert 22.5 <= per_second <= 27.5, (per_second, count, log)
    assert 0.036 <= spacing_s <= 0.044, (spacing_s, log)  # 1/25 s of bag time at rate 1
    assert "/clock at 25 Hz of the playback time" in log, log


def test_bag_play_clock_leaves_the_bag_s_own_clock_out_and_defaults_to_40_hz(
    nodes, ros_env, tmp_path
):
    """A bag with its own /clock at 500 Hz, played at rate 2 with a bare --clock: /clock at
    40 per wall second, each 2/40 s of bag time after the last, and none of the bag's."""
    bag = _bag(tmp_path / "states_and_clock", with_clock=True)
    values, states, log = _play(nodes, ros_env, bag, "--clock", "--rate", "2")
    assert states == STEPS, log
    per_second, spacing_s, count = _measured(values, rate=2.0)
    assert 36.0 <= per_second <= 44.0, (per_second, count, log)
    assert 0.045 <= spacing_s <= 0.055, (spacing_s, log)  # rate / HZ = 2 / 40 s of bag time
    # the bag's /clock (1501 messages, 2 ms apart) would be 750 per wall second at rate 2
    assert len(values) < 0.2 * STEPS, len(values)
    assert "the bag's own /clock not replayed" in log, log
