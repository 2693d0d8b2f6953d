"""The run record and layout (delta_bag.run_record): round trip through a real bag, read back
with an independent reader (the mcap library and mcap-ros2-support), and by the analysis."""

import json

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from delta_bag import BagWriter, QosProfile, open_bag
from delta_bag.errors import BagFormatError
from delta_bag.run_record import (
    RECORD_KEY,
    VERSION_KEY,
    AnnouncedGraph,
    JointController,
    RunLayout,
    RunRecord,
    announced_parameters,
    record_from_announcements,
    record_from_custom_data,
)


def record() -> RunRecord:
    return RunRecord(
        controller_interface_version=1,
        scenario="figure8_triangle",
        mode="realtime",
        duration_s=2.0,
        controllers={
            j: JointController(
                label="pd_controller",
                kind="command",
                node=f"/{j}/controller",
                command=("python3", "examples/pd_controller.py", "--joint", j),
            )
            for j in ("joint1", "joint2", "joint3")
        },
        parameters={"/plant": {"mode": "realtime", "control_period_s": 0.001, "payload_kg": 1.5}},
        options={"executor": "lean", "cpu_pinning": {"plant": [0]}},
    )


def test_layout():
    layout = RunLayout("runs/x")
    assert (
        layout.params_file("/joint1/controller") == layout.run_dir / "params/joint1_controller.yaml"
    )
    assert layout.params_file("/plant").name == "plant.yaml"
    assert layout.logs_dir.name == "logs" and layout.network_dir.name == "network"
    assert layout.bag_dir("circle", "mine=x y").name == "circle-mine_x_y"
    assert RunLayout.timestamped("out", "circle", "pid", "T1").run_dir.name == "circle-pid-T1"


def test_json_round_trip_and_refusals():
    r = record()
    assert RunRecord.from_json(r.to_json()) == r
    assert r.controller_label == "pd_controller"
    assert r.source == "given"
    older = json.loads(r.to_json())
    del older["source"]  # a record written before the field: given to the recorder
    assert RunRecord.from_dict(older) == r
    assert record_from_custom_data({}) is None
    with pytest.raises(BagFormatError, match="not JSON"):
        RunRecord.from_json("{")
    with pytest.raises(BagFormatError, match="malformed"):
        RunRecord.from_json('{"scenario": "x"}')


def test_parameters_naming_files_of_the_run_follow_the_run_when_it_moves():
    from dataclasses import replace

    r = replace(
        record(),
        run_dir="/scratch/delta-run-1/attempt-1",
        parameters={
            "/plant": {
                "robot_config": "/scratch/delta-run-1/attempt-1/robot.yaml",
                "trajectory_config": "/elsewhere/trajectories.yaml",
                "payload_kg": 2.0,
            },
            "/joint1/controller": {"joint": "joint1"},
        },
    )
    assert RunRecord.from_json(r.to_json()) == r
    moved = r.parameters_at("/home/me/runs/attempt-1/")
    assert moved["/plant"] == {
        "robot_config": "/home/me/runs/attempt-1/robot.yaml",
        "trajectory_config": "/elsewhere/trajectories.yaml",  # outside the run: unchanged
        "payload_kg": 2.0,
    }
    assert moved["/joint1/controller"] == {"joint": "joint1"}
    # a record without its directory (an older one) leaves every value as it is
    assert replace(r, run_dir="").parameters_at("/x") == r.parameters
    # a sibling whose name merely starts with the run's is not inside it
    sibling = replace(r, parameters={"/plant": {"f": "/scratch/delta-run-1/attempt-10/a"}})
    assert sibling.parameters_at("/y")["/plant"]["f"] == "/scratch/delta-run-1/attempt-10/a"


