"""``ros2 topic`` and ``ros2 node`` for the embedded set-up (no ros2cli there).

    topic list [-t] [-c] [--include-hidden-topics]
    topic echo TOPIC [TYPE] [--once] [--timeout S] [--field A.B] [-l N | -f] [--no-arr]
               [--no-str] [--flow-style] [--qos-reliability R] [--qos-durability D]
    topic hz TOPIC [-w N] [--wall-time]
    node list [-a] [-c]

``main_topic`` and ``main_node`` are the executables ``ros2 run delta_ros topic`` and
``ros2 run delta_ros node``. They print what ``ros2 topic`` and ``ros2 node`` print in Jazzy.
The tool joins the graph on this shell's ROS_DOMAIN_ID as one hidden node
(``_delta_ros2cli_PID``) without parameter services, waits for discovery (at most
``--spin-time``, default 2 s) before it answers, and reads best effort (``echo``: reliable on
a latched topic), so that a running graph is left alone.

Exit codes: 0 (also after Ctrl-C), 1 when the topic cannot be found or its type imported, or
``--timeout`` passed without a message, 2 on bad usage.

The output formats, the discovery wait and the QoS choices in full: docs/commands.md,
"ros2 topic and ros2 node".
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import math
import numbers
import os
import sys
import time
from collections import deque
from collections.abc import Sequence
from typing import Any

TRUNCATE_LENGTH = 128
HZ_WINDOW = 10000
HIDDEN_PREFIX = "_"


class Failed(Exception):
    """The topic is not there, its type cannot be imported, or nothing came in time."""


def is_hidden(name: str) -> bool:
    """A hidden topic or node name: one of its parts starts with ``_``."""
    return any(part.startswith(HIDDEN_PREFIX) for part in name.split("/"))


# --- messages as YAML ----------------------------------------------------------------------


def message_class(type_name: str) -> Any:
    """The Python class of ``pkg/msg/Name`` (or ``pkg/Name``). Raises Failed."""
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(parts):
        raise Failed(f"The message type '{type_name}' is invalid")
    try:
        return getattr(importlib.import_module(f"{parts[0]}.{parts[1]}"), parts[2])
    except (ImportError, AttributeError):
        raise Failed(f"The message type '{type_name}' is invalid") from None


def _type_name(kind: Any) -> str:
    """A field's element type as ros2cli names it in an abbreviated array."""
    for attribute in ("typename", "name"):
        if isinstance(getattr(kind, attribute, None), str):
            return kind.typename if attribute == "typename" else kind.name
    if hasattr(kind, "namespaced_name"):
        return "/".join(kind.namespaced_name())
    names = type(kind).__name__
    return "wstring" if "WString" in names else "string" if "String" in names else "unknown"


def _abbreviated(value: Any, kind: Any) -> str:
    """``--no-arr``'s text for an array field: its element type and size."""
    element = _type_name(getattr(kind, "value_type", None))
    kind_name = type(kind).__name__
    if kind_name == "Array":
        return f"<array type: {element}[{kind.size}]>"
    if kind_name == "BoundedSequence":
        return f"<sequence type: {element}[{kind.maximum_size}], length: {len(value)}>"
    if kind_name == "UnboundedSequence":
        return f"<sequence type: {element}, length: {len(value)}>"
    return "unknown"


def to_plain(
    value: Any,
    truncate_length: int | None = TRUNCATE_LENGTH,
    no_arr: bool = False,
    no_str: bool = False,
    kind: Any = None,
) -> Any:
    """A message, or a field's value, as plain Python data in field order (dicts, lists,
    numbers, strings), arrays, strings and bytes cut after ``truncate_length`` elements with
    ``'...'``; ``kind`` is the field's rosidl type (for ``no_arr``)."""
    cut = {"truncate_length": truncate_length, "no_arr": no_arr, "no_str": no_str}
    if hasattr(value, "get_fields_and_field_types"):
        names = list(value.get_fields_and_field_types())
        kinds = list(getattr(value, "SLOT_TYPES", ()))[: len(names)]
        kinds += [None] * (len(names) - len(kinds))
        return {
            name: to_plain(getattr(value, name), **cut, kind=field_kind)
            for name, field_kind in zip(names, kinds)
        }
    longer = truncate_length is not None and hasattr(value, "__len__")
    longer = longer and len(value) > truncate_length
    if isinstance(value, bytes):
        text = "".join(chr(c) for c in (value[:truncate_length] if longer else value))
        return text + "..." if longer else text
    if isinstance(value, str):
        if no_str:
            return f"<string length: <{len(value)}>>"
        return value[:truncate_length] + "..." if longer else value
    if isinstance(value, bool) or type(value).__name__ in ("bool_", "bool"):
        return bool(value)
    if isinstance(value, numbers.Number):  # numpy's scalars too
        return int(value) if isinstance(value, numbers.Integral) else float(value)
    if hasattr(value, "__len__"):  # list, tuple, array.array, numpy.ndarray
        if no_arr and kind is not None:
            return _abbreviated(value, kind)
        items = value[:truncate_length] if longer else value
        plain = [to_plain(v, **cut) for v in items]
        return plain + ["..."] if longer else plain
    return value


