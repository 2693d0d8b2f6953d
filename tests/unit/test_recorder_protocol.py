"""The recorder's decisions without DDS: delta_protocol.recorders and delta_bag.recorder.

The status to the plant (when it goes out, what it says), when the bag closes after the run's
end or a stop, the subscription slots and their QoS, the log time read from /clock's CDR bytes,
the run record from announcements and the lines the recorder prints, each against cases
worked out by hand. tests/ros/test_recorder*.py run the same objects inside the node.
"""

from __future__ import annotations

import errno
from datetime import datetime
from types import SimpleNamespace

import pytest

from delta_bag.errors import BagError
from delta_bag.qos import QosProfile
from delta_bag.recorder import (
    Announcements,
    RecorderOptions,
    Slot,
    bag_custom_data,
    clock_ns_from_cdr,
    closed_line,
    default_output_name,
    qos_from_rclpy,
    record_line,
    recorded_topics,
    recorder_slots,
    type_hash_of,
    write_failed_line,
)
from delta_bag.run_record import VERSION_KEY, AnnouncedGraph, RunRecord
from delta_protocol.recorders import (
    LATCHED_TOPICS,
    PROJECT_TOPICS,
    RecorderStatus,
    RecordingEnd,
)
from delta_protocol.run_end import RunEnd

# ---- the status ------------------------------------------------------------------------


def test_a_status_goes_out_at_start_and_at_each_topics_first_message_only() -> None:
    status = RecorderStatus(["/clock", "/joint_states", "/diagnostics"])
    assert status.to_publish() == {"/clock": 0, "/joint_states": 0, "/diagnostics": 0}
    assert status.to_publish() is None  # told once
    status.count("/joint_states", 3)  # first messages of /joint_states
    status.count("/clock")  # and of /clock, in the same wake
    assert status.to_publish() == {"/clock": 1, "/joint_states": 3, "/diagnostics": 0}
    status.count("/joint_states", 2)  # not a first message: nothing to tell
    status.count("/clock", 10)
    assert status.to_publish() is None
    status.count("/diagnostics", 0)  # no message is not a first message
    assert status.to_publish() is None
    status.count("/diagnostics")
    assert status.to_publish() == {"/clock": 11, "/joint_states": 5, "/diagnostics": 1}
    assert status.to_publish() is None
    assert list(status.received) == ["/clock", "/joint_states", "/diagnostics"]  # the order


def test_the_status_says_what_was_heard_and_a_copy_goes_out() -> None:
    status = RecorderStatus(["/a"])
    sent = status.to_publish()
    assert not status.heard("/a") and not status.heard("/not_recorded")
    status.count("/a")
    assert status.heard("/a") and sent == {"/a": 0}  # what went out is not changed later
    with pytest.raises(KeyError):
        status.count("/not_recorded")  # only recorded topics are counted


# ---- the end of the run ----------------------------------------------------------------

END = RunEnd("completed", 0, 2000, 2.0, "completed: 2000 steps")


def _never_asked() -> bool:
    raise AssertionError("the graph was asked although the answer was known")


def test_no_end_before_the_announcement() -> None:
    end = RecordingEnd(grace_s=2.0, stay_after_run=False)
    assert not end.ended
    assert not end.over(1e9, _never_asked)


def test_after_the_announcement_the_bag_closes_when_the_others_left_or_after_the_grace() -> None:
    end = RecordingEnd(grace_s=2.0, stay_after_run=False)
    line = end.announced(END, now_s=10.0)
    assert line == (
        "the run ended: completed: 2000 steps (reason completed, plant exit code 0, 2000 steps, "
        "t = 2.000 s); closing the bag once the other nodes have left"
    )
    assert end.ended and end.run_end is END and end.arrived_s == 10.0
    assert not end.over(11.0, lambda: True)  # others still publish, 1 s into the grace
    assert end.over(11.0, lambda: False)  # they left
    assert not end.over(11.999, lambda: True)
    assert end.over(12.0, _never_asked)  # 2 s after: closes whoever is left
    assert end.over(50.0, _never_asked)


