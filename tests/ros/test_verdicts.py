"""The rig stays in charge: verdicts on a misbehaving controller, a request flood and an early
Ctrl-C, with real node processes over real DDS (own ROS_DOMAIN_ID, localhost only)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from composed_graph import start_graph
from probe import Probe
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from test_by_hand import run_end_of

from delta_analysis.runs import load_bag_run
from delta_bag import open_bag
from delta_bag.reader import read_bag
from delta_bringup.controllers import ControllerSpec
from delta_bringup.graph import run_graph
from delta_bringup.processes import find_executable
from delta_bringup.scenario import load_scenario
from delta_protocol.exit_codes import EXIT_PARTICIPANT_LEFT, EXIT_STALE_COMMAND, EXIT_WRONG_STAMP
from delta_protocol.names import JOINTS
from delta_ros.execution import ExecutionOptions
from delta_studies.bench.startup import NODE_EXECUTABLES, handlers_in_place

REPO = Path(__file__).resolve().parents[2]
FIGURE8 = REPO / "config" / "scenarios" / "figure8.yaml"
MISBEHAVING = Path(__file__).resolve().parent / "misbehaving_controller.py"
pytestmark = pytest.mark.ros
SEPARATE = ExecutionOptions(composed_controllers=False)  # one process per controller


def test_a_wrong_stamp_is_named_with_both_stamps_and_the_timeout_says_who_answered(
    nodes, ros_env, tmp_path
):
    scenario = load_scenario(FIGURE8, duration_s=60.0)
    started = start_graph(
        nodes,
        tmp_path,
        scenario,
        plant_extra={"step_timeout_s": 2.0, "startup_timeout_s": 20.0},
        skip_joint="joint3",
    )
    log = (tmp_path / "joint3_wrong.log").open("wb")
    wrong = subprocess.Popen(
        [sys.executable, str(MISBEHAVING), "--joint", "joint3", "--stamp-offset-ns", "1"]
        + ["--ros-args", "-r", "__ns:=/joint3"],
        env=ros_env,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    try:
        code = started["plant"].popen.wait(timeout=120)
    finally:
        os.killpg(wrong.pid, signal.SIGINT)
        try:
            wrong.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(wrong.pid, signal.SIGKILL)
        log.close()
    text = started["plant"].log_path.read_text()
    assert code == EXIT_WRONG_STAMP, text[-3000:]
    assert (
        "joint3: command stamped 0.000000001 s answers no pending step "
        "(expected 0.000000000 s, step 0)" in text
    ), text[-3000:]
    timeout = text.split("lockstep timeout")[-1].splitlines()[0]
    assert "joint3 (answering the wrong step" in timeout, timeout
    assert "the last stamped 0.000000001 s, expected 0.000000000 s" in timeout, timeout
    assert "joint1" not in timeout and "joint2" not in timeout, timeout


def test_a_realtime_clock_starts_once_every_joint_has_answered_state_0(nodes, ros_env, tmp_path):
    """Realtime, joint2's first answer takes 0.4 s (four command timeouts): the plant waits for
    it before its clock starts, so the run completes with no stale command; without that wait
    the watchdog stopped it at t = 0.1 s ("no command yet"), as it stopped one quiet start in
    four when a controller's reader got its first states 0.1 s late from the middleware."""
    import json

    scenario = load_scenario(FIGURE8, duration_s=1.0, mode="realtime")
    report = tmp_path / "timing.json"
    started = start_graph(
        nodes, tmp_path, scenario, plant_extra={"timing_report": str(report)}, skip_joint="joint2"
    )
    slow = nodes.start(
        "joint2_slow",
        "",
        "",
        command=[sys.executable, str(MISBEHAVING), "--joint", "joint2"]
        + ["--first-answer-delay-s", "0.4", "--ros-args", "-r", "__ns:=/joint2"],
    )
    code = started["plant"].popen.wait(timeout=180)
    text = started["plant"].log_path.read_text()
    assert code == 0, f"{text[-3000:]}\n{slow.log_tail(20)}"
    waited = text.split("every joint answered state 0 ")[1].split(" ms")[0]
    assert float(waited) >= 400.0, waited
    assert "stale command" not in text, text[-3000:]
    timing = json.loads(report.read_text())
    assert timing["joint2_stale_episodes"] == 0 and timing["joint2_longest_unanswered_s"] < 0.1


