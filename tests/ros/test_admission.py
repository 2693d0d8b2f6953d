"""Only the graph's own participants on the control topics; non-finite commands invalidate a run.

- A foreign publisher on /joint1/effort_command, joining a running lockstep graph, is named by
  the plant within a second of matching, and the bring-up ends with exit code 3.
- A foreign publisher present before the graph starts stops the run (exit 3), named. Whether
  that happens before step 0 depends on when DDS discovery brings its endpoint to the plant:
  the plant waits while an effort topic has a publisher it cannot name yet, but a participant
  it has not discovered at all is invisible to it (seen here: discovered 2.5 s after start).
- Non-finite efforts (sent by a stand-in /joint1/controller for ten steps) are counted, applied
  as zero, reported on /diagnostics (recorded in the bag, level ERROR) and the plant ends with
  exit code 4: the run is complete and invalid.
"""

from __future__ import annotations

import math
import re
import threading
import time
from pathlib import Path

import pytest
from probe import Probe
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from delta_analysis.runs import load_bag_run
from delta_bag import read_bag
from delta_bringup.graph import plan_graph, run_graph, write_plan_files
from delta_bringup.scenario import load_scenario
from delta_protocol.exit_codes import EXIT_INTRUDER, EXIT_INVALID
from delta_ros.execution import ExecutionOptions
from delta_ros.qos import CONTROL_QOS
from delta_ros.run_end import parse_run_end

REPO = Path(__file__).resolve().parents[2]
FIGURE8 = REPO / "config" / "scenarios" / "figure8.yaml"
pytestmark = pytest.mark.ros
SEPARATE = ExecutionOptions(composed_controllers=False)  # one process per controller
_LOG_TIME = re.compile(r"\[(\d+\.\d+)\] \[plant\]: foreign publisher")


def test_intruder_joining_a_running_graph_is_named_within_a_second(ros_env, tmp_path):
    scenario = load_scenario(FIGURE8, duration_s=300.0)
    outcome = {}
    runner = threading.Thread(
        target=lambda: outcome.update(
            result=run_graph(
                scenario,
                "ladrc",
                tmp_path / "run",
                record=False,
                env=ros_env,
                say=lambda _line: None,
            )
        )
    )
    runner.start()
    plant_log = tmp_path / "run" / "logs" / "plant.log"
    deadline = time.monotonic() + 90.0
    while time.monotonic() < deadline and "progress: t =" not in (
        plant_log.read_text() if plant_log.exists() else ""
    ):
        time.sleep(0.2)
    assert runner.is_alive(), outcome
    with Probe(int(ros_env["ROS_DOMAIN_ID"]), name="intruder") as probe:
        publisher = probe.node.create_publisher(JointState, "/joint1/effort_command", CONTROL_QOS)
        while publisher.get_subscription_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.005)
        matched = time.time()
        for _ in range(20):
            publisher.publish(JointState(name=["joint1"], effort=[math.nan]))
            time.sleep(0.05)
        runner.join(60.0)
    assert not runner.is_alive(), "the bring-up did not end after the intruder appeared"
    result = outcome["result"]
    assert result.returncode == EXIT_INTRUDER, (result.failure, result.logs)
    assert "/intruder" in result.failure and "/joint1/effort_command" in result.failure
    detected = float(_LOG_TIME.search(plant_log.read_text()).group(1))
    print(f"intruder named {detected - matched:.3f} s after it matched the plant")
    assert detected - matched < 1.0, f"named {detected - matched:.2f} s after matching"


def test_intruder_present_before_start_stops_the_run(nodes, ros_env, tmp_path):
    """The intruder's participant is older than the plant's, and on a loaded machine the plant
    found it only 1.5 s after it had started (CI): the plant checks the publishers it knows of.
    ``settle_s`` 30 s gives discovery that long before step 0 (the test does not wait for it:
    the plant stops the run as soon as it sees the intruder)."""
    scenario = load_scenario(FIGURE8, duration_s=5.0)
    with Probe(int(ros_env["ROS_DOMAIN_ID"]), name="controller", namespace="/joint9") as probe:
        probe.node.create_publisher(JointState, "/joint2/effort_command", CONTROL_QOS)
        result = run_graph(
            scenario,
            "ladrc",
            tmp_path / "run",
            record=False,
            env=ros_env,
            say=lambda _line: None,
            plant_overrides={"settle_s": 30.0},
        )
    assert result.returncode == EXIT_INTRUDER, (result.failure, result.logs)
    assert "/joint9/controller" in result.failure and "/joint2/effort_command" in result.failure
    plant_log = (tmp_path / "run" / "logs" / "plant.log").read_text()
    assert "announced on /plant/run_end: foreign publisher(s)" in plant_log
    assert "(reason intruder, plant exit code 3, 0 steps" in plant_log


