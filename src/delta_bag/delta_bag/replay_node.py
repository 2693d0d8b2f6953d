"""Replay node: publishes a bag's messages again, with their original timing and /clock.

``ros2 run delta_bag replay BAG [--rate R | --stepped] [--topics T ...] [--delay S]
[--wait-for-subscribers [S]] [--clock [HZ]] [--salvage] [--ros-args ...]``

The bag is verified before anything is published (a damaged one is refused, exit 2, unless
``--salvage``); messages are published as the bytes the bag holds, in log-time order, at
``t0 + (log_i - log_0) / R``, each topic with the QoS its original publishers offered; a /clock
is published when the bag has none; ``--stepped`` plays step by step from standard input.
``--clock [HZ]`` is rosbag2's: /clock at HZ (default 40) per second of wall time, carrying the
player's time, and the bag's own /clock is not replayed. The protocol in full is
docs/commands.md ("Replaying a bag").
"""

from __future__ import annotations

import argparse
import os
import select
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from rclpy.duration import Duration
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.utilities import remove_ros_args

from delta_bag import BagError, QosProfile
from delta_bag.qos import INFINITE_NS
from delta_bag.recorder_node import CLOCK_TOPIC, import_message_type
from delta_bag.rosbag2 import offered_qos
from delta_bag.sequential import ConverterOptions, SequentialReader, StorageFilter, StorageOptions
from delta_ros.run import StopFlag, enable_stack_dumps, init_ros, node_options, stop_on_signals
from delta_ros.teardown import end_nodes

MIN_DEPTH = 1000
DEFAULT_CLOCK_HZ = 40.0
"""``--clock`` without a value: rosbag2's default (``ros2 bag play --clock``, Jazzy)."""
CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


def _compatible_same(offers: Sequence[QosProfile]) -> bool:
    first = offers[0]
    return all(
        (o.reliability, o.durability, o.deadline_ns, o.liveliness, o.liveliness_lease_duration_ns)
        == (
            first.reliability,
            first.durability,
            first.deadline_ns,
            first.liveliness,
            first.liveliness_lease_duration_ns,
        )
        for o in offers
    )


def publisher_qos(offers: Sequence[QosProfile]) -> QoSProfile:
    """The QoS to replay a topic with, from its recorded offers (see the module docstring)."""
    profile = QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=MIN_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )
    if not offers or not _compatible_same(offers):
        return _keep_all_if_reliable(profile)
    offer = offers[0]
    reliability = {
        "reliable": ReliabilityPolicy.RELIABLE,
        "best_effort": ReliabilityPolicy.BEST_EFFORT,
    }.get(offer.reliability)
    durability = {
        "volatile": DurabilityPolicy.VOLATILE,
        "transient_local": DurabilityPolicy.TRANSIENT_LOCAL,
    }.get(offer.durability)
    if reliability is not None:
        profile.reliability = reliability
    if durability is not None:
        profile.durability = durability
    profile.depth = max(MIN_DEPTH, offer.depth)

    def duration(ns: int) -> Duration | None:
        return None if ns in (0, INFINITE_NS) else Duration(nanoseconds=ns)

    for name, ns in (
        ("deadline", offer.deadline_ns),
        ("lifespan", offer.lifespan_ns),
        ("liveliness_lease_duration", offer.liveliness_lease_duration_ns),
    ):
        value = duration(ns)
        if value is not None:
            setattr(profile, name, value)
    if offer.liveliness == "manual_by_topic":
        profile.liveliness = LivelinessPolicy.MANUAL_BY_TOPIC
    return _keep_all_if_reliable(profile)


