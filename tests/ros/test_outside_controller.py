"""A user's controller in the loop: examples/pd_controller.py (plain rclpy, nothing of ours)
through the bring-up as a command (lockstep, realtime) and as external nodes the test starts
itself; real processes over real DDS, one ROS_DOMAIN_ID per test."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from delta_analysis.runs import load_bag_run
from delta_bag import open_bag, read_bag
from delta_bag.run_record import RunLayout, record_from_custom_data
from delta_bringup.controllers import ControllerSpec
from delta_bringup.graph import run_graph
from delta_bringup.processes import NodeProcesses, find_executable
from delta_bringup.scenario import load_scenario
from delta_protocol.names import CONTROLLER_INTERFACE_VERSION

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = REPO / "examples" / "pd_controller.py"
BANDWIDTH = 40.0  # the example's default w [rad/s]
JOINTS = ("joint1", "joint2", "joint3")
pytestmark = pytest.mark.ros


def pd_law(y, v, r, rd, rdd, b0, limit, w=BANDWIDTH):
    """The example's law, written again here (its module docstring)."""
    return np.clip((w**2 * (r - y) + 2.0 * w * (rd - v) + rdd) / b0, -limit, limit)


def check_record(bag_dir: Path, kind: str, label: str) -> dict:
    record = record_from_custom_data(open_bag(bag_dir).metadata.custom_data)
    assert record is not None
    assert record.controller_interface_version == CONTROLLER_INTERFACE_VERSION
    assert record.controller_label == label
    for joint in JOINTS:
        c = record.controllers[joint]
        assert (c.kind, c.label, c.node) == (kind, label, f"/{joint}/controller")
        if kind == "command":
            assert str(EXAMPLE) in c.command and joint in c.command
        assert set(record.parameters[f"/{joint}/controller"]) == {
            "joint",
            "control_period_s",
            "torque_limit_nm",
            "b0",
        }
    assert "/plant" in record.parameters and "/trajectory" in record.parameters
    return record.to_dict()


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_example_through_the_bringup(ros_env, tmp_path, mode):
    scenario = load_scenario("figure8_triangle", mode=mode, duration_s=1.5)
    spec = ControllerSpec.parse(f"{sys.executable} {EXAMPLE} --joint {{joint}}")
    lines: list[str] = []
    result = run_graph(scenario, spec, tmp_path / "run", env=ros_env, say=lines.append)
    assert result.returncode == 0, result.failure + "\n" + result.logs
    assert result.bag_dir == RunLayout(tmp_path / "run").bag_dir(scenario.name, "pd_controller")
    for joint in JOINTS:  # supervised like our nodes: a log each, a clean exit
        assert (tmp_path / "run" / "logs" / f"{joint}_controller.log").is_file()
        assert result.exit_codes[f"{joint}_controller"] == 0
    record = check_record(result.bag_dir, "command", "pd_controller")
    run = load_bag_run(result.bag_dir)
    assert run.info.controller == "pd_controller" and run.info.mode == mode
    assert run.record == record
    assert np.all(np.isfinite(run.q))  # tracked without diverging
    if mode == "realtime":
        return  # what a realtime run achieves depends on the machine's load: no bound here
    # lockstep: every step answered exactly once, with the example's law applied to the state
    # and reference points of its own stamp (read from the bag, computed here again)
    data = read_bag(result.bag_dir, ["/joint_states"] + [f"/{j}/effort_command" for j in JOINTS])
    states = data["/joint_states"]
    grid = np.asarray(states["stamp_ns"])
    for i, joint in enumerate(JOINTS):
        efforts = data[f"/{joint}/effort_command"]
        stamps = np.asarray(efforts["stamp_ns"])
        assert len(np.unique(stamps)) == len(stamps)  # no step answered twice
        assert set(stamps) <= set(grid)
        params = json.loads(json.dumps(record["parameters"][f"/{joint}/controller"]))
        k = np.searchsorted(grid, stamps)
        u = pd_law(
            run.q[k, i],
            run.qd[k, i],
            run.q_ref[k, i],
            run.qd_ref[k, i],
            run.qdd_ref[k, i],
            params["b0"],
            params["torque_limit_nm"],
        )
        np.testing.assert_allclose(np.asarray(efforts["effort"])[:, 0], u, rtol=1e-9, atol=1e-9)
    assert len(grid) == int(round(1.5 / scenario.control_period_s)) + 1


