"""Composition layer: the one place where the three packages meet.

delta_sim (plant), delta_trajectory (reference) and delta_ladrc (controllers) do not import each
other's cores (delta_trajectory uses delta_sim's kinematics only). A scenario file is turned here
into one parameter mapping per node, keyed by the node's fully qualified name:

    /plant               delta_sim.plant_setup.PLANT_PARAMETERS
    /trajectory          delta_trajectory.reference_setup.TRAJECTORY_PARAMETERS
    /jointN/controller   delta_ladrc.factory.CONTROLLER_PARAMETERS

The bring-up writes these mappings as ros__parameters files for the node processes; the offline
closed loop builds the same plant, reference and controllers from the same mappings. That is
why a lockstep run of the node graph equals the offline run.

Resolved here because it needs two packages at once:
- the start pose: the plant starts at rest at the reference's start pose q_s;
- b0 "from the nominal model" (b0: 0.0 in controllers.yaml): b0_i = 1 / M_ii(q_s) of the lumped
  model (forearm split 2/3) of the nominal robot (robot.yaml with the scenario's payload_kg),
  times the scenario's model_error.b0_scale. The same b0 tunes PID's matched gains (J_n = 1/b0),
  so both controllers are designed on the same, possibly wrong, nominal model.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from delta_bringup.errors import ConfigError
from delta_bringup.scenario import Scenario
from delta_ladrc.errors import ConfigError as ControllerConfigError
from delta_ladrc.factory import build_controller, resolve_controller_parameters
from delta_ros.param_spec import brief_repr, resolve
from delta_sim.closed_loop import ClosedLoopResult, run_closed_loop
from delta_sim.config_files import load_yaml_file
from delta_sim.dynamics import LumpedDynamics
from delta_sim.params import load_robot_params
from delta_sim.plant_setup import JOINTS, PLANT_PARAMETERS, build_plant
from delta_trajectory.reference_setup import TRAJECTORY_PARAMETERS, build_reference

PLANT = "/plant"
TRAJECTORY = "/trajectory"


def controller_fqn(joint: str) -> str:
    return f"/{joint}/controller"


def load_controller_blocks(path: Path) -> dict[str, dict[str, Any]]:
    """ros__parameters of /jointN/controller from controllers.yaml, keyed by joint name.

    Other top-level blocks are ignored (a parameter file may hold other nodes' parameters).
    """
    document = load_yaml_file(path, ConfigError, "controllers file")
    if not isinstance(document, Mapping):
        document = {}
    blocks = {}
    for joint in JOINTS:
        for key in (controller_fqn(joint), controller_fqn(joint).lstrip("/")):
            if key in document:
                block = document[key]
                values = block.get("ros__parameters", {}) if isinstance(block, Mapping) else None
                if not isinstance(values, Mapping):
                    raise ConfigError(
                        f"{path}: '{key}' must be a mapping with a mapping 'ros__parameters:'"
                    )
                blocks[joint] = dict(values)
                break
        else:
            raise ConfigError(f"{path}: no block '{controller_fqn(joint)}: ros__parameters:'")
    return blocks


def nominal_b0(robot_config: Path, payload_kg: float, q_start: np.ndarray) -> np.ndarray:
    """b0_i = 1 / M_ii(q_start) of the nominal lumped model carrying ``payload_kg``, shape (3,)."""
    nominal = LumpedDynamics(load_robot_params(robot_config).with_payload(payload_kg))
    return 1.0 / np.diag(nominal.mass_matrix(q_start))


def disturbance_parameters(config: dict[str, Any]) -> dict[str, Any]:
    """The plant's flat disturbance parameters from a scenario's ``disturbance`` mapping."""

    def number(key: str, value: Any) -> float:
        # keys the disturbance type does not use are not checked by disturbance_from_config,
        # but they are written to the plant's parameters all the same
        if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
            raise ConfigError(f"disturbance '{key}': expected a number, got {brief_repr(value)}")
        try:
            return float(value)
        except OverflowError:
            raise ConfigError(
                f"disturbance '{key}' = {brief_repr(value)} is beyond any float"
            ) from None

    def per_joint(key: str, value: Any) -> list[float]:
        if not isinstance(value, (list, tuple)):
            return [number(key, value)] * 3
        if len(value) != 3:
            raise ConfigError(
                f"disturbance '{key}': expected one value or three, got {brief_repr(value)}"
            )
        return [number(key, v) for v in value]

    known = {"type", "amplitude_nm", "frequency_hz", "phase_rad", "start_s"}
    unknown = sorted((k for k in config if k not in known), key=repr)
    if unknown:
        raise ConfigError(
            f"scenario disturbance: unknown key(s) {[brief_repr(k) for k in unknown[:5]]}; "
            f"known: {sorted(known)}"
        )
    return {
        "disturbance_type": config.get("type", "none"),
        "disturbance_amplitude_nm": per_joint("amplitude_nm", config.get("amplitude_nm", 0.0)),
        "disturbance_frequency_hz": number("frequency_hz", config.get("frequency_hz", 1.0)),
        "disturbance_phase_rad": per_joint("phase_rad", config.get("phase_rad", 0.0)),
        "disturbance_start_s": number("start_s", config.get("start_s", 0.0)),
    }


def node_parameters(
    scenario: Scenario, controller: str | None = None, check_feasibility: bool = True
) -> dict[str, dict[str, Any]]:
    """Parameters of every node of the scenario's graph, by fully qualified node name."""
    controller = controller or scenario.controller
    h = scenario.control_period_s
    robot_config = scenario.config_path("robot_config")
    true_payload = scenario.payload_kg * scenario.model_error.payload_scale
    trajectory = {
        "robot_config": str(robot_config),
        "trajectories_config": str(scenario.config_path("trajectories_config")),
        "trajectory": scenario.trajectory,
        "control_period_s": h,
        "check_duration_s": scenario.duration_s,
        "payload_kg": true_payload,
    }
    reference = build_reference(trajectory, check=check_feasibility).reference
    q_start = reference.start_joint_rad
    plant = {
        "robot_config": str(robot_config),
        "payload_kg": true_payload,
        "mode": scenario.mode,
        "control_period_s": h,
        "physics_substeps": int(scenario.physics_substeps),
        "duration_s": scenario.duration_s,
        "initial_positions_rad": [float(v) for v in q_start],
        "sensor_noise_std_rad": scenario.sensor.noise_std_rad,
        "sensor_quantization_rad": scenario.sensor.quantization_rad,
        "sensor_seed": int(scenario.sensor.seed),
        **disturbance_parameters(scenario.disturbance),
    }
    b0 = nominal_b0(robot_config, scenario.payload_kg, q_start)
    # resolve(): every value checked against its node's table and typed as declared
    # (a YAML integer where the node declares a double would be refused by rclpy).
    result = {
        PLANT: resolve(PLANT_PARAMETERS, plant),
        TRAJECTORY: resolve(TRAJECTORY_PARAMETERS, trajectory),
    }
    result.update(
        controller_parameters(
            scenario.config_path("controllers_config"),
            controller,
            h,
            b0,
            scenario.model_error.b0_scale,
        )
    )
    return result


def controller_parameters(
    path: Path,
    controller: str,
    control_period_s: float,
    b0_nominal: Sequence[float],
    b0_scale: float,
) -> dict[str, dict[str, Any]]:
    """Parameters of the three controller nodes, by fully qualified name: the blocks of the
    controllers file ``path`` with the scenario's ``controller`` type and period; b0 0.0 is
    replaced by ``b0_nominal[i]`` [rad/s^2 per N m], then every b0 is scaled by ``b0_scale``."""
    result = {}
    for i, (joint, block) in enumerate(load_controller_blocks(path).items()):
        values = dict(block)
        values.update(joint=joint, controller_type=controller, control_period_s=control_period_s)
        try:  # the file's values, as written: names, types and ranges
            values = resolve_controller_parameters(values)
        except ControllerConfigError as exc:
            raise ControllerConfigError(f"{path}: {controller_fqn(joint)}: {exc}") from None
        if values["b0"] <= 0.0:
            values["b0"] = float(b0_nominal[i])
        values["b0"] = values["b0"] * b0_scale
        result[controller_fqn(joint)] = resolve_controller_parameters(values)
    return result


def run_offline(
    scenario: Scenario,
    controller: str | None = None,
    parameters: dict[str, dict[str, Any]] | None = None,
) -> ClosedLoopResult:
    """The offline closed loop of the scenario, built from exactly the nodes' parameters."""
    parameters = parameters or node_parameters(scenario, controller)
    setup = build_plant(parameters[PLANT])
    reference = build_reference(parameters[TRAJECTORY], check=False).reference
    controllers = [build_controller(parameters[controller_fqn(j)]) for j in JOINTS]
    return run_closed_loop(
        setup.plant, controllers, reference, scenario.duration_s, x0=setup.x0, sensor=setup.sensor
    )