def _keep_all_if_reliable(profile: QoSProfile) -> QoSProfile:
    """Reliable and volatile: keep-all history, so that a subscriber slower than the replay
    makes ``publish`` wait instead of a sample being overwritten before it was acknowledged
    (keep_last 1000 lost 3-35 messages at --rate 10)."""
    if (
        profile.reliability == ReliabilityPolicy.RELIABLE
        and profile.durability == DurabilityPolicy.VOLATILE
    ):
        profile.history = HistoryPolicy.KEEP_ALL
    return profile


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="ros2 run delta_bag replay",
        description="Publish a bag's messages again with their original timing and /clock.",
    )
    parser.add_argument("bag", help="bag directory or .mcap file")
    parser.add_argument(
        "--rate", type=float, default=1.0, help="playback rate: 2 plays twice as fast (default 1)"
    )
    parser.add_argument(
        "--stepped",
        action="store_true",
        help="one step (one log time) at a time, as standard input asks: "
        "Enter = 1 step, N = N steps, c = continue timed, q = quit",
    )
    parser.add_argument("--topics", nargs="+", default=None, help="topics to replay (all)")
    parser.add_argument(
        "--salvage",
        action="store_true",
        help="play a damaged or short bag's intact chunks (saying what is skipped) instead of "
        "refusing it",
    )
    parser.add_argument(
        "--delay", type=float, default=0.0, help="wall time to wait before the first message [s]"
    )
    parser.add_argument(
        "--clock",
        type=_positive_hz,
        nargs="?",
        const=DEFAULT_CLOCK_HZ,
        default=None,
        metavar="HZ",
        help="as rosbag2's ros2 bag play --clock: publish /clock at HZ per second of wall time "
        f"(default {DEFAULT_CLOCK_HZ:g}) with the playback time, instead of the bag's own /clock "
        "(not replayed then); without it, /clock goes out before every later log time, or the "
        "bag's own is replayed",
    )
    parser.add_argument(
        "--wait-for-subscribers",
        type=float,
        nargs="?",
        const=10.0,
        default=None,
        metavar="S",
        help="wait up to S s (default 10) for a subscriber on every topic",
    )
    options = parser.parse_args(list(argv))
    if not options.rate > 0.0 or options.rate > 1e6:
        parser.error(f"--rate must be in (0, 1e6], got {options.rate}")
    if options.delay < 0.0:
        parser.error(f"--delay must be >= 0, got {options.delay}")
    return options


def _positive_hz(text: str) -> float:
    """``--clock``'s value: a finite frequency > 0 [Hz] (rosbag2: 'Value must be positive')."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a frequency: {text!r}") from None
    if not 0.0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"must be > 0 Hz, got {text}")
    return value


class ClockTimer:
    """``--clock HZ``: /clock every 1/HZ s of wall time from its own thread, as rosbag2's
    player does with a wall timer, each message carrying the player's time: held (paused) at
    a log time, or running from one at ``rate`` x wall time. Missed periods (a stalled
    process) are skipped, not made up in a burst, as an rcl timer does."""

    def __init__(self, publisher: Any, clock_class: Any, hz: float, rate: float) -> None:
        self.publisher = publisher
        self.msg = clock_class()
        self.period_s = 1.0 / hz
        self.rate = rate
        self.lock = threading.Lock()
        self.held_ns: int | None = None  # paused at this time (None: nothing to say yet)
        self.origin: tuple[int, float] | None = None  # (log time, monotonic) while running
        self.published = 0
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._run, name="clock", daemon=True)

    def hold(self, log_ns: int) -> None:
        with self.lock:
            self.held_ns, self.origin = log_ns, None

    def run_from(self, log_ns: int, monotonic_s: float) -> None:
        with self.lock:
            self.held_ns, self.origin = None, (log_ns, monotonic_s)

    def now_ns(self) -> int | None:
        """The player's time [ns], or None before it is known."""
        with self.lock:
            if self.origin is None:
                return self.held_ns
            log_ns, start = self.origin
        return log_ns + int((time.monotonic() - start) * self.rate * 1e9)

    def start(self) -> None:
        self.thread.start()

    def stop(self) -> None:
        self.done.set()
        if self.thread.is_alive():
            self.thread.join(5.0)

    def _run(self) -> None:
        due = time.monotonic()
        while not self.done.is_set():
            now_ns = self.now_ns()
            if now_ns is not None:
                self.msg.clock.sec, self.msg.clock.nanosec = divmod(now_ns, 1_000_000_000)
                try:
                    self.publisher.publish(self.msg)
                    self.published += 1
                except _rclpy.RCLError:  # the context going down under us at the end
                    return
            due += self.period_s
            left = due - time.monotonic()
            if left < 0.0:  # behind by whole periods: skip them
                due += (int(-left / self.period_s) + 1) * self.period_s
                left = due - time.monotonic()
            if self.done.wait(max(0.0, left)):
                return