def test_a_recorder_that_fell_behind_records_on_while_newer_states_come_in() -> None:
    end = RecordingEnd(grace_s=2.0, stay_after_run=False)
    end.state(1_000_000_000, published_ns=1, now_s=9.0)  # the newest state when it ended
    end.announced(END, now_s=10.0)
    end.state(1_500_000_000, published_ns=2, now_s=11.5)  # the backlog still coming in
    assert not end.over(12.0, lambda: True)  # 2 s after the announcement: not over
    assert not end.over(13.4, lambda: True)
    end.state(1_500_000_000, published_ns=3, now_s=13.0)  # a repeat of a state is no progress
    assert end.over(13.5, _never_asked)  # 2 s after the newest state
    assert end.over(12.0, lambda: False)  # the publishers left: nothing more can come


def test_states_before_the_announcement_do_not_extend_the_grace() -> None:
    end = RecordingEnd(grace_s=2.0, stay_after_run=False)
    end.state(2_000_000_000, published_ns=1, now_s=9.9)  # the last step's state, then the end
    end.announced(END, now_s=10.0)
    assert not end.over(11.999, lambda: True)
    assert end.over(12.0, _never_asked)


def test_only_the_first_announcement_counts() -> None:
    end = RecordingEnd(grace_s=2.0, stay_after_run=False)
    end.announced(END, now_s=10.0)
    later = RunEnd("interrupted", 130, 5, 0.005, "interrupted")
    end.announced(later, now_s=11.5)
    assert end.run_end is END and end.arrived_s == 10.0
    assert end.over(12.0, _never_asked)  # the grace counts from the first


def test_stay_after_run_records_on_until_stopped() -> None:
    end = RecordingEnd(grace_s=2.0, stay_after_run=True)
    assert end.announced(END, now_s=10.0).endswith("; recording on (stay_after_run is true)")
    assert not end.over(11.0, _never_asked)
    assert not end.over(1e9, _never_asked)


def test_a_stop_before_the_announcement_waits_for_it_while_the_plant_is_there() -> None:
    end = RecordingEnd(grace_s=2.0, stay_after_run=False)
    assert end.waits_after_stop(lambda: True)
    assert not end.waits_after_stop(lambda: False)  # no plant: nothing to wait for
    # stopped at 5 s: waits while the plant is there and has not announced, until 7 s
    assert not end.stop_wait_over(6.0, 5.0, lambda: True)
    assert not end.stop_wait_over(7.0, 5.0, lambda: True)  # the deadline itself still waits
    assert end.stop_wait_over(7.001, 5.0, _never_asked)
    assert end.stop_wait_over(6.0, 5.0, lambda: False)  # the plant left
    end.announced(END, now_s=6.5)
    assert end.stop_wait_over(6.5, 5.0, _never_asked)  # the announcement came
    assert not end.waits_after_stop(_never_asked)  # a stop after it closes at once


# ---- the slots and their QoS -------------------------------------------------------------

TYPES = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/joint_states": "sensor_msgs/msg/JointState",
    "/plant/run_end": "diagnostic_msgs/msg/DiagnosticStatus",
    "/run/parameters": "rcl_interfaces/msg/ParameterEvent",
}
LATCHED = frozenset({"/plant/run_end", "/run/parameters"})


def _qos(reliability: str = "reliable", durability: str = "volatile") -> QosProfile:
    return QosProfile(reliability=reliability, durability=durability)


def test_the_slots_record_then_follow_with_the_clock_first_and_best_effort() -> None:
    slots = recorder_slots(
        ["/joint_states", "/other", "/clock", "/plant/run_end"],
        ["/plant/run_end", "/run/parameters"],  # run_end is recorded already
        TYPES,
        LATCHED,
        clock="/clock",
        sim_time=False,
    )
    assert list(slots) == ["/clock", "/joint_states", "/other", "/plant/run_end", "/run/parameters"]
    got = {
        n: (s.type_name, s.recorded, s.reliability, s.durability, s.registered)
        for n, s in slots.items()
    }
    assert got == {
        "/clock": ("rosgraph_msgs/msg/Clock", True, "best_effort", "volatile", False),
        "/joint_states": ("sensor_msgs/msg/JointState", True, "reliable", "volatile", False),
        "/other": (None, True, "reliable", "volatile", False),  # its type from the graph
        "/plant/run_end": (TYPES["/plant/run_end"], True, "reliable", "transient_local", False),
        "/run/parameters": (TYPES["/run/parameters"], False, "reliable", "transient_local", False),
    }


