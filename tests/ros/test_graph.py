"""The node graph as real processes over real DDS (localhost only, one ROS_DOMAIN_ID per test)."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from composed_graph import start_graph
from probe import Probe
from sensor_msgs.msg import JointState

from delta_bringup.compose import run_offline
from delta_bringup.graph import run_graph
from delta_bringup.processes import find_executable
from delta_bringup.scenario import load_scenario
from delta_protocol.exit_codes import EXIT_PARTICIPANT_LEFT
from delta_ros import tracepoints
from delta_ros.execution import ExecutionOptions
from delta_studies.trace_realtime import Tracepoints

REPO = Path(__file__).resolve().parents[2]
FIGURE8 = REPO / "config" / "scenarios" / "figure8.yaml"
pytestmark = pytest.mark.ros
SEPARATE = ExecutionOptions(composed_controllers=False)  # one process per controller

EXECUTABLES = [
    ("delta_sim", "plant"),
    ("delta_bag", "record"),
    ("delta_bag", "replay"),
    ("delta_analysis", "analyze"),
    ("delta_bag", "reindex"),
    ("delta_ladrc", "controller"),
    ("delta_ladrc", "tune"),
    ("delta_trajectory", "trajectory"),
    ("delta_ros", "param"),
]

DOCUMENTED_TOPICS = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/joint_states": "sensor_msgs/msg/JointState",
    "/joint_reference": "trajectory_msgs/msg/JointTrajectory",
    "/platform_reference": "geometry_msgs/msg/PointStamped",
    "/joint1/effort_command": "sensor_msgs/msg/JointState",
    "/joint2/effort_command": "sensor_msgs/msg/JointState",
    "/joint3/effort_command": "sensor_msgs/msg/JointState",
    "/joint1/eso_state": "sensor_msgs/msg/JointState",
    "/joint2/eso_state": "sensor_msgs/msg/JointState",
    "/joint3/eso_state": "sensor_msgs/msg/JointState",
    "/plant/disturbance": "sensor_msgs/msg/JointState",
    "/platform_pose": "geometry_msgs/msg/PointStamped",
    "/robot_markers": "visualization_msgs/msg/MarkerArray",
}


@pytest.mark.parametrize("package,executable", EXECUTABLES)
def test_executable_is_found_like_ros2_run(package, executable):
    from ament_index_python.packages import get_package_prefix

    path = find_executable(package, executable)
    assert path == Path(get_package_prefix(package)) / "lib" / package / executable
    assert path.is_relative_to(REPO / "install"), "found in this workspace's colcon install"
    assert os.access(path, os.X_OK)


def test_nodes_advertise_documented_topics_and_stop_on_sigint(nodes, ros_env, tmp_path):
    scenario = load_scenario(FIGURE8, duration_s=600.0)
    started = start_graph(nodes, tmp_path, scenario, plant_extra={"marker_rate_hz": 50.0})
    with Probe(int(ros_env["ROS_DOMAIN_ID"])) as probe:
        probe.subscribe("/joint_states", JointState)
        probe.wait_for(
            lambda: len(probe.received("/joint_states")) > 50,
            60.0,
            "the graph to run (50 joint states)",
        )
        types = probe.topic_types()
    for topic, type_name in DOCUMENTED_TOPICS.items():
        assert types.get(topic) == [type_name], f"{topic}: advertised as {types.get(topic)}"
    codes = nodes.stop_all()
    assert codes == {name: 0 for name in codes}, f"exit codes after SIGINT: {codes}"
    for name, process in started.items():
        assert "Traceback" not in process.log_path.read_text(), f"{name} crashed"


def test_nodes_stop_cleanly_on_sigterm(nodes, ros_env, tmp_path):
    """SIGTERM (what launch escalates to, and what `kill` sends) is a clean stop, like SIGINT."""
    scenario = load_scenario(FIGURE8, duration_s=600.0)
    started = start_graph(nodes, tmp_path, scenario)
    with Probe(int(ros_env["ROS_DOMAIN_ID"])) as probe:
        probe.subscribe("/joint_states", JointState)
        probe.wait_for(
            lambda: len(probe.received("/joint_states")) > 50,
            60.0,
            "the graph to run (50 joint states)",
        )
    codes = {}
    for name, process in reversed(started.items()):  # one at a time, as stop_all does
        os.killpg(process.popen.pid, signal.SIGTERM)
        try:
            codes[name] = process.popen.wait(15.0)
        except subprocess.TimeoutExpired:
            codes[name] = None
    assert codes == {name: 0 for name in started}, f"exit codes after SIGTERM: {codes}"


def test_repeated_sigint_while_stopping_is_still_a_clean_stop(nodes, ros_env, tmp_path):
    """A terminal Ctrl-C under ros2 launch: SIGINT from the terminal to the process group, then
    again from launch to each process 10-50 ms later. Every node keeps exiting 0 however the
    second (and further) SIGINTs fall during its stop; before the fix, one landing during
    Python's finalization killed the node (exit -2)."""
    scenario = load_scenario(FIGURE8, duration_s=600.0)
    started = start_graph(nodes, tmp_path, scenario)
    with Probe(int(ros_env["ROS_DOMAIN_ID"])) as probe:
        probe.subscribe("/joint_states", JointState)
        probe.wait_for(
            lambda: len(probe.received("/joint_states")) > 50,
            60.0,
            "the graph to run (50 joint states)",
        )
    codes = {}
    for name, process in reversed(started.items()):
        deadline = time.monotonic() + 15.0
        while process.popen.poll() is None and time.monotonic() < deadline:
            os.killpg(process.popen.pid, signal.SIGINT)
            time.sleep(0.01)
        try:
            codes[name] = process.popen.wait(1.0)
        except subprocess.TimeoutExpired:
            codes[name] = None
    assert codes == {name: 0 for name in started}, f"exit codes under repeated SIGINT: {codes}"