def message_yaml(message: Any, flow_style: bool = False, **cut: Any) -> str:
    """``message`` as the YAML document ``ros2 topic echo`` prints (without the ``---``)."""
    import yaml

    plain = to_plain(message, **cut)
    if not isinstance(plain, dict):
        return f"{plain}\n"
    return yaml.safe_dump(
        plain,
        sort_keys=False,
        allow_unicode=True,
        width=sys.maxsize,
        default_flow_style=flow_style,
    )


# --- the tool's node -------------------------------------------------------------------------


class Session:
    """rclpy initialised and one hidden node without services."""

    def __init__(self, spin_time_s: float) -> None:
        import rclpy
        from rclpy.node import Node
        from rclpy.parameter import Parameter
        from rclpy.signals import SignalHandlerOptions

        from delta_ros import ros_args

        ros_args.init(
            [sys.argv[0]],
            lambda argv: rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO),
        )
        self.node = Node(
            f"_delta_ros2cli_{os.getpid()}",
            start_parameter_services=False,
            enable_rosout=False,
            parameter_overrides=[Parameter("start_type_description_service", value=False)],
        )
        self.spin_time_s = spin_time_s

    def discover(self, found=None) -> None:
        """Wait until the graph stops changing (module docstring), or ``found()`` is true; a
        graph of this node alone is not settled (a slow discovery has found nobody yet)."""
        quiet = self.spin_time_s / 4
        start = last_change = time.monotonic()
        seen = None
        while (now := time.monotonic()) - start < self.spin_time_s:
            if found is not None and found():
                return
            view = (
                tuple(sorted(self.node.get_node_names_and_namespaces())),
                tuple(sorted((n, tuple(t)) for n, t in self.node.get_topic_names_and_types())),
            )
            if view != seen:
                seen, last_change = view, now
            elif (
                found is None
                and len(view[0]) > 1  # not only this node: discovery has begun
                and now - start >= quiet
                and now - last_change >= quiet
            ):
                return
            time.sleep(0.05)

    def topic_types(self, topic: str) -> list[str] | None:
        for name, types in self.node.get_topic_names_and_types():
            if name == topic:
                return list(types)
        return None

    def close(self) -> None:
        import rclpy

        with contextlib.suppress(Exception):
            self.node.destroy_node()
        rclpy.try_shutdown()


def _absolute(topic: str) -> str:
    return topic if topic.startswith("/") else f"/{topic}"


def topic_list(session: Session, args: argparse.Namespace, out=sys.stdout) -> int:
    session.discover()
    topics = sorted(
        (name, list(types))
        for name, types in session.node.get_topic_names_and_types()
        if args.include_hidden_topics or not is_hidden(name)
    )
    if args.count_topics:
        print(len(topics), file=out)
        return 0
    for name, types in topics:
        print(f"{name} [{', '.join(types)}]" if args.show_types else name, file=out)
    return 0


def node_list(session: Session, args: argparse.Namespace, out=sys.stdout) -> int:
    session.discover()
    names = sorted(
        (namespace.rstrip("/") + "/" + name)
        for name, namespace in session.node.get_node_names_and_namespaces()
        if args.all or (name and not name.startswith(HIDDEN_PREFIX))
    )
    if args.count_nodes:
        print(len(names), file=out)
        return 0
    if len(set(names)) < len(names):
        print(
            "WARNING: Be aware that there are nodes in the graph that share an exact name, "
            "which can have unintended side effects.",
            file=sys.stderr,
        )
    for name in names:
        print(name, file=out)
    return 0


def _type_of(session: Session, topic: str, given: str | None, wait: bool) -> Any:
    """The message class of ``topic`` (``given``, or the graph's); ``wait``: until it appears."""
    if given:
        return message_class(given)
    session.discover(found=lambda: session.topic_types(topic) is not None)
    types = session.topic_types(topic)
    if types is None:
        print(f"WARNING: topic [{topic}] does not appear to be published yet", flush=True)
        if not wait:
            raise Failed("Could not determine the type for the passed topic")
        while (types := session.topic_types(topic)) is None:
            time.sleep(0.1)
    if len(types) > 1:
        raise Failed(
            f"Cannot echo topic '{topic}', as it contains more than one type: [{', '.join(types)}]"
        )
    return message_class(types[0])


