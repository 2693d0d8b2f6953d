"""ControllerSpec: what a runner's controller string means (delta_bringup.controllers)."""

import sys
from pathlib import Path

import pytest

from delta_bringup.controllers import (
    GIVEN_PARAMETERS,
    ControllerSpec,
    given_parameters,
    parse_controller_list,
    program_label,
)
from delta_bringup.errors import ConfigError

PD = "python3 examples/pd_controller.py --joint {joint}"


def test_ours_and_external():
    assert ControllerSpec.parse("ladrc") == ControllerSpec("ladrc", "ours")
    assert ControllerSpec.parse("pid").kind == "ours"
    assert ControllerSpec.parse("external") == ControllerSpec("external", "external")
    with pytest.raises(ConfigError, match="takes no label"):
        ControllerSpec.parse("pid", label="mine")


def test_command_labels():
    spec = ControllerSpec.parse(PD)
    assert (spec.label, spec.kind, spec.command) == ("pd_controller", "command", PD)
    assert ControllerSpec.parse(f"mine={PD}") == ControllerSpec("mine", "command", PD)
    assert ControllerSpec.parse(PD, label="pd40").label == "pd40"
    assert program_label("ros2 run my_pkg my_ctl --joint {joint}") == "my_ctl"
    assert program_label("env FOO=1 python3 -u /x/y/ctl.py {joints}") == "ctl"
    # an '=' inside the command does not make a label
    spec = ControllerSpec.parse("python3 c.py --gain=3 --joint {joint}")
    assert spec.label == "c" and spec.command.startswith("python3")


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", "empty"),
        ("python3 c.py", "exactly one"),
        ("python3 c.py {joint} {joints}", "exactly one"),
        ("python3 c.py {joint} {node}", "unknown field"),
        ("python3 c.py --joint {joint} 'open", "quotation"),
        ("mine=", "no command"),
        ("ladrc=python3 c.py {joint}", "taken"),
        ("python3 c.py --x{ros_args} {joint}", "stand alone"),
    ],
)
def test_refused(text, match):
    with pytest.raises(ConfigError, match=match):
        ControllerSpec.parse(text)


def test_argv_per_joint_and_for_all(tmp_path):
    spec = ControllerSpec.parse(PD)
    assert spec.per_joint
    argv = spec.argv(["joint2"], [tmp_path / "j2.yaml"])
    assert argv == [
        "python3",
        "examples/pd_controller.py",
        "--joint",
        "joint2",
        "--ros-args",
        "-r",
        "__ns:=/joint2",
        "--params-file",
        str(tmp_path / "j2.yaml"),
    ]
    spec = ControllerSpec.parse("all=my_ctl --joints {joints} {ros_args} --verbose")
    assert not spec.per_joint
    files = [tmp_path / f"{j}.yaml" for j in ("joint1", "joint2", "joint3")]
    argv = spec.argv(["joint1", "joint2", "joint3"], files)
    assert argv[:3] == ["my_ctl", "--joints", "joint1,joint2,joint3"]
    assert argv[3:] == [
        "--ros-args",
        *[a for f in files for a in ("--params-file", str(f))],
        "--",  # the ROS arguments end before the command's own flag
        "--verbose",
    ]


def test_text_round_trip():
    for text in ("ladrc", "external", f"mine={PD}"):
        assert ControllerSpec.parse(ControllerSpec.parse(text).text()) == ControllerSpec.parse(text)


def test_list_keeps_commas_inside_a_command():
    specs = parse_controller_list(f"pid,ladrc,mine={PD} --gains 1,2,3,two=python3 t.py {{joint}}")
    assert [s.label for s in specs] == ["pid", "ladrc", "mine", "two"]
    assert specs[2].command == f"{PD} --gains 1,2,3"
    with pytest.raises(ConfigError, match="differ"):
        parse_controller_list("pid,pid")
    with pytest.raises(ConfigError, match="none"):
        parse_controller_list(",")


def test_given_parameters_are_the_contracts():
    composed = {"joint": "joint1", "control_period_s": 0.001, "torque_limit_nm": 50.0, "b0": 2.5}
    assert given_parameters({**composed, "observer_bandwidth_rad_s": 300.0}) == composed
    assert set(GIVEN_PARAMETERS) == set(composed)


def test_runners_key_by_label_and_pass_the_spec(tmp_path):
    from delta_studies.experiment import matrix_tasks
    from delta_studies.montecarlo import GraphMonteCarlo, draw_tasks

    specs = parse_controller_list(f"pid,mine={PD}")
    tasks = matrix_tasks(tmp_path, [["circle"], ["none"], ["nominal"], specs], 1.0)
    assert [(t.key[3], t.controller) for t in tasks] == [("pid", "pid"), ("mine", f"mine={PD}")]
    assert [t.scenario.controller for t in tasks] == ["pid", "ladrc"]  # a scenario names ours
    config = GraphMonteCarlo(draws=1, seed=1, controllers=("pid", f"mine={PD}"), duration_s=1.0)
    tasks = draw_tasks(config, tmp_path)
    assert [(t.key, t.controller) for t in tasks] == [
        (("draw0000", "pid"), "pid"),
        (("draw0000", "mine"), f"mine={PD}"),
    ]
    with pytest.raises(ConfigError, match="external"):
        GraphMonteCarlo(draws=1, seed=1, controllers=("external",))


