"""Benchmark the recorder: the highest message rate it records without losing a message.

For each offered rate (messages/s in total, spread over 12 topics like the 12 topics a 1 kHz
lockstep run publishes), a fresh recorder (the installed executable, as ``ros2 run`` starts
it) records the topics while a publisher process sends JointState-sized messages (3 joints,
156 bytes of CDR) at that rate for a few seconds; the recorder is stopped with SIGINT and the
messages in the bag are compared with the messages sent. The rates double until a run loses
messages or the publisher cannot reach the rate (then the result is a lower bound: the
publisher, not the recorder, was the limit).

Several publisher processes can share the topics (``--publishers N``); on a 2-core machine they
compete with the recorder for the CPU. The publisher is reliable keep_all by default: a sample
dropped by the transport (a full receive buffer on a loaded machine) is then retransmitted, so
what is measured is the recorder's own loss (its subscription queues overflowing);
``--publisher-qos keep_last`` uses the project's CONTROL_QOS instead (reliable, keep_last 100).

Run inside the environment:  . scripts/env.sh && scripts/bench_recorder [--seconds 4]
Prints messages/s, MB/s and the recorder's CPU use per rate beside the rate of a 1 kHz lockstep
run at real time (5 topics every step, 6 auxiliary topics every 10th, reference windows and
markers: 5630 msg/s; 12020 msg/s with one message per step on every topic, the protocol before
windows and decimation). A graph at a real-time factor of 2 offers twice that. The last line is
machine-readable: recorder_headroom=VALUE  (highest lossless rate / lockstep rate).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from delta_bringup.processes import lease_domain_id

TOPICS = 12
# Messages per simulated second of a 1 kHz lockstep run with the recorder: /clock,
# /joint_states and three efforts every step, six auxiliary topics every 10th step (the default
# aux_decimation), /joint_reference in windows of 100 steps, /robot_markers at 20 Hz.
LOCKSTEP_RATE = 5 * 1000 + 6 * 100 + 10 + 20
# The protocol before windows and decimation: 12 topics every step, markers at 20 Hz.
PER_STEP_LOCKSTEP_RATE = 12 * 1000 + 20
HERE = Path(__file__).resolve()


def cpu_seconds(pid: int) -> float:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def kill_group(popen: subprocess.Popen) -> None:
    for sig in (signal.SIGINT, signal.SIGKILL):
        if popen.poll() is not None:
            return
        try:
            os.killpg(popen.pid, sig)
            popen.wait(15)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            pass


def run_level(
    rate: float,
    seconds: float,
    qos: str,
    workdir: Path,
    env: dict,
    queue_depth: int,
    n_publishers: int,
) -> dict:
    from delta_bag import read_metadata
    from delta_bringup.processes import find_executable

    bag = workdir / f"bench_{int(rate)}"
    topics = "[" + ", ".join(f"'/bench/t{i}'" for i in range(TOPICS)) + "]"
    log = (workdir / f"recorder_{int(rate)}.log").open("wb")
    recorder = subprocess.Popen(
        [
            str(find_executable("delta_bag", "record")),
            "--ros-args",
            "-p",
            f"output:={bag}",
            "-p",
            f"topics:={topics}",
            "-p",
            f"queue_depth:={queue_depth}",
        ],
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    log.close()
    publishers: list[subprocess.Popen] = []
    try:
        for first in range(n_publishers):
            publishers.append(
                subprocess.Popen(
                    [
                        sys.executable,
                        "-m",
                        "delta_studies.bench.recorder_node",
                        "--rate",
                        str(rate / n_publishers),
                        "--seconds",
                        str(seconds),
                        "--qos",
                        qos,
                        "--first",
                        str(first),
                        "--step",
                        str(n_publishers),
                    ],
                    env=env,
                    stdout=subprocess.PIPE,
                    stderr=subprocess.STDOUT,
                    start_new_session=True,
                    text=True,
                )
            )
        cpu0, wall0 = cpu_seconds(recorder.pid), time.monotonic()
        outputs = [p.communicate(timeout=seconds + 120)[0] for p in publishers]
        cpu1, wall1 = cpu_seconds(recorder.pid), time.monotonic()
        summaries = [json.loads(out.strip().splitlines()[-1]) for out in outputs]
        if not all("sent" in s for s in summaries):
            raise RuntimeError(f"publisher: {outputs}")
        os.killpg(recorder.pid, signal.SIGINT)
        recorder.wait(60)
    finally:
        for publisher in publishers:
            kill_group(publisher)
        kill_group(recorder)
    summary = {
        "sent": {k: v for s in summaries for k, v in s["sent"].items()},
        "elapsed_s": max(s["elapsed_s"] for s in summaries),
        "failures": sum(s["failures"] for s in summaries),
    }
    meta = read_metadata(bag)
    got = {t.topic_metadata.name: t.message_count for t in meta.topics_with_message_count}
    sent = summary["sent"]
    total_sent = sum(sent.values())
    lost = sum(max(0, n - got.get(t, 0)) for t, n in sent.items())
    size = sum(f.stat().st_size for f in bag.glob("*.mcap"))
    elapsed = summary["elapsed_s"]
    shutil.rmtree(bag, ignore_errors=True)
    cpu = cpu1 - cpu0
    return {
        "offered": rate,
        "achieved": total_sent / elapsed,
        "sent": total_sent,
        "recorded": meta.message_count,
        "lost": lost,
        "mb_s": size / elapsed / 1e6,
        "cpu": cpu / (wall1 - wall0),
        "us_per_msg": cpu / max(meta.message_count, 1) * 1e6,
        "failures": summary["failures"],
    }


def main() -> int:
    parser = argparse.ArgumentParser(
        prog="scripts/bench_recorder", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--seconds", type=float, default=4.0, help="publishing time per rate")
    parser.add_argument("--start-rate", type=float, default=float(LOCKSTEP_RATE))
    parser.add_argument("--max-rate", type=float, default=400_000.0)
    parser.add_argument("--publisher-qos", choices=("keep_all", "keep_last"), default="keep_all")
    parser.add_argument(
        "--queue-depth",
        type=int,
        default=10000,
        help="the recorder's queue_depth parameter (its default: 10000)",
    )
    parser.add_argument(
        "--refine",
        type=int,
        default=2,
        help="after the first failing rate, halve the interval to the best lossless one this "
        "many times (default 2)",
    )
    parser.add_argument(
        "--publishers",
        type=int,
        default=2,
        help="publisher processes sharing the topics (default 2: one alone could not send "
        "fast enough to find the recorder's limit)",
    )
    options = parser.parse_args()
    with lease_domain_id() as domain:
        return bench(options, domain)


def bench(options: argparse.Namespace, domain: int) -> int:
    """The rates, one recorder and its publishers each, on ``domain``; prints the table."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    workdir = Path(tempfile.mkdtemp(prefix="bench_recorder_"))
    print(
        f"recorder benchmark: {TOPICS} topics of JointState (3 joints), "
        f"{options.seconds:.0f} s per rate, publisher {options.publisher_qos}, recorder "
        f"queue_depth {options.queue_depth}, "
        f"ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}, {os.cpu_count()} cores "
        f"(load {os.getloadavg()[0]:.1f})"
    )
    print(
        f"1 kHz lockstep run at real time: {LOCKSTEP_RATE} msg/s "
        f"({PER_STEP_LOCKSTEP_RATE} msg/s with every topic every step)"
    )
    print(f"publisher processes: {options.publishers}")
    print(
        f"{'offered':>10} {'achieved':>10} {'sent':>8} {'recorded':>9} {'lost':>6} "
        f"{'MB/s':>6} {'rec. CPU':>8} {'CPU/msg':>8}"
    )
    best = 0.0
    costs: list[float] = []
    rate = options.start_rate
    failed_at = None  # the lowest rate that lost messages or saturated the recorder
    refinements = 0
    try:
        while rate <= options.max_rate:
            r = run_level(
                rate,
                options.seconds,
                options.publisher_qos,
                workdir,
                env,
                options.queue_depth,
                options.publishers,
            )
            print(
                f"{r['offered']:10.0f} {r['achieved']:10.0f} {r['sent']:8d} "
                f"{r['recorded']:9d} {r['lost']:6d} {r['mb_s']:6.2f} {r['cpu'] * 100:7.0f}% "
                f"{r['us_per_msg']:6.1f}us",
                flush=True,
            )
            costs.append(r["us_per_msg"])
            if r["lost"] or r["failures"]:
                print(
                    f"  {r['lost']} messages lost at {r['achieved']:.0f} msg/s"
                    if r["lost"]
                    else f"  saturated: {r['failures']} publish calls timed out (the recorder's "
                    "side stopped acknowledging); nothing lost"
                )
                failed_at = rate
            elif r["achieved"] < 0.9 * rate:
                best = max(best, r["achieved"])
                print(
                    f"  the publishers reached only {r['achieved']:.0f} of {rate:.0f} msg/s: "
                    "the recorder kept up with all they could send (a lower bound)"
                )
                break
            else:
                best = max(best, r["achieved"])
            if failed_at is None:
                rate *= 2.0
            elif refinements < options.refine and best > 0:
                refinements += 1  # between the best lossless rate and the first failure
                rate = (best + failed_at) / 2.0
                print(f"  refining between {best:.0f} and {failed_at:.0f} msg/s")
            else:
                break
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    headroom = best / LOCKSTEP_RATE
    if costs:
        cost = min(costs)
        print(
            f"recorder CPU per message (all its threads, DDS included): {cost:.1f} us, i.e. "
            f"one dedicated core would record ~{1e6 / cost:.0f} msg/s "
            f"({1e6 / cost / LOCKSTEP_RATE:.1f} x lockstep; an estimate, not measured)"
        )
    print(
        f"sustained lossless rate {best:.0f} msg/s = {headroom:.2f} x the 1 kHz lockstep rate "
        f"({best / PER_STEP_LOCKSTEP_RATE:.2f} x the rate of one message per step on every topic)"
    )
    print(f"recorder_headroom={headroom:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
