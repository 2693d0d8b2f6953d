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
  so both controllers are designed on the same, possibly wrong, nominal model. The nominal
  model's own 1/M_ii (before b0_scale) is the controllers' ``nominal_plant_gain``: the plant
  a runtime change is checked against for stability.

Scheduled changes (the scenario's ``parameter_changes``) become one schedule per node,
``{step: {parameter: value}}`` (``parameter_schedules``, checked here in order as the nodes
check them): the bring-up gives each node its schedule as the parameter ``parameter_schedule``
and the node applies it itself at the boundary of that step; ``run_offline`` applies the same
schedule at the same steps. A node that knows its own step applies a change at exactly that
step, whatever the machine's speed; a change sent from outside (a service call timed against
/clock) could not be, unless the plant waited for it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from delta_bag.run_record import RunRecord
from delta_bringup.errors import ConfigError
from delta_bringup.scenario import Scenario
from delta_ladrc.errors import ConfigError as ControllerConfigError
from delta_ladrc.factory import (
    CONTROLLER_PARAMETERS,
    build_controller,
    checked_change,
    resolve_controller_parameters,
)
from delta_protocol.names import PLANT, TRAJECTORY, controller_fqn  # importable from here too
from delta_ros.param_spec import ParamSpec, brief_repr, resolve
from delta_ros.schedule import Schedule, coerce_value, parse_schedule, step_at
from delta_sim.closed_loop import ClosedLoopResult, run_closed_loop
from delta_sim.config_files import load_yaml_file
from delta_sim.dynamics import LumpedDynamics
from delta_sim.params import load_robot_params
from delta_sim.plant_setup import JOINTS, PLANT_PARAMETERS, build_plant, plant_change
from delta_trajectory.reference_setup import TRAJECTORY_PARAMETERS, build_reference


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
        # the nominal plant's gain, against which a runtime change is checked for stability
        values.setdefault("nominal_plant_gain", float(b0_nominal[i]))
        try:  # the file's values, as written: names, types and ranges
            values = resolve_controller_parameters(values)
        except ControllerConfigError as exc:
            raise ControllerConfigError(f"{path}: {controller_fqn(joint)}: {exc}") from None
        if values["b0"] <= 0.0:
            values["b0"] = float(b0_nominal[i])
        values["b0"] = values["b0"] * b0_scale
        result[controller_fqn(joint)] = resolve_controller_parameters(values)
    return result


def _node_tables(fqn: str) -> tuple[ParamSpec, ...] | None:
    if fqn == PLANT:
        return PLANT_PARAMETERS
    if fqn in {controller_fqn(j) for j in JOINTS}:
        return CONTROLLER_PARAMETERS
    if fqn == TRAJECTORY:
        return TRAJECTORY_PARAMETERS
    return None


def change_checker(fqn: str, values: dict[str, Any]):
    """The check a running node ``fqn`` makes of its parameters after a change (the same
    function its delta_ros.live_params uses): returns what its ``retune`` takes."""
    if fqn == PLANT:
        return plant_change
    plant_gain = values.get("nominal_plant_gain") or values.get("b0") or None
    return lambda candidate: checked_change(candidate, plant_gain)


def parameter_schedules(
    scenario: Scenario, parameters: dict[str, dict[str, Any]]
) -> dict[str, Schedule]:
    """The scenario's ``parameter_changes`` as one schedule per node, ``{step: {name: value}}``.

    A change at time_s takes effect at the first step k with k h >= time_s (delta_ros.schedule
    .step_at). Every change is checked as the node will check it: a node of the graph, a
    tunable parameter of that node, a value of the declared type in range, and the node's
    parameters after each step's changes valid (for a controller: the nominal loop predicted
    stable).

    Raises
    ------
    ConfigError
        Naming the change (its index in the scenario) and what is wrong.
    """
    h = scenario.control_period_s
    schedules: dict[str, Schedule] = {}
    for i, change in enumerate(scenario.parameter_changes):
        where = f"parameter_changes[{i}]"
        specs = _node_tables(change.node) if change.node in parameters else None
        if specs is None:
            raise ConfigError(
                f"{where}: node {brief_repr(change.node)} is not a node of the graph "
                f"(tunable nodes: {PLANT}, {', '.join(controller_fqn(j) for j in JOINTS)})"
            )
        spec = next((s for s in specs if s.name == change.parameter), None)
        tunable = sorted(s.name for s in specs if s.tunable)
        if spec is None or not spec.tunable:
            raise ConfigError(
                f"{where}: {brief_repr(change.parameter)} is not a tunable parameter of "
                f"{change.node}"
                f"; tunable: {tunable}"
            )
        value = change.value
        if isinstance(value, tuple):
            value = list(value)
        try:
            value = coerce_value(spec, value, where)
            step = step_at(change.time_s, h)
        except ValueError as error:
            raise ConfigError(str(error)) from None
        schedules.setdefault(change.node, {}).setdefault(step, {})[change.parameter] = value
    for fqn, schedule in schedules.items():
        schedules[fqn] = dict(sorted(schedule.items()))
        values = dict(parameters[fqn])
        check = change_checker(fqn, values)
        for step, changes in schedules[fqn].items():
            values.update(changes)
            try:
                check(dict(values))
            except ValueError as error:
                raise ConfigError(
                    f"parameter_changes: {fqn} at t = {step * h:g} s (step {step}): "
                    f"{' '.join(str(error).split())}"
                ) from None
    return schedules


