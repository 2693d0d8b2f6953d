"""The real recorder executable against a real publisher process, on an isolated domain.

The publisher (this file run as a script, ``publish`` mode) sends every project topic of
docs/model.md's topic table at each step k, stamped k * period, with the plant's QoS (/clock
first, then the rest; markers every ``--marker-every`` steps). The recorder is started as
``ros2 run`` would (install/delta_sim/lib/delta_sim/recorder, found through the ament index).

Checked: SIGINT gives a complete bag holding exactly one message per step per topic (no loss,
no duplicate, in order), metadata.yaml and the MCAP statistics agree, QoS and type hashes come
from the graph; SIGKILL after the recorder took every step loses less than 0.1 s of simulated
time (its chunk budget), and the installed ``reindex`` then gives a bag with every message of
the torn file's complete chunks (counted with the mcap library).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

PROJECT_TOPICS = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/joint_states": "sensor_msgs/msg/JointState",
    "/joint_reference": "trajectory_msgs/msg/JointTrajectory",
    "/platform_reference": "geometry_msgs/msg/PointStamped",
    **{f"/joint{j}/effort_command": "sensor_msgs/msg/JointState" for j in (1, 2, 3)},
    **{f"/joint{j}/eso_state": "sensor_msgs/msg/JointState" for j in (1, 2, 3)},
    "/plant/disturbance": "sensor_msgs/msg/JointState",
    "/platform_pose": "geometry_msgs/msg/PointStamped",
    "/robot_markers": "visualization_msgs/msg/MarkerArray",
}
# recorded by default too: /diagnostics (the plant's verdict on the commands), the parameter
# changes and /plant/run_end; the synthetic publisher publishes none of them (its node's own
# parameter event at start-up may or may not reach the recorder), so they are left out of the
# counts
PARAMETER_TOPICS = ("/parameter_events", "/parameter_applied")
# the nodes' parameter announcements (delta_ros.params): here the recorder's own alone
ANNOUNCEMENTS = "/run/parameters"
RECORDED_TOPICS = {
    **PROJECT_TOPICS,
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/plant/run_end": "diagnostic_msgs/msg/DiagnosticStatus",
    **{topic: "rcl_interfaces/msg/ParameterEvent" for topic in PARAMETER_TOPICS},
    ANNOUNCEMENTS: "rcl_interfaces/msg/ParameterEvent",
    # the robot (from the plant; the synthetic publisher publishes none of them)
    "/robot_description": "std_msgs/msg/String",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/tf": "tf2_msgs/msg/TFMessage",
}
PERIOD_NS = 1_000_000
HERE = Path(__file__).resolve()


# ------------------------------------------------------------------------------------------
# publisher process (python test_recorder.py publish ...)
# ------------------------------------------------------------------------------------------
def publish_main(argv: list[str]) -> int:
    import importlib

    import rclpy
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=0, help="0: until SIGINT")
    parser.add_argument("--marker-every", type=int, default=50)
    parser.add_argument("--period-s", type=float, default=0.001)
    parser.add_argument(
        "--linger-s", type=float, default=0.0, help="stay up this long after the last step"
    )
    options = parser.parse_args(argv)
    rclpy.init()
    node = rclpy.create_node("synthetic_publisher")

    def qos(depth: int) -> QoSProfile:
        # keep_all: a sample the transport dropped (a full receive buffer on a loaded machine)
        # is repaired by retransmission only if the writer still holds it; keep_last 100 at
        # 1 kHz would have overwritten it before the repair (the loss then is the publisher's,
        # not the recorder's). The recorder's own queue (keep_last 1000) is still under test.
        return QoSProfile(
            history=HistoryPolicy.KEEP_ALL,
            depth=depth,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.VOLATILE,
        )

    publishers = {}
    classes = {}
    for topic, type_name in PROJECT_TOPICS.items():
        package, _, name = type_name.split("/")
        classes[topic] = getattr(importlib.import_module(f"{package}.msg"), name)
        depth = 10 if topic == "/clock" else 1 if topic == "/robot_markers" else 100
        publishers[topic] = node.create_publisher(classes[topic], topic, qos(depth))
    # Start only once the recorder has a reliable subscription on every topic (its /clock
    # subscription starts best-effort and is made reliable when it sees this publisher).
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        if all(
            any(
                i.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                for i in node.get_subscriptions_info_by_topic(topic)
            )
            for topic in PROJECT_TOPICS
        ):
            break
        time.sleep(0.05)
    else:
        print("no reliable recorder subscription on every topic", flush=True)
        return 3
    time.sleep(0.3)
    from visualization_msgs.msg import Marker

    msgs = {topic: cls() for topic, cls in classes.items()}
    msgs["/joint_reference"].joint_names = ["joint1", "joint2", "joint3"]
    from trajectory_msgs.msg import JointTrajectoryPoint

    point = JointTrajectoryPoint()
    msgs["/joint_reference"].points = [point]
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    start = time.monotonic()
    k = 0
    while not stop and (options.steps == 0 or k < options.steps):
        sec, nsec = divmod(k * PERIOD_NS, 1_000_000_000)
        clock = msgs["/clock"]
        clock.clock.sec, clock.clock.nanosec = sec, nsec
        publishers["/clock"].publish(clock)
        for topic, msg in msgs.items():
            if topic == "/clock":
                continue
            if topic == "/robot_markers":
                if k % options.marker_every:
                    continue
                msg.markers = [Marker(id=k)]
                publishers[topic].publish(msg)
                continue
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
            if topic == "/joint_reference":
                point.positions = [float(k), 0.0, 0.0]
            elif hasattr(msg, "position"):
                msg.name = ["joint1", "joint2", "joint3"]
                msg.position = [float(k), 1.0, 2.0]
                msg.velocity = [0.0, 0.0, 0.0]
                msg.effort = [0.1, 0.2, 0.3]
            else:
                msg.point.x = float(k)
            publishers[topic].publish(msg)
        k += 1
        delay = start + k * options.period_s - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    from rclpy.duration import Duration

    if not stop:
        for publisher in publishers.values():
            publisher.wait_for_all_acked(Duration(seconds=10))
    print(f"published {k} steps", flush=True)
    lingering = time.monotonic() + options.linger_s
    while not stop and time.monotonic() < lingering:
        time.sleep(0.05)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def publish_custom_main(argv: list[str]) -> int:
    """/custom/status (std_msgs/String, best-effort) and /custom/latched (transient_local)."""
    import rclpy
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    count = int(argv[0])
    rclpy.init()
    node = rclpy.create_node("custom_publisher")
    latched = node.create_publisher(
        String,
        "/custom/latched",
        QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=1,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        ),
    )
    status = node.create_publisher(
        String,
        "/custom/status",
        QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=50, reliability=ReliabilityPolicy.BEST_EFFORT
        ),
    )
    latched.publish(String(data="published before anyone listened"))
    print("latched sent", flush=True)

    def subscribed(topic, **policy) -> bool:
        return any(
            all(getattr(i.qos_profile, k) == v for k, v in policy.items())
            for i in node.get_subscriptions_info_by_topic(topic)
        )

    deadline = time.monotonic() + 60.0
    while not (
        subscribed("/custom/status", reliability=ReliabilityPolicy.BEST_EFFORT)
        and subscribed("/custom/latched", durability=DurabilityPolicy.TRANSIENT_LOCAL)
    ):
        if time.monotonic() > deadline:
            print("the recorder did not adapt its subscriptions", flush=True)
            return 3
        time.sleep(0.05)
    time.sleep(0.3)
    for k in range(count):
        status.publish(String(data=f"status {k}"))
        time.sleep(0.002)
    time.sleep(1.0)
    print(f"published {count}", flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def durabilities_main(argv: list[str]) -> int:
    """Print the durability each recorder subscription on the topics of ``argv`` requests, once
    a subscription is on every one of them (no publisher is created)."""
    import rclpy

    rclpy.init()
    node = rclpy.create_node("qos_probe")
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        infos = {t: node.get_subscriptions_info_by_topic(t) for t in argv}
        if all(infos.values()):
            for topic, found in infos.items():
                names = sorted({i.qos_profile.durability.name.lower() for i in found})
                print(f"{topic} {','.join(names)}", flush=True)
            break
        time.sleep(0.05)
    else:
        print("no subscription on every topic", flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


# ------------------------------------------------------------------------------------------
# tests
# ------------------------------------------------------------------------------------------
def start_publisher(env: dict, log: Path, *args: str) -> subprocess.Popen:
    handle = log.open("wb")
    try:
        return subprocess.Popen(
            [sys.executable, str(HERE), "publish", *args],
            env=env,
            stdout=handle,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    finally:
        handle.close()


def stop_group(popen: subprocess.Popen, sig: int = signal.SIGINT, timeout: float = 10.0) -> None:
    """Signal the process group; escalate to SIGKILL; never leave a child behind."""
    for s in (sig, signal.SIGKILL):
        if popen.poll() is not None:
            break
        try:
            os.killpg(popen.pid, s)
        except ProcessLookupError:
            break
        with contextlib.suppress(subprocess.TimeoutExpired):
            popen.wait(timeout)
    with contextlib.suppress(ProcessLookupError):
        os.killpg(popen.pid, signal.SIGKILL)


def wait_for_log(path: Path, text: str, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text(errors="replace"):
            return
        time.sleep(0.05)
    raise AssertionError(
        f"'{text}' not in {path} after {timeout} s:\n"
        f"{path.read_text(errors='replace') if path.exists() else ''}"
    )


pytestmark = [pytest.mark.ros]


@pytest.mark.slow
def test_sigint_gives_a_complete_lossless_bag(nodes, ros_env, tmp_path):
    import numpy as np
    from mcap.reader import make_reader

    from delta_bag import msgdefs, read_bag, read_metadata

    steps, marker_every = 1500, 50
    bag = tmp_path / "lockstep_bag"
    recorder = nodes.start(
        "recorder",
        "delta_bag",
        "record",
        ros_args=["-p", f"output:={bag}", "-p", "use_sim_time:=true"],
    )
    wait_for_log(recorder.log_path, f"recording {len(RECORDED_TOPICS)} topics")
    wall_start = time.time_ns()
    publisher = start_publisher(
        ros_env,
        tmp_path / "publisher.log",
        "--steps",
        str(steps),
        "--marker-every",
        str(marker_every),
    )
    try:
        assert publisher.wait(180) == 0, (tmp_path / "publisher.log").read_text()
    finally:
        stop_group(publisher)
    wall_end = time.time_ns()
    os.killpg(recorder.popen.pid, signal.SIGINT)
    assert recorder.popen.wait(30) == 0, recorder.log_tail()
    assert "closed bag" in recorder.log_tail()

    meta = read_metadata(bag)
    expected = {t: steps for t in PROJECT_TOPICS}
    expected["/robot_markers"] = steps // marker_every  # (/diagnostics: no publisher, no topic)
    counts = {t.topic_metadata.name: t.message_count for t in meta.topics_with_message_count}
    others = sum(counts.pop(t, 0) for t in PARAMETER_TOPICS)
    # the recorder announced its own parameters, latched; nobody else announced, so it wrote
    # no run record built from announcements
    assert counts.pop(ANNOUNCEMENTS) == 1
    assert counts == expected
    assert meta.message_count == sum(expected.values()) + others + 1
    assert "delta.run_record" not in meta.custom_data, meta.custom_data
    for info in meta.topics_with_message_count:
        topic = info.topic_metadata
        if topic.name in (*PARAMETER_TOPICS, ANNOUNCEMENTS):
            continue
        assert topic.type == RECORDED_TOPICS[topic.name]
        # the graph's type hash (recorded) is the one rosidl wrote next to the .msg
        assert topic.type_description_hash == msgdefs.type_hash(topic.type)
        (offer,) = topic.offered_qos_profiles
        assert (offer.reliability, offer.durability) == ("reliable", "volatile")
    with open(bag / f"{bag.name}_0.mcap", "rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        stats = reader.get_summary().statistics
        assert stats.message_count == meta.message_count
        assert sum(1 for _ in reader.iter_messages()) == meta.message_count

    data = read_bag(bag)
    stamps = np.arange(steps, dtype=np.int64) * PERIOD_NS
    np.testing.assert_array_equal(data["/clock"]["clock_ns"], stamps)
    # log time of /clock is the sim time it carries (the recorder's clock is /clock itself)
    np.testing.assert_array_equal(data["/clock"].log_time_ns, stamps)
    (announced,) = data[ANNOUNCEMENTS]["messages"]
    assert announced.node == "/recorder"
    assert {p.name for p in announced.new_parameters} >= {"output", "topics", "run_record"}
    for topic, series in data.items():
        if topic in ("/clock", "/robot_markers", *PARAMETER_TOPICS, ANNOUNCEMENTS):
            continue
        np.testing.assert_array_equal(series["stamp_ns"], stamps, err_msg=topic)
        # logged at the simulated time it was published in: each step's /clock goes out first
        np.testing.assert_array_equal(series.log_time_ns, stamps, err_msg=topic)
        # publish time = DDS source timestamp, on the wall clock
        assert (
            wall_start <= series.publish_time_ns.min() <= series.publish_time_ns.max() <= wall_end
        ), topic
    np.testing.assert_array_equal(data["/robot_markers"]["marker_count"], 1)


@pytest.mark.slow
def test_sigkill_loses_under_0_1_s_of_steps_and_reindex_keeps_every_complete_chunk(
    nodes, ros_env, tmp_path
):
    """The publisher sends 3050 steps (3 s of simulated time), waits until the recorder has
    acknowledged every message, and stays up; the recorder, having taken them, is SIGKILLed.
    What it loses is the chunk it had not closed: less than its 0.1 s budget of log time."""
    import numpy as np
    from mcap.records import Chunk, Message
    from mcap.stream_reader import StreamReader, breakup_chunk

    from delta_bag import read_bag, read_metadata
    from delta_bringup.processes import find_executable

    # 3050 steps: the budget closes chunks at log times 99 + 99 m ms, the last one complete
    # at 2970 ms, so the kill can lose up to 79 ms (of the 99 a chunk can hold)
    steps, marker_every, budget_ns = 3050, 50, 100_000_000
    bag = tmp_path / "killed_bag"
    mcap_file = bag / f"{bag.name}_0.mcap"
    recorder = nodes.start(
        "recorder",
        "delta_bag",
        "record",
        ros_args=["-p", f"output:={bag}", "-p", "use_sim_time:=true"],
    )
    wait_for_log(recorder.log_path, f"recording {len(RECORDED_TOPICS)} topics")
    log = tmp_path / "publisher.log"
    publisher = start_publisher(
        ros_env,
        log,
        "--steps",
        str(steps),
        "--marker-every",
        str(marker_every),
        "--linger-s",
        "120",
    )
    try:
        wait_for_log(log, f"published {steps} steps", timeout=180.0)
        time.sleep(1.0)  # every message acknowledged: the recorder's wait set has woken
        assert recorder.popen.poll() is None, recorder.log_tail()
        os.killpg(recorder.popen.pid, signal.SIGKILL)
        recorder.popen.wait(10)
    finally:
        stop_group(publisher)
    assert not (bag / "metadata.yaml").exists()

    # Independent count with the mcap library: messages of the chunks that are whole and
    # pass their CRC, stopping at the first record that is torn.
    in_chunks = 0
    chunks = 0
    with open(mcap_file, "rb") as stream:
        try:
            for record in StreamReader(stream, emit_chunks=True).records:
                if isinstance(record, Chunk):
                    if len(record.data) != record.uncompressed_size:
                        break
                    chunks += 1
                    in_chunks += sum(
                        isinstance(r, Message) for r in breakup_chunk(record, validate_crc=True)
                    )
        except Exception:
            pass
    # 3 s of steps in chunks of < 0.1 s: 30 (the 768 KiB byte budget alone closes ~25)
    assert chunks >= 30

    # What the kill lost, per topic: the steps missing from the end (salvage reads the torn
    # file up to its last complete chunk; every topic holds a gap-free prefix).
    data = read_bag(bag, salvage=True)
    assert sum(len(s) for s in data.values()) == in_chunks
    lost_steps = {}
    lag_ns = 0  # log time - stamp: 0 here, each step's /clock published before the rest
    for topic, series in data.items():
        if topic in ("/robot_markers", *PARAMETER_TOPICS, ANNOUNCEMENTS):
            continue
        values = series["clock_ns"] if topic == "/clock" else series["stamp_ns"]
        np.testing.assert_array_equal(values, np.arange(len(series)) * PERIOD_NS, err_msg=topic)
        lost_steps[topic] = steps - len(series)
        lag_ns = max(lag_ns, int(np.max(series.log_time_ns - values)))
    clock = data["/clock"]
    lost_sim_ns = (steps - 1) * PERIOD_NS - int(clock.log_time_ns[-1])
    print(
        f"SIGKILL lost {lost_sim_ns / 1e9:.3f} s of simulated time: {lost_steps['/clock']} "
        f"of {steps} steps on /clock, {sorted(set(lost_steps.values()))} per topic (budget "
        f"{budget_ns / 1e9} s, {chunks} chunks, recorder lag up to {lag_ns / 1e6:.0f} ms)"
    )
    # The budget is on log time: what was taken and not yet written spans < 0.1 s of it.
    # /clock logs its own time, so its steps lost ARE the simulated time lost.
    assert 0 <= lost_sim_ns < budget_ns
    assert lost_steps["/clock"] * PERIOD_NS == lost_sim_ns
    # A topic loses what /clock lost plus what of its last messages was taken but not yet in a
    # complete chunk: a take writes its messages in log-time order, but the messages of one
    # step can come in two takes (take_period_s apart); the bound allows 100 ms of that.
    for topic, lost in lost_steps.items():
        assert lost_sim_ns <= lost * PERIOD_NS <= lost_sim_ns + max(lag_ns, 100_000_000), topic
    markers = len(data["/robot_markers"])
    assert steps // marker_every - markers <= budget_ns // PERIOD_NS // marker_every + 1

    result = subprocess.run(
        [str(find_executable("delta_bag", "reindex")), str(bag)],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    # the recorder was killed between writes: the file ends after a complete record, so
    # reindex loses nothing of it
    assert result.returncode == 0, result.stdout + result.stderr
    assert (bag / f"{mcap_file.name}.orig").is_file()
    meta = read_metadata(bag)
    assert meta.message_count == in_chunks
    data = read_bag(bag)
    assert sum(len(s) for s in data.values()) == in_chunks


@pytest.mark.slow
def test_types_from_the_graph_and_qos_adapted_to_the_offers(nodes, ros_env, tmp_path):
    from delta_bag import read_bag, read_metadata

    log = (tmp_path / "custom.log").open("wb")
    publisher = subprocess.Popen(
        [sys.executable, str(HERE), "publish-custom", "200"],
        env=ros_env,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    log.close()
    try:
        wait_for_log(tmp_path / "custom.log", "latched sent")
        bag = tmp_path / "custom_bag"
        recorder = nodes.start(
            "recorder",
            "delta_bag",
            "record",
            ros_args=[
                "-p",
                f"output:={bag}",
                "-p",
                "topics:=['/custom/status', '/custom/latched']",
            ],
        )
        assert publisher.wait(120) == 0, (tmp_path / "custom.log").read_text()
    finally:
        stop_group(publisher)
    os.killpg(recorder.popen.pid, signal.SIGINT)
    assert recorder.popen.wait(30) == 0, recorder.log_tail()
    meta = read_metadata(bag)
    status = meta.topic("/custom/status")
    latched = meta.topic("/custom/latched")
    assert status.topic_metadata.type == latched.topic_metadata.type == "std_msgs/msg/String"
    assert [o.reliability for o in status.topic_metadata.offered_qos_profiles] == ["best_effort"]
    assert [o.durability for o in latched.topic_metadata.offered_qos_profiles] == [
        "transient_local"
    ]
    # the latched message was published before the recorder started: transient_local got it
    assert latched.message_count == 1
    # best-effort may drop, but what arrived is in order and never duplicated
    data = read_bag(bag)
    texts = [m.data for m in data["/custom/status"]["messages"]]
    numbers = [int(t.split()[1]) for t in texts]
    assert 0 < len(numbers) <= 200 and numbers == sorted(set(numbers))
    assert data["/custom/latched"]["messages"][0].data == "published before anyone listened"


def test_latched_topics_are_subscribed_transient_local_before_any_publisher(
    nodes, ros_env, tmp_path
):
    """/plant/run_end, /robot_description and /tf_static are subscribed as the plant offers them
    from the start: a re-subscription when the plant appears could miss the one announcement it
    publishes just before it exits (it did, on a loaded CI machine); so are the nodes'
    parameter announcements (/run/parameters), each published once."""
    recorder = nodes.start(
        "recorder", "delta_bag", "record", ros_args=["-p", f"output:={tmp_path / 'bag'}"]
    )
    topics = [
        "/plant/run_end",
        "/robot_description",
        "/tf_static",
        ANNOUNCEMENTS,
        "/joint_states",
    ]
    probe = subprocess.run(
        [sys.executable, str(HERE), "durabilities", *topics],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert recorder.returncode is None, recorder.log_tail()
    assert probe.stdout.split("\n")[:-1] == [
        "/plant/run_end transient_local",
        "/robot_description transient_local",
        "/tf_static transient_local",
        "/run/parameters transient_local",
        "/joint_states volatile",
    ], probe.stdout + probe.stderr


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "publish":
        raise SystemExit(publish_main(sys.argv[2:]))
    if len(sys.argv) > 1 and sys.argv[1] == "publish-custom":
        raise SystemExit(publish_custom_main(sys.argv[2:]))
    if len(sys.argv) > 1 and sys.argv[1] == "durabilities":
        raise SystemExit(durabilities_main(sys.argv[2:]))
    raise SystemExit("usage: test_recorder.py publish [--steps N] [--marker-every M]")
