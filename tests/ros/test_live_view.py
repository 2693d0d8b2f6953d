"""The live view over the Foxglove WebSocket protocol, read by a plain protocol client.

A running graph (lockstep) and the live view node on a free port; a WebSocket client (the
``websockets`` package) connects offering the protocol's two names, as the Foxglove app does:
``foxglove.sdk.v1`` (the current foxglove-sdk's name, the one it accepts) and
``foxglove.websocket.v1`` (the same protocol under its older name); it reads
serverInfo and the advertised channels (CDR messages with ros2msg schemas), subscribes, and
decodes what arrives with the advertised schemas (mcap-ros2-support's decoder): the robot
description parses as a URDF naming joint1..3, /tf carries the platform's chain, joint states
have three joints with their applied torques, /joint_error is reference - measured.
``plan_graph(live=True)`` starts the same node."""

from __future__ import annotations

import contextlib
import json
import socket
import struct
import threading
import time
from pathlib import Path

import pytest
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory

from delta_bringup.graph import plan_graph, run_graph
from delta_bringup.scenario import load_scenario

websockets_sync = pytest.importorskip("websockets.sync.client")
urdf = pytest.importorskip("urdf_parser_py.urdf")

REPO = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.ros
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
WANTED = [
    "/robot_description",
    "/tf_static",
    "/tf",
    "/joint_states",
    "/joint_error",
]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_plan_with_live_starts_the_live_view(tmp_path):
    scenario = load_scenario(REPO / "config" / "scenarios" / "figure8.yaml", duration_s=0.1)
    plan = plan_graph(scenario, None, tmp_path, record=False, live=True)
    names = [(n.package, n.executable) for n in plan.nodes]
    assert ("delta_description", "live_view") in names
    assert names[-1] == ("delta_sim", "plant")
    assert ("delta_description", "live_view") not in [
        (n.package, n.executable) for n in plan_graph(scenario, None, tmp_path, record=False).nodes
    ]