def test_sim_time_adds_the_clock_unrecorded_and_first() -> None:
    slots = recorder_slots(["/joint_states"], [], TYPES, LATCHED, clock="/clock", sim_time=True)
    assert list(slots) == ["/clock", "/joint_states"]
    clock = slots["/clock"]
    assert (clock.type_name, clock.recorded, clock.reliability) == (
        "rosgraph_msgs/msg/Clock",
        False,
        "best_effort",
    )
    assert list(recorder_slots(["/a"], [], TYPES, LATCHED, clock="/clock", sim_time=False)) == [
        "/a"
    ]


def test_a_slot_adapts_its_request_to_the_offers_until_its_first_message() -> None:
    # a topic of unknown type takes the first publisher's type and rosbag2's request
    slot = Slot("/other", None)
    assert slot.adapt([_qos("best_effort"), _qos()], "std_msgs/msg/String", heard=False)
    assert (slot.type_name, slot.reliability, slot.durability) == (
        "std_msgs/msg/String",
        "best_effort",
        "volatile",
    )
    # a known type: subscribed again only if the request changes
    slot = Slot("/clock", "rosgraph_msgs/msg/Clock", reliability="best_effort")
    assert slot.adapt([_qos()], "rosgraph_msgs/msg/Clock", heard=False)  # all reliable
    assert (slot.reliability, slot.durability) == ("reliable", "volatile")
    assert not slot.adapt([_qos()], "rosgraph_msgs/msg/Clock", heard=False)  # unchanged
    latched = [_qos(durability="transient_local")] * 2
    assert not slot.adapt(latched, "rosgraph_msgs/msg/Clock", heard=True)  # heard: kept
    assert (slot.reliability, slot.durability) == ("reliable", "volatile")
    slot = Slot("/tf_static", "tf2_msgs/msg/TFMessage", durability="transient_local")
    assert not slot.adapt(latched, "tf2_msgs/msg/TFMessage", heard=False)
    assert slot.adapt(latched + [_qos()], "tf2_msgs/msg/TFMessage", heard=False)  # one volatile
    assert slot.durability == "volatile"


def test_the_project_table_is_the_recorders_default() -> None:
    from delta_ros.params import PARAMETERS_TYPE
    from delta_ros.run_end import RUN_END_TYPE

    joint_state = "sensor_msgs/msg/JointState"
    expected = {
        "/clock": "rosgraph_msgs/msg/Clock",
        "/joint_states": joint_state,
        "/joint_reference": "trajectory_msgs/msg/JointTrajectory",
        "/platform_reference": "geometry_msgs/msg/PointStamped",
        **{f"/joint{i}/effort_command": joint_state for i in (1, 2, 3)},
        **{f"/joint{i}/eso_state": joint_state for i in (1, 2, 3)},
        "/plant/disturbance": joint_state,
        "/platform_pose": "geometry_msgs/msg/PointStamped",
        "/robot_markers": "visualization_msgs/msg/MarkerArray",
        "/robot_description": "std_msgs/msg/String",
        "/tf_static": "tf2_msgs/msg/TFMessage",
        "/tf": "tf2_msgs/msg/TFMessage",
        "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
        "/parameter_events": "rcl_interfaces/msg/ParameterEvent",
        "/parameter_applied": "rcl_interfaces/msg/ParameterEvent",
        "/plant/run_end": RUN_END_TYPE,
        "/run/parameters": PARAMETERS_TYPE,
    }
    assert expected == PROJECT_TOPICS
    assert list(PROJECT_TOPICS)[:2] == ["/clock", "/joint_states"]
    latched = {
        "/plant/run_end",
        "/run/parameters",
        "/robot_description",
        "/tf_static",
    }
    assert latched == LATCHED_TOPICS