@pytest.mark.parametrize("controller", ["ladrc", "pid"])
def test_lockstep_graph_equals_offline_closed_loop(controller, ros_env, tmp_path):
    scenario = load_scenario(FIGURE8, duration_s=2.0, controller=controller)
    with Probe(int(ros_env["ROS_DOMAIN_ID"])) as probe:
        # The probe is one of the run's listeners: it hears every topic, and every node waits
        # for it (the plant before step 0, joint1's controller before it follows the plant).
        # Step 0 is re-sent if incomplete after resend_after_s (a recovery the exact counts
        # below would see as a duplicate): a generous value for a loaded machine.
        probe.listen_to_graph()
        result = run_graph(
            scenario,
            controller,
            tmp_path / "run",
            record=False,
            env=ros_env,
            plant_overrides={"resend_after_s": 10.0},
            listeners=1,
            say=lambda _: None,
        )
        assert result.returncode == 0, f"{result.failure}\n{result.logs}"
        probe.wait_for(
            lambda: len(probe.received("/joint_states")) >= scenario.steps + 1,
            10.0,
            "every joint state",
        )
        probe.wait_for(
            lambda: len(probe.received("/joint1/effort_command")) >= scenario.steps + 1,
            10.0,
            "every joint1 effort",
        )
        states = probe.received("/joint_states")
        efforts = probe.received("/joint1/effort_command")
    offline = run_offline(scenario, controller)
    stamps = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in states])
    assert len(states) == scenario.steps + 1, "one /joint_states per step, none lost or repeated"
    np.testing.assert_array_equal(stamps, np.arange(scenario.steps + 1) * 1_000_000)
    graph_q = np.array([m.position for m in states])
    error = np.max(np.abs(graph_q - offline.measured))
    assert error <= 1e-9, f"graph vs offline joint angles differ by {error:.3g} rad"
    assert np.ptp(graph_q[:, 0]) > 0.1, "the robot moved (the comparison is not of a resting robot)"
    effort_stamps = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in efforts])
    np.testing.assert_array_equal(
        effort_stamps,
        np.arange(scenario.steps + 1) * 1_000_000,
        err_msg="one joint1 effort per step, none lost or repeated",
    )
    graph_u = np.array([m.effort[0] for m in efforts])
    np.testing.assert_allclose(graph_u, offline.command[:, 0], rtol=0, atol=1e-9)


def test_killed_controller_is_named_and_bringup_fails(ros_env, tmp_path):
    run_dir = tmp_path / "run"
    bringup = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "delta_bringup.bringup",
            "--scenario",
            str(FIGURE8),
            "--duration",
            "600",
            "--no-record",
            "--separate-controllers",  # joint2's controller is a process of its own
            "--run-dir",
            str(run_dir),
        ],
        env={**ros_env},
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(bringup.stdout), daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + 90
        while not any("graph connected" in line for line in lines):
            assert time.monotonic() < deadline and bringup.poll() is None, "".join(lines)
            time.sleep(0.2)
        time.sleep(1.0)
        victims = subprocess.run(
            ["pgrep", "-f", str(run_dir / "params" / "joint2_controller.yaml")],
            capture_output=True,
            text=True,
        ).stdout.split()
        assert victims, "joint2 controller process not found"
        for pid in victims:
            os.kill(int(pid), signal.SIGKILL)
        bringup.wait(timeout=120)
        reader.join(timeout=10)
    finally:
        if bringup.poll() is None:  # let the bring-up stop its nodes, then insist
            bringup.send_signal(signal.SIGINT)
            try:
                bringup.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(bringup.pid, signal.SIGKILL)
        leftovers = subprocess.run(
            ["pgrep", "-f", str(run_dir)], capture_output=True, text=True
        ).stdout.split()
        for pid in leftovers:  # node processes of this test's own run directory
            with contextlib.suppress(ProcessLookupError):
                os.killpg(int(pid), signal.SIGKILL)
    text = "".join(lines)
    assert bringup.returncode == EXIT_PARTICIPANT_LEFT, text  # a node failed during the run
    assert "joint2_controller" in text and "FAILED" in text, text


