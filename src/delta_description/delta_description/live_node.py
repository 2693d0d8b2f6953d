"""Live view: the running graph served over the Foxglove WebSocket protocol (foxglove-sdk).

``ros2 run delta_description live_view [--ros-args -p port:=8765 -p rate_hz:=30.0]``, or
``scripts/bringup --live``; then Foxglove (or Lichtblick): Open connection, Foxglove WebSocket,
``ws://127.0.0.1:8765``, and the shipped layout foxglove/delta_layout.json.

Protocol: the server (foxglove.start_server) speaks the Foxglove WebSocket protocol under its
current subprotocol name ``foxglove.sdk.v1`` (the same messages as ``foxglove.websocket.v1``;
foxglove-sdk accepts only the new name: the Foxglove app offers both, Lichtblick from its
release of December 2025 on). It advertises one
channel per topic with message encoding ``cdr`` and schema encoding ``ros2msg`` (the full message
definition, as a rosbag2 MCAP holds it: delta_bag.msgdefs), and sends each message as the CDR
bytes the topic carried. Every message is logged in simulated time, as the bag holds it: a
stamped one (every sampled topic, /tf included: the plant stamps each /tf with its step's
time) at its header stamp; /robot_description (no stamp), /tf_static and each
/joint_reference window (stamped ahead of the plant) at the simulated time of the newest
/joint_states (0 before the first). The server broadcasts that time too (capability ``time``).

Throttle: the per-step topics are subscribed best effort, keep last 1, and never waited on
(``polled_subscriptions``, delta_ros.lean_spin): DDS keeps only the newest sample, and a timer
at ``rate_hz`` (wall clock) takes it and forwards it. A best-effort reader never holds back the
plant's reliable writers, and this process wakes ``rate_hz`` times a second, not at 1 kHz.
/joint_reference is the exception: the trajectory sends its windows of points ahead of the
plant, so the view keeps the last ``REFERENCE_DEPTH`` windows (at the default 100 steps a
window, ten a second of simulated time), forwards each, and keeps their points until the plant
has passed them. /robot_description and /tf_static (reliable, transient local) are forwarded as
they come and sent again to each client that subscribes to them later, to that client alone.

Torques: /joint_states carries in ``effort`` the torque applied over the previous period (after
saturation), so the three 1 kHz effort topics are not subscribed: each subscription costs DDS
work per message even when only the newest is kept (scripts/bench_live, on a loaded machine:
the view with them cost +34 % CPU per step of the whole graph, without them +18 to +22 %).

Derived channel /joint_error (sensor_msgs/msg/JointState, position = reference - measured [rad],
stamped with the state's time): for each forwarded /joint_states, from the kept reference point
of the same time.
"""

from __future__ import annotations

import threading

import foxglove
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from delta_bag import msgdefs
from delta_protocol.names import (
    DISTURBANCE_TOPIC,
    JOINTS,
    PLATFORM_POSE_TOPIC,
    PLATFORM_REFERENCE_TOPIC,
    REFERENCE_TOPIC,
    ROBOT_DESCRIPTION_TOPIC,
    STATE_TOPIC,
    TF_STATIC_TOPIC,
    TF_TOPIC,
    eso_topic,
)
from delta_ros.lean_spin import take_all
from delta_ros.param_spec import ParamSpec
from delta_ros.params import declare_parameters
from delta_ros.qos import LATCHED_QOS
from delta_ros.run import run_node

LATCHED = {
    ROBOT_DESCRIPTION_TOPIC: "std_msgs/msg/String",
    TF_STATIC_TOPIC: "tf2_msgs/msg/TFMessage",
}
SAMPLED = {
    TF_TOPIC: "tf2_msgs/msg/TFMessage",
    STATE_TOPIC: "sensor_msgs/msg/JointState",
    REFERENCE_TOPIC: "trajectory_msgs/msg/JointTrajectory",
    **{eso_topic(j): "sensor_msgs/msg/JointState" for j in JOINTS},
    DISTURBANCE_TOPIC: "sensor_msgs/msg/JointState",
    PLATFORM_POSE_TOPIC: "geometry_msgs/msg/PointStamped",
    PLATFORM_REFERENCE_TOPIC: "geometry_msgs/msg/PointStamped",
}
ERROR_TOPIC = "/joint_error"