def test_the_graphs_qos_and_type_hash_in_bag_form() -> None:
    from rclpy.duration import Duration
    from rclpy.qos import (
        DurabilityPolicy,
        HistoryPolicy,
        LivelinessPolicy,
        QoSProfile,
        ReliabilityPolicy,
    )

    offer = QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=7,
        reliability=ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
        deadline=Duration(seconds=1, nanoseconds=5),
        liveliness=LivelinessPolicy.AUTOMATIC,
    )
    got = qos_from_rclpy(offer)
    assert (got.history, got.depth, got.reliability, got.durability) == (
        "keep_last",
        7,
        "best_effort",
        "transient_local",
    )
    assert (got.deadline_ns, got.lifespan_ns, got.liveliness) == (1_000_000_005, 0, "automatic")
    assert got.avoid_ros_namespace_conventions is False
    good = "RIHS01_" + "ab" * 32
    infos = [
        SimpleNamespace(topic_type_hash="RIHS01_short"),  # malformed: passed over
        SimpleNamespace(),  # none reported
        SimpleNamespace(topic_type_hash=good),
    ]
    assert type_hash_of(infos) == good
    assert type_hash_of(infos[:2]) is None


# ---- times, names, options ---------------------------------------------------------------


def test_the_log_time_from_a_clock_messages_cdr_bytes() -> None:
    from builtin_interfaces.msg import Time
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    data = serialize_message(Clock(clock=Time(sec=12, nanosec=345_678_901)))
    assert clock_ns_from_cdr(data) == 12_345_678_901
    little = b"\x00\x01\x00\x00" + (3).to_bytes(4, "little") + (500).to_bytes(4, "little")
    big = b"\x00\x00\x00\x00" + (3).to_bytes(4, "big") + (500).to_bytes(4, "big")
    assert clock_ns_from_cdr(little) == clock_ns_from_cdr(big) == 3_000_000_500
    assert clock_ns_from_cdr(little[:11]) is None  # too short
    negative = b"\x00\x01\x00\x00" + (-1).to_bytes(4, "little", signed=True) + bytes(4)
    assert clock_ns_from_cdr(negative) is None


def test_the_options_read_from_the_parameters() -> None:
    values = {
        "output": "",
        "topics": ["/a", "/b", "/a"],
        "queue_depth": 10000,
        "storage_preset_profile": "zstd_fast",
        "max_chunk_span_s": 0.1,
        "run_record": "",
        "discovery_period_s": 0.1,
        "take_period_s": 0.002,
        "stay_after_run": False,
        "run_end_grace_s": 2.0,
    }
    now = datetime(2024, 1, 2, 3, 4, 5)
    assert default_output_name(now) == "rosbag2_2024_01_02-03_04_05"  # rosbag2's default name
    o = RecorderOptions.from_parameters(values, now=now)
    assert o.output == "rosbag2_2024_01_02-03_04_05"
    assert (o.queue_depth, o.discovery_period_s, o.run_record) == (10000, 0.1, "")
    assert o.take_period_s == 0.002
    assert (o.stay_after_run, o.run_end_grace_s) == (False, 2.0)
    assert (o.topics, o.compression, o.max_chunk_span_ns) == (["/a", "/b"], "zstd", 100_000_000)
    o = RecorderOptions.from_parameters(
        {**values, "output": "bag", "storage_preset_profile": "none", "max_chunk_span_s": 0.0}
    )
    assert (o.output, o.compression, o.max_chunk_span_ns) == ("bag", "none", None)
    for bad in ([], ["relative"], ["/a", "b"]):
        with pytest.raises(BagError, match="must list absolute topic names"):
            recorded_topics(bad)


# ---- the run record and the lines printed --------------------------------------------------

GRAPH = AnnouncedGraph(
    plant="/plant",
    controllers={"joint1": "/joint1/controller"},
    version_parameter="controller_interface_version",
    version=1,
)


def _announcement(node: str, **parameters: str) -> SimpleNamespace:
    """A decoded ParameterEvent with string parameters (ParameterValue type 4)."""
    params = [
        SimpleNamespace(name=k, value=SimpleNamespace(type=4, string_value=v))
        for k, v in parameters.items()
    ]
    return SimpleNamespace(node=node, new_parameters=params)