def test_record_in_a_bag_read_back_independently(tmp_path):
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
    from rclpy.serialization import serialize_message

    r = record()
    bag_dir = tmp_path / "bag"
    timing = {"command_age_p50_us": 812.0, "deadline_miss_rate": 0.01}
    status = DiagnosticStatus(
        level=DiagnosticStatus.OK,
        name="plant",
        message="completed",
        values=[
            KeyValue(key="reason", value="completed"),
            KeyValue(key="timing", value=json.dumps(timing)),
        ],
    )
    with BagWriter(bag_dir, custom_data=r.custom_data()) as bag:
        bag.add_topic("/plant/run_end", "diagnostic_msgs/msg/DiagnosticStatus", [QosProfile()])
        bag.write("/plant/run_end", serialize_message(status), 5, 5)
    # metadata.yaml, as rosbag2 reads it
    meta = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9
    assert RunRecord.from_json(meta["custom_data"][RECORD_KEY]) == r
    assert str(meta["custom_data"][VERSION_KEY]) == "1"  # a plain YAML scalar
    # the MCAP file alone, through the mcap library: the rosbag2 metadata record carries it too
    (mcap_path,) = bag_dir.glob("*.mcap")
    with mcap_path.open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        records = {m.name: m.metadata for m in reader.iter_metadata()}
        serialized = yaml.safe_load(records["rosbag2"]["serialized_metadata"])
        assert RunRecord.from_json(serialized["custom_data"][RECORD_KEY]) == r
        stream.seek(0)
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        (decoded,) = [m for _, _, _, m in reader.iter_decoded_messages(topics=["/plant/run_end"])]
        assert {kv.key: kv.value for kv in decoded.values}["timing"] == json.dumps(timing)
    # and our reader
    assert record_from_custom_data(open_bag(bag_dir).metadata.custom_data) == r


GRAPH = AnnouncedGraph(
    plant="/plant",
    controllers={j: f"/{j}/controller" for j in ("joint1", "joint2", "joint3")},
    version_parameter="controller_interface_version",
    version=7,
)


def test_a_record_built_from_hand_made_announcements():
    announced = {
        "/plant": {
            "mode": "realtime",
            "duration_s": 2.5,
            "controller_interface_version": 1,
            "payload_kg": 1.5,
        },
        "/trajectory": {"trajectory": "circle", "entry_time_s": -1.0},
        "/joint1/controller": {"joint": "joint1", "controller_type": "ladrc", "b0": 0.4},
        "/joint2/controller": {"joint": "joint2", "controller_type": "pid", "b0": 0.5},
        "/joint3/controller": {"joint": "joint3"},  # a node of ours that names no law
        "/recorder": {"output": "bag", "run_record": ""},
    }
    r = record_from_announcements(announced, GRAPH)
    assert (r.source, r.scenario, r.mode, r.duration_s) == ("announced", "by_hand", "realtime", 2.5)
    assert r.controller_interface_version == 1  # the plant's own, not the graph's default
    assert r.parameters == announced and r.parameters is not announced
    assert r.controllers == {
        "joint1": JointController("ladrc", "announced", "/joint1/controller"),
        "joint2": JointController("pid", "announced", "/joint2/controller"),
        "joint3": JointController("unknown", "external", "/joint3/controller"),
    }
    assert r.controller_label == "ladrc+pid+unknown"
    assert r.options == {} and r.run_dir == ""
    assert RunRecord.from_json(r.to_json()) == r
    assert record_from_custom_data(r.custom_data()) == r
    # no plant announced: nothing is made up
    alone = record_from_announcements({"/joint1/controller": {"controller_type": "pid"}}, GRAPH)
    assert (alone.mode, alone.duration_s, alone.controller_interface_version) == ("unknown", 0.0, 7)
    assert alone.controller_label == "pid+unknown"
    rebuilt = record_from_announcements(announced, GRAPH, source="bag_announcements")
    assert rebuilt.source == "bag_announcements" and rebuilt.controllers == r.controllers


def test_announced_parameters_of_parameter_events():
    from rcl_interfaces.msg import ParameterEvent
    from rclpy.parameter import Parameter

    def event(node, **values):
        message = ParameterEvent(node=node)
        message.new_parameters = [
            Parameter(name, value=value).to_parameter_msg() for name, value in values.items()
        ]
        return message

    unset = event("/plant")
    unset.new_parameters = [Parameter("robot_config").to_parameter_msg()]  # NOT_SET
    messages = [
        event("/plant", mode="lockstep", steps=5),
        event(
            "joint1/controller",
            b0=0.39,
            feedforward=True,
            gains=[1.0, 2.5],
            steps=[1, 2],
            flags=[True, False],
            names=["a", "b"],
            law="ladrc",
        ),
        event("/plant", mode="realtime", duration_s=2.0),  # the later one holds everything
    ]
    got = announced_parameters(messages + [unset])
    assert got == {
        "/plant": {},
        "/joint1/controller": {
            "b0": 0.39,
            "feedforward": True,
            "gains": [1.0, 2.5],
            "steps": [1, 2],
            "flags": [True, False],
            "names": ["a", "b"],
            "law": "ladrc",
        },
    }
    assert announced_parameters(messages)["/plant"] == {"mode": "realtime", "duration_s": 2.0}
    assert all(type(v) is float for v in got["/joint1/controller"]["gains"])
    assert json.loads(json.dumps(got)) == got  # plain values, JSON as they are