def run_offline(
    scenario: Scenario,
    controller: str | None = None,
    parameters: dict[str, dict[str, Any]] | None = None,
    schedules: dict[str, Schedule] | None = None,
    command_delay_steps: int = 0,
) -> ClosedLoopResult:
    """The offline closed loop of the scenario, built from exactly the nodes' parameters.

    ``schedules`` (default: the scenario's ``parameter_schedules``) are applied at their steps
    as the nodes apply them: the plant's through ``Plant.retune``, a controller's through its
    ``retune``, before anything of that step is computed. The result lists them in
    ``parameter_changes``. ``command_delay_steps`` n delays every command by n samples
    (``delta_sim.closed_loop.run_closed_loop``): the model a realtime run across a link is set
    against.
    """
    parameters = parameters or node_parameters(scenario, controller)
    if schedules is None:
        schedules = parameter_schedules(scenario, parameters)
    return _offline_loop(
        parameters, schedules, scenario.control_period_s, scenario.duration_s, command_delay_steps
    )


def run_offline_record(record: RunRecord, command_delay_steps: int = 0) -> ClosedLoopResult:
    """The offline closed loop of a run's record alone (``delta_bag.run_record.RunRecord``,
    what the bring-up planned and the bag holds): the nodes' parameters as recorded, each node's
    ``parameter_schedule`` applied at its steps. Equals the graph's run of that record."""
    # each core takes its own table's parameters; the node's own (timeouts, the handshake,
    # realtime scheduling) do not change the physics or the control
    parameters = {
        fqn: {k: v for k, v in values.items() if k in {s.name for s in _node_tables(fqn) or ()}}
        for fqn, values in record.parameters.items()
    }
    schedules = {
        fqn: parse_schedule(values["parameter_schedule"], _node_tables(fqn) or ())
        for fqn, values in record.parameters.items()
        if values.get("parameter_schedule")
    }
    h = parameters[PLANT]["control_period_s"]
    return _offline_loop(parameters, schedules, h, record.duration_s, command_delay_steps)


def _offline_loop(
    parameters: Mapping[str, dict[str, Any]],
    schedules: Mapping[str, Schedule],
    h: float,
    duration_s: float,
    command_delay_steps: int,
) -> ClosedLoopResult:
    """The closed loop of ``parameters`` for ``duration_s``, ``schedules`` applied at their
    steps (period ``h`` s)."""
    setup = build_plant(parameters[PLANT])
    reference = build_reference(parameters[TRAJECTORY], check=False).reference
    controllers = [build_controller(parameters[controller_fqn(j)]) for j in JOINTS]
    targets = {PLANT: setup.plant.retune} | {
        controller_fqn(j): c.retune for j, c in zip(JOINTS, controllers)
    }
    current = {fqn: dict(parameters[fqn]) for fqn in schedules}
    checks = {fqn: change_checker(fqn, parameters[fqn]) for fqn in schedules}
    steps = sorted({step for schedule in schedules.values() for step in schedule})
    applied: list[dict[str, Any]] = []

    def on_step(k: int) -> None:
        if not steps or k != steps[0]:
            return
        steps.pop(0)
        for fqn, schedule in schedules.items():
            if k not in schedule:
                continue
            current[fqn].update(schedule[k])
            staged = checks[fqn](dict(current[fqn]))
            if fqn == PLANT:
                targets[fqn](*staged)
            else:
                targets[fqn](staged)
            applied.append({"step": k, "t_s": k * h, "node": fqn, "changes": dict(schedule[k])})

    result = run_closed_loop(
        setup.plant,
        controllers,
        reference,
        duration_s,
        x0=setup.x0,
        sensor=setup.sensor,
        on_step=on_step if steps else None,
        command_delay_steps=command_delay_steps,
    )
    result.parameter_changes = applied
    return result