LIVE_PARAMETERS = (
    ParamSpec("host", "127.0.0.1", "address the WebSocket server binds to"),
    ParamSpec("port", 8765, "WebSocket port (0: any free port, logged) [-]", 0, 65535),
    ParamSpec(
        "rate_hz", 30.0, "forwarding rate of each sampled topic (wall clock) [Hz]", 0.1, 1000.0
    ),
)
SAMPLED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
REFERENCE_DEPTH = 64
"""/joint_reference windows DDS keeps between two timer ticks (best effort, never waited on)."""
REFERENCE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=REFERENCE_DEPTH,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
MAX_REFERENCE_POINTS = 100_000
"""Reference points kept at most (the oldest go first): a bound, far above what windows ahead
of the plant hold (at most 101 windows of 100 points by default)."""


def _message_type(type_name: str) -> type:
    package, _, name = type_name.split("/")
    module = __import__(f"{package}.msg", fromlist=[name])
    return getattr(module, name)


def _stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _channel(topic: str, type_name: str) -> foxglove.Channel:
    schema = foxglove.Schema(
        name=type_name,
        encoding="ros2msg",
        data=msgdefs.message_definition(type_name).encode(),
    )
    return foxglove.Channel(topic, schema=schema, message_encoding="cdr")


class _Resend(foxglove.ServerListener):
    """Server listener: a client subscribing to a latched channel gets its message again, alone.

    A subclass of the SDK's ServerListener, whose other callbacks (``on_unsubscribe``, called
    for each channel a client leaves or disconnects from, ...) do nothing: the server calls
    them all."""

    def __init__(self, view: LiveView) -> None:
        self.view = view

    def on_subscribe(self, client, channel) -> None:
        self.view.resend(channel.topic, client.id)