def test_plant_names_missing_joint_and_exits_nonzero(nodes, tmp_path):
    scenario = load_scenario(FIGURE8, duration_s=600.0)
    started = start_graph(
        nodes, tmp_path, scenario, plant_extra={"step_timeout_s": 2.0, "progress_period_s": 0.5}
    )
    plant = started["plant"]
    deadline = time.monotonic() + 60
    while "progress" not in plant.log_path.read_text() and time.monotonic() < deadline:
        time.sleep(0.2)
    os.killpg(started["joint3"].popen.pid, signal.SIGKILL)
    code = plant.popen.wait(timeout=30)
    log = plant.log_path.read_text()
    assert code == 1, log[-2000:]
    assert "lockstep timeout" in log, log[-2000:]
    named = log.split("lockstep timeout")[-1].splitlines()[0]
    assert "joint3" in named and "joint1" not in named and "joint2" not in named, named


@pytest.mark.parametrize(
    "package,executable,ros_args,name",
    [
        (
            "delta_ladrc",
            "controller",
            ["-p", "controller_bandwidth_rad_s:=-5.0"],
            "controller_bandwidth_rad_s",
        ),
        ("delta_ladrc", "controller", ["-p", "controller_type:=fuzzy"], "controller_type"),
        ("delta_sim", "plant", ["-p", "control_period_s:=5.0"], "control_period_s"),
        ("delta_sim", "plant", ["-p", "no_such_parameter:=1.0"], "no_such_parameter"),
        ("delta_trajectory", "trajectory", ["-p", "trajectory:=nowhere"], "nowhere"),
    ],
)
def test_bad_parameter_is_refused_at_start_naming_it(nodes, package, executable, ros_args, name):
    process = nodes.start(f"{executable}_bad", package, executable, ros_args=ros_args)
    code = process.popen.wait(timeout=60)
    output = process.log_path.read_text()
    assert code == 2, output
    assert name in output and "refused" in output, output


def test_realtime_mode_reports_command_age_and_deadline_misses(ros_env, tmp_path):
    scenario = load_scenario(FIGURE8, duration_s=2.0, mode="realtime")
    report = tmp_path / "timing.json"
    traced = tmp_path / "tracepoints"
    traced.mkdir()
    result = run_graph(
        scenario,
        "ladrc",
        tmp_path / "run",
        record=False,
        env={**ros_env, tracepoints.ENV: str(traced)},
        plant_overrides={"timing_report": str(report)},
        say=lambda _: None,
        options=SEPARATE,  # each controller process says what scheduling it got
    )
    assert result.returncode == 0, f"{result.failure}\n{result.logs}"
    timing = json.loads(report.read_text())
    assert timing["periods"] == scenario.steps
    # every period judged but the first two (they apply the answers to state 0, the handshake)
    assert timing["commands"] == 3 * (scenario.steps - 2), "every period after the second judged"
    for key in ("command_age_p50_us", "command_age_p99_us", "deadline_miss_rate"):
        assert timing[key] is not None and np.isfinite(timing[key]), timing
    # Commands did arrive and were applied within a few periods (a dead loop has no command
    # ages; a silent joint makes the plant exit 1), and the run stayed bounded (the plant exits 1
    # on a non-finite state). The deadline-miss rate itself is load-dependent: 0.07-0.08 on a
    # quiet machine with SCHED_FIFO, 0.13-0.40 without, over 0.2 under load, so it is reported,
    # not bounded (scripts/bench_realtime measures it).
    assert 0.0 < timing["command_age_p50_us"] <= timing["command_age_p99_us"]
    assert timing["command_age_p50_us"] < 50_000, timing
    # The plant judges and integrates period k at its start and publishes the state at its end
    # when the next period starts: no state goes out before its time, no period is judged
    # before its start, and both happen early in the period (a plant that integrated period k
    # at its end would judge it a whole period late).
    period_ns = round(scenario.control_period_s * 1e9)
    t = Tracepoints.load(traced, period_ns)
    assert set(t.periods) == set(range(scenario.steps)), "every period judged once"
    # the states of boundaries a late plant fell behind on are never published
    assert set(t.states) <= set(range(scenario.steps + 1)) and len(t.states) > scenario.steps / 2
    steps = sorted(set(t.periods) & set(t.states) - {0})  # state 0 goes out before the clock
    assert all(t.states[k][0] >= t.periods[k] for k in steps), "a state went out early"
    assert all(t.judged[k] >= t.periods[k] for k in steps), "a period judged before its start"
    assert statistics.median(t.judged[k] - t.periods[k] for k in steps) < period_ns / 2
    assert statistics.median(t.states[k][0] - t.periods[k] for k in steps) < period_ns / 2
    assert set(t.answers) == {"joint1", "joint2", "joint3"}  # each controller wrote its rows
    # a realtime run asks for SCHED_FIFO and locked memory, and each loop node says what it got
    for name in ("plant", "trajectory", "joint1_controller"):
        log = (tmp_path / "run" / "logs" / f"{name}.log").read_text()
        line = next((x for x in log.splitlines() if "scheduling: " in x), "")
        assert "SCHED_FIFO priority" in line or "refused" in line, (name, line)
