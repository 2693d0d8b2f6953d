"""config/node_defaults.yaml: every node's defaults are the default scenario's, as composed.

The file is generated (delta_bringup.node_defaults); these tests fail when it is stale, when it
differs from what the bring-up gives the nodes for the default scenario, or when a block names
a parameter its node does not declare.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from delta_bringup.compose import PLANT, TRAJECTORY, controller_fqn, node_parameters
from delta_bringup.node_defaults import DEFAULT_SCENARIO, node_defaults, render
from delta_bringup.scenario import config_dir, load_scenario
from delta_ros.node_defaults import FILENAME, defaults_block
from delta_ros.param_spec import ParameterError
from delta_sim.dynamics import LumpedDynamics
from delta_sim.kinematics import DeltaKinematics
from delta_sim.params import load_robot_params
from delta_trajectory.config import load_trajectory

REPO = Path(__file__).resolve().parents[2]
FILE = REPO / "config" / FILENAME
JOINTS = ("joint1", "joint2", "joint3")


def shipped() -> dict:
    return yaml.safe_load(FILE.read_text())


def test_the_file_is_current() -> None:
    assert FILE.read_text() == render(node_defaults()), (
        "config/node_defaults.yaml is stale: python -m delta_bringup.node_defaults --write"
    )


def test_the_default_scenario_is_the_launch_files_default() -> None:
    launch = (REPO / "src/delta_bringup/launch/delta.launch.py").read_text()
    match = re.search(r'"scenario",\s*default_value="([^"]+)"', launch)
    assert match and match.group(1) == DEFAULT_SCENARIO


def test_blocks_equal_what_the_bring_up_composes() -> None:
    scenario = load_scenario(DEFAULT_SCENARIO)
    composed = node_parameters(scenario)
    document = shipped()
    for fqn, values in composed.items():
        block = defaults_block(document, fqn)
        for key in ("robot_config", "trajectories_config"):
            if key in values:  # written as "" = the node's own default file, the same file
                assert block[key] == ""
                assert Path(values[key]).resolve() == (config_dir() / Path(values[key]).name)
                values = {k: v for k, v in values.items() if k != key}
                block = {k: v for k, v in block.items() if k != key}
        extra = set(block) - set(values)
        assert {k: block[k] for k in set(values)} == values, fqn
        # what the bring-up adds beside the composed parameters (graph.run_parameters)
        assert extra <= {"duration_s", "step_timeout_s", "progress_period_s"}, (fqn, extra)
    assert defaults_block(document, TRAJECTORY)["duration_s"] == scenario.duration_s
    assert defaults_block(document, PLANT)["duration_s"] == scenario.duration_s


def test_start_pose_and_b0_against_an_independent_computation() -> None:
    """q_s: inverse kinematics of the figure-8's point at t = 0; b0_i = 1 / M_ii(q_s) of the
    lumped model with the scenario's nominal payload."""
    scenario = load_scenario(DEFAULT_SCENARIO)
    robot = load_robot_params(config_dir() / "robot.yaml").with_payload(scenario.payload_kg)
    spec = load_trajectory(scenario.trajectory, config_dir() / "trajectories.yaml")
    kinematics = DeltaKinematics(robot)
    p0 = spec.joint_reference(kinematics).sample_full(0.0)[0]
    q_s = kinematics.inverse(np.asarray(p0))
    document = shipped()
    np.testing.assert_allclose(
        defaults_block(document, PLANT)["initial_positions_rad"], q_s, rtol=0, atol=1e-12
    )
    b0 = 1.0 / np.diag(LumpedDynamics(robot).mass_matrix(q_s))
    for i, joint in enumerate(JOINTS):
        block = defaults_block(document, controller_fqn(joint))
        assert block["joint"] == joint
        assert block["b0"] == pytest.approx(b0[i], rel=1e-12)
        assert block["nominal_plant_gain"] == pytest.approx(b0[i], rel=1e-12)


def test_every_block_names_only_declared_parameters_with_valid_values() -> None:
    from delta_ladrc.controller_node import NODE_PARAMETERS as CONTROLLER_NODE
    from delta_ladrc.factory import CONTROLLER_PARAMETERS
    from delta_sim.plant_node import NODE_PARAMETERS as PLANT_NODE
    from delta_sim.plant_setup import PLANT_PARAMETERS
    from delta_trajectory.reference_setup import TRAJECTORY_PARAMETERS
    from delta_trajectory.trajectory_node import NODE_PARAMETERS as TRAJECTORY_NODE

    tables = {
        PLANT: PLANT_PARAMETERS + PLANT_NODE,
        TRAJECTORY: TRAJECTORY_PARAMETERS + TRAJECTORY_NODE,
        **{controller_fqn(j): CONTROLLER_PARAMETERS + CONTROLLER_NODE for j in JOINTS},
    }
    document = shipped()
    assert set(document) == set(tables)
    for fqn, specs in tables.items():
        by_name = {s.name: s for s in specs}
        for name, value in defaults_block(document, fqn).items():
            assert name in by_name, f"{fqn}: {name}"
            by_name[name].check(value)


@pytest.mark.parametrize(
    "document,words",
    [
        ([1, 2], "mapping of node names"),
        ({"/plant": 3}, "ros__parameters"),
        ({"/plant": {"ros__parameters": [1]}}, "ros__parameters"),
    ],
)
def test_a_malformed_defaults_document_is_refused(document, words) -> None:
    with pytest.raises(ParameterError, match=words):
        defaults_block(document, "/plant")


def test_a_node_without_a_block_keeps_its_tables_defaults() -> None:
    assert defaults_block(shipped(), "/joint4/controller") == {}
    assert defaults_block(None, "/plant") == {}


def test_the_parameter_tables_of_docs_by_hand_are_current() -> None:
    from delta_bringup.node_defaults import docs_with_tables, parameter_tables

    page = (REPO / "docs" / "by_hand.md").read_text()
    assert docs_with_tables(page, parameter_tables()) == page, (
        "stale: python -m delta_bringup.node_defaults --docs docs/by_hand.md"
    )
    assert "| `b0` | `0.3906823584519561` (scenario) |" in page
