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
bytes the topic carried, logged at its header stamp (simulated time). The server broadcasts the
simulated time of the newest /joint_states too (capability ``time``).

Throttle: the per-step topics are subscribed best effort, keep last 1, and never waited on
(``polled_subscriptions``, delta_ros.lean_spin): DDS keeps only the newest sample, and a timer
at ``rate_hz`` (wall clock) takes it and forwards it. A best-effort reader never holds back the
plant's reliable writers, and this process wakes ``rate_hz`` times a second, not at 1 kHz.
/robot_description and /tf_static (reliable, transient local) are forwarded as they come and
sent again to each client that subscribes to them later.

Torques: /joint_states carries in ``effort`` the torque applied over the previous period (after
saturation), so the three 1 kHz effort topics are not subscribed: each subscription costs DDS
work per message even when only the newest is kept (scripts/bench_live, on a loaded machine:
the view with them cost +34 % CPU per step of the whole graph, without them +18 to +22 %).

Derived channel /joint_error (sensor_msgs/msg/JointState, position = reference - measured [rad],
stamped with the state's time): from the newest /joint_states and the /joint_reference point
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
from delta_ros.lean_spin import take_all
from delta_ros.param_spec import ParamSpec
from delta_ros.params import declare_parameters
from delta_ros.qos import LATCHED_QOS
from delta_ros.run import run_node
from delta_sim.joints import JOINTS

LATCHED = {
    "/robot_description": "std_msgs/msg/String",
    "/tf_static": "tf2_msgs/msg/TFMessage",
}
SAMPLED = {
    "/tf": "tf2_msgs/msg/TFMessage",
    "/joint_states": "sensor_msgs/msg/JointState",
    "/joint_reference": "trajectory_msgs/msg/JointTrajectory",
    **{f"/{j}/eso_state": "sensor_msgs/msg/JointState" for j in JOINTS},
    "/plant/disturbance": "sensor_msgs/msg/JointState",
    "/platform_pose": "geometry_msgs/msg/PointStamped",
    "/platform_reference": "geometry_msgs/msg/PointStamped",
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


class _Resend:
    """Server listener: a client subscribing to a latched channel gets its message again."""

    def __init__(self, view: LiveView) -> None:
        self.view = view

    def on_subscribe(self, client, channel) -> None:
        self.view.resend(channel.topic)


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
            sub = self.create_subscription(
                _message_type(type_name),
                topic,
                lambda data, t=topic: self.newest.__setitem__(t, data),
                SAMPLED_QOS,
                raw=True,
            )
            self.polled_subscriptions.add(sub)
            self.sampled.append(sub)
        self.reference: JointTrajectory | None = None
        self.create_timer(1.0 / p["rate_hz"], self.forward)
        self.get_logger().info(
            f"live view: Foxglove WebSocket on ws://{p['host']}:{self.port} "
            f"({len(self.channels)} channels, sampled at {p['rate_hz']:g} Hz)"
        )

    def on_latched(self, topic: str, data: bytes) -> None:
        with self.lock:
            self.latched[topic] = data
        self.channels[topic].log(data)

    def resend(self, topic: str) -> None:
        with self.lock:
            data = self.latched.get(topic)
        if data is not None:
            self.channels[topic].log(data)

    def forward(self) -> None:
        """Take the newest sample of every sampled topic and send it (with /joint_error)."""
        self.newest.clear()
        for sub in self.sampled:
            take_all(sub)
        for topic, data in self.newest.items():
            self.channels[topic].log(data, log_time=self._log_time(topic, data))
        if "/joint_reference" in self.newest:
            self.reference = deserialize_message(self.newest["/joint_reference"], JointTrajectory)
        if "/joint_states" in self.newest:
            state = deserialize_message(self.newest["/joint_states"], JointState)
            t_ns = _stamp_ns(state.header.stamp)
            self.server.broadcast_time(t_ns)
            error = self.joint_error(state, t_ns)
            if error is not None:
                self.channels[ERROR_TOPIC].log(serialize_message(error), log_time=t_ns)

    def _log_time(self, topic: str, data: bytes) -> int | None:
        """The header stamp [ns] of a stamped message (every sampled type but TFMessage)."""
        if topic == "/tf":
            return None
        # every other sampled type starts with std_msgs/Header: CDR header (4 bytes), then
        # int32 sec, uint32 nanosec (little endian in the project's graph)
        if len(data) < 12 or data[1] != 1:
            return None
        sec = int.from_bytes(data[4:8], "little", signed=True)
        nanosec = int.from_bytes(data[8:12], "little")
        return sec * 1_000_000_000 + nanosec

    def joint_error(self, state: JointState, t_ns: int) -> JointState | None:
        """reference - measured at the state's time, when the reference has that point."""
        if self.reference is None or not self.reference.points:
            return None
        base_ns = _stamp_ns(self.reference.header.stamp)
        for point in self.reference.points:
            if base_ns + _stamp_ns(point.time_from_start) == t_ns:
                names = list(self.reference.joint_names)
                measured = dict(zip(state.name, state.position))
                if not all(n in measured for n in names):
                    return None
                out = JointState(name=names)
                out.header.stamp = state.header.stamp
                out.position = [float(r) - measured[n] for n, r in zip(names, point.positions)]
                return out
        return None

    def destroy_node(self) -> None:
        self.server.stop()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """``ros2 run delta_description live_view`` (``--help``: its parameters, starting nothing)."""
    return run_node(LiveView, args, parameters=LIVE_PARAMETERS)


if __name__ == "__main__":
    raise SystemExit(main())