def _pids_of(run_dir: Path, name: str) -> list[int]:
    out = subprocess.run(
        ["pgrep", "-f", str(run_dir / "params" / name)], capture_output=True, text=True
    ).stdout
    return [int(pid) for pid in out.split()]


def _stall_evidence(run_dir: Path, graph) -> str:
    """For a failure: the other nodes' last log lines and, from the bag, the last publish time
    of each joint's answers and of the states (whose silence came first)."""
    lines = []
    for log in sorted((run_dir / "logs").glob("*.log")):
        if log.name != "plant.log":
            tail = log.read_text(errors="replace").splitlines()[-6:]
            lines += [f"--- {log.name}", *tail]
    try:
        data = read_bag(graph.bag_dir, salvage=True)
        for topic in ("/joint_states", *(f"/{j}/effort_command" for j in JOINTS)):
            published = np.sort(data[topic]["publish_time_ns"])
            gaps = np.diff(published)
            at = int(np.argmax(gaps)) if len(gaps) else 0
            lines.append(
                f"{topic}: {len(published)} messages, last published {published[-1]} ns; "
                f"longest silence {gaps[at] * 1e-6 if len(gaps) else 0:.1f} ms from "
                f"{published[at]} ns"
            )
    except Exception as error:  # the evidence must not hide the failure
        lines.append(f"bag unreadable: {error!r}")
    return "\n".join(lines)


def test_a_stalled_realtime_controller_is_named_and_ends_the_run_with_a_readable_bag(
    ros_env, tmp_path
):
    """SIGSTOP of joint2's controller for 0.5 s: the watchdog names it within its timeout
    (200 periods, 0.2 s), the run ends with verdict stale_command, the bag is complete."""
    scenario = load_scenario(FIGURE8, duration_s=30.0, mode="realtime")
    run_dir = tmp_path / "run"
    result: dict = {}

    def run() -> None:
        result["run"] = run_graph(
            scenario,
            "ladrc",
            run_dir,
            record=True,
            env=ros_env,
            plant_overrides={"command_timeout_periods": 200, "progress_period_s": 0.5},
            say=lambda _: None,
            options=SEPARATE,  # joint2's controller is a process of its own, stopped alone
        )

    runner = threading.Thread(target=run, daemon=True)
    runner.start()
    plant_log = run_dir / "logs" / "plant.log"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and runner.is_alive():
        if plant_log.exists() and "progress" in plant_log.read_text():
            break
        time.sleep(0.2)
    assert runner.is_alive(), result
    victims = _pids_of(run_dir, "joint2_controller.yaml")
    assert victims, "joint2's controller process not found"
    stopped_at = time.monotonic()
    for pid in victims:
        os.kill(pid, signal.SIGSTOP)
    try:
        time.sleep(0.5)
    finally:
        for pid in victims:
            os.kill(pid, signal.SIGCONT)
    runner.join(timeout=120)
    assert not runner.is_alive(), "the run did not end"
    graph = result["run"]
    text = plant_log.read_text()
    assert graph.returncode == EXIT_STALE_COMMAND, f"{graph.failure}\n{text[-3000:]}"
    assert graph.exit_codes["plant"] == EXIT_STALE_COMMAND
    named = [line for line in text.splitlines() if "stale command:" in line]
    assert named and "joint2" in named[0], f"{text[-3000:]}\n{_stall_evidence(run_dir, graph)}"
    # named within its timeout: the age it gives is just past 0.2 s, well inside the 0.5 s stall
    # (printed to the microsecond, so an age less than 0.5 us past the timeout prints as 0.2)
    age = float(named[0].split("unanswered for ")[1].split(" s")[0])
    assert 0.2 <= age < 0.5, named[0]
    periods = float(named[0].split(" s (")[1].split(" periods")[0])
    assert periods == pytest.approx(age / 1e-3, abs=1e-3), named[0]
    assert "stale command from joint2" in text
    assert time.monotonic() - stopped_at < 60
    bag = open_bag(graph.bag_dir)  # complete: no salvage needed
    assert bag.integrity.ok, bag.integrity.summary()
    assert bag.topic_types().get("/joint_states")
    # and analyze marks it INCOMPLETE, naming who stopped it (the plant's log beside the bag)
    run = load_bag_run(graph.bag_dir)
    assert run.incomplete, run.notes
    assert "of a planned 30.000 s" in run.ended_early, run.ended_early
    assert "stale command from joint2" in run.ended_early, run.ended_early


