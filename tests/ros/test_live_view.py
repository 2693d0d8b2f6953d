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


def test_live_view_speaks_the_foxglove_protocol(nodes, ros_env, tmp_path):
    port = _free_port()
    nodes.start("live_view", "delta_description", "live_view", ros_args=["-p", f"port:={port}"])
    scenario = load_scenario(REPO / "config" / "scenarios" / "figure8.yaml", duration_s=3.0)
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
    client = contextlib.ExitStack()
    ws = client.enter_context(
        websockets_sync.connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS, open_timeout=5)
    )
    graph.start()
    decoded: dict[str, list] = {}
    try:
        assert ws.subprotocol == "foxglove.sdk.v1"
        channels: dict[int, dict] = {}
        info = None
        while not set(WANTED) <= {c["topic"] for c in channels.values()}:
            frame = ws.recv(timeout=10)
            assert isinstance(frame, str)
            message = json.loads(frame)
            if message["op"] == "serverInfo":
                info = message
            elif message["op"] == "advertise":
                channels.update({c["id"]: c for c in message["channels"]})
        assert info is not None and "time" in info["capabilities"]
        by_topic = {c["topic"]: c for c in channels.values()}
        for topic in WANTED:
            assert by_topic[topic]["encoding"] == "cdr"
            assert by_topic[topic]["schemaEncoding"] == "ros2msg"
        factory = DecoderFactory()
        decoders = {}
        subscriptions = []
        for sub_id, topic in enumerate(WANTED, start=1):
            c = by_topic[topic]
            schema = Schema(
                id=c["id"], name=c["schemaName"], encoding="ros2msg", data=c["schema"].encode()
            )
            decoders[sub_id] = (topic, factory.decoder_for("cdr", schema))
            subscriptions.append({"id": sub_id, "channelId": c["id"]})
        ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
        end = time.monotonic() + 90
        while time.monotonic() < end and not all(len(decoded.get(t, [])) >= 2 for t in WANTED[2:]):
            try:
                frame = ws.recv(timeout=5)
            except TimeoutError:
                continue
            if isinstance(frame, str) or frame[0] != 0x01:  # 0x01: message data
                continue
            sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
            topic, decode = decoders[sub_id]
            decoded.setdefault(topic, []).append((log_time, decode(frame[13:])))
    finally:
        client.close()
        graph.join(timeout=300)
    assert outcome["result"].returncode == 0, outcome["result"].failure
    robot = urdf.URDF.from_xml_string(decoded["/robot_description"][0][1].data)
    assert {"joint1", "joint2", "joint3"} <= set(robot.joint_map)
    assert {t.child_frame_id for t in decoded["/tf_static"][0][1].transforms} == {"platform"}
    tf_children = {t.child_frame_id for t in decoded["/tf"][-1][1].transforms}
    assert {"upper_arm1", "forearm1", "platform_mount1"} <= tf_children
    state = decoded["/joint_states"][-1][1]
    assert list(state.name) == ["joint1", "joint2", "joint3"] and len(state.position) == 3
    log_time, _ = decoded["/joint_states"][-1]
    stamp = state.header.stamp.sec * 10**9 + state.header.stamp.nanosec
    assert log_time == stamp  # logged at the simulated time of its stamp
    assert len(state.effort) == 3  # the applied torques
    error = decoded["/joint_error"][-1][1]
    assert list(error.name) == ["joint1", "joint2", "joint3"]
    assert all(abs(e) < 0.05 for e in error.position)  # a tracking error, not an angle