def test_a_record_from_announcements_needs_a_node_besides_the_recorder() -> None:
    announcements = Announcements("/recorder", GRAPH)
    assert announcements.record() is None
    announcements.add(_announcement("/recorder", output="bag"))
    assert announcements.record() is None  # its own announcement alone makes no record
    announcements.add(_announcement("plant", mode="first"))  # a name without its slash
    announcements.add(_announcement("/plant", mode="realtime"))  # replaces the first
    announcements.add(_announcement("/joint1/controller", controller_type="ladrc"))
    record = announcements.record()
    assert record is not None
    assert (record.source, record.mode, record.controller_label) == (
        "announced",
        "realtime",
        "ladrc",
    )
    assert record.parameters["/plant"] == {"mode": "realtime"}
    assert set(record.parameters) == {"/recorder", "/plant", "/joint1/controller"}
    assert record_line(record) == (
        "[recorder] run record built from the announcements of /joint1/controller, /plant, "
        "/recorder: ladrc, realtime"
    )


def test_the_custom_data_at_start_and_a_malformed_record_refused() -> None:
    assert bag_custom_data(1, "") == {VERSION_KEY: "1"}
    record = _given_record()
    data = bag_custom_data(1, record.to_json())
    assert data == record.custom_data()  # the record's own version replaces the default
    assert RunRecord.from_json(data["delta.run_record"]) == record
    with pytest.raises(ValueError, match="^parameter 'run_record': "):
        bag_custom_data(1, "{not json")


def _given_record() -> RunRecord:
    announcements = Announcements("/recorder", GRAPH)
    announcements.add(_announcement("/plant", mode="lockstep"))
    record = announcements.record()
    assert record is not None
    return record


def test_the_lines_the_recorder_prints() -> None:
    full = OSError(errno.ENOSPC, "No space left on device")
    assert write_failed_line("bag", full, 42) == (
        "[recorder] disk full writing bag: recording stopped; the bag keeps the 42 message(s) "
        "already in its file; salvage it with 'ros2 run delta_bag reindex bag' (or read it with "
        "'analyze --salvage') once there is space"
    )
    other = OSError(errno.EIO, "Input/output error")
    assert write_failed_line("b", other, 0).startswith(
        "[recorder] write failed (Input/output error) writing b: recording stopped; the bag "
        "keeps the 0 message(s)"
    )
    topic = SimpleNamespace
    metadata = SimpleNamespace(
        message_count=5,
        topics_with_message_count=[
            topic(topic_metadata=topic(name="/clock"), message_count=3),
            topic(topic_metadata=topic(name="/a"), message_count=2),
        ],
    )
    assert (
        closed_line("bag", metadata) == "[recorder] closed bag bag: 5 messages (/clock: 3, /a: 2)"
    )


def _end(steps: int, h: float = 0.001) -> RunEnd:
    return RunEnd("completed", 0, steps, steps * h, "completed")


def test_another_plants_announcement_is_recorded_not_followed() -> None:
    """A second graph's latched /plant/run_end: published before the recorder started, or
    before this run's first state, or ending before the last state recorded."""
    end = RecordingEnd(grace_s=2.0, stay_after_run=False, started_ns=1_000)
    line = end.announced(_end(0), 10.0, published_ns=900)  # latched from before our start
    assert "another plant's" in line and "before this recorder started" in line
    assert not end.ended
    end.state(0, 2_000, 10.5)  # state 0 of this run, published at 2 us
    end.state(3_405_000_000, 5_000, 10.6)
    line = end.announced(_end(0), 11.0, published_ns=1_500)
    assert "before the first state recorded" in line and not end.ended
    line = end.announced(_end(17), 11.5, published_ns=6_000)  # ends at 0.017 s
    assert "ends at t = 0.017 s, before the last state recorded" in line and not end.ended
    line = end.announced(_end(3405), 12.0, published_ns=7_000)  # this run's own
    assert end.ended and end.run_end.steps == 3405 and "another" not in line
    assert end.over(12.0 + 2.0, lambda: True)


def test_a_run_that_ends_before_its_first_state_is_still_followed() -> None:
    """The plant refused at step 0 (an intruder) announces before any state: it is believed,
    since it was published after the recorder started."""
    end = RecordingEnd(grace_s=2.0, stay_after_run=False, started_ns=1_000)
    end.announced(RunEnd("intruder", 3, 0, 0.0, "intruder on /joint1/effort_command"), 5.0, 1_200)
    assert end.ended