def test_a_burst_of_500_parameter_sets_is_answered_while_the_loop_keeps_stepping(
    nodes, ros_env, tmp_path
):
    scenario = load_scenario(FIGURE8, duration_s=60.0)
    start_graph(nodes, tmp_path, scenario)
    with Probe(int(ros_env["ROS_DOMAIN_ID"])) as probe:
        probe.subscribe("/clock", Clock, depth=100000)
        probe.wait_for(lambda: len(probe.received("/clock")) > 100, 90.0, "the graph to step")
        client = probe.parameter_client("/joint1/controller")
        value = client.get_parameters(["torque_limit_nm"])
        current = probe.result(value).values[0].double_value
        answered_at: list[int] = []  # the number of /clock ticks seen when each answer came

        def done(_future) -> None:
            answered_at.append(len(probe.received("/clock")))

        futures = []
        for _ in range(500):
            future = client.set_parameters([Parameter("torque_limit_nm", value=current)])
            future.add_done_callback(done)
            futures.append(future)
        probe.wait_for(lambda: all(f.done() for f in futures), 120.0, "500 answers")
        results = [f.result().results[0] for f in futures]
    assert len(results) == 500
    assert all(r.successful for r in results), [r.reason for r in results if not r.successful][:3]
    # the loop kept stepping between the answers: the plant's clock advanced while they came,
    # and many answers saw a new tick since the previous one (one pass answering everything
    # would show the same count for all 500)
    assert max(answered_at) - min(answered_at) >= 50, (min(answered_at), max(answered_at))
    distinct = len(set(answered_at))
    assert distinct >= 20, distinct


@pytest.mark.parametrize(
    "package,executable,ros_args",
    [
        ("delta_sim", "plant", []),
        ("delta_ladrc", "controller", ["--ros-args", "-p", "b0:=0.5"]),
        ("delta_trajectory", "trajectory", []),
    ],
)
def test_ctrl_c_during_start_up_is_a_clean_exit(ros_env, tmp_path, package, executable, ros_args):
    """SIGINT while the node imports or builds itself (1-3 s after exec, where the issue saw
    tracebacks under ``ros2 launch``): exit 0, no traceback. Not covered here: the interpreter's
    own start, before any code of ours runs (scripts/bench_startup measures it); a runner of
    ours covers it (the test after the next)."""
    path = find_executable(package, executable)
    for delay in (1.0, 1.8, 2.6):
        log = tmp_path / f"{executable}_{delay}.log"
        with log.open("wb") as out:
            node = subprocess.Popen(
                [str(path), *ros_args], env=ros_env, stdout=out, stderr=subprocess.STDOUT
            )
            time.sleep(delay)
            node.send_signal(signal.SIGINT)
            try:
                code = node.wait(timeout=60)
            finally:
                if node.poll() is None:
                    node.kill()
        text = log.read_text()
        assert code == 0, (delay, code, text[-2000:])
        assert "Traceback" not in text and "KeyboardInterrupt" not in text, (delay, text[-2000:])


