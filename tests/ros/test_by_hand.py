"""Every node by hand: the five executables and the recorder started as a user types them, each
in its own process, no parameter file, run the default scenario to its end and equal the
bring-up's run; contradicting parameters are refused by name; /plant/run_end ends every node.

The executables are started from the colcon install (install/PKG/lib/PKG/EXE, what `ros2 run
PKG EXE` runs) on the test's own ROS_DOMAIN_ID, localhost only.
"""

from __future__ import annotations

import json
import os
import re
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from delta_bag.reader import read_bag
from delta_bringup.compose import run_offline
from delta_bringup.graph import run_graph
from delta_bringup.node_defaults import DEFAULT_SCENARIO
from delta_bringup.processes import STACK_DUMP_SIGNAL
from delta_bringup.scenario import load_scenario
from delta_ros.run_end import parse_run_end
from delta_sim.plant_node import NODE_PARAMETERS

pytestmark = pytest.mark.ros

JOINTS = ("joint1", "joint2", "joint3")
RUN_S = 600.0  # wall time a by-hand run may take on a loaded machine [s]


def wait_for_line(process, words: str, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while words not in process.log_path.read_text(errors="replace"):
        assert process.returncode is None, f"{process.name} exited: {process.log_tail(20)}"
        assert time.monotonic() < deadline, f"{process.name}: no '{words}' in {timeout_s} s"
        time.sleep(0.1)


def start_by_hand(nodes, order, extra=None, bag: Path | None = None) -> dict:
    """The recorder first (when ``bag``), then the nodes of ``order`` (plant, trajectory,
    joint1..3) as `ros2 run` starts them: the controllers with their namespace only, every node
    with the -p of ``extra`` (by name) only."""
    extra = extra or {}
    started = {}
    if bag is not None:
        started["recorder"] = nodes.start(
            "recorder", "delta_bag", "record", ros_args=["-p", f"output:={bag}"]
        )
        wait_for_line(started["recorder"], "recording", 60.0)
    for name in order:
        args = list(extra.get(name, ()))
        if name in JOINTS:
            started[name] = nodes.start(
                name, "delta_ladrc", "controller", ros_args=["-r", f"__ns:=/{name}", *args]
            )
        elif name == "plant":
            started[name] = nodes.start(name, "delta_sim", "plant", ros_args=args)
        else:
            started[name] = nodes.start(name, "delta_trajectory", "trajectory", ros_args=args)
    return started


def wait_all(started: dict, timeout_s: float) -> dict[str, int | None]:
    """Wait for every process to exit; one still running then writes its threads' stacks to its
    log (``logs`` shows them), so that a hang says where it is."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and any(p.returncode is None for p in started.values()):
        time.sleep(0.2)
    hung = [p for p in started.values() if p.returncode is None]
    for process in hung:
        os.kill(process.popen.pid, STACK_DUMP_SIGNAL)
    if hung:
        time.sleep(1.0)
    return {name: p.returncode for name, p in started.items()}


def logs(started: dict) -> str:
    """Each process's last log lines; a process still running, its last 80 (its stacks)."""
    return "\n".join(
        f"--- {n}\n{p.log_tail(15 if p.returncode is not None else 80)}" for n, p in started.items()
    )


def run_end_of(bag: Path):
    messages = read_bag(bag)["/plant/run_end"]["messages"]
    assert len(messages) == 1, f"{len(messages)} announcements recorded"
    return parse_run_end(messages[0]), messages[0]


def test_five_nodes_by_hand_run_the_default_scenario_as_the_bring_up(nodes, tmp_path):
    """No parameter at all (the controllers their namespace), started in a mixed order, the
    recorder first, then the plant: the default scenario to its end, recorded from step 0,
    equal to the bring-up's run (its offline twin) to 1e-9 rad; every node, the recorder
    included, exits 0 by itself."""
    bag = tmp_path / "bag"
    started = start_by_hand(nodes, ["plant", "joint3", "trajectory", "joint1", "joint2"], bag=bag)
    codes = wait_all(started, RUN_S)
    assert codes == {name: 0 for name in started}, f"{codes}\n{logs(started)}"
    # The plant is not told of the recorder, older than itself and found 0.4-0.6 s after its
    # start (once 0.42 s: the bag began at t = 0.108 s): it gives discovery that long first.
    plant_log = started["plant"].log_path.read_text()
    ready, start = (
        float(re.search(rf"\[(\d+\.\d+)\] \[plant\]: {words}", plant_log).group(1))
        for words in ("plant ready", "all participants connected")
    )
    discovery_s = next(spec.default for spec in NODE_PARAMETERS if spec.name == "discovery_s")
    assert start - ready >= discovery_s - 0.1, f"step 0 {start - ready:.3f} s after its start"
    scenario = load_scenario(DEFAULT_SCENARIO)
    offline = run_offline(scenario)
    data = read_bag(bag)
    # Started by hand, nothing tells the plant to wait long before it re-sends step 0 (a
    # participant whose endpoints matched late would miss it; a cold first start compiles for
    # seconds): a re-sent state and its answers repeat stamp 0, identical, and nothing else may
    # repeat.
    state = data["/joint_states"]
    stamps = np.asarray(state.fields["stamp_ns"])
    q_all = np.asarray(state.fields["position"])
    first = np.r_[True, np.diff(stamps) != 0]
    assert set(stamps[~first]) <= {0}, "only step 0 may be published again"
    np.testing.assert_array_equal(q_all[stamps == 0], np.repeat(q_all[:1], (stamps == 0).sum(), 0))
    q = q_all[first]
    np.testing.assert_array_equal(stamps[first], np.arange(scenario.steps + 1) * 1_000_000)
    np.testing.assert_allclose(q, offline.measured, rtol=0, atol=1e-9)
    for joint in JOINTS:  # the answers to the final state too: the recorder left last
        effort = data[f"/{joint}/effort_command"]
        answered = np.asarray(effort.fields["stamp_ns"])
        assert set(answered[np.r_[True, np.diff(answered) != 0] == 0]) <= {0}, joint
        assert len(np.unique(answered)) == scenario.steps + 1, joint
    end, msg = run_end_of(bag)
    assert (end.reason, end.exit_code, end.steps) == ("completed", 0, scenario.steps)
    assert end.sim_time_s == pytest.approx(scenario.duration_s) and msg.level == 0
    for name in ("trajectory", *JOINTS):
        assert "the run ended" in started[name].log_path.read_text(), name
    analysed_as_the_bring_up_describes_it(bag, tmp_path)


def analysed_as_the_bring_up_describes_it(bag: Path, tmp_path: Path) -> None:
    """The by-hand bag, moved where nothing lies beside it, describes its run as the
    bring-up's record would: the recorder built the record from the nodes' announcements on
    /run/parameters. The same bag without any record (as a foreign recorder writes it, the
    announcements still in it) is described alike from its /run/parameters messages."""
    from delta_bag import BagWriter, open_bag

    moved = tmp_path / "elsewhere" / "by-hand"
    moved.parent.mkdir()
    os.replace(bag, moved)
    described_from_the_bag_alone(moved, "announced")
    announced = {m.node for m in read_bag(moved)["/run/parameters"]["messages"]}
    graph = {"/plant", "/trajectory", "/recorder", *(f"/{j}/controller" for j in JOINTS)}
    assert graph <= announced, f"announcements recorded from {sorted(announced)}"
    foreign = tmp_path / "foreign" / "by-hand"  # the same messages, no custom_data at all
    contents = open_bag(moved)
    with BagWriter(foreign) as copy:
        for topic in contents.topics:
            copy.add_topic(
                topic.name,
                topic.type,
                topic.offered_qos_profiles,
                type_hash=topic.type_description_hash or None,
            )
        for m in contents.messages():
            copy.write(m.topic, m.data, m.log_time_ns, m.publish_time_ns)
    described_from_the_bag_alone(foreign, "bag_announcements")


def described_from_the_bag_alone(path: Path, source: str) -> None:
    """The analysis of the by-hand bag at ``path`` names the controller, the mode, b0 and the
    entry time, says nothing is unknown or assumed, and gives the disturbance estimate."""
    from delta_analysis.report import analyze_runs, format_table
    from delta_analysis.runs import load_bag_run
    from delta_bringup.node_defaults import node_defaults

    run = load_bag_run(path)
    out = path.parent / "analysis"
    result = analyze_runs([run], out, title="by hand")
    text = format_table(result) + "\n" + (out / "report.md").read_text()
    for words in ("unknown", "not recoverable", "assumed"):
        assert words not in text, f"{words!r} in the analysis of {path}:\n{text}"
    assert run.record is not None and run.record["source"] == source, run.record
    labels = {j: c["label"] for j, c in run.record["controllers"].items()}
    assert labels == {j: "ladrc" for j in JOINTS}
    assert (run.info.controller, run.info.mode) == ("ladrc", "lockstep")
    assert run.info.b0 is not None, run.info.b0_source
    b0 = [node_defaults()[f"/{j}/controller"]["b0"] for j in JOINTS]
    np.testing.assert_allclose(run.info.b0, b0, rtol=1e-12)
    assert run.info.entry_time_s == 1.0, run.info.entry_source
    assert run.verdict.startswith("completed (plant exit code 0, 5000 steps"), run.verdict
    metrics = result["runs"]["by-hand"]
    assert metrics["run"]["controller"] == "ladrc"
    assert metrics["run"]["b0_source"] == "controller parameters"
    assert 0.0 < metrics["disturbance_estimate_lag_ms"] < 100.0, metrics
    assert "disturbance" in result["figures"], result["figures"]
    assert (out / result["figures"]["disturbance"]).is_file()


@pytest.mark.parametrize(
    "joint,words",
    [
        ("joint4", "parameter 'joint' = 'joint4' of /joint3/controller is not in /joint_states"),
        ("joint2", "contradicts its topic /joint3/effort_command, which the plant applies to "),
    ],
)
def test_a_controller_joint_contradicting_the_plant_is_refused_by_name(nodes, joint, words):
    started = start_by_hand(
        nodes,
        ["trajectory", "joint1", "joint2", "joint3", "plant"],
        extra={"joint3": ["-p", f"joint:={joint}"], "plant": ["-p", "step_timeout_s:=2.0"]},
    )
    codes = wait_all(started, RUN_S)
    log = started["joint3"].log_path.read_text()
    assert codes["joint3"] == 2, f"{codes}\n{logs(started)}"
    assert words in log and "[refused]" in log, log[-2000:]
    # the plant names the joint whose effort is missing at step 0, then announces the end
    plant_log = started["plant"].log_path.read_text()
    assert codes["plant"] == 1, plant_log[-2000:]
    assert "no effort for step 0" in plant_log and "from: joint3" in plant_log
    assert "reason step_timeout" in plant_log
    assert {codes[n] for n in ("trajectory", "joint1", "joint2")} == {0}, logs(started)


def test_a_plant_start_pose_contradicting_the_trajectory_is_refused_by_name(nodes):
    """The plant refuses before step 0, naming its parameter and the trajectory's start pose;
    the controllers leave on the announcement; the trajectory node, told to stay, stays."""
    started = start_by_hand(
        nodes,
        ["trajectory", "plant", "joint1", "joint2", "joint3"],
        extra={
            "plant": ["-p", "initial_positions_rad:=[0.3, 0.3254301759290229, 0.4]"],
            "trajectory": ["-p", "stay_after_run:=true"],
        },
    )
    plant = started["plant"]
    assert plant.popen.wait(RUN_S) == 2, plant.log_tail(20)
    log = plant.log_path.read_text()
    assert "[refused] parameter 'initial_positions_rad' = [0.3, 0.3254301759290229, 0.4]" in log
    assert "does not match the start pose of trajectory's reference" in log
    assert "0.3254301759290229, 0.3254301759290229, 0.3254301759290229" in log
    assert "joint3 is 0.0745698 rad off" in log, log[-1500:]
    assert "all participants connected" not in log  # never started
    codes = wait_all({j: started[j] for j in JOINTS}, 60.0)
    assert codes == {j: 0 for j in JOINTS}, logs(started)
    time.sleep(1.0)
    trajectory = started["trajectory"]
    assert trajectory.returncode is None, trajectory.log_tail(10)
    assert "reason failed, plant exit code 2" in trajectory.log_path.read_text()
    assert "staying (stay_after_run is true)" in trajectory.log_path.read_text()
    assert nodes.stop_all() == {name: 0 for name in started} | {"plant": 2}


def test_an_interrupted_run_is_announced_and_every_node_leaves(nodes, tmp_path):
    """SIGINT to the plant mid-run: it announces 'interrupted' (level ERROR), the others and the
    recorder exit 0 by themselves, and the bag holds the announcement."""
    bag = tmp_path / "bag"
    started = start_by_hand(
        nodes,
        ["joint1", "joint2", "joint3", "trajectory", "plant"],
        extra={"plant": ["-p", "duration_s:=600.0"], "trajectory": ["-p", "duration_s:=600.0"]},
        bag=bag,
    )
    plant = started["plant"]
    wait_for_line(plant, "all participants connected", 120.0)
    # mid-run: once the plant reports progress past step 0 (on a loaded machine the first
    # reference windows can take a heartbeat period or a step-0 re-send to arrive)
    deadline = time.monotonic() + 120.0
    while not any(
        float(t) > 0.05
        for t in re.findall(
            r"progress: t = ([0-9.]+) s", plant.log_path.read_text(errors="replace")
        )
    ):
        assert plant.returncode is None and time.monotonic() < deadline, plant.log_tail(20)
        time.sleep(0.1)
    os.killpg(plant.popen.pid, signal.SIGINT)
    codes = wait_all(started, 60.0)
    assert codes == {name: 0 for name in started}, f"{codes}\n{logs(started)}"
    end, msg = run_end_of(bag)
    assert end.reason == "interrupted" and msg.level == 2 and end.steps > 0
    assert end.message.startswith("interrupted (SIGINT) at t = "), end.message
    # every state up to the last step is in the bag, once (step 0 may have been re-sent: see
    # the first test)
    stamps = np.asarray(read_bag(bag)["/joint_states"].fields["stamp_ns"])
    assert set(stamps[np.r_[False, np.diff(stamps) == 0]]) <= {0}, "only step 0 may repeat"
    np.testing.assert_array_equal(np.unique(stamps), np.arange(end.steps + 1) * 1_000_000)


def test_a_terminal_ctrl_c_to_every_node_at_once_still_records_how_the_run_ended(nodes, tmp_path):
    """A terminal's Ctrl-C under ``ros2 launch`` reaches every process of the group at once:
    the recorder gets its SIGINT together with the plant, and must still hold the plant's
    announcement (before, it closed the bag first: analysis said "stopped by unknown")."""
    bag = tmp_path / "bag"
    started = start_by_hand(
        nodes,
        ["joint1", "joint2", "joint3", "trajectory", "plant"],
        extra={"plant": ["-p", "duration_s:=600.0"], "trajectory": ["-p", "duration_s:=600.0"]},
        bag=bag,
    )
    plant = started["plant"]
    wait_for_line(plant, "progress: t = ", 120.0)
    for process in started.values():  # as the terminal does: every process, at once
        os.killpg(process.popen.pid, signal.SIGINT)
    codes = wait_all(started, 60.0)
    assert codes == {name: 0 for name in started}, f"{codes}\n{logs(started)}"
    end, msg = run_end_of(bag)
    assert end.reason == "interrupted" and end.steps > 0, end


def test_a_realtime_run_announces_its_timing_and_the_bring_up_counts_it_a_success(
    ros_env, tmp_path
):
    """Through the bring-up (every node leaves by itself on the announcement, which run_graph
    must count as a clean end): the realtime timing summary is in /plant/run_end as JSON, the
    same numbers the plant writes to its timing report, which adds the misses over time."""
    scenario = load_scenario(DEFAULT_SCENARIO, duration_s=1.0, mode="realtime")
    report = tmp_path / "timing.json"
    result = run_graph(
        scenario,
        None,
        tmp_path / "run",
        record=True,
        env=ros_env,
        plant_overrides={"timing_report": str(report)},
        say=lambda _: None,
    )
    assert result.returncode == 0, f"{result.failure}\n{result.logs}"
    assert result.exit_codes == {name: 0 for name in result.exit_codes}
    end, _ = run_end_of(result.bag_dir)
    assert end.reason == "completed" and end.steps == scenario.steps
    written = json.loads(report.read_text())
    timeline = written.pop("timeline")  # the file only: misses per 0.1 s block, clock start
    assert end.timing == written
    assert timeline["block_periods"] == 100 and len(timeline["misses_per_block"]) == 10
    assert sum(timeline["misses_per_block"]) == round(
        written["deadline_miss_rate"] * written["commands"]
    )
