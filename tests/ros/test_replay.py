"""The real replay executable publishing a bag to a real subscriber process.

A bag is written here with BagWriter from serialized messages; a subscriber process (this file
run as a script, ``subscribe`` mode: reliable raw subscriptions, /clock included) stores the
bytes it receives; the replay is started as ``ros2 run`` would. Checked: the subscriber gets
exactly the bag's bytes, as many, in order, and /clock advances with them (from the bag's log
times when the bag has no /clock, the bag's own /clock messages when it has). A bag with a
damaged chunk is refused (exit 2, one line naming the chunk) before anything is published;
with --salvage exactly the intact chunks' messages are published.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

HERE = Path(__file__).resolve()
TYPES = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/platform_pose": "geometry_msgs/msg/PointStamped",
    "/clock": "rosgraph_msgs/msg/Clock",
}


# ------------------------------------------------------------------------------------------
# subscriber process (python test_replay.py subscribe OUT --expect TOPIC=N ...)
# ------------------------------------------------------------------------------------------
def subscribe_main(argv: list[str]) -> int:
    import importlib

    import rclpy
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    parser = argparse.ArgumentParser()
    parser.add_argument("out")
    parser.add_argument("--expect", nargs="+", required=True, help="TOPIC=COUNT")
    parser.add_argument("--timeout-s", type=float, default=120.0)
    options = parser.parse_args(argv)
    expect = {item.rsplit("=", 1)[0]: int(item.rsplit("=", 1)[1]) for item in options.expect}
    rclpy.init()
    node = rclpy.create_node("replay_checker")
    qos = QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=10000,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )
    received: dict[str, list[str]] = {topic: [] for topic in expect}
    for topic in expect:
        package, _, name = TYPES[topic].split("/")
        cls = getattr(importlib.import_module(f"{package}.msg"), name)
        node.create_subscription(
            cls, topic, lambda data, t=topic: received[t].append(data.hex()), qos, raw=True
        )
    print("subscribed", flush=True)
    deadline = time.monotonic() + options.timeout_s
    while time.monotonic() < deadline and any(len(received[t]) < n for t, n in expect.items()):
        rclpy.spin_once(node, timeout_sec=0.1)
    end = time.monotonic() + 1.0  # anything extra (a duplicate) would arrive now
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    Path(options.out).write_text(json.dumps(received))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


# ------------------------------------------------------------------------------------------
# tests
# ------------------------------------------------------------------------------------------
def make_bag(path: Path, steps: int, with_clock: bool, chunk_size: int | None = None) -> None:
    from geometry_msgs.msg import PointStamped
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from delta_bag import BagWriter, QosProfile

    t0 = 5_000_000_000
    with BagWriter(path, **({} if chunk_size is None else {"chunk_size": chunk_size})) as bag:
        for topic, type_name in TYPES.items():
            if topic != "/clock" or with_clock:
                bag.add_topic(topic, type_name, [QosProfile(history="unknown", depth=0)])
        for k in range(steps):
            t = t0 + k * 2_000_000  # 2 ms apart in log time
            sec, nsec = divmod(t, 10**9)
            if with_clock:
                clock = Clock()
                clock.clock.sec, clock.clock.nanosec = sec, nsec
                bag.write("/clock", serialize_message(clock), t)
            js = JointState(name=["joint1", "joint2", "joint3"], position=[k, 2.0 * k, -k])
            js.header.stamp.sec, js.header.stamp.nanosec = sec, nsec
            bag.write("/joint_states", serialize_message(js), t)
            if k % 2 == 0:  # a second topic at half the rate
                pose = PointStamped()
                pose.header.stamp = js.header.stamp
                pose.point.x = float(k)
                bag.write("/platform_pose", serialize_message(pose), t + 500_000)


def run_replay(
    nodes,
    ros_env,
    tmp_path: Path,
    bag: Path,
    expect: dict[str, int],
    rate: float = 1.0,
    stepped_input: bytes | None = None,
    timeout_s: float = 120.0,
    extra_args: tuple[str, ...] = (),
) -> dict[str, list[bytes]]:
    out = tmp_path / "received.json"
    log = (tmp_path / "subscriber.log").open("wb")
    subscriber = subprocess.Popen(
        [
            sys.executable,
            str(HERE),
            "subscribe",
            str(out),
            "--timeout-s",
            str(timeout_s),
            "--expect",
            *[f"{t}={n}" for t, n in expect.items()],
        ],
        env=ros_env,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    log.close()
    try:
        deadline = time.monotonic() + 60
        while "subscribed" not in (tmp_path / "subscriber.log").read_text(errors="replace"):
            assert time.monotonic() < deadline and subscriber.poll() is None, (
                tmp_path / "subscriber.log"
            ).read_text()
            time.sleep(0.05)
        pace = ["--stepped"] if stepped_input is not None else ["--rate", str(rate)]
        replay = nodes.start(
            "replay",
            "delta_bag",
            "replay",
            args=[str(bag), *pace, "--wait-for-subscribers", "60", "--delay", "0.5", *extra_args],
            stdin=subprocess.PIPE if stepped_input is not None else subprocess.DEVNULL,
        )
        if stepped_input is not None:
            replay.popen.stdin.write(stepped_input)
            replay.popen.stdin.close()
        assert replay.popen.wait(180) == 0, replay.log_tail()
        if stepped_input is None:
            assert "[replay] published" in replay.log_tail()
        assert subscriber.wait(180) == 0, (tmp_path / "subscriber.log").read_text()
    finally:
        for sig in (signal.SIGINT, signal.SIGKILL):
            if subscriber.poll() is None:
                os.killpg(subscriber.pid, sig)
                with contextlib.suppress(subprocess.TimeoutExpired):
                    subscriber.wait(5)
    return {t: [bytes.fromhex(h) for h in v] for t, v in json.loads(out.read_text()).items()}


def bag_bytes(bag: Path) -> tuple[dict[str, list[bytes]], list[int]]:
    from delta_bag import iter_messages

    by_topic: dict[str, list[bytes]] = {}
    log_times = []
    for message in iter_messages(bag):
        by_topic.setdefault(message.topic, []).append(message.data)
        log_times.append(message.log_time_ns)
    return by_topic, log_times


def clock_ns(data: bytes) -> int:
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock

    msg = deserialize_message(data, Clock)
    return msg.clock.sec * 1_000_000_000 + msg.clock.nanosec


pytestmark = [pytest.mark.ros]


@pytest.mark.slow
def test_replay_publishes_the_bag_bytes_and_clock_from_log_times(nodes, ros_env, tmp_path):
    steps = 400
    bag = tmp_path / "no_clock_bag"
    make_bag(bag, steps, with_clock=False)
    stored, log_times = bag_bytes(bag)
    expected_clock = sorted(set(log_times))
    received = run_replay(
        nodes,
        ros_env,
        tmp_path,
        bag,
        {"/joint_states": steps, "/platform_pose": steps // 2, "/clock": len(expected_clock)},
        rate=4.0,
    )
    assert received["/joint_states"] == stored["/joint_states"]
    assert received["/platform_pose"] == stored["/platform_pose"]
    # /clock: one tick per distinct log time, in order, from the first to the last
    assert [clock_ns(d) for d in received["/clock"]] == expected_clock


@pytest.mark.slow
def test_replay_replays_the_bags_own_clock(nodes, ros_env, tmp_path):
    steps = 300
    bag = tmp_path / "clock_bag"
    make_bag(bag, steps, with_clock=True)
    stored, _ = bag_bytes(bag)
    received = run_replay(
        nodes,
        ros_env,
        tmp_path,
        bag,
        {"/joint_states": steps, "/platform_pose": steps // 2, "/clock": steps},
        rate=10.0,
    )
    assert received == {t: stored[t] for t in received}
    ticks = [clock_ns(d) for d in received["/clock"]]
    assert ticks == sorted(ticks) and len(set(ticks)) == steps


def test_stepped_replay_plays_exactly_the_steps_asked_for(nodes, ros_env, tmp_path):
    """Enter = 1 step, N = N steps, then q: the subscriber gets those steps and nothing more
    (a step = one log time; the bag's /platform_pose lies 0.5 ms after its /joint_states)."""
    steps = 40
    bag = tmp_path / "clock_bag"
    make_bag(bag, steps, with_clock=True)
    groups: dict[int, list[tuple[str, bytes]]] = {}
    from delta_bag import iter_messages

    for message in iter_messages(bag):
        groups.setdefault(message.log_time_ns, []).append((message.topic, message.data))
    answers = b"\n4\nnonsense\n\n1\n\nq\n"
    played_steps = 1 + 4 + 1 + 1 + 1  # "", "4", (nonsense: asked again) "", "1", ""
    played = [groups[t] for t in sorted(groups)[:played_steps]]
    expected: dict[str, list[bytes]] = {}
    for group in played:
        for topic, data in group:
            expected.setdefault(topic, []).append(data)
    received = run_replay(
        nodes,
        ros_env,
        tmp_path,
        bag,
        {t: len(v) for t, v in expected.items()},
        stepped_input=answers,
        timeout_s=60.0,
    )
    assert received == expected
    log = (tmp_path / "logs" / "replay.log").read_text()
    assert log.count("[replay] next step") == 6, log  # before each answer but the nonsense
    assert "not understood: 'nonsense'" in log


def test_stepped_replay_continues_timed_on_c(nodes, ros_env, tmp_path):
    steps = 60
    bag = tmp_path / "no_clock_bag"
    make_bag(bag, steps, with_clock=False)
    stored, log_times = bag_bytes(bag)
    received = run_replay(
        nodes,
        ros_env,
        tmp_path,
        bag,
        {"/joint_states": steps, "/platform_pose": steps // 2, "/clock": len(set(log_times))},
        stepped_input=b"3\nc\n",
        timeout_s=60.0,
    )
    assert received["/joint_states"] == stored["/joint_states"]
    assert received["/platform_pose"] == stored["/platform_pose"]


def test_stepper_reads_lines_unbuffered_and_stops_at_the_end_of_input():
    from delta_bag.replay_node import Stepper
    from delta_ros.run import StopFlag

    read, write = os.pipe()
    os.write(write, b"2\n\nc")  # several lines in one read, the last without \n
    os.close(write)
    said: list[str] = []
    with os.fdopen(read, "rb") as stream:
        stepper = Stepper(stream, StopFlag(), say=said.append)
        admitted = [stepper.admit(t) for t in (0, 0, 1, 2, 2, 3)]
    assert admitted == ["step", "step", "step", "step", "step", "timed"]
    assert len(said) == 3
    read, write = os.pipe()
    os.close(write)
    with os.fdopen(read, "rb") as stream:
        assert Stepper(stream, StopFlag(), say=said.append).admit(0) is None


def test_stepper_stops_waiting_when_stop_is_set():
    import threading

    from delta_bag.replay_node import Stepper
    from delta_ros.run import StopFlag

    read, write = os.pipe()
    stop = StopFlag()
    threading.Timer(0.3, stop.set).start()
    with os.fdopen(read, "rb") as stream:
        started = time.monotonic()
        assert Stepper(stream, stop, say=lambda _: None).admit(0) is None
        assert time.monotonic() - started < 5.0
    os.close(write)


def test_replay_stops_mid_bag_on_sigint(nodes, ros_env, tmp_path):
    bag = tmp_path / "long_bag"
    make_bag(bag, 5000, with_clock=False)  # 10 s of log time
    replay = nodes.start("replay", "delta_bag", "replay", args=[str(bag), "--rate", "1"])
    time.sleep(3.0)  # start-up (~1 s), then playing
    assert replay.popen.poll() is None, replay.log_tail()
    started = time.monotonic()
    os.killpg(replay.popen.pid, signal.SIGINT)
    assert replay.popen.wait(10) == 0, replay.log_tail()
    assert time.monotonic() - started < 3.0, "stopped at once, not at the end of the bag"
    assert "[replay] stopped early after" in replay.log_tail()


def _damage_chunk(bag: Path, k: int) -> tuple[dict, dict[str, list[bytes]], list[int]]:
    """Flip a byte in the middle of chunk k; return its index entry and, by mcap's own parser,
    the intact chunks' message bytes per topic and their log times."""
    from mcap.data_stream import ReadDataStream
    from mcap.reader import make_reader
    from mcap.records import Chunk, Message
    from mcap.stream_reader import breakup_chunk

    mcap_file = bag / f"{bag.name}_0.mcap"
    kept: dict[str, list[bytes]] = {}
    log_times: list[int] = []
    with open(mcap_file, "rb") as stream:
        summary = make_reader(stream).get_summary()
        topics = {c.id: c.topic for c in summary.channels.values()}
        for i, index in enumerate(summary.chunk_indexes):
            if i == k:
                continue
            stream.seek(index.chunk_start_offset + 9)
            for record in breakup_chunk(Chunk.read(ReadDataStream(stream)), validate_crc=True):
                if isinstance(record, Message):
                    kept.setdefault(topics[record.channel_id], []).append(record.data)
                    log_times.append(record.log_time)
        target = summary.chunk_indexes[k]
    data = bytearray(mcap_file.read_bytes())
    data[target.chunk_start_offset + target.chunk_length // 2] ^= 0xFF
    mcap_file.write_bytes(bytes(data))
    entry = {
        "offset": target.chunk_start_offset,
        "start": target.message_start_time,
        "end": target.message_end_time,
    }
    return entry, kept, log_times


def test_replay_refuses_a_damaged_bag_before_publishing(nodes, tmp_path):
    bag = tmp_path / "damaged_bag"
    make_bag(bag, 400, with_clock=False, chunk_size=4096)
    chunk, kept, _ = _damage_chunk(bag, 3)
    replay = nodes.start("replay", "delta_bag", "replay", args=[str(bag), "--rate", "100"])
    assert replay.popen.wait(60) == 2, replay.log_tail()
    log = replay.log_tail()
    (line,) = [text for text in log.splitlines() if text.startswith("[refused]")]
    start, end = chunk["start"] / 1e9, chunk["end"] / 1e9
    readable = sum(map(len, kept.values()))
    assert f"is damaged: damaged_bag_0.mcap chunk 3 at byte {chunk['offset']} (" in line
    assert f"log time {start:.6f}-{end:.6f} s, {600 - readable} messages: " in line
    assert "fails its CRC" in line
    assert f"[{readable} messages readable of the 600 metadata.yaml promises]" in line
    assert "[replay] published" not in log


@pytest.mark.slow
def test_replay_with_salvage_publishes_exactly_the_intact_chunks(nodes, ros_env, tmp_path):
    bag = tmp_path / "damaged_bag"
    make_bag(bag, 400, with_clock=False, chunk_size=4096)
    chunk, kept, log_times = _damage_chunk(bag, 3)
    assert 0 < len(kept["/joint_states"]) < 400
    expected_clock = sorted(set(log_times))
    received = run_replay(
        nodes,
        ros_env,
        tmp_path,
        bag,
        {
            "/joint_states": len(kept["/joint_states"]),
            "/platform_pose": len(kept["/platform_pose"]),
            "/clock": len(expected_clock),
        },
        rate=4.0,
        extra_args=("--salvage",),
    )
    assert received["/joint_states"] == kept["/joint_states"]
    assert received["/platform_pose"] == kept["/platform_pose"]
    assert [clock_ns(d) for d in received["/clock"]] == expected_clock
    log = (tmp_path / "logs" / "replay.log").read_text()
    assert f"[replay] skipped damaged_bag_0.mcap chunk 3 at byte {chunk['offset']}" in log
    assert f"[replay] published {len(log_times)} messages" in log


def test_stop_flag_wait_ends_on_a_signal_handled_while_waiting():
    """The handler runs on the waiting thread itself: a lock-taking Event could deadlock here."""
    import threading

    from delta_ros.run import stop_on_signals

    with stop_on_signals() as stop:
        for _ in range(20):  # signals landing at random points of wait()
            threading.Timer(0.013, os.kill, (os.getpid(), signal.SIGINT)).start()
            started = time.monotonic()
            assert stop.wait(10.0)
            assert time.monotonic() - started < 2.0
            stop.clear()


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "subscribe":
        raise SystemExit(subscribe_main(sys.argv[2:]))
    raise SystemExit("usage: test_replay.py subscribe OUT --expect TOPIC=N ...")


@pytest.mark.parametrize("rate", [10.0, 100.0])
def test_replay_at_any_rate_delivers_every_message_to_a_reliable_subscriber(
    nodes, ros_env, tmp_path, rate
):
    """--rate 10 used to arrive 3-35 messages short (keep_last 1000 writers overwrote samples
    before a slower subscriber acknowledged them); --rate 100 asks for 50 kHz, far more than one
    subscriber takes, so the replay has to wait for it."""
    steps = 5000
    bag = tmp_path / "fast_bag"
    make_bag(bag, steps, with_clock=True)
    stored, _ = bag_bytes(bag)
    received = run_replay(
        nodes,
        ros_env,
        tmp_path,
        bag,
        {"/joint_states": steps, "/platform_pose": steps // 2, "/clock": steps},
        rate=rate,
    )
    for topic in ("/joint_states", "/platform_pose", "/clock"):
        assert len(received[topic]) == len(stored[topic]), topic
        assert received[topic] == stored[topic], topic
    log = (tmp_path / "logs" / "replay.log").read_text()
    assert "could not be published" not in log and "not acknowledged" not in log, log[-2000:]
