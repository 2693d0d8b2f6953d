"""A reader outside the graph that stops reading cannot stop a run (issue 30, item 8).

A user's `ros2 topic echo /joint_states` suspended with Ctrl-Z, or a subscriber that never takes
its messages, never acknowledges what the graph's reliable writers send it. With keep-all
writers that filled their history and Fast DDS finally failed a publish: the plant died of
``RCLError: Failed to publish`` within seconds. The runs here last longer than one writer
history (``delta_ros.qos.WRITER_HISTORY_DEPTH`` messages) so that such a writer would fill.
Lockstep: the run completes and equals the offline loop. Realtime: no crash and no hang, the
plant's own verdict recorded (completed, or a stale command: the stopped reader still slows
every publish on its topic for as long as its lease lasts).
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from delta_bag import read_bag
from delta_bringup.compose import run_offline
from delta_bringup.graph import run_graph
from delta_bringup.scenario import load_scenario
from delta_protocol.exit_codes import EXIT_STALE_COMMAND
from delta_ros.qos import WRITER_HISTORY_DEPTH
from delta_ros.run_end import parse_run_end
from delta_ros.shm import remove_stale_port_segments

REPO = Path(__file__).resolve().parents[2]
FIGURE8 = REPO / "config" / "scenarios" / "figure8.yaml"
STRANGER = Path(__file__).with_name("stopped_reader.py")
pytestmark = [pytest.mark.ros, pytest.mark.slow]

# (topic, how it stops): an echo suspended after its first message, a keep-all reader that never
# takes one, on a topic of each writer on the critical path (plant, controller, /clock)
STRANGERS = (
    ("/joint_states", "echo"),
    ("/joint1/effort_command", "stalled"),
    ("/clock", "stalled"),
    ("/joint2/effort_command", "echo"),
)


def _start_strangers(env: dict[str, str], log_dir: Path) -> list[subprocess.Popen]:
    log_dir.mkdir(parents=True, exist_ok=True)
    started = []
    for i, (topic, mode) in enumerate(STRANGERS):
        log = open(log_dir / f"stranger{i}.log", "w")  # noqa: SIM115 - closed with the process
        started.append(
            subprocess.Popen(
                [sys.executable, str(STRANGER), topic, mode],
                env=env,
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        )
    deadline = time.monotonic() + 30.0
    try:
        for i, _ in enumerate(STRANGERS):
            path = log_dir / f"stranger{i}.log"
            while "ready" not in path.read_text():
                assert time.monotonic() < deadline, (
                    f"stranger {i} did not start: {path.read_text()}"
                )
                time.sleep(0.05)
    except BaseException:
        _stop(started)
        raise
    return started


def _stop(processes: list[subprocess.Popen]) -> None:
    """Kill the strangers, then remove the shared-memory ports they leave behind: a process
    killed after a SIGSTOP can leave its port locked half-way, and every later participant
    that picks that port would wait for it forever (the next test's nodes, seen in CI)."""
    for process in processes:
        if process.poll() is None:
            process.send_signal(signal.SIGCONT)
            process.kill()
        process.wait(10.0)
    subprocess.run(["fastdds", "shm", "clean"], capture_output=True, timeout=60, check=False)
    remove_stale_port_segments(min_age_s=0.0)


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_a_reader_that_stops_reading_does_not_stop_the_run(mode, ros_env, tmp_path):
    duration = 6.0
    scenario = load_scenario(FIGURE8, duration_s=duration, mode=mode)
    assert scenario.steps > WRITER_HISTORY_DEPTH, "the run outlasts one writer history"
    strangers = _start_strangers(ros_env, tmp_path / "strangers")
    try:
        result = run_graph(scenario, "ladrc", tmp_path / "run", env=ros_env, say=lambda _: None)
        stopped = [
            (topic, mode, p.poll())
            for (topic, mode), p in zip(STRANGERS, strangers)
            if p.poll() is not None
        ]
    finally:
        _stop(strangers)
    assert not stopped, f"a stranger process ended before the run did: {stopped}"
    if mode == "realtime":
        # What realtime guarantees: no crash and no hang; the run ends with the plant's own
        # verdict, recorded. A stopped reader still makes every publish on its topic slower
        # until its lease expires (Fast DDS re-opens its unresponsive shared-memory port on
        # each send), so a run may end by the watchdog: docs/reliability.md has the numbers.
        assert result.returncode in (0, EXIT_STALE_COMMAND), f"{result.failure}\n{result.logs}"
        bag = read_bag(result.bag_dir, ["/joint_states", "/plant/run_end"])
        (end,) = [parse_run_end(m) for m in bag["/plant/run_end"]["messages"]]
        assert end.reason in ("completed", "stale_command"), end
        stamps = bag["/joint_states"]["stamp_ns"]
        assert np.all(np.diff(stamps) > 0) and np.all(stamps % 1_000_000 == 0), stamps
        assert stamps[-1] >= (end.steps - 100) * 1_000_000, "the recorder has the states to the end"
        return
    assert result.returncode == 0, f"{result.failure}\n{result.logs}"
    bag = read_bag(result.bag_dir, ["/joint_states", "/joint1/effort_command"])
    states = bag["/joint_states"]
    expected = np.arange(scenario.steps + 1) * 1_000_000
    np.testing.assert_array_equal(states["stamp_ns"], expected)
    np.testing.assert_array_equal(bag["/joint1/effort_command"]["stamp_ns"], expected)
    offline = run_offline(scenario, "ladrc")
    error = np.max(np.abs(states["position"] - offline.measured))
    assert error <= 1e-9, f"graph vs offline joint angles differ by {error:.3g} rad"