class Stepper:
    """For --stepped: admits the bag's messages one step (one log time) at a time, asking the
    input stream before each step how far to go."""

    def __init__(
        self,
        stream: Any,
        stop: StopFlag,
        say: Callable[[str], None] = lambda text: print(text, flush=True),
    ) -> None:
        self.fd = stream.fileno()
        self.stop = stop
        self.say = say
        self.pending = b""  # read, not yet split into lines
        self.current: int | None = None  # log time of the step being played
        self.left = 0  # steps still to play without asking

    def admit(self, log_time_ns: int) -> str | None:
        """'step': publish this message now; 'timed': play on with timing; None: stop."""
        if log_time_ns == self.current:
            return "step"
        self.current = log_time_ns
        if self.left == 0:
            answer = self.ask(log_time_ns)
            if answer is None or answer == "timed":
                return answer
            self.left = answer
        self.left -= 1
        return "step"

    def ask(self, log_time_ns: int) -> int | str | None:
        self.say(
            f"[replay] next step t = {log_time_ns / 1e9:.6f} s; "
            "Enter: 1 step, N: N steps, c: continue timed, q: quit"
        )
        while (line := self.read_line()) is not None:
            text = line.strip().lower()
            if text == "":
                return 1
            if text in ("c", "continue"):
                return "timed"
            if text in ("q", "quit"):
                return None
            if text.isdecimal() and int(text) > 0:
                return int(text)
            self.say(f"[replay] not understood: {line.strip()!r} (Enter, N > 0, c or q)")
        return None

    def read_line(self) -> str | None:
        """The next line, or None at the end of input or on stop; polls, so that a signal is
        noticed while waiting (unbuffered reads: select sees no data a buffer holds)."""
        while b"\n" not in self.pending:
            if self.stop.is_set():
                return None
            ready, _, _ = select.select([self.fd], [], [], 0.1)
            if not ready:
                continue
            chunk = os.read(self.fd, 4096)
            if not chunk:
                if not self.pending:
                    return None
                self.pending += b"\n"  # a last line without its newline
            self.pending += chunk
        line, self.pending = self.pending.split(b"\n", 1)
        return line.decode(errors="replace")


