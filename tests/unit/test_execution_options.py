"""The execution options (delta_ros.execution): built from a scenario block or a command line,
handed to the nodes as arguments and read back there, refused by name when wrong; the plan of a
graph carries them (composition, pinning, niceness, node arguments); no DELTA_* variable of
theirs is read anywhere."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from delta_bringup.errors import ConfigError
from delta_bringup.graph import cpu_plan, plan_graph
from delta_bringup.scenario import load_scenario, scenario_from_dict
from delta_ros import environment, execution
from delta_ros.execution import ExecutionOptions, ExecutionOptionsError, split_node_arguments

REPO = Path(__file__).resolve().parents[2]


def test_dict_round_trip_and_refusals() -> None:
    options = ExecutionOptions(executor="events", composed_controllers=True, gc_freeze=False)
    assert ExecutionOptions.from_dict(options.to_dict()) == options
    assert ExecutionOptions.from_dict(None) == ExecutionOptions()
    assert ExecutionOptions.from_dict({"cpu_pinning": False}).cpu_pinning is False
    with pytest.raises(ExecutionOptionsError, match="unknown key.*'executer'"):
        ExecutionOptions.from_dict({"executer": "lean"})
    with pytest.raises(ExecutionOptionsError, match="executor must be one of"):
        ExecutionOptions(executor="fast")
    with pytest.raises(ExecutionOptionsError, match="gc_freeze must be true or false"):
        ExecutionOptions(gc_freeze="off")  # type: ignore[arg-type]
    with pytest.raises(ExecutionOptionsError, match="trajectory_niceness"):
        ExecutionOptions(trajectory_niceness=40)


def test_node_arguments_are_read_back_and_leave_the_rest() -> None:
    options = ExecutionOptions(
        executor="single", parameter_services=False, gc_freeze=False, batch_scheduling=False
    )
    argv = ["plant", *options.node_arguments(), "--ros-args", "-p", "x:=1"]
    read, rest = split_node_arguments(argv)
    assert (read.executor, read.parameter_services, read.gc_freeze, read.batch_scheduling) == (
        "single",
        False,
        False,
        False,
    )
    assert rest == ["plant", "--ros-args", "-p", "x:=1"]
    # after --ros-args nothing is taken; absent flags keep their defaults
    read, rest = split_node_arguments(["x", "--ros-args", "--executor=events"])
    assert read == ExecutionOptions() and rest == ["x", "--ros-args", "--executor=events"]
    with pytest.raises(ExecutionOptionsError, match="--gc-freeze must be on or off"):
        split_node_arguments(["x", "--gc-freeze=maybe"])


def test_command_line_flags_over_a_base() -> None:
    parser = argparse.ArgumentParser()
    execution.add_arguments(parser)
    base = ExecutionOptions(executor="events")
    assert execution.from_arguments(parser.parse_args([]), base) == base
    args = parser.parse_args(["--composed-controllers", "--no-cpu-pinning", "--executor", "lean"])
    assert execution.from_arguments(args, base) == ExecutionOptions(
        executor="lean", composed_controllers=True, cpu_pinning=False
    )
    args = parser.parse_args(["--no-batch-scheduling"])
    assert execution.from_arguments(args, base) == ExecutionOptions(
        executor="events", batch_scheduling=False
    )
    args = parser.parse_args(["--separate-controllers"])
    assert execution.from_arguments(args, base) == ExecutionOptions(
        executor="events", composed_controllers=False
    )


def test_scenario_block() -> None:
    base = {"name": "x", "trajectory": "figure8"}
    scenario = scenario_from_dict({**base, "execution": {"executor": "events"}})
    assert scenario.execution == ExecutionOptions(executor="events")
    assert scenario_from_dict(base).execution == ExecutionOptions()
    with pytest.raises(ConfigError, match="scenario.execution: unknown key"):
        scenario_from_dict({**base, "execution": {"pinning": False}})


def test_the_plan_carries_the_options(tmp_path: Path) -> None:
    scenario = load_scenario("figure8", duration_s=0.1)
    options = ExecutionOptions(executor="events", trajectory_niceness=3)
    plan = plan_graph(scenario, "ladrc", tmp_path / "a", record=True, options=options)
    assert plan.options == options
    for node in plan.nodes:
        flags = options.node_arguments()
        assert node.args[-len(flags) :] == flags, node.name
    assert {n.name: n.niceness for n in plan.nodes}["trajectory"] == 3
    # the defaults compose the controllers; the scenario's block is the default of its runs
    names = [n.name for n in plan_graph(scenario, "ladrc", tmp_path / "c", record=False).nodes]
    assert "controllers" in names and "joint1_controller" not in names
    blocked = scenario.__class__(
        **{**scenario.__dict__, "execution": ExecutionOptions(composed_controllers=False)}
    )
    names = [n.name for n in plan_graph(blocked, "ladrc", tmp_path / "b", record=False).nodes]
    assert "controllers" not in names and "joint1_controller" in names
    assert cpu_plan({0, 1, 2, 3}, pinning=False) == {}
    assert cpu_plan({0, 1, 2, 3})["plant"] == {0}


def test_environment_reads_are_in_one_module() -> None:
    """Only delta_ros.environment reads an environment variable named DELTA_*; elsewhere the
    name may stand in documentation and messages only."""
    read = re.compile(r"(\.get\(|environ\[|getenv\()\s*[\"']DELTA_")
    offenders = []
    for path in sorted((REPO / "src").rglob("*.py")):
        if path == Path(environment.__file__).resolve() or "build" in path.parts:
            continue
        for number, line in enumerate(path.read_text().splitlines(), 1):
            if read.search(line):
                offenders.append(f"{path.relative_to(REPO)}:{number}: {line.strip()}")
    assert not offenders, "\n".join(offenders)
    for example in ('os.environ.get("DELTA_X")', "os.environ['DELTA_X']", 'env.get("DELTA_X")'):
        assert read.search(example), example
    assert environment.scratch_dir is not None and "DELTA_EXECUTOR" not in environment.VARIABLES


def test_node_overrides_reach_the_recorder_too(tmp_path: Path) -> None:
    """An override by node name changes the recorder's parameter file as it changes the
    others' (they were dropped for /recorder, whose file holds the run record)."""
    scenario = load_scenario("figure8", duration_s=0.1)
    overrides = {"/recorder": {"max_chunk_span_s": 0.5}, "/plant": {"progress_period_s": 7.0}}
    plan = plan_graph(scenario, "ladrc", tmp_path / "a", record=True, node_overrides=overrides)
    by_node = {node: values for blocks in plan.files.values() for node, values in blocks.items()}
    assert by_node["/recorder"]["max_chunk_span_s"] == 0.5
    assert "run_record" in by_node["/recorder"]
    assert by_node["/plant"]["progress_period_s"] == 7.0
