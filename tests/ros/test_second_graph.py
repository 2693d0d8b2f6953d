"""A second graph on the domain of a running one is refused, and says so without touching the
running graph's topics: a plant started by hand that finds another node of its name exits 2
with one line before it publishes anything (no /plant/run_end, which the other graph's nodes
and recorder follow, no /joint_states, which its controllers would take for an impersonator);
the running graph goes on."""

from __future__ import annotations

import time

import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from probe import Probe
from sensor_msgs.msg import JointState
from test_by_hand import JOINTS, start_by_hand

from delta_ros.qos import LATCHED_QOS

pytestmark = pytest.mark.ros


def wait_exit(process, timeout_s: float) -> int | None:
    deadline = time.monotonic() + timeout_s
    while process.returncode is None and time.monotonic() < deadline:
        time.sleep(0.1)
    return process.returncode


def test_a_second_plant_beside_a_running_graph_is_refused_in_one_line(nodes, ros_env):
    with Probe(int(ros_env["ROS_DOMAIN_ID"])) as probe:
        announced = []
        probe.node.create_subscription(
            DiagnosticStatus, "/plant/run_end", announced.append, LATCHED_QOS
        )
        probe.subscribe("/joint_states", JointState)
        long_run = {"plant": ["-p", "duration_s:=600.0"], "trajectory": ["-p", "duration_s:=600.0"]}
        first = start_by_hand(nodes, ["plant", "trajectory", *JOINTS], long_run)
        probe.wait_for(lambda: len(probe.received("/joint_states")) > 100, 120.0, "graph 1 runs")
        second = nodes.start("plant_2", "delta_sim", "plant")
        assert wait_exit(second, 60.0) == 2, second.log_tail(20)
        log = second.log_path.read_text(errors="replace")
        assert "another node named /plant is on ROS_DOMAIN_ID" in log
        assert "Traceback" not in log
        running = len(probe.received("/joint_states"))
        time.sleep(1.0)
        assert len(probe.received("/joint_states")) > running, "the running graph stopped"
        assert all(p.returncode is None for p in first.values()), "a node of graph 1 left"
        assert announced == [], "the refused plant announced on the running graph's run_end"
