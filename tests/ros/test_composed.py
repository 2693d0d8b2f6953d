"""The two layouts of the controllers: composed in one process (the default,
ExecutionOptions(composed_controllers=True)) and one process per node
(``composed_controllers=False``, ``--separate-controllers``, as `ros2 run` starts them by hand):
the same graph, the same messages, each equal to the offline closed loop."""

from __future__ import annotations

import numpy as np
import pytest

from delta_bag.reader import read_bag
from delta_bringup.compose import run_offline
from delta_bringup.graph import plan_graph, run_graph
from delta_bringup.scenario import load_scenario
from delta_ros.execution import ExecutionOptions

pytestmark = pytest.mark.ros


def test_composed_plan_starts_one_controller_process(tmp_path):
    options = ExecutionOptions(composed_controllers=True)
    plan = plan_graph(
        load_scenario("figure8", duration_s=0.1), "ladrc", tmp_path, record=True, options=options
    )
    names = [node.name for node in plan.nodes]
    assert names.count("controllers") == 1 and not any(n.endswith("_controller") for n in names)
    composed = plan.nodes[names.index("controllers")]
    assert composed.args == ("joint1", "joint2", "joint3", *options.node_arguments())
    files = [
        composed.ros_args[i + 1] for i, a in enumerate(composed.ros_args) if a == "--params-file"
    ]
    assert [f.rsplit("/", 1)[1] for f in files] == [f"joint{i}_controller.yaml" for i in (1, 2, 3)]


def test_the_default_layout_is_composed(tmp_path):
    names = [
        node.name
        for node in plan_graph(
            load_scenario("figure8", duration_s=0.1), "ladrc", tmp_path, record=False
        ).nodes
    ]
    assert "controllers" in names and "joint1_controller" not in names


def test_separate_plan_starts_one_process_per_controller(tmp_path):
    options = ExecutionOptions(composed_controllers=False)
    plan = plan_graph(
        load_scenario("figure8", duration_s=0.1), "ladrc", tmp_path, record=False, options=options
    )
    names = [node.name for node in plan.nodes]
    assert [n for n in names if "controller" in n] == [f"joint{i}_controller" for i in (1, 2, 3)]


@pytest.mark.parametrize("composed", [True, False], ids=["composed", "separate"])
@pytest.mark.parametrize("controller", ["ladrc", "pid"])
def test_both_layouts_equal_the_offline_loop(controller, composed, ros_env, tmp_path):
    scenario = load_scenario("figure8_triangle", duration_s=0.6, controller=controller)
    result = run_graph(
        scenario,
        controller,
        tmp_path / "run",
        record=True,
        env=dict(ros_env),
        say=lambda _: None,
        options=ExecutionOptions(composed_controllers=composed),
    )
    assert result.returncode == 0, f"{result.failure}\n{result.logs}"
    logs = sorted(p.name for p in (tmp_path / "run" / "logs").glob("*.log"))
    if composed:
        assert "controllers.log" in logs and "joint1_controller.log" not in logs, logs
    else:
        assert "controllers.log" not in logs and "joint1_controller.log" in logs, logs
    bag = read_bag(result.bag_dir)
    offline = run_offline(scenario, controller)
    steps = scenario.steps + 1
    state = bag["/joint_states"]
    np.testing.assert_array_equal(state["stamp_ns"], np.arange(steps) * 1_000_000)
    np.testing.assert_allclose(state["position"], offline.measured, rtol=0, atol=1e-9)
    effort = np.column_stack([bag[f"/joint{i}/effort_command"]["effort"][:, 0] for i in (1, 2, 3)])
    np.testing.assert_allclose(effort, offline.command, rtol=0, atol=1e-9)
