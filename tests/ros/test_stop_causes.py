"""A node stopped from outside says by what, in the bag as on the console: a closed terminal
(SIGHUP) is a clean stop announced as such, not exit 129 with no verdict; a runner that is
gone is named, not announced as "interrupted (SIGINT or SIGTERM)"."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time

import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from probe import Probe

from delta_bringup.processes import find_executable
from delta_ros.qos import LATCHED_QOS
from delta_ros.run_end import parse_run_end

pytestmark = pytest.mark.ros


def wait_until(condition, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.1)


def announcement(probe: Probe, received: list) -> str:
    wait_until(lambda: received, 30.0, "/plant/run_end")
    return parse_run_end(received[-1]).message


def test_a_closed_terminal_is_a_clean_stop_announced_as_such(nodes, ros_env):
    with Probe(int(ros_env["ROS_DOMAIN_ID"])) as probe:
        received: list = []
        probe.node.create_subscription(
            DiagnosticStatus, "/plant/run_end", received.append, LATCHED_QOS
        )
        plant = nodes.start("plant", "delta_sim", "plant")
        wait_until(lambda: "plant ready" in plant.log_path.read_text(), 60.0, "plant ready")
        os.killpg(plant.popen.pid, signal.SIGHUP)
        wait_until(lambda: plant.returncode is not None, 30.0, "the plant's exit")
        assert plant.returncode == 0, plant.log_tail(20)
        assert announcement(probe, received).startswith("interrupted (SIGHUP: its terminal closed)")


def test_a_node_whose_runner_is_gone_says_so(ros_env, tmp_path):
    plant_exe = str(find_executable("delta_sim", "plant"))
    launcher = subprocess.Popen(  # a runner that starts the plant, then dies without a word
        [
            sys.executable,
            "-c",
            "import os, subprocess, sys, time\n"
            "env = dict(os.environ, DELTA_PARENT_PID=str(os.getpid()))\n"
            f"log = open({str(tmp_path / 'plant.log')!r}, 'wb')\n"
            f"p = subprocess.Popen([{plant_exe!r}], env=env, stdout=log, stderr=log,"
            " start_new_session=True)\n"
            "print(p.pid, flush=True)\n"
            "time.sleep(600)\n",
        ],
        env=ros_env,
        stdout=subprocess.PIPE,
        text=True,
    )
    plant_pid = int(launcher.stdout.readline())
    try:
        with Probe(int(ros_env["ROS_DOMAIN_ID"])) as probe:
            received: list = []
            probe.node.create_subscription(
                DiagnosticStatus, "/plant/run_end", received.append, LATCHED_QOS
            )
            log = tmp_path / "plant.log"
            wait_until(lambda: "plant ready" in log.read_text(), 60.0, "plant ready")
            launcher.kill()
            launcher.wait()
            message = announcement(probe, received)
            assert message.startswith(
                f"interrupted (the process that started it ({launcher.pid}) is gone)"
            ), message
    finally:
        launcher.kill()
        with contextlib.suppress(ProcessLookupError):  # it left by itself, as it should
            os.killpg(plant_pid, signal.SIGKILL)
