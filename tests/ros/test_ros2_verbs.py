"""A ROS user's first commands against a running bring-up, through the ``ros2`` stand-in
(``scripts/standin/ros2`` -> ``delta_ros.graph_cli``, ``delta_ros.param_cli``): ``ros2 topic
list [-t]``, ``ros2 node list``, ``ros2 topic echo --once /joint_states``, ``ros2 topic hz
/joint_states`` and ``ros2 param get /plant nosuch_param``, with the output ros2cli prints.

The bring-up is ``scripts/bringup`` in a process of its own on the test's ROS_DOMAIN_ID (the
``nodes`` fixture stops it, and it its nodes, even when the test fails).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
STANDIN = REPO / "scripts" / "standin" / "ros2"
STANDIN_LABEL = "[ros2 stand-in]"
GRAPH_NODES = ["/joint1/controller", "/joint2/controller", "/joint3/controller", "/plant"]
pytestmark = pytest.mark.ros


def _real_ros2_on_path() -> bool:
    mark = "The Delta LADRC project's stand-in for ros2"
    for d in os.environ.get("PATH", "").split(os.pathsep):
        exe = Path(d) / "ros2"
        if exe.is_file() and mark not in exe.read_text(errors="replace"):
            return True
    return False


def _ros2(env: dict, *args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(STANDIN), *args], env=env, capture_output=True, text=True, timeout=timeout
    )


def _stderr(proc: subprocess.CompletedProcess) -> list[str]:
    """stderr without the stand-in's label and Fast DDS's shared-memory port warnings."""
    return [
        ln
        for ln in proc.stderr.splitlines()
        if ln.strip() and not ln.startswith(STANDIN_LABEL) and "RTPS_TRANSPORT_SHM" not in ln
    ]


def _wait_connected(log: Path, process, timeout_s: float = 240.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        text = log.read_text(errors="replace") if log.exists() else ""
        if "graph connected" in text:
            return
        if process.returncode is not None:
            raise AssertionError(f"the bring-up ended before it ran:\n{text[-3000:]}")
        time.sleep(0.5)
    raise AssertionError(f"the bring-up did not connect in {timeout_s} s")


def test_topic_node_and_param_verbs_against_a_running_bringup(nodes, ros_env, tmp_path):
    if _real_ros2_on_path():
        pytest.skip("a real ros2 is on PATH: the stand-in gives way to it")
    bringup = nodes.start(
        "bringup",
        "",
        "",
        command=[
            str(REPO / "scripts" / "bringup"),
            "--scenario",
            "figure8_triangle",
            "--duration",
            "120",
            "--no-record",
            "--run-dir",
            str(tmp_path / "run"),
        ],
    )
    try:
        _wait_connected(bringup.log_path, bringup)
        _check_the_verbs(bringup, ros_env)
    finally:  # the bring-up stops its nodes in order on SIGINT (the fixture would hurry it)
        if bringup.returncode is None:
            os.killpg(bringup.popen.pid, signal.SIGINT)
            with contextlib.suppress(subprocess.TimeoutExpired):
                bringup.popen.wait(120)


def _check_the_verbs(bringup, ros_env: dict) -> None:

    listed = _ros2(ros_env, "topic", "list")
    assert listed.returncode == 0, listed.stderr[-2000:]
    topics = listed.stdout.split()
    assert topics == sorted(topics)
    assert {"/joint_states", "/clock", "/joint1/effort_command", "/plant/run_end"} <= set(topics)
    typed = _ros2(ros_env, "topic", "list", "-t").stdout.splitlines()
    assert "/joint_states [sensor_msgs/msg/JointState]" in typed

    node_list = _ros2(ros_env, "node", "list")
    assert node_list.returncode == 0, node_list.stderr[-2000:]
    names = node_list.stdout.split()
    assert names == sorted(names) and set(GRAPH_NODES + ["/trajectory"]) <= set(names)
    assert not any(n.split("/")[-1].startswith("_") for n in names), "hidden nodes shown"

    echo = _ros2(ros_env, "topic", "echo", "--once", "/joint_states")
    assert echo.returncode == 0, echo.stderr[-2000:]
    assert echo.stdout.endswith("\n---\n") and echo.stdout.count("---\n") == 1, echo.stdout
    message = yaml.safe_load(echo.stdout.removesuffix("---\n"))
    assert list(message) == ["header", "name", "position", "velocity", "effort"]
    assert message["name"] == ["joint1", "joint2", "joint3"]
    assert len(message["position"]) == 3 and set(message["header"]["stamp"]) == {"sec", "nanosec"}

    latched = _ros2(ros_env, "topic", "echo", "--once", "/trajectory/start_pose")
    assert latched.returncode == 0 and "position:" in latched.stdout, latched.stderr[-2000:]

    hz = subprocess.Popen(
        [str(STANDIN), "topic", "hz", "/joint_states"],
        env=ros_env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        time.sleep(8.0)
        assert bringup.returncode is None, "the run ended while hz listened"
        os.killpg(hz.pid, signal.SIGINT)
        out, err = hz.communicate(timeout=60)
    finally:
        if hz.poll() is None:
            os.killpg(hz.pid, signal.SIGKILL)
            hz.wait()
    assert hz.returncode == 0, err[-2000:]
    lines = out.splitlines()
    rates = [ln for ln in lines if ln.startswith("average rate: ")]
    assert rates, out
    stats = lines[lines.index(rates[-1]) + 1]
    assert stats.startswith("\tmin: ") and " max: " in stats and " std dev: " in stats, stats
    assert stats.rsplit("window: ", 1)[1].isdigit()
    assert float(rates[-1].split(": ")[1]) > 0.0

    missing = _ros2(ros_env, "param", "--timeout", "30", "get", "/plant", "nosuch_param")
    assert missing.returncode == 1 and _stderr(missing) == ["Parameter not set"], missing.stderr
    present = _ros2(ros_env, "param", "--timeout", "30", "get", "/plant", "mode")
    assert present.returncode == 0 and present.stdout == "String value is: lockstep\n"

    assert bringup.returncode is None, "the graph kept running through all of it"