def echo_qos(session: Session, topic: str, reliability: str | None, durability: str | None):
    """The echo subscription's QoS (module docstring): best effort unless every publisher is
    reliable and transient local; durability as the publishers offer it."""
    from rclpy.qos import DurabilityPolicy, QoSPresetProfiles, ReliabilityPolicy

    profile = QoSPresetProfiles.SENSOR_DATA.value
    offers = session.node.get_publishers_info_by_topic(topic)
    latched = bool(offers) and all(
        o.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for o in offers
    )
    reliable = latched and all(
        o.qos_profile.reliability == ReliabilityPolicy.RELIABLE for o in offers
    )
    profile.durability = DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE
    profile.reliability = ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT
    if reliability is not None:
        profile.reliability = ReliabilityPolicy.get_from_short_key(reliability)
    if durability is not None:
        profile.durability = DurabilityPolicy.get_from_short_key(durability)
    return profile


def topic_echo(session: Session, args: argparse.Namespace, stop, out=sys.stdout) -> int:
    from delta_ros.lean_spin import spin_lean

    topic = _absolute(args.topic_name)
    msg_type = _type_of(session, topic, args.message_type, wait=False)
    fields = [f for f in (args.field or "").split(".") if f]
    if args.field is not None and not fields:
        raise Failed(f"Invalid field value '{args.field}'")
    cut = {
        "truncate_length": None if args.full_length else args.truncate_length,
        "no_arr": args.no_arr,
        "no_str": args.no_str,
    }
    received = 0

    def show(message: Any) -> None:
        nonlocal received
        if stop.is_set():  # --once: the rest of what the loop takes in one go is not shown
            return
        for name in fields:
            try:
                message = getattr(message, name)
            except AttributeError as error:
                raise Failed(f"Invalid field '{'.'.join(fields)}': {error}") from None
        out.write(message_yaml(message, args.flow_style, **cut) + "---\n")
        out.flush()
        received += 1
        if args.once:
            stop.set()

    qos = echo_qos(session, topic, args.qos_reliability, args.qos_durability)
    session.node.create_subscription(msg_type, topic, show, qos)
    deadline = None if args.timeout is None else time.monotonic() + args.timeout
    session.node.create_timer(
        0.05, lambda: stop.set() if deadline is not None and time.monotonic() > deadline else None
    )
    spin_lean([session.node], stop)
    if args.timeout is not None and received == 0 and time.monotonic() > deadline:
        raise Failed(f"no message on {topic} within {args.timeout:g} s")
    return 0


class RateWindow:
    """Arrival times of a topic's messages and their statistics (as ``ros2 topic hz``)."""

    def __init__(self, window: int) -> None:
        self.intervals: deque[int] = deque(maxlen=window)
        self.last_ns: int | None = None
        self.printed_ns: int | None = None

    def add(self, now_ns: int) -> None:
        if self.last_ns is not None and now_ns >= self.last_ns:
            self.intervals.append(now_ns - self.last_ns)
        elif self.last_ns is not None:  # the clock went back (a replay restarted)
            self.intervals.clear()
        self.last_ns = now_ns

    def report(self) -> str | None:
        """The lines to print once a second of arrivals has passed since the last, else None."""
        if not self.intervals or self.last_ns is None:
            return None
        if self.printed_ns is None:
            self.printed_ns = self.last_ns
            return None
        if self.last_ns < self.printed_ns + 1_000_000_000:
            return None
        self.printed_ns = self.last_ns
        n = len(self.intervals)
        mean = sum(self.intervals) / n
        std = math.sqrt(sum((x - mean) ** 2 for x in self.intervals) / n)
        rate = 1e9 / mean if mean > 0 else 0.0
        return (
            f"average rate: {rate:.3f}\n\tmin: {min(self.intervals) * 1e-9:.3f}s "
            f"max: {max(self.intervals) * 1e-9:.3f}s std dev: {std * 1e-9:.5f}s window: {n}"
        )


def topic_hz(session: Session, args: argparse.Namespace, stop, out=sys.stdout) -> int:
    from rclpy.qos import qos_profile_sensor_data

    from delta_ros.lean_spin import spin_lean

    with contextlib.suppress(OSError):
        os.nice(19)  # what the graph leaves (module docstring)
    topic = _absolute(args.topic_name)
    msg_type = _type_of(session, topic, None, wait=True)
    window = RateWindow(args.window_size)

    def arrived(_raw: bytes) -> None:
        window.add(time.time_ns())  # the tool's clock: wall time (it has no use_sim_time)
        if (lines := window.report()) is not None:
            print(lines, file=out, flush=True)

    session.node.create_subscription(msg_type, topic, arrived, qos_profile_sensor_data, raw=True)
    spin_lean([session.node], stop)
    return 0


