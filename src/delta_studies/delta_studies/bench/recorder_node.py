"""The ROS side of ``scripts/bench_recorder``: the publisher process that offers the recorder
its messages (delta_studies.bench.recorder starts it, the recorder and the rates)."""

from __future__ import annotations

import argparse
import json
import sys
import time

from delta_protocol.names import JOINTS
from delta_studies.bench.recorder import TOPICS


def main(argv: list[str]) -> int:
    """Publish ``rate`` msg/s over ``topics`` topics for ``seconds``; print a JSON summary."""
    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    parser = argparse.ArgumentParser()
    parser.add_argument("--rate", type=float, required=True)
    parser.add_argument("--seconds", type=float, required=True)
    parser.add_argument("--topics", type=int, default=TOPICS)
    parser.add_argument(
        "--first",
        type=int,
        default=0,
        help="publish topics first, "
        "first + step, ... (several publisher processes share the topics)",
    )
    parser.add_argument("--step", type=int, default=1)
    parser.add_argument("--qos", choices=("keep_all", "keep_last"), default="keep_all")
    options = parser.parse_args(argv)
    rclpy.init()
    node = rclpy.create_node("bench_publisher")
    qos = QoSProfile(
        history=HistoryPolicy.KEEP_ALL if options.qos == "keep_all" else HistoryPolicy.KEEP_LAST,
        depth=100,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )
    names = [f"/bench/t{i}" for i in range(options.first, options.topics, options.step)]
    publishers = [node.create_publisher(JointState, name, qos) for name in names]
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:  # the recorder subscribes once it sees us
        if all(
            any(
                i.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                for i in node.get_subscriptions_info_by_topic(n)
            )
            for n in names
        ):
            break
        time.sleep(0.05)
    else:
        print(json.dumps({"error": "no recorder subscription"}), flush=True)
        return 3
    time.sleep(0.5)
    msg = JointState(
        name=list(JOINTS),
        position=[0.1, 0.2, 0.3],
        velocity=[1.0, 2.0, 3.0],
        effort=[4.0, 5.0, 6.0],
    )
    data = serialize_message(msg)
    sent = [0] * len(names)
    per_tick = options.rate / 1000.0  # messages per 1 ms tick, over all topics
    owed = 0.0
    start = time.monotonic()
    tick = 0
    failures = 0
    index = 0
    while True:
        now = time.monotonic()
        if now - start >= options.seconds:
            break
        due = int((now - start) * 1000.0) + 1
        while tick < due:
            owed += per_tick
            tick += 1
        while owed >= 1.0:
            try:
                publishers[index].publish(data)
                sent[index] += 1
            except Exception:
                failures += 1
            index = (index + 1) % len(names)
            owed -= 1.0
        sleep = start + tick / 1000.0 - time.monotonic()
        if sleep > 0:
            time.sleep(sleep)
    elapsed = time.monotonic() - start
    for publisher in publishers:
        publisher.wait_for_all_acked(Duration(seconds=10))
    print(
        json.dumps(
            {
                "sent": dict(zip(names, sent)),
                "elapsed_s": elapsed,
                "bytes": len(data),
                "failures": failures,
            }
        ),
        flush=True,
    )
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