class LiveView(Node):
    """Subscribes to the graph's topics and forwards them to a Foxglove WebSocket server."""

    def __init__(self) -> None:
        super().__init__("live_view")
        self.exit_code = 0
        p = declare_parameters(self, LIVE_PARAMETERS)
        self.channels = {t: _channel(t, n) for t, n in {**LATCHED, **SAMPLED}.items()}
        self.channels[ERROR_TOPIC] = _channel(ERROR_TOPIC, "sensor_msgs/msg/JointState")
        self.latched: dict[str, bytes] = {}
        self.lock = threading.Lock()
        self.newest: dict[str, bytes] = {}
        self.windows: list[bytes] = []  # /joint_reference windows taken this tick
        # reference point time [ns] -> (joint names, positions), oldest first
        self.reference: dict[int, tuple[tuple[str, ...], tuple[float, ...]]] = {}
        self.sim_time_ns = 0  # the stamp of the newest /joint_states
        self.server = foxglove.start_server(
            name="delta live view",
            host=p["host"],
            port=p["port"],
            capabilities=[foxglove.Capability.Time],
            supported_encodings=["cdr"],
            server_listener=_Resend(self),
        )
        self.port = self.server.port
        for topic, type_name in LATCHED.items():
            self.create_subscription(
                _message_type(type_name),
                topic,
                lambda data, t=topic: self.on_latched(t, data),
                LATCHED_QOS,
                raw=True,
            )
        self.polled_subscriptions: set = set()  # see delta_ros.lean_spin
        self.sampled = []
        for topic, type_name in SAMPLED.items():
            reference = topic == REFERENCE_TOPIC
            sub = self.create_subscription(
                _message_type(type_name),
                topic,
                self.windows.append
                if reference
                else lambda data, t=topic: self.newest.__setitem__(t, data),
                REFERENCE_QOS if reference else SAMPLED_QOS,
                raw=True,
            )
            self.polled_subscriptions.add(sub)
            self.sampled.append(sub)
        self.create_timer(1.0 / p["rate_hz"], self.forward)
        self.get_logger().info(
            f"live view: Foxglove WebSocket on ws://{p['host']}:{self.port} "
            f"({len(self.channels)} channels, sampled at {p['rate_hz']:g} Hz)"
        )

    def on_latched(self, topic: str, data: bytes) -> None:
        with self.lock:
            self.latched[topic] = data
        self.channels[topic].log(data, log_time=self.sim_time_ns)

    def resend(self, topic: str, client_id: int | None = None) -> None:
        """Send ``topic``'s latched message again, to client ``client_id`` only (None: all).

        foxglove-sdk makes each connected client a sink of its own, and numbers clients and
        sinks with two counters of the process that both start at 1 and both advance once per
        connection; this process has no other sink (no MCAP writer), so a client's sink id is
        its client id (tests/ros/test_live_view.py checks that only the new client gets it)."""
        with self.lock:
            data = self.latched.get(topic)
        if data is not None:
            self.channels[topic].log(data, log_time=self.sim_time_ns, sink_id=client_id)

    def forward(self) -> None:
        """Take the newest sample of every sampled topic, and every reference window, and send
        them (with /joint_error for the newest /joint_states)."""
        self.newest.clear()
        self.windows.clear()
        for sub in self.sampled:
            take_all(sub)
        state = None
        if STATE_TOPIC in self.newest:
            state = deserialize_message(self.newest[STATE_TOPIC], JointState)
            self.sim_time_ns = _stamp_ns(state.header.stamp)
        for data in self.windows:
            self.channels[REFERENCE_TOPIC].log(data, log_time=self.sim_time_ns)
            self.keep_window(deserialize_message(data, JointTrajectory))
        for topic, data in self.newest.items():
            self.channels[topic].log(data, log_time=self._log_time(topic, data))
        if state is not None:
            t_ns = self.sim_time_ns
            self.server.broadcast_time(t_ns)
            error = self.joint_error(state, t_ns)
            if error is not None:
                self.channels[ERROR_TOPIC].log(serialize_message(error), log_time=t_ns)
            # the plant has passed these points: drop them
            self.reference = {t: v for t, v in self.reference.items() if t > t_ns}

    def keep_window(self, window: JointTrajectory) -> None:
        """Keep every point of a /joint_reference window by its time (header + time_from_start)."""
        base_ns = _stamp_ns(window.header.stamp)
        names = tuple(window.joint_names)
        for point in window.points:
            self.reference[base_ns + _stamp_ns(point.time_from_start)] = (
                names,
                tuple(point.positions),
            )
        excess = len(self.reference) - MAX_REFERENCE_POINTS
        if excess > 0:  # the oldest first (the windows come in time order)
            for t in list(self.reference)[:excess]:
                del self.reference[t]

    def _log_time(self, topic: str, data: bytes) -> int:
        """The header stamp [ns] of a sampled message: its own header's, for /tf its first
        transform's (the plant stamps them all with the step's time); the simulated time of
        the newest /joint_states when it has none."""
        # CDR: encapsulation header (4 bytes, data[1] == 1: little endian, as in this graph);
        # a std_msgs/Header starts with int32 sec, uint32 nanosec; a TFMessage with the uint32
        # length of its transforms, then the first TransformStamped's header
        offset = 8 if topic == TF_TOPIC else 4
        if len(data) < offset + 8 or data[1] != 1:
            return self.sim_time_ns
        if topic == TF_TOPIC and int.from_bytes(data[4:8], "little") == 0:
            return self.sim_time_ns
        sec = int.from_bytes(data[offset : offset + 4], "little", signed=True)
        nanosec = int.from_bytes(data[offset + 4 : offset + 8], "little")
        return sec * 1_000_000_000 + nanosec

    def joint_error(self, state: JointState, t_ns: int) -> JointState | None:
        """reference - measured at the state's time, when a kept window has that point."""
        point = self.reference.get(t_ns)
        if point is None:
            return None
        names, positions = point
        measured = dict(zip(state.name, state.position))
        if not all(n in measured for n in names):
            return None
        out = JointState(name=list(names))
        out.header.stamp = state.header.stamp
        out.position = [float(r) - measured[n] for n, r in zip(names, positions)]
        return out

    def destroy_node(self) -> None:
        self.server.stop()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """``ros2 run delta_description live_view`` (``--help``: its parameters, starting nothing)."""
    return run_node(LiveView, args, parameters=LIVE_PARAMETERS)


if __name__ == "__main__":
    raise SystemExit(main())