@pytest.mark.parametrize("package,executable", NODE_EXECUTABLES)
def test_ctrl_c_as_soon_as_a_node_started_by_hand_has_its_handlers_is_a_clean_exit(
    ros_env, tmp_path, package, executable
):
    """Started as ``ros2 run`` starts it (nothing blocked), SIGINT the moment the executable's
    own handlers are in place (read from /proc/PID/status): the node executables are plain
    scripts whose first import installs them, so from there on, imports included, a Ctrl-C is
    one line and exit 0."""
    args = ["joint1", "joint2", "joint3"] if executable == "controllers" else []
    if executable == "record":
        args += ["--ros-args", "-p", f"output:={tmp_path / 'bag'}"]
    log = tmp_path / f"{executable}.log"
    with log.open("wb") as out:
        node = subprocess.Popen(
            [str(find_executable(package, executable)), *args],
            env=ros_env,
            stdout=out,
            stderr=subprocess.STDOUT,
            cwd=tmp_path,
        )
        try:
            deadline = time.monotonic() + 30.0
            while not handlers_in_place(node.pid):
                assert node.poll() is None and time.monotonic() < deadline, log.read_text()
                time.sleep(0.0002)
            node.send_signal(signal.SIGINT)
            code = node.wait(timeout=60)
        finally:
            if node.poll() is None:
                node.kill()
                node.wait()
    text = log.read_text()
    assert code == 0, (code, text[-2000:])
    assert "Traceback" not in text and "KeyboardInterrupt" not in text, text[-2000:]
    assert "SIGINT while starting: stopped before the node started" in text, text[-2000:]
    assert not (tmp_path / "bag").exists()  # stopped before it started: nothing recorded


@pytest.mark.parametrize(
    "package,executable",
    [
        ("delta_sim", "plant"),
        ("delta_ladrc", "controllers"),
        ("delta_trajectory", "trajectory"),
        ("delta_bag", "record"),
        ("delta_description", "live_view"),
    ],
)
def test_a_runner_s_stop_in_a_node_s_first_instant_is_a_clean_exit(
    nodes, tmp_path, package, executable
):
    """A runner of ours starts its nodes with SIGINT and SIGTERM held until their entry point
    has its handlers (NodeProcesses.start(hold_signals=True)): SIGINT at once after exec, in
    the interpreter's own start, is a clean exit 0, no traceback, and so is a SIGTERM."""
    args = ["joint1", "joint2", "joint3"] if executable == "controllers" else []
    for k, (sig, delay) in enumerate(
        [(signal.SIGINT, 0.0), (signal.SIGINT, 0.02), (signal.SIGINT, 0.06), (signal.SIGTERM, 0.0)]
    ):
        node = nodes.start(
            f"{executable}_{k}",
            package,
            executable,
            args=args,
            ros_args=["-p", f"output:={tmp_path / f'bag{k}'}"] if executable == "record" else [],
            hold_signals=True,
        )
        time.sleep(delay)
        os.killpg(node.popen.pid, sig)
        code = node.popen.wait(timeout=60)
        text = node.log_path.read_text()
        assert code == 0, (sig, delay, code, text[-2000:])
        assert "Traceback" not in text and "KeyboardInterrupt" not in text, (delay, text[-2000:])
        assert "while starting: stopped before the node started" in text, text[-2000:]


CRASHING = Path(__file__).resolve().parent / "crashing_controller.py"


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_a_controller_crashing_mid_run_is_one_verdict_in_every_mode(ros_env, tmp_path, mode):
    """joint3's controller raises at step 300 (a traceback, exit 1): the plant sees its
    publisher vanish and ends the run naming joint3 (participant_left, exit 8), in lockstep as
    in realtime (where the watchdog raced it before: exit 5, and 1 in lockstep); the bag's
    /plant/run_end says the same, and the bring-up exits with the same code."""
    scenario = load_scenario(FIGURE8, mode=mode, duration_s=2.0)
    command = (
        f"crash={sys.executable} {CRASHING} --crash-step 300 --crash-joint joint3 --joint {{joint}}"
    )
    result = run_graph(
        scenario, ControllerSpec.parse(command), tmp_path / "run", env=ros_env, say=lambda _: None
    )
    assert result.returncode == EXIT_PARTICIPANT_LEFT, (result.failure, result.logs)
    # named by the plant's verdict or by the controller's exit, whichever the runner saw first
    assert "joint3" in result.failure, result.failure
    assert result.exit_codes["joint3_controller"] == 1, result.exit_codes
    end, _msg = run_end_of(result.bag_dir)
    assert (end.reason, end.exit_code) == ("participant_left", EXIT_PARTICIPANT_LEFT), end
    assert end.message.startswith("joint3: controller left the graph during the run"), end