def test_external_controllers_started_by_hand(ros_env, tmp_path):
    scenario = load_scenario("figure8_triangle", duration_s=1.2)
    run_dir = tmp_path / "run"
    layout = RunLayout(run_dir)
    lines: list[str] = []
    outcome: dict = {}

    def bringup() -> None:
        outcome["result"] = run_graph(scenario, "external", run_dir, env=ros_env, say=lines.append)

    thread = threading.Thread(target=bringup)
    thread.start()
    mine = NodeProcesses(tmp_path / "mine", env=ros_env)
    try:
        deadline = time.monotonic() + 120.0
        while not any("still waiting for" in line for line in lines):
            assert thread.is_alive() and time.monotonic() < deadline, lines
            time.sleep(0.2)
        said = " ".join(lines)
        assert "/joint1/controller" in said and str(layout.params_dir) in said
        # the plant declares the interface version it speaks, read-only
        param = [str(find_executable("delta_ros", "param"))]
        got = subprocess.run(
            [*param, "get", "/plant", "controller_interface_version"],
            env=ros_env,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert got.returncode == 0 and str(CONTROLLER_INTERFACE_VERSION) in got.stdout, got
        changed = subprocess.run(
            [*param, "set", "/plant", "controller_interface_version", "2"],
            env=ros_env,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert changed.returncode != 0, changed
        for joint in JOINTS:
            mine.start(
                joint,
                "",
                "",
                command=[
                    sys.executable,
                    str(EXAMPLE),
                    "--joint",
                    joint,
                    "--ros-args",
                    "--params-file",
                    str(layout.params_file(f"/{joint}/controller")),
                ],
            )
        thread.join(timeout=300.0)
        assert not thread.is_alive()
        assert mine.wait_exit(10.0) == []  # they leave by themselves on /plant/run_end ...
    finally:
        codes = mine.stop_all()
        thread.join(timeout=60.0)
    result = outcome["result"]
    assert result.returncode == 0, result.failure + "\n" + result.logs
    assert codes == {joint: 0 for joint in JOINTS}  # ... with exit 0
    assert not any(name.endswith("controller") for name in result.exit_codes)  # none of ours
    check_record(result.bag_dir, "external", "external")
    run = load_bag_run(result.bag_dir)
    assert run.info.controller == "external" and np.all(np.isfinite(run.q))


SLOW_TO_LEAVE = """\
import importlib.util, os, signal, sys, time

spec = importlib.util.spec_from_file_location("pd_controller", {example!r})
example = importlib.util.module_from_spec(spec)
spec.loader.exec_module(example)
code = example.main()  # returns once the plant has announced the end of the run
signal.signal(signal.SIGINT, lambda *_: os._exit(3))  # signalled while leaving: exit 3
time.sleep(1.5)  # a slow teardown, well inside the runner's wait
sys.exit(code)
"""


def test_a_controller_leaving_by_itself_after_the_run_is_not_signalled(ros_env, tmp_path):
    """After the plant's announcement the runner waits for the nodes to leave by themselves
    (delta_bringup.graph.END_EXIT_WAIT_S) before it sends SIGINT: a SIGINT reaching a Python
    node in its interpreter's finalization kills it (exit -2), as happened to the example."""
    script = tmp_path / "slow_to_leave.py"
    script.write_text(SLOW_TO_LEAVE.format(example=str(EXAMPLE)))
    scenario = load_scenario("figure8_triangle", mode="lockstep", duration_s=0.2)
    spec = ControllerSpec.parse(f"{sys.executable} {script} --joint {{joint}}")
    result = run_graph(scenario, spec, tmp_path / "run", env=ros_env, say=lambda line: None)
    assert result.returncode == 0, result.failure + "\n" + result.logs
    assert {name: result.exit_codes[f"{name}_controller"] for name in JOINTS} == {
        name: 0 for name in JOINTS
    }


STUBBORN = REPO / "tests" / "ros" / "stubborn_controller.py"


def test_a_controller_that_ignores_sigint_and_sigterm_is_killed_and_named(ros_env, tmp_path):
    """A user's controller that ignores SIGINT and SIGTERM after a completed run: killed with
    SIGKILL (not with the stack-dump signal our nodes answer, which killed it as exit -10 and
    showed nothing), named with what was done to it; the run completed, so the bring-up still
    shows its table (GraphRun.completed)."""
    scenario = load_scenario("figure8_triangle", mode="lockstep", duration_s=0.2)
    command = f"{sys.executable} {STUBBORN} --after-run ignore-signals --joint {{joint}}"
    spec = ControllerSpec.parse(f"stubborn={command}")
    result = run_graph(scenario, spec, tmp_path / "run", env=ros_env, say=lambda line: None)
    assert result.completed, result.failure + "\n" + result.logs
    assert result.returncode == 1
    codes = {name: result.exit_codes[f"{name}_controller"] for name in JOINTS}
    assert codes == {name: -9 for name in JOINTS}, codes
    assert "ignored SIGINT and SIGTERM: killed (SIGKILL)" in result.failure, result.failure
    assert result.exit_codes["plant"] == 0 and result.exit_codes["recorder"] == 0


def test_a_controller_that_leaves_only_on_sigint_gets_one_line_of_advice(ros_env, tmp_path):
    scenario = load_scenario("figure8_triangle", mode="lockstep", duration_s=0.2)
    command = f"{sys.executable} {STUBBORN} --after-run wait-for-sigint --joint {{joint}}"
    said: list[str] = []
    result = run_graph(
        scenario, ControllerSpec.parse(command), tmp_path / "run", env=ros_env, say=said.append
    )
    assert result.returncode == 0 and result.completed, result.failure + "\n" + result.logs
    advice = [line for line in said if "left only when stopped (SIGINT)" in line]
    assert len(advice) == 3 and "docs/controller_interface.md" in advice[0], said