class ReplayNode(Node):
    """Publishers for the bag's topics; :meth:`play` publishes the messages."""

    def __init__(self, options: argparse.Namespace) -> None:
        super().__init__("replay", **node_options(services=False))  # play() serves none
        self.options = options
        self.input = sys.stdin  # --stepped reads its commands here
        self.reader = SequentialReader(salvage=options.salvage)
        self.reader.open(StorageOptions(uri=str(options.bag)), ConverterOptions("", "cdr"))
        integrity = self.reader.integrity
        if integrity is not None and not integrity.ok:
            print(f"[replay] salvaging: {integrity.summary()}", flush=True)
            for line in integrity.report_lines():
                print(f"[replay] {line}", flush=True)
        topics = self.reader.get_all_topics_and_types()
        types = {t.name: t.type for t in topics}
        selected = list(types) if options.topics is None else list(options.topics)
        unknown = [t for t in selected if t not in types]
        if unknown:
            raise BagError(f"topic(s) {unknown} not in bag {options.bag}; topics: {sorted(types)}")
        self.clock_hz = getattr(options, "clock", None)
        self.clock_left_out = False  # --clock HZ: the bag's own /clock is not replayed
        if self.clock_hz is not None and CLOCK_TOPIC in selected:
            selected.remove(CLOCK_TOPIC)  # rosbag2 adds /clock to the topics it excludes
            self.clock_left_out = True
            if not selected:
                raise BagError(
                    f"--clock publishes its own {CLOCK_TOPIC} instead of the bag's: --topics "
                    f"leaves nothing else to play in {options.bag}"
                )
        self.selected = selected  # the reader's filter passes these topics only
        self.reader.set_filter(StorageFilter(topics=selected))
        self.publishers_by_topic: dict[str, Any] = {}
        for meta in topics:
            if meta.name not in selected:
                continue
            msg_class = import_message_type(meta.type)
            self.publishers_by_topic[meta.name] = self.create_publisher(
                msg_class, meta.name, publisher_qos(offered_qos(meta))
            )
        self.clock_from_bag = CLOCK_TOPIC in self.publishers_by_topic
        self.clock_publisher = None
        self.clock_timer: ClockTimer | None = None
        if not self.clock_from_bag:
            from rosgraph_msgs.msg import Clock

            self.clock_class = Clock
            self.clock_publisher = self.create_publisher(Clock, CLOCK_TOPIC, CLOCK_QOS)
            if self.clock_hz is not None:
                self.clock_timer = ClockTimer(
                    self.clock_publisher, Clock, self.clock_hz, options.rate
                )
                self.clock_timer.hold(self._first_log_time())

    def _first_log_time(self) -> int | None:
        """The log time playback starts from (the first selected message's), or None."""
        wanted = set(self.selected)
        for message in self.reader.contents.messages(wanted):
            return int(message.log_time_ns)
        return None

    def clock_text(self) -> str:
        """How /clock is published, for the last line."""
        if self.clock_timer is not None:
            left_out = "; the bag's own /clock not replayed" if self.clock_left_out else ""
            return (
                f"/clock at {self.clock_hz:g} Hz of the playback time "
                f"({self.clock_timer.published} messages{left_out})"
            )
        return "/clock from the bag" if self.clock_from_bag else "/clock from log times"

    def _all_publishers(self) -> list[Any]:
        extra = [self.clock_publisher] if self.clock_publisher is not None else []
        return [*self.publishers_by_topic.values(), *extra]

    def wait_for_subscribers(self, timeout_s: float, stop: StopFlag) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and not stop.is_set():
            if all(p.get_subscription_count() > 0 for p in self._all_publishers()):
                return True
            stop.wait(0.02)
        if stop.is_set():
            return False
        missing = [p.topic_name for p in self._all_publishers() if p.get_subscription_count() == 0]
        self.get_logger().warning(f"no subscriber after {timeout_s} s on {missing}; playing")
        return False

    def play(self, stop: StopFlag) -> dict[str, Any]:
        """Publish every selected message on schedule, until the end or ``stop``; returns counts
        and lateness."""
        rate = self.options.rate
        publishers = self.publishers_by_topic
        timer = self.clock_timer
        clock_pub = self.clock_publisher if timer is None else None  # HZ: the timer's alone
        clock_msg = self.clock_class() if clock_pub is not None else None
        last_clock = -1
        first_log = None
        start = 0.0
        count = 0
        undelivered = 0  # messages whose publish never succeeded (stopped while blocked)
        worst_late = 0.0
        complete = False  # True once every message was published
        stepper = Stepper(self.input, stop) if self.options.stepped else None
        played_from = None
        reader = self.reader
        while reader.has_next():
            topic, data, log_ns = reader.read_next()
            if played_from is None:
                played_from = time.monotonic()
            if stepper is not None:
                go = stepper.admit(log_ns)
                if go is None:
                    break
                if go == "timed":
                    stepper = None  # from here on, timed from this message
                elif timer is not None:
                    timer.hold(log_ns)  # the player's time: this step's
            if stepper is None:
                if first_log is None:
                    first_log = log_ns
                    start = time.monotonic()
                    if timer is not None:
                        timer.run_from(first_log, start)
                due = start + (log_ns - first_log) / 1e9 / rate
                ahead = due - time.monotonic()
                if stop.is_set() or (ahead > 0.0 and stop.wait(ahead)):
                    break
                if ahead <= 0.0:
                    worst_late = max(worst_late, -ahead)
            elif stop.is_set():
                break
            if clock_pub is not None and log_ns > last_clock:
                clock_msg.clock.sec, clock_msg.clock.nanosec = divmod(log_ns, 1_000_000_000)
                clock_pub.publish(clock_msg)
                last_clock = log_ns
            if _publish(publishers[topic], data, stop):
                count += 1
            else:
                undelivered += 1
        else:
            complete = True
        elapsed = time.monotonic() - played_from if played_from is not None else 0.0
        return {
            "messages": float(count),
            "elapsed_s": elapsed,
            "worst_late_s": worst_late,
            "complete": complete,
            "undelivered": undelivered,
        }

    def wait_acked(self, timeout_s: float = 5.0) -> list[str]:
        """Wait until reliable subscribers acknowledged everything; returns the topics that
        were not acknowledged in time."""
        unacked = []
        for publisher in self._all_publishers():
            try:
                if not publisher.wait_for_all_acked(Duration(seconds=timeout_s)):
                    unacked.append(publisher.topic_name)
            except Exception:
                continue
        return unacked


