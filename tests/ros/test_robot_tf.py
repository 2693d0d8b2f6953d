"""A default bring-up's bag shows the robot: /robot_description, /tf_static and /tf are in it.

Read with an independent decoder (mcap-ros2-support, from the ros2msg schemas in the file): the
description parses with urdf_parser_py and names joint1..3; every /tf message decodes, holds
every moving joint's transform, and the platform frame composed down the tree from /tf_static
and /tf equals /platform_pose (FK of the measured joints) at the same stamps; the recorded
joint states are those of the offline loop, as without TF (publishing TF changes nothing)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from delta_bag.reader import read_bag
from delta_bringup.compose import run_offline
from delta_bringup.graph import run_graph
from delta_bringup.scenario import load_scenario

urdf = pytest.importorskip("urdf_parser_py.urdf")

REPO = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.ros


def _quat_matrix(q) -> np.ndarray:
    x, y, z, w = q.x, q.y, q.z, q.w
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _frame_in(edges: dict, frame: str, root: str = "base") -> tuple[np.ndarray, np.ndarray]:
    """Pose of ``frame`` in ``root`` through child -> (parent, rotation, translation) edges."""
    r, t = np.eye(3), np.zeros(3)
    while frame != root:
        parent, rr, tt = edges[frame]
        r, t = rr @ r, rr @ t + tt
        frame = parent
    return r, t


def test_default_bringup_bag_holds_description_and_tf(ros_env, tmp_path):
    scenario = load_scenario(REPO / "config" / "scenarios" / "figure8.yaml", duration_s=0.6)
    result = run_graph(scenario, None, tmp_path / "run", env=ros_env, say=lambda _: None)
    assert result.returncode == 0, f"{result.failure}\n{result.logs}"
    (mcap_file,) = sorted(Path(result.bag_dir).glob("*.mcap"))
    decoded: dict[str, list] = {}
    with mcap_file.open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, ros_msg in reader.iter_decoded_messages(
            topics=["/robot_description", "/tf_static", "/tf"]
        ):
            decoded.setdefault(channel.topic, []).append((message.log_time, ros_msg))
    assert set(decoded) == {"/robot_description", "/tf_static", "/tf"}
    assert len(decoded["/robot_description"]) == 1
    robot = urdf.URDF.from_xml_string(decoded["/robot_description"][0][1].data)
    assert {"joint1", "joint2", "joint3"} <= set(robot.joint_map)
    moving = {j.child for j in robot.joints if j.type != "fixed"}
    fixed = {j.child for j in robot.joints if j.type == "fixed"}

    static_edges = {}
    for _, msg in decoded["/tf_static"]:
        for tf in msg.transforms:
            tr = tf.transform.translation
            static_edges[tf.child_frame_id] = (
                tf.header.frame_id,
                _quat_matrix(tf.transform.rotation),
                np.array([tr.x, tr.y, tr.z]),
            )
    assert set(static_edges) == fixed
    # simulated time: /tf_static stamped with step 0's time, every log time within the run
    for _, msg in decoded["/tf_static"]:
        assert {(tf.header.stamp.sec, tf.header.stamp.nanosec) for tf in msg.transforms} == {(0, 0)}
    end_ns = round(scenario.duration_s * 1e9)
    for topic, messages in decoded.items():
        assert all(0 <= log_time <= end_ns for log_time, _ in messages), topic

    bag = read_bag(result.bag_dir)
    pose = bag["/platform_pose"]
    pose_at = dict(
        zip(np.asarray(pose.fields["stamp_ns"]).tolist(), np.asarray(pose.fields["point"]))
    )
    tf_messages = decoded["/tf"]
    steps = scenario.steps + 1
    every = 20  # 50 Hz at h = 1 ms (the plant's default tf_rate_hz)
    assert len(tf_messages) == -(-steps // every)
    compared = 0
    worst = 0.0
    for _, msg in tf_messages:
        stamps = {tf.header.stamp.sec * 10**9 + tf.header.stamp.nanosec for tf in msg.transforms}
        assert len(stamps) == 1
        (stamp,) = stamps
        edges = dict(static_edges)
        for tf in msg.transforms:
            tr = tf.transform.translation
            edges[tf.child_frame_id] = (
                tf.header.frame_id,
                _quat_matrix(tf.transform.rotation),
                np.array([tr.x, tr.y, tr.z]),
            )
        assert {tf.child_frame_id for tf in msg.transforms} == moving
        rotation, position = _frame_in(edges, "platform")
        np.testing.assert_allclose(rotation, np.eye(3), atol=1e-9)
        if stamp in pose_at:
            worst = max(worst, float(np.max(np.abs(position - pose_at[stamp]))))
            compared += 1
    assert compared == len(tf_messages)  # /platform_pose every 10 steps, /tf every 20
    assert worst < 1e-9
    offline = run_offline(scenario, scenario.controller)
    bag_q = np.asarray(bag["/joint_states"].fields["position"])
    np.testing.assert_allclose(bag_q, offline.measured, rtol=0, atol=1e-9)