# --- command lines ---------------------------------------------------------------------------


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value <= 0:
        raise argparse.ArgumentTypeError("value must be a positive integer")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError("Expects a floating point number") from None
    if not (value > 0.0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError("Value must be positive")
    return value


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--spin-time",
        type=_positive_float,
        default=2.0,
        help="longest wait for discovery [s] (default 2)",
    )
    parser.add_argument("--no-daemon", action="store_true", help="accepted; there is no daemon")


def topic_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ros2 topic", description="ros2 topic for the embedded set-up (list, echo, hz)"
    )
    sub = parser.add_subparsers(dest="verb", required=True, metavar="list|echo|hz")
    p = sub.add_parser("list", help="Output a list of available topics")
    p.add_argument("-t", "--show-types", action="store_true", help="show the topics' types")
    p.add_argument("-c", "--count-topics", action="store_true", help="only count them")
    p.add_argument("--include-hidden-topics", action="store_true", help="hidden topics too")
    _common(p)
    p = sub.add_parser("echo", help="Output messages from a topic")
    p.add_argument("topic_name", help="the topic (e.g. /joint_states)")
    p.add_argument("message_type", nargs="?", help="its type (default: the graph's)")
    p.add_argument("--once", action="store_true", help="print the first message, then exit")
    p.add_argument(
        "--timeout", type=_positive_float, help="exit 1 after this long without a message [s]"
    )
    p.add_argument("--field", help="print only this field (a.b for a sub-field)")
    p.add_argument("-f", "--full-length", action="store_true", help="do not cut anything")
    p.add_argument(
        "-l",
        "--truncate-length",
        type=_positive_int,
        default=TRUNCATE_LENGTH,
        help=f"cut arrays, strings and bytes after this many elements (default {TRUNCATE_LENGTH})",
    )
    p.add_argument("--no-arr", action="store_true", help="do not print arrays")
    p.add_argument("--no-str", action="store_true", help="do not print strings")
    p.add_argument("--flow-style", action="store_true", help="YAML flow style")
    p.add_argument(
        "--qos-reliability",
        choices=("reliable", "best_effort"),
        help="override the reliability (default: best effort, module docstring)",
    )
    p.add_argument(
        "--qos-durability",
        choices=("volatile", "transient_local"),
        help="override the durability (default: as the publishers offer)",
    )
    _common(p)
    p = sub.add_parser("hz", help="Print the average publishing rate")
    p.add_argument("topic_name", help="the topic (e.g. /joint_states)")
    p.add_argument(
        "-w",
        "--window",
        dest="window_size",
        type=_positive_int,
        default=HZ_WINDOW,
        help=f"intervals averaged (default {HZ_WINDOW})",
    )
    p.add_argument(
        "--wall-time",
        dest="use_wtime",
        action="store_true",
        help="time arrivals on wall time (always, here)",
    )
    _common(p)
    return parser


def node_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ros2 node", description="ros2 node for the embedded set-up (list)"
    )
    sub = parser.add_subparsers(dest="verb", required=True, metavar="list")
    p = sub.add_parser("list", help="Output a list of available nodes")
    p.add_argument("-a", "--all", action="store_true", help="hidden nodes too")
    p.add_argument("-c", "--count-nodes", action="store_true", help="only count them")
    _common(p)
    return parser


def _run(args: argparse.Namespace, verbs: dict) -> int:
    from delta_ros.ros_args import RosArgumentsError
    from delta_ros.run import stop_on_signals

    session = None
    with stop_on_signals(restore=False) as stop:
        try:
            session = Session(args.spin_time)
            return verbs[args.verb](session, args, stop)
        except RosArgumentsError as error:
            print(f"[refused] {error}", file=sys.stderr, flush=True)
            return 2
        except Failed as error:
            print(error, file=sys.stderr, flush=True)
            return 1
        finally:
            if session is not None:
                session.close()


def main_topic(argv: Sequence[str] | None = None) -> int:
    args = topic_parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    return _run(
        args,
        {
            "list": lambda s, a, _stop: topic_list(s, a),
            "echo": topic_echo,
            "hz": topic_hz,
        },
    )


def main_node(argv: Sequence[str] | None = None) -> int:
    args = node_parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    return _run(args, {"list": lambda s, a, _stop: node_list(s, a)})


if __name__ == "__main__":
    sys.exit(main_topic())