def _publish(publisher: Any, data: bytes, stop: StopFlag, give_up_s: float = 30.0) -> bool:
    """Publish ``data``; a keep-all writer whose history is full refuses after its blocking time
    (an RCLError): retry until it goes, ``stop`` or ``give_up_s``. False: not delivered."""
    deadline = time.monotonic() + give_up_s
    while True:
        try:
            publisher.publish(data)
            return True
        except _rclpy.RCLError:
            if stop.is_set() or time.monotonic() > deadline:
                return False
            time.sleep(0.001)


def main(args: list[str] | None = None) -> int:
    """``ros2 run delta_bag replay BAG [--rate R | --stepped] [--topics ...]``."""
    argv = list(sys.argv if args is None else args)
    options = parse_args(remove_ros_args(argv)[1:])
    enable_stack_dumps()
    node = None
    with stop_on_signals(restore=False) as stop:
        init_ros(argv)
        try:
            try:
                node = ReplayNode(options)
            except (ValueError, BagError, OSError) as error:
                print(f"[refused] {error}", file=sys.stderr, flush=True)
                return 2
            if node.clock_timer is not None:  # from now on, as rosbag2's from its start
                node.clock_timer.start()
            if options.wait_for_subscribers is not None:
                node.wait_for_subscribers(options.wait_for_subscribers, stop)
            if options.delay > 0.0:
                stop.wait(options.delay)
            try:
                stats = node.play(stop)
            finally:
                if node.clock_timer is not None:  # playback over: so is its time
                    node.clock_timer.stop()
            unacked = []
            if not stop.is_set():  # a signal means now: no 5 s wait in C code
                unacked = node.wait_acked()
            print(
                f"[replay] {'published' if stats['complete'] else 'stopped early after'} "
                f"{int(stats['messages'])} messages of "
                f"{len(node.publishers_by_topic)} topics in {stats['elapsed_s']:.3f} s "
                f"({'stepped' if options.stepped else f'rate {options.rate}'}, "
                f"{node.clock_text()}, worst lateness {stats['worst_late_s'] * 1e3:.1f} ms)",
                flush=True,
            )
            if stats["undelivered"]:
                print(
                    f"[replay] {stats['undelivered']} message(s) could not be published (a "
                    "subscriber kept the writer's history full until the replay gave up)",
                    flush=True,
                )
            if unacked:
                print(
                    "[replay] not acknowledged by every reliable subscriber within 5 s: "
                    + ", ".join(unacked),
                    flush=True,
                )
        finally:
            if node is not None and node.clock_timer is not None:
                node.clock_timer.stop()
            end_nodes([node], 0)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