def test_non_finite_commands_are_counted_and_invalidate_the_run(nodes, ros_env, tmp_path):
    """joint1's controller is a stand-in that answers every state with 0 N m, and with NaN at
    steps 50-59; the other nodes are the bring-up's own, recorded."""
    steps, bad = 200, range(50, 60)
    scenario = load_scenario(FIGURE8, duration_s=steps * 1e-3)
    plan = plan_graph(scenario, "ladrc", tmp_path / "run", record=True, options=SEPARATE)
    write_plan_files(plan)
    with Probe(int(ros_env["ROS_DOMAIN_ID"]), name="controller", namespace="/joint1") as probe:
        effort = probe.node.create_publisher(JointState, "/joint1/effort_command", CONTROL_QOS)

        def answer(state: JointState) -> None:
            k = round((state.header.stamp.sec * 1e9 + state.header.stamp.nanosec) / 1e6)
            msg = JointState(name=["joint1"], effort=[math.nan if k in bad else 0.0])
            msg.header.stamp = state.header.stamp
            effort.publish(msg)

        probe.node.create_subscription(JointState, "/joint_states", answer, CONTROL_QOS)
        probe.subscribe("/joint_reference", JointTrajectory)
        started = {}
        for node in plan.nodes:
            if node.name == "joint1_controller":
                continue
            started[node.name] = nodes.start(
                node.name, node.package, node.executable, ros_args=list(node.ros_args)
            )
        plant = started["plant"]
        plant.popen.wait(120.0)
    assert plant.returncode == EXIT_INVALID, plant.log_tail(30)
    log = plant.log_path.read_text()
    assert "joint1: non-finite effort nan for step 50" in log
    assert "run invalid: 10 non-finite effort command(s)" in log
    nodes.stop_all()
    bag = read_bag(plan.bag_dir)
    statuses = [m.status[0] for m in bag["/diagnostics"]["messages"]]
    last = {kv.key: kv.value for kv in statuses[-1].values}
    assert statuses[-1].level == 2 and last["run valid"] == "false"
    assert last["joint1 non-finite"] == "10" and last["first non-finite step"] == "50"
    assert last["joint2 non-finite"] == "0"
    run = load_bag_run(plan.bag_dir)
    assert run.invalid.startswith("10 non-finite effort command(s): run invalid"), run.invalid
    assert "joint1 non-finite: 10" in run.invalid and "first at step 50" in run.invalid
    assert any(note.startswith("INVALID run") for note in run.notes)
    (end,) = [parse_run_end(m) for m in bag["/plant/run_end"]["messages"]]
    assert (end.reason, end.exit_code, end.steps) == ("invalid", EXIT_INVALID, steps)
    assert end.message.startswith("run invalid: 10 non-finite effort command(s)")
    applied = bag["/joint_states"]["effort"]
    assert (applied[51:61, 0] == 0.0).all(), "a NaN command is applied as zero torque"


@pytest.mark.parametrize(
    ("name", "namespace", "mode"),
    [
        ("controller", "/joint1", "lockstep"),
        ("stray", "", "lockstep"),
        ("controller", "/joint1", "realtime"),
    ],
)
def test_an_intruder_s_commands_are_never_applied(name, namespace, mode, ros_env, tmp_path):
    """An impersonator with the controller's own node name, or a stray node, answering every
    state with 50 N m on /joint1/effort_command: the run stops naming it (exit 3, in the bag)
    and not one of its commands was integrated (the applied torque the plant reports in
    /joint_states never is 50 N m), in lockstep as in realtime. Before, 28 of 72 of an
    impersonator's were applied."""
    scenario = load_scenario(FIGURE8, duration_s=300.0, mode=mode)
    outcome = {}
    runner = threading.Thread(
        target=lambda: outcome.update(
            result=run_graph(scenario, "ladrc", tmp_path / "run", env=ros_env, say=lambda _: None)
        )
    )
    runner.start()
    plant_log = tmp_path / "run" / "logs" / "plant.log"
    deadline = time.monotonic() + 90.0
    while time.monotonic() < deadline and "progress: t =" not in (
        plant_log.read_text() if plant_log.exists() else ""
    ):
        time.sleep(0.2)
    assert runner.is_alive(), outcome
    with Probe(int(ros_env["ROS_DOMAIN_ID"]), name=name, namespace=namespace) as probe:
        publisher = probe.node.create_publisher(JointState, "/joint1/effort_command", CONTROL_QOS)

        def answer(state: JointState) -> None:
            publisher.publish(JointState(header=state.header, name=["joint1"], effort=[50.0]))

        probe.node.create_subscription(JointState, "/joint_states", answer, CONTROL_QOS)
        runner.join(120.0)
    assert not runner.is_alive(), "the bring-up did not end after the intruder appeared"
    result = outcome["result"]
    assert result.returncode == EXIT_INTRUDER, (result.failure, result.logs)
    assert f"{namespace}/{name}" in result.failure, result.failure
    bag = read_bag(result.bag_dir, ["/joint_states", "/plant/run_end"])
    (end,) = [parse_run_end(m) for m in bag["/plant/run_end"]["messages"]]
    assert (end.reason, end.exit_code) == ("intruder", EXIT_INTRUDER)
    applied = bag["/joint_states"]["effort"][:, 0]
    assert len(applied) > 100 and not (applied == 50.0).any(), "an intruder's command applied"
