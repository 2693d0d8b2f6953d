"""A recorded lockstep run: the bag holds exactly one message per step on every per-step topic,
the reference of every step exactly once (in windows of points), one message per
``aux_decimation`` steps on the auxiliary topics, with the stamps and values the live run
published (and the offline closed loop computed), each logged at its own step's time, with
scheduled parameter changes applied at exactly their steps by the graph and offline alike."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from probe import Probe
from rclpy.parameter import parameter_value_to_python

from delta_analysis.runs import load_bag_run
from delta_bag.reader import read_bag
from delta_bringup.compose import run_offline
from delta_bringup.graph import run_graph
from delta_bringup.scenario import load_scenario

REPO = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.ros

PER_STEP_TOPICS = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/joint_states": "sensor_msgs/msg/JointState",
    **{f"/joint{i}/effort_command": "sensor_msgs/msg/JointState" for i in (1, 2, 3)},
}
AUX_TOPICS = {  # one message every AUX_DECIMATION steps (the nodes' default)
    "/platform_reference": "geometry_msgs/msg/PointStamped",
    "/plant/disturbance": "sensor_msgs/msg/JointState",
    "/platform_pose": "geometry_msgs/msg/PointStamped",
    **{f"/joint{i}/eso_state": "sensor_msgs/msg/JointState" for i in (1, 2, 3)},
}
AUX_DECIMATION = 10
REFERENCE_WINDOW = 100  # the trajectory node's default reference_window_steps


# A controller change of each kind and two plant changes, mid-run (scenario parameter_changes).
SCHEDULES = {
    "ladrc": [
        (0.6, "/joint2/controller", "observer_bandwidth_rad_s", 450.0),
        (0.6, "/joint2/controller", "controller_bandwidth_rad_s", 50.0),
        (0.75, "/joint1/controller", "b0", 0.3),
    ],
    "pid": [
        (0.6, "/joint2/controller", "controller_bandwidth_rad_s", 55.0),
        (0.75, "/joint1/controller", "pid_velocity_feedforward", False),
    ],
}
PLANT_SCHEDULE = [
    (0.9, "/plant", "disturbance_amplitude_nm", [30.0, 0.0, 15.0]),
    (1.1, "/plant", "payload_kg", 3.0),
]


@pytest.mark.parametrize("controller", ["ladrc", "pid"])
def test_recorded_lockstep_run_matches_live_and_offline(controller, ros_env, tmp_path):
    changes = [
        {"time_s": t, "node": node, "parameter": name, "value": value}
        for t, node, name, value in SCHEDULES[controller] + PLANT_SCHEDULE
    ]
    scenario = load_scenario(
        REPO / "config" / "scenarios" / "figure8_triangle.yaml",
        duration_s=1.5,
        controller=controller,
        parameter_changes=changes,
    )
    aux = dict(AUX_TOPICS)
    if controller == "pid":
        aux = {t: v for t, v in aux.items() if not t.endswith("/eso_state")}
    with Probe(int(ros_env["ROS_DOMAIN_ID"])) as probe:
        probe.listen_to_graph()  # one of the run's listeners: every node waits for it
        result = run_graph(
            scenario,
            controller,
            tmp_path / "run",
            record=True,
            env=ros_env,
            plant_overrides={"resend_after_s": 10.0},
            listeners=1,
            say=lambda _: None,
        )
        assert result.returncode == 0, f"{result.failure}\n{result.logs}"
        probe.wait_for(
            lambda: len(probe.received("/joint_states")) >= scenario.steps + 1,
            10.0,
            "every joint state at the probe",
        )
        live = probe.received("/joint_states")
    bag = read_bag(result.bag_dir)
    steps = scenario.steps + 1
    expected_stamps = np.arange(steps) * 1_000_000
    for topics, every in ((PER_STEP_TOPICS, 1), (aux, AUX_DECIMATION)):
        for topic, type_name in topics.items():
            data = bag[topic]
            assert data.type == type_name, topic
            want = expected_stamps[::every]
            assert len(data.log_time_ns) == len(want), (
                f"{topic}: {len(data.log_time_ns)} messages, want {len(want)}"
            )
            stamps = (
                np.asarray(data.fields["clock_ns"])
                if topic == "/clock"
                else np.asarray(data.fields["stamp_ns"])
            )
            np.testing.assert_array_equal(stamps, want, err_msg=topic)
            # logged at the simulated time it was published in (docs/recording.md): the plant's
            # and the answers at their step's; a reference earlier, its window going out ahead;
            # an observer state after its step's answer, so in that step or a later one
            logs = np.asarray(data.log_time_ns)
            if topic == "/platform_reference":
                assert np.all(logs <= want) and np.all(np.diff(logs) >= 0), topic
            elif topic.endswith("/eso_state"):
                late = logs - want
                assert np.all(late >= 0) and np.all(late < every * 1_000_000), (topic, late.max())
            else:
                np.testing.assert_array_equal(logs, want, err_msg=f"{topic} log times")
    # the reference: windows of REFERENCE_WINDOW points, every step's point exactly once
    reference = bag["/joint_reference"]
    assert reference.type == "trajectory_msgs/msg/JointTrajectory"
    assert len(reference) == -(-steps // REFERENCE_WINDOW)
    np.testing.assert_array_equal(reference.fields["stamp_ns"], expected_stamps[::REFERENCE_WINDOW])
    np.testing.assert_array_equal(reference.fields["point_stamp_ns"], expected_stamps)
    assert len(bag["/robot_markers"].log_time_ns) >= 1
    bag_q = np.asarray(bag["/joint_states"].fields["position"])
    live_q = np.array([m.position for m in live])
    np.testing.assert_array_equal(bag_q, live_q)
    offline = run_offline(scenario, controller)
    np.testing.assert_allclose(bag_q, offline.measured, rtol=0, atol=1e-9)
    # every scheduled change, applied by its node at its step and recorded with it
    applied = sorted(
        (
            m.stamp.sec * 1_000_000_000 + m.stamp.nanosec,
            m.node,
            p.name,
            parameter_value_to_python(p.value),
        )
        for m in bag["/parameter_applied"]["messages"]
        for p in m.changed_parameters
    )
    wanted = sorted(
        (round(c["time_s"] * 1e3) * 1_000_000, c["node"], c["parameter"], c["value"])
        for c in changes
    )
    assert applied == wanted
    assert sorted((c["step"], c["node"]) for c in offline.parameter_changes) == sorted(
        {(round(c["time_s"] * 1e3), c["node"]) for c in changes}
    )
    unchanged = run_offline(
        load_scenario(
            REPO / "config" / "scenarios" / "figure8_triangle.yaml",
            duration_s=1.5,
            controller=controller,
        ),
        controller,
    )
    first = min(round(c["time_s"] * 1e3) for c in changes)
    np.testing.assert_array_equal(offline.command[:first], unchanged.command[:first])
    assert np.max(np.abs(offline.command[first:] - unchanged.command[first:])) > 0.1, (
        "the scheduled changes changed the run"
    )
    effort = np.column_stack(
        [np.asarray(bag[f"/joint{i}/effort_command"].fields["effort"])[:, 0] for i in (1, 2, 3)]
    )
    np.testing.assert_allclose(effort, offline.command, rtol=0, atol=1e-9)
    injected = np.asarray(bag["/plant/disturbance"].fields["effort"])
    np.testing.assert_allclose(injected, offline.disturbance[::AUX_DECIMATION], rtol=0, atol=1e-12)
    # the analysis fills the steps between from the plant's parameters and recorded changes
    run = load_bag_run(result.bag_dir)
    np.testing.assert_allclose(run.disturbance, offline.disturbance, rtol=0, atol=1e-9)
    assert any("computed from the plant's parameters" in note for note in run.notes), run.notes
    np.testing.assert_array_equal(run.q_ref, offline.q_ref)
    for key, want in (
        ("point_positions", offline.q_ref),
        ("point_velocities", offline.qd_ref),
        ("point_accelerations", offline.qdd_ref),
    ):
        np.testing.assert_array_equal(reference.fields[key], want, err_msg=key)
    if controller == "ladrc":
        for i in range(3):
            eso = bag[f"/joint{i + 1}/eso_state"].fields
            observer = offline.observer[::AUX_DECIMATION, i]
            np.testing.assert_allclose(eso["position"][:, 0], observer[:, 0], rtol=0, atol=1e-9)
            np.testing.assert_allclose(eso["velocity"][:, 0], observer[:, 1], rtol=0, atol=1e-9)
