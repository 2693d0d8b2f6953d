"""The machine's floor: the bare round trip between two rclpy processes, measured as a step is.

Every lockstep step of the graph contains at least one DDS round trip (the plant publishes the
state, a controller answers with its effort), and every realtime period must fit one inside its
budget. How long that round trip takes depends more on the machine (its virtual CPUs, the steal
time, the other load) than on this project's code, and it moves by a factor of two between
sittings on a shared machine. So the benchmarks and the realtime bring-up measure it in the same
invocation, with the same loop, wire format, QoS and scheduling as the graph, and state their
figures as ratios to it.

Two processes, each one rclpy node spun by the project's lean loop (``delta_ros.lean_spin``):

- ``ping`` (where the plant runs) publishes a three-joint sensor_msgs/JointState as CDR bytes
  (``delta_ros.wire``, the plant's /joint_states) on ``/floor/ping``, stamped with its sequence
  number k, on the control QoS;
- ``echo`` (where a controller runs) decodes it and answers with a one-joint JointState of the
  same stamp on ``/floor/pong``, as a controller answers with its effort.

Lockstep (``mode="lockstep"``): ping k+1 goes out as soon as pong k is in; the round trip is
the time from publishing ping k to taking pong k. Realtime (``mode="realtime"``): ping k goes
out at the start of period k (absolute deadlines t0 + k h, ``delta_ros.lean_spin.Deadline``);
a *miss* is a period k+1 that starts before pong k has arrived: the same rule as the plant's
deadline misses (``delta_protocol.timing``), with the whole period as the budget (the plant
spends part of it integrating before it publishes, so the graph's budget is shorter).

Each process measures its own CPU time (``time.process_time``: all its threads, the middleware's
included) between the first and the last measured round trip, so ``cpu_per_roundtrip_us`` is
what one bare round trip costs the machine. Before measuring, ``warmup`` round trips are made
(discovery, the first allocations, the shared-memory segments).

``measure_floor`` runs the pair as two child processes on a leased ROS_DOMAIN_ID, localhost
only, and returns a ``Floor``; ``python -m delta_bringup.floor`` prints one.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from typing import Any

from delta_bringup.processes import STACK_DUMP_SIGNAL, lease_domain_id

PING_TOPIC = "/floor/ping"
PONG_TOPIC = "/floor/pong"
_RESULT = "floor_result "  # prefix of the JSON line each role prints at its end


@dataclass(frozen=True)
class Floor:
    """What the bare round trip costs here, now.

    ``miss_rate`` and ``period_us`` are None in lockstep.
    """

    mode: str  # lockstep | realtime
    count: int  # measured round trips (realtime: periods)
    rtt_median_us: float
    rtt_p99_us: float
    cpu_per_roundtrip_us: float  # both processes, all their threads
    fifo: bool  # both processes asked for SCHED_FIFO (plant's and controller's levels)
    scheduling: str  # what the two processes got, in their words
    period_us: float | None = None
    miss_rate: float | None = None  # fraction of periods that started before their pong

    def to_dict(self) -> dict:
        return asdict(self)

    def summary(self) -> str:
        text = (
            f"floor ({self.mode}, {self.count} round trips): round trip median "
            f"{self.rtt_median_us:.0f} us, p99 {self.rtt_p99_us:.0f} us, CPU "
            f"{self.cpu_per_roundtrip_us:.0f} us per round trip"
        )
        if self.miss_rate is not None:
            text += f", {100 * self.miss_rate:.2f} % of {self.period_us:.0f} us periods missed"
        return text


def percentile(values: list[float], q: float) -> float:
    """The ``q`` quantile (0..1) of ``values`` by linear interpolation (numpy's default)."""
    ordered = sorted(values)
    if not ordered:
        return math.nan
    position = q * (len(ordered) - 1)
    low = math.floor(position)
    high = min(low + 1, len(ordered) - 1)
    return ordered[low] + (ordered[high] - ordered[low]) * (position - low)


def measure_floor(
    mode: str = "lockstep",
    count: int = 2000,
    period_s: float = 1e-3,
    fifo: bool = False,
    cpus: tuple[int | None, int | None] = (None, None),
    warmup: int = 200,
    env: Mapping[str, str] | None = None,
    timeout_s: float = 60.0,
    answer: bool = True,
    exit_grace_s: float = 10.0,
) -> Floor:
    """Run the ping and echo processes once and return their figures.

    ``cpus``: the CPU each of (ping, echo) is pinned to, as the graph pins the plant and the
    controllers (None: not pinned). ``fifo``: SCHED_FIFO at the plant's (80) and a
    controller's (70) levels, memory locked, as a realtime bring-up asks. ``answer=False``
    (realtime only): the echo takes every ping and never answers, so every period is a miss,
    whatever the machine's timing (the check of the miss rule).

    A process's figures count once it has printed them: one that then does not exit within
    ``exit_grace_s`` (a middleware teardown that hangs, seen once in CI) has its stacks written
    to stderr and is killed, and the probe says so on stderr without losing the figures.
    """
    if mode not in ("lockstep", "realtime"):
        raise ValueError(f"mode must be lockstep or realtime, not {mode!r}")
    if not answer and mode != "realtime":
        raise ValueError("answer=False needs mode='realtime' (a lockstep ping would wait for ever)")
    if count < 10 or warmup < 0 or period_s <= 0:
        raise ValueError("count >= 10, warmup >= 0 and period_s > 0 are needed")
    env = dict(os.environ if env is None else env)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    pinned = bool(env.get("ROS_DOMAIN_ID"))
    with contextlib.nullcontext() if pinned else lease_domain_id() as domain:
        if not pinned:
            env["ROS_DOMAIN_ID"] = str(domain)
        common = [
            f"--mode={mode}",
            f"--count={count}",
            f"--warmup={warmup}",
            f"--period-us={period_s * 1e6:.3f}",
        ]
        roles = {}
        for role, cpu, priority in (("echo", cpus[1], 70), ("ping", cpus[0], 80)):
            command = [sys.executable, "-m", "delta_bringup.floor", role, *common]
            if fifo:
                command.append(f"--fifo={priority}")
            if cpu is not None:
                command.append(f"--cpu={cpu}")
            if role == "echo" and not answer:
                command.append("--silent")
            roles[role] = _Probe(role, command, env)
        try:
            deadline = time.monotonic() + timeout_s
            outputs = {role: roles[role].result(deadline) for role in ("ping", "echo")}
        finally:
            for probe in roles.values():
                probe.finish(exit_grace_s)
    ping, echo = outputs["ping"], outputs["echo"]
    rtts = ping["rtt_us"]
    return Floor(
        mode=mode,
        count=len(rtts) if mode == "lockstep" else ping["periods"],
        rtt_median_us=percentile(rtts, 0.5),
        rtt_p99_us=percentile(rtts, 0.99),
        cpu_per_roundtrip_us=(ping["cpu_s"] + echo["cpu_s"]) / max(1, len(rtts)) * 1e6,
        fifo=fifo,
        scheduling=f"ping: {ping['scheduling']}; echo: {echo['scheduling']}",
        period_us=period_s * 1e6 if mode == "realtime" else None,
        miss_rate=ping["misses"] / ping["periods"] if mode == "realtime" else None,
    )


class _Probe:
    """One role's child process, its output read as it comes (the result line is the product;
    the process's exit is only awaited, within a grace period, after it)."""

    def __init__(self, role: str, command: list[str], env: Mapping[str, str]) -> None:
        self.role = role
        self.popen = subprocess.Popen(
            command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        self.line: str | None = None
        self.printed = threading.Event()  # the result line is in, or stdout has closed
        self.err: list[str] = []
        threading.Thread(target=self._read_out, daemon=True).start()
        self.err_reader = threading.Thread(target=self._read_err, daemon=True)
        self.err_reader.start()

    def _read_out(self) -> None:
        for text in self.popen.stdout:
            if text.startswith(_RESULT) and self.line is None:
                self.line = text
                self.printed.set()
        self.printed.set()

    def _read_err(self) -> None:
        for text in self.popen.stderr:
            self.err.append(text)

    def result(self, deadline: float) -> dict:
        """The role's figures, once printed (RuntimeError: it failed, or nothing by deadline)."""
        if not self.printed.wait(max(0.0, deadline - time.monotonic())):
            raise RuntimeError(f"floor probe: no result from the {self.role} process in time")
        if self.line is None:
            self.popen.wait()
            self.err_reader.join(5.0)
            raise RuntimeError(
                f"floor probe: the {self.role} process failed (exit {self.popen.returncode}): "
                f"{''.join(self.err).strip()[-400:]}"
            )
        return json.loads(self.line[len(_RESULT) :])

    def finish(self, grace_s: float) -> None:
        """Wait up to ``grace_s`` for the exit; a process still there is dumped and killed."""
        try:
            code = self.popen.wait(grace_s if self.line is not None else 0.0)
        except subprocess.TimeoutExpired:
            pass
        else:
            if code != 0 and self.line is not None:
                print(
                    f"floor probe: the {self.role} process exited {code} after its result "
                    "(figures kept)",
                    file=sys.stderr,
                    flush=True,
                )
            return
        if self.line is not None:  # it finished its work and hangs on the way out: say where
            self.popen.send_signal(STACK_DUMP_SIGNAL)
            time.sleep(1.0)
        self.popen.kill()
        self.popen.wait()
        self.err_reader.join(5.0)
        if self.line is not None:
            print(
                f"floor probe: the {self.role} process had not exited {grace_s:g} s after its "
                f"result (figures kept; killed). Its stacks:\n{''.join(self.err[-60:])}",
                file=sys.stderr,
                flush=True,
            )


def cpu_times() -> tuple[int, ...]:
    """The machine's CPU time counters (``/proc/stat``'s ``cpu`` line, clock ticks): user,
    nice, system, idle, iowait, irq, softirq, steal, ... (empty where there is no /proc)."""
    try:
        with open("/proc/stat") as stream:
            first = stream.readline().split()
    except OSError:
        return ()
    return tuple(int(v) for v in first[1:])


def steal_fraction(before: tuple[int, ...], after: tuple[int, ...]) -> float | None:
    """Fraction of the machine's CPU time stolen by the hypervisor between two ``cpu_times``
    (the time the virtual CPUs were ready to run and did not), or None where not counted.
    guest and guest_nice are already inside user and nice, so they are left out of the total."""
    if len(before) < 8 or len(after) < 8:
        return None
    delta = [b - a for a, b in zip(before[:8], after[:8])]
    total = sum(delta)
    return delta[7] / total if total > 0 else None


# --- the two roles (child processes) ---------------------------------------------------------


def _role_main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m delta_bringup.floor",
        description="One side of the floor probe (delta_bringup.floor); measure_floor starts "
        "both. Without a role: measure the floor and print it.",
    )
    parser.add_argument("role", nargs="?", choices=("ping", "echo"))
    parser.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    parser.add_argument("--count", type=int, default=2000)
    parser.add_argument("--warmup", type=int, default=200)
    parser.add_argument("--period-us", type=float, default=1000.0)
    parser.add_argument("--fifo", type=int, default=0, help="SCHED_FIFO priority (0: normal)")
    parser.add_argument("--cpu", type=int, default=None)
    parser.add_argument("--silent", action="store_true", help="echo: never answer a ping")
    args = parser.parse_args(argv)
    if args.role is None:
        try:
            floor = measure_floor(
                args.mode, args.count, args.period_us * 1e-6, bool(args.fifo), warmup=args.warmup
            )
        except (RuntimeError, ValueError) as error:
            print(f"floor: {error}", file=sys.stderr)
            return 2
        print(floor.summary())
        print(json.dumps(floor.to_dict()))
        return 0
    if args.cpu is not None:
        os.sched_setaffinity(0, {args.cpu})
    return _run_role(args)


def _echo_side(
    node: Any, args: argparse.Namespace, wires: tuple[Any, Any], cpu_at: dict, stop: Any
) -> tuple[Any, Callable[[], None]]:
    """The echo role: answer each ping with a pong of its stamp; (publisher, measure)."""
    from sensor_msgs.msg import JointState

    from delta_ros.lean_spin import spin_lean
    from delta_ros.qos import CONTROL_QOS

    three, one = wires
    total = args.warmup + args.count
    publisher = node.create_publisher(JointState, PONG_TOPIC, CONTROL_QOS)

    def on_ping(data: bytes) -> None:
        k = three.decode(data).stamp_ns
        if k == args.warmup:
            cpu_at["first"] = time.process_time()
        if not args.silent:
            publisher.publish(one.encode(k, effort=(0.0,)))
        if k == total - 1:
            cpu_at["last"] = time.process_time()
            stop.set()

    node.create_subscription(JointState, PING_TOPIC, on_ping, CONTROL_QOS, raw=True)
    return publisher, lambda: spin_lean(node, stop)


def _ping_side(
    node: Any,
    args: argparse.Namespace,
    wires: tuple[Any, Any],
    cpu_at: dict,
    stop: Any,
    result: dict,
) -> tuple[Any, Callable[[], None]]:
    """The ping role: ping after each pong (lockstep) or at each period's start (realtime),
    timing the round trips into ``result``; (publisher, measure)."""
    from sensor_msgs.msg import JointState

    from delta_ros.lean_spin import spin_lean
    from delta_ros.qos import CONTROL_QOS

    three, one = wires
    total = args.warmup + args.count
    period_ns = int(round(args.period_us * 1e3))
    publisher = node.create_publisher(JointState, PING_TOPIC, CONTROL_QOS)
    state = {"k": -1, "answered": True, "misses": 0, "periods": 0}
    sent_ns: dict[int, int] = {}  # ping k -> when it was published
    values = (0.1, 0.2, 0.3)

    def send(k: int) -> None:
        state["k"], state["answered"] = k, False
        if k == args.warmup:
            cpu_at["first"] = time.process_time()
        sent_ns[k] = time.monotonic_ns()
        publisher.publish(three.encode(k, values, values, values))

    def on_pong(data: bytes) -> None:
        now = time.monotonic_ns()
        k = one.decode(data).stamp_ns
        sent = sent_ns.pop(k, None)
        if sent is not None and k >= args.warmup:
            result["rtt_us"].append((now - sent) * 1e-3)
        if k != state["k"]:
            return  # a pong after its period ended (realtime): counted as a miss
        state["answered"] = True
        if args.mode == "realtime":
            return  # the next ping waits for its period; the last verdict ends the run
        if k == total - 1:
            cpu_at["last"] = time.process_time()
            stop.set()
        else:
            send(k + 1)

    node.create_subscription(JointState, PONG_TOPIC, on_pong, CONTROL_QOS, raw=True)

    class Periods:
        """The realtime ping's deadlines: one ping at the start of each period."""

        spin_margin_ns = 100_000

        def __init__(self) -> None:
            self.start_ns: int | None = None

        def due_ns(self) -> int | None:
            if self.start_ns is None:
                return None
            return self.start_ns + (state["k"] + 1) * period_ns

        def on_due(self) -> None:
            k = state["k"] + 1
            if k > args.warmup:  # period k starts: did pong k-1 arrive? (count verdicts)
                state["periods"] += 1
                state["misses"] += 0 if state["answered"] else 1
            if k >= total:
                cpu_at["last"] = time.process_time()
                stop.set()
                return
            send(k)

    periods = Periods()

    def measure() -> None:
        time.sleep(0.3)
        if args.mode == "lockstep":
            send(0)
            spin_lean(node, stop)
        else:
            periods.start_ns = time.monotonic_ns() + period_ns
            state["k"] = -1
            spin_lean(node, stop, periods)
        result.update(misses=state["misses"], periods=state["periods"])

    return publisher, measure


def _wait_for_peer(node: Any, publisher: Any, role: str) -> bool:
    """Spin until the other process's endpoints match both ways (False after 20 s)."""
    import rclpy

    # wait for the other side (both directions matched), then give discovery a moment
    deadline = time.monotonic() + 20.0
    other = PING_TOPIC if role == "echo" else PONG_TOPIC
    while publisher.get_subscription_count() == 0 or node.count_publishers(other) == 0:
        if time.monotonic() > deadline:
            print(f"floor {role}: the other process never connected", file=sys.stderr)
            return False
        rclpy.spin_once(node, timeout_sec=0.05)
    return True


def _run_role(args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.duration import Duration
    from rclpy.node import Node

    from delta_ros.realtime import apply_realtime
    from delta_ros.run import StopFlag, batch_middleware_threads, enable_stack_dumps, init_ros
    from delta_ros.wire import JointStateWire

    enable_stack_dumps()
    init_ros(None)
    node = Node(f"floor_{args.role}")
    stop = StopFlag()
    three = JointStateWire(("joint1", "joint2", "joint3"), expect=[(3, 3, 3)])
    one = JointStateWire(("joint1",), expect=[(0, 0, 1)])
    result: dict = {"rtt_us": []}
    cpu_at: dict[str, float] = {}
    if args.role == "echo":
        publisher, measure = _echo_side(node, args, (three, one), cpu_at, stop)
    else:
        publisher, measure = _ping_side(node, args, (three, one), cpu_at, stop, result)
    scheduling = apply_realtime(args.fifo, args.fifo > 0) if args.fifo else "normal scheduling"
    batch_middleware_threads()  # as the graph's nodes
    if not _wait_for_peer(node, publisher, args.role):
        return 1
    measure()
    # the last ping (the echo stops on it) or pong must reach the other side before this
    # process leaves: a writer gone before its reader acknowledged takes the message with it
    publisher.wait_for_all_acked(Duration(seconds=5.0))
    result["cpu_s"] = cpu_at.get("last", 0.0) - cpu_at.get("first", 0.0)
    result["scheduling"] = scheduling
    print(_RESULT + json.dumps(result), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(_role_main(sys.argv[1:]))