class _Client:
    """A plain Foxglove WebSocket protocol client: reads the advertised channels, subscribes to
    ``topics`` and decodes what arrives (log time, message, arrived while ``running()``)."""

    def __init__(self, port: int, topics: list[str]) -> None:
        self.stack = contextlib.ExitStack()
        self.ws = self.stack.enter_context(
            websockets_sync.connect(
                f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS, open_timeout=5
            )
        )
        self.topics = topics
        self.info = None
        self.by_topic: dict[str, dict] = {}
        self.decoders: dict[int, tuple] = {}
        self.decoded: dict[str, list] = {}

    def subscribe(self) -> None:
        channels: dict[int, dict] = {}
        while not set(self.topics) <= {c["topic"] for c in channels.values()}:
            frame = self.ws.recv(timeout=10)
            assert isinstance(frame, str)
            message = json.loads(frame)
            if message["op"] == "serverInfo":
                self.info = message
            elif message["op"] == "advertise":
                channels.update({c["id"]: c for c in message["channels"]})
        self.by_topic = {c["topic"]: c for c in channels.values()}
        factory = DecoderFactory()
        subscriptions = []
        for sub_id, topic in enumerate(self.topics, start=1):
            c = self.by_topic[topic]
            schema = Schema(
                id=c["id"], name=c["schemaName"], encoding="ros2msg", data=c["schema"].encode()
            )
            self.decoders[sub_id] = (topic, factory.decoder_for("cdr", schema))
            subscriptions.append({"id": sub_id, "channelId": c["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))

    def receive(self, timeout: float, running=lambda: False) -> bool:
        """Decode the next message data frame (False: none within ``timeout``)."""
        try:
            frame = self.ws.recv(timeout=timeout)
        except TimeoutError:
            return False
        if isinstance(frame, str) or frame[0] != 0x01:  # 0x01: message data
            return True
        sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
        topic, decode = self.decoders[sub_id]
        self.decoded.setdefault(topic, []).append((log_time, decode(frame[13:]), running()))
        return True

    def close(self) -> None:
        self.stack.close()


def _ns(stamp) -> int:
    return stamp.sec * 10**9 + stamp.nanosec


def test_live_view_speaks_the_foxglove_protocol(nodes, ros_env, tmp_path):
    """One client for the whole run, a second one joining later for the latched topics.

    - /joint_error comes DURING the run, for (nearly) every forwarded /joint_states: the view
      keeps the reference windows the trajectory sends ahead (with the newest window only, the
      plant's step is never in it until the last one).
    - Every message is logged in simulated time (a wall-clock log time would be ~1.7e18 ns):
      /tf at its transforms' stamp, the latched topics at the run's simulated time.
    - The second client's subscription sends the latched messages to it, not again to the
      first; clients leaving log no error (no ``AttributeError`` of a missing listener
      callback)."""
    port = _free_port()
    live = nodes.start(
        "live_view", "delta_description", "live_view", ros_args=["-p", f"port:={port}"]
    )
    duration_s = 4.0
    scenario = load_scenario(REPO / "config" / "scenarios" / "figure8.yaml", duration_s=duration_s)
    outcome = {}
    graph = threading.Thread(
        target=lambda: outcome.update(
            result=run_graph(
                scenario, None, tmp_path / "run", record=False, env=ros_env, say=lambda _: None
            )
        ),
        daemon=True,
    )
    deadline = time.monotonic() + 60
    while True:  # wait until the live view listens
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            break
        except OSError:
            assert time.monotonic() < deadline, "the live view never listened"
            time.sleep(0.3)
    first = _Client(port, WANTED)
    second = None
    graph.start()
    try:
        assert first.ws.subprotocol == "foxglove.sdk.v1"
        first.subscribe()
        assert first.info is not None and "time" in first.info["capabilities"]
        for topic in WANTED:
            assert first.by_topic[topic]["encoding"] == "cdr"
            assert first.by_topic[topic]["schemaEncoding"] == "ros2msg"
        end = time.monotonic() + 600  # a loaded machine: the graph's own limits apply first
        while time.monotonic() < end and graph.is_alive():
            first.receive(1.0, graph.is_alive)
        for _ in range(20):  # what was still on its way
            if not first.receive(0.2):
                break
        assert not graph.is_alive(), "the run did not end"
        # a second client, after the run: it gets the latched messages, the first does not
        second = _Client(port, ["/robot_description", "/tf_static"])
        second.subscribe()
        until = time.monotonic() + 5
        while time.monotonic() < until and len(second.decoded) < 2:
            second.receive(0.5)
        for _ in range(10):
            if not first.receive(0.3):
                break
    finally:
        if second is not None:
            second.close()
        first.close()
        graph.join(timeout=300)
    result = outcome["result"]
    assert result.returncode == 0, result.failure
    decoded = first.decoded
    robot = urdf.URDF.from_xml_string(decoded["/robot_description"][0][1].data)
    assert {"joint1", "joint2", "joint3"} <= set(robot.joint_map)
    assert {t.child_frame_id for t in decoded["/tf_static"][0][1].transforms} == {"platform"}
    tf_children = {t.child_frame_id for t in decoded["/tf"][-1][1].transforms}
    assert {"upper_arm1", "forearm1", "platform_mount1"} <= tf_children
    state = decoded["/joint_states"][-1][1]
    assert list(state.name) == ["joint1", "joint2", "joint3"] and len(state.position) == 3
    assert len(state.effort) == 3  # the applied torques

    # simulated time everywhere: the stamps, and the latched topics at the run's time
    end_ns = int(duration_s * 1e9)
    for topic, messages in decoded.items():
        for log_time, _msg, _ in messages:
            assert 0 <= log_time <= end_ns, f"{topic} logged at {log_time} ns: not simulated time"
    for log_time, msg, _ in decoded["/joint_states"]:
        assert log_time == _ns(msg.header.stamp)  # logged at the simulated time of its stamp
    for log_time, msg, _ in decoded["/tf"]:
        assert {_ns(t.header.stamp) for t in msg.transforms} == {log_time}

    # /joint_error during the run, for the forwarded states, before the last second
    states = {_ns(msg.header.stamp): msg for _, msg, _ in decoded["/joint_states"]}
    errors = decoded.get("/joint_error", [])
    during = [(t, e) for t, e, running in errors if running and t <= end_ns - 10**9]
    assert len(during) >= 5, f"/joint_error during the run: {len(during)} of {len(errors)}"
    assert len(errors) >= 0.5 * len(states), f"{len(errors)} errors for {len(states)} states"
    for log_time, error, _ in errors:
        assert log_time == _ns(error.header.stamp) and log_time in states
        assert list(error.name) == ["joint1", "joint2", "joint3"]
        assert all(abs(e) < 0.05 for e in error.position)  # a tracking error, not an angle

    # the latched messages: once to the first client, once to the second
    assert len(decoded["/robot_description"]) == 1
    assert len(decoded["/tf_static"]) == 1
    assert {t: len(m) for t, m in second.decoded.items()} == {
        "/robot_description": 1,
        "/tf_static": 1,
    }
    description = decoded["/robot_description"][0][1].data
    assert second.decoded["/robot_description"][0][1].data == description
    time.sleep(1.0)  # both clients have left
    log = live.log_path.read_text(errors="replace")
    assert "AttributeError" not in log and "Callback failed" not in log, log[-2000:]


def test_the_bringup_prints_the_live_view_address(ros_env, tmp_path):
    """``--live``: the console says where Foxglove connects (not only the live view's log)."""
    scenario = load_scenario(REPO / "config" / "scenarios" / "figure8.yaml", duration_s=2.0)
    said: list[str] = []
    result = run_graph(
        scenario, None, tmp_path / "run", record=False, env=ros_env, say=said.append, live=True
    )
    assert result.returncode == 0, f"{result.failure}\n{result.logs}"
    lines = [line for line in said if "live view:" in line]
    assert len(lines) == 1 and "ws://127.0.0.1:" in lines[0], said