def test_plan_of_a_command_and_of_external(tmp_path):
    from delta_bringup.plan import plan_graph, write_plan_files
    from delta_bringup.scenario import load_scenario

    scenario = load_scenario("figure8_triangle", duration_s=1.0)
    plan = plan_graph(scenario, PD, tmp_path / "a")
    names = [n.name for n in plan.nodes]
    assert names == [
        "recorder",
        "joint1_controller",
        "joint2_controller",
        "joint3_controller",
        "trajectory",
        "plant",
    ]
    command = plan.nodes[1].command
    assert command[:4] == ("python3", "examples/pd_controller.py", "--joint", "joint1")
    params = tmp_path / "a" / "params" / "joint1_controller.yaml"
    assert command[4:] == ("--ros-args", "-r", "__ns:=/joint1", "--params-file", str(params))
    # the plant, not the user's controller, counts the recorder
    assert plan.record.parameters["/plant"]["listeners"] == 1
    assert "listeners" not in plan.record.parameters["/joint1/controller"]
    assert plan.record.controllers["joint2"].command[3] == "joint2"
    assert plan.record.parameters["/joint1/controller"]["joint"] == "joint1"
    plan = plan_graph(scenario, "external", tmp_path / "b", record=False)
    assert [n.name for n in plan.nodes] == ["trajectory", "plant"]
    assert not (tmp_path / "b").exists(), "planning writes nothing"
    write_plan_files(plan)
    assert (tmp_path / "b" / "params" / "joint3_controller.yaml").is_file()


def test_the_example_imports_nothing_of_ours():
    import ast
    from pathlib import Path

    example = Path(__file__).resolve().parents[2] / "examples" / "pd_controller.py"
    names = set()
    for node in ast.walk(ast.parse(example.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            names.add((node.module or "").split(".")[0])
    ros = {"rclpy", "builtin_interfaces", "diagnostic_msgs", "sensor_msgs", "trajectory_msgs"}
    assert names - set(sys.stdlib_module_names) <= ros, names  # the standard library, and ROS


def test_ros_args_before_the_user_s_own_flags_are_closed_with_a_double_dash(tmp_path):
    """``{ros_args}`` placed before the controller's own flags: the ROS arguments end with
    ``--``, so rclpy does not take ``--joint joint1`` for one of them (it refused them:
    UnknownROSArgsError)."""
    spec = ControllerSpec.parse("mine=python3 c.py {ros_args} --joint {joint}")
    argv = spec.argv(["joint1"], [Path("/p/joint1_controller.yaml")])
    assert argv == [
        "python3",
        "c.py",
        "--ros-args",
        "-r",
        "__ns:=/joint1",
        "--params-file",
        "/p/joint1_controller.yaml",
        "--",
        "--joint",
        "joint1",
    ]
    last = ControllerSpec.parse("mine=python3 c.py --joint {joint} {ros_args}")
    assert last.argv(["joint1"], [Path("/p/j.yaml")])[-1] == "/p/j.yaml", "nothing after: no --"
    rclpy_utilities = pytest.importorskip("rclpy.utilities")
    params = tmp_path / "joint1_controller.yaml"
    params.write_text("/**:\n  ros__parameters: {}\n")
    argv[6] = str(params)
    assert rclpy_utilities.remove_ros_args(argv[1:]) == ["c.py", "--joint", "joint1"]


def test_external_controllers_can_be_labelled(tmp_path):
    """Two hand-started controllers told apart in bags and tables: ``--controller external
    --controller-label NAME`` labels the run's record."""
    from delta_bringup.plan import plan_graph
    from delta_bringup.scenario import load_scenario

    spec = ControllerSpec.parse("external", label="my_js_controller")
    assert (spec.label, spec.kind) == ("my_js_controller", "external")
    assert ControllerSpec.parse(spec.text()).kind == "external"
    plan = plan_graph(load_scenario("figure8_triangle", duration_s=0.5), spec, tmp_path / "r")
    assert {c.label for c in plan.record.controllers.values()} == {"my_js_controller"}
    assert [n.name for n in plan.nodes] == ["recorder", "trajectory", "plant"]
    with pytest.raises(ConfigError, match="label"):
        ControllerSpec.parse("external", label="pid")


def test_a_user_s_per_joint_parameter_file_is_keyed_by_the_full_and_the_bare_node_name(tmp_path):
    """rclpy and rclcpp take a node's block by its full name (/joint1/controller); rclnodejs
    looks under the bare node name only (controller) and silently ran with its own b0. A file
    read by one node (one per joint) holds the same block under both."""
    import yaml

    from delta_bringup.plan import plan_graph, write_plan_files
    from delta_bringup.scenario import load_scenario

    scenario = load_scenario("figure8_triangle", duration_s=0.5)
    for controller, run in ((PD, "a"), ("external", "b")):
        plan = plan_graph(scenario, controller, tmp_path / run, record=False)
        write_plan_files(plan)
        for joint in ("joint1", "joint2", "joint3"):
            blocks = yaml.safe_load(
                (tmp_path / run / "params" / f"{joint}_controller.yaml").read_text()
            )
            full = blocks[f"/{joint}/controller"]["ros__parameters"]
            assert blocks["controller"]["ros__parameters"] == full
            assert full["joint"] == joint and full["b0"] > 0
    plan = plan_graph(scenario, "all=my_ctl --joints {joints}", tmp_path / "c", record=False)
    write_plan_files(plan)  # one process reads all three files: full names only
    blocks = yaml.safe_load((tmp_path / "c" / "params" / "joint2_controller.yaml").read_text())
    assert list(blocks) == ["/joint2/controller"]
