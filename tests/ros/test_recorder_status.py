"""The recorder-status protocol of step 0 (delta_ros.recording), with real processes over DDS.

The recorder says on /recorder/status what it has heard; the plant holds step 0 until every
recorder on the graph has heard each topic that carries step 0, re-sending state 0 meanwhile
(a recorder started before the others once lost the first second of the efforts: the
controllers' writers had not matched it yet). The "recorder" the plant waits for here is the
test's own participant, so that the test decides when it has heard everything.
"""

from __future__ import annotations

import time
from pathlib import Path

from composed_graph import start_graph
from diagnostic_msgs.msg import DiagnosticStatus
from probe import Probe
from sensor_msgs.msg import JointState

from delta_bringup.scenario import load_scenario
from delta_protocol.names import RECORDER_STATUS_TOPIC
from delta_protocol.recorders import recorders_waiting
from delta_ros.qos import CONTROL_QOS
from delta_ros.recording import (
    RECORDER_STATUS_QOS,
    RECORDER_STATUS_READER_QOS,
    parse_status,
    status_message,
)

REPO = Path(__file__).resolve().parents[2]
FIGURE8 = REPO / "config" / "scenarios" / "figure8.yaml"


def _wait(condition, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"timed out after {timeout_s} s waiting for {what}"
        time.sleep(0.05)


def test_recorders_waiting_names_each_recorder_and_what_it_has_not_heard():
    statuses = {
        "/rec_a": {"/joint_states": 3, "/joint1/effort_command": 0, "/joint1/eso_state": 0},
        "/rec_b": {"/joint_states": 1, "/diagnostics": 0},  # not a step-0 topic: not waited for
    }
    published = {"/joint_states", "/joint1/effort_command"}  # no observer on the graph
    waiting = recorders_waiting(
        ["/rec_a", "/rec_b", "/rec_c"], statuses, lambda topic: topic in published
    )
    assert waiting == [
        "recorder /rec_a (nothing received yet on /joint1/effort_command)",
        f"recorder /rec_c (no status on {RECORDER_STATUS_TOPIC} yet)",
    ]
    assert recorders_waiting([], statuses, lambda _topic: True) == []
    name, received = parse_status(status_message("/rec_a", "bag", statuses["/rec_a"]))
    assert (name, received) == ("/rec_a", statuses["/rec_a"])


def test_the_recorder_says_what_it_has_heard(nodes, ros_env, tmp_path):
    """At start every recorded topic at 0; a topic's first message is told at once."""
    recorder = nodes.start(
        "recorder", "delta_bag", "record", ros_args=["-p", f"output:={tmp_path / 'bag'}"]
    )
    with Probe(int(ros_env["ROS_DOMAIN_ID"]), name="listener") as probe:
        statuses: list[dict[str, int]] = []
        probe.node.create_subscription(
            DiagnosticStatus,
            RECORDER_STATUS_TOPIC,
            lambda msg: statuses.append(parse_status(msg)[1]),
            RECORDER_STATUS_READER_QOS,
        )
        _wait(lambda: statuses, 60, "the recorder's first status")
        assert statuses[0]["/joint_states"] == 0 and statuses[0]["/joint1/effort_command"] == 0
        publisher = probe.node.create_publisher(JointState, "/joint1/effort_command", CONTROL_QOS)
        _wait(lambda: publisher.get_subscription_count() >= 1, 60, "the recorder's reader")
        time.sleep(0.5)  # the recorder's reader matched the writer back
        publisher.publish(JointState(name=["joint1"], effort=[1.0]))
        _wait(lambda: statuses[-1]["/joint1/effort_command"] >= 1, 20, "a status saying so")
        assert statuses[-1]["/joint_states"] == 0, statuses[-1]
    assert recorder.returncode is None, recorder.log_tail()


def _fake_recorder(probe: Probe, heard: dict[str, int]):
    """A status publisher in ``probe`` saying the recorder ``probe``'s node has ``heard``."""
    publisher = probe.node.create_publisher(
        DiagnosticStatus, RECORDER_STATUS_TOPIC, RECORDER_STATUS_QOS
    )
    name = probe.node.get_fully_qualified_name()
    publisher.publish(status_message(name, "nowhere", heard))
    return publisher, name


def _hold_the_graph_for(nodes, tmp_path: Path, probe_name: str, ros_env, heard, **plant):
    """The composed graph but joint3's controller; the test's recorder (a newcomer, which the
    plant discovers at once: a participant older than the plant was found up to seconds late
    here) joins once the plant is up; then joint3's controller, which completes the graph."""
    scenario = load_scenario(FIGURE8, duration_s=0.5)
    started = start_graph(
        nodes, tmp_path, scenario, plant_extra={"resend_after_s": 0.2, **plant}, skip_joint="joint3"
    )
    plant_log = started["plant"].log_path
    _wait(lambda: "waiting for: joint3" in plant_log.read_text(), 120, "the plant's start-up")
    probe = Probe(int(ros_env["ROS_DOMAIN_ID"]), name=probe_name)
    try:
        publisher, name = _fake_recorder(probe, heard)
        _wait(lambda: publisher.get_subscription_count() >= 1, 60, "the plant's status reader")
    except BaseException:
        probe.close()
        raise
    time.sleep(0.5)  # and the plant's reader has matched the status writer back
    files = sorted((tmp_path / "params").glob("*joint3*"))
    started["joint3"] = nodes.start(
        "joint3_controller",
        "delta_ladrc",
        "controller",
        ros_args=["-r", "__ns:=/joint3", "--params-file", str(files[0])],
    )
    return started, probe, publisher, name


def test_the_plant_holds_step_0_until_every_recorder_has_heard_it(nodes, ros_env, tmp_path):
    """A recorder that has heard /joint_states but not joint1's command: the plant re-sends
    state 0 (and the controllers their answers) and goes no further until it says so."""
    heard = {"/joint_states": 1, "/joint1/effort_command": 0, "/diagnostics": 0}
    started, probe, publisher, name = _hold_the_graph_for(
        nodes, tmp_path, "slow_recorder", ros_env, heard
    )
    with probe:
        probe.subscribe("/joint1/effort_command", JointState)
        plant_log = started["plant"].log_path
        held = (
            f"step 0 answered by every joint; waiting for: recorder {name} "
            "(nothing received yet on /joint1/effort_command)"
        )
        _wait(lambda: held in plant_log.read_text(), 60, "the held step 0")
        _wait(lambda: len(probe.received("/joint1/effort_command")) >= 2, 30, "re-sent answers")
        answers = probe.received("/joint1/effort_command")
        assert {(m.header.stamp.sec, m.header.stamp.nanosec) for m in answers} == {(0, 0)}
        assert started["plant"].popen.poll() is None, plant_log.read_text()[-3000:]
        heard["/joint1/effort_command"] = 1
        publisher.publish(status_message(name, "nowhere", heard))
        code = started["plant"].popen.wait(timeout=120)
    text = plant_log.read_text()
    assert code == 0, text[-3000:]
    assert "every recorder has heard step 0" in text and "run completed: t = 0.500 s" in text


def test_a_recorder_that_never_hears_step_0_is_named_at_the_step_timeout(nodes, ros_env, tmp_path):
    started, probe, _publisher, name = _hold_the_graph_for(
        nodes, tmp_path, "deaf_recorder", ros_env, {"/joint_states": 0}, step_timeout_s=3.0
    )
    with probe:
        code = started["plant"].popen.wait(timeout=120)
    text = started["plant"].log_path.read_text()
    assert code == 1, text[-3000:]
    assert "lockstep timeout: every joint answered step 0, but after 3." in text, text[-3000:]
    assert (
        f"s still waiting for: recorder {name} (nothing received yet on /joint_states)"
    ) in text, text[-3000:]
