"""The plant's parameter table and its construction from parameter values.

The plant node declares ``PLANT_PARAMETERS`` as ROS parameters; the offline closed loop builds
the same plant from the same values with ``build_plant``. One table and one constructor for
both is what makes a lockstep run equal the offline run.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from delta_ros.param_spec import ParamSpec, resolve
from delta_sim.closed_loop import SensorModel
from delta_sim.disturbance import disturbance_from_config
from delta_sim.errors import ConfigError
from delta_sim.joints import JOINTS  # noqa: F401 - re-exported: the names in chain order
from delta_sim.params import RobotParams, load_robot_params
from delta_sim.plant import Plant

MAX_DISTURBANCE_NM = 1e4
"""Largest injected amplitude a running plant accepts [N m] (30x the torque limit)."""

PLANT_PARAMETERS = (
    ParamSpec(
        "robot_config", "", "robot parameter file (YAML, key robot:); empty: config/robot.yaml"
    ),
    ParamSpec(
        "payload_kg",
        -1.0,
        "payload the true robot carries (-1: robot.yaml's) [kg]",
        -1.0,
        1000.0,
        tunable=True,
    ),
    ParamSpec("mode", "lockstep", "time mode", choices=("lockstep", "realtime")),
    ParamSpec("control_period_s", 0.001, "control period h [s]", 1e-5, 0.1),
    ParamSpec("physics_substeps", 5, "RK4 substeps per control period [-]", 1, 1000),
    ParamSpec(
        "duration_s", 0.0, "simulated time to run, then exit 0; 0: until stopped [s]", 0.0, 1e6
    ),
    ParamSpec("initial_positions_rad", [0.0, 0.0, 0.0], "start joint angles, at rest [rad]"),
    ParamSpec(
        "disturbance_type",
        "none",
        "injected disturbance torque d(t)",
        choices=("none", "triangle", "step"),
        tunable=True,
    ),
    ParamSpec(
        "disturbance_amplitude_nm",
        [0.0, 0.0, 0.0],
        "disturbance amplitude per joint [N m]",
        tunable=True,
    ),
    ParamSpec(
        "disturbance_frequency_hz",
        1.0,
        "triangle-wave frequency [Hz]",
        0.0,
        1000.0,
        tunable=True,
    ),
    ParamSpec(
        "disturbance_phase_rad",
        [0.0, 0.0, 0.0],
        "triangle-wave phase per joint [rad]",
        tunable=True,
    ),
    ParamSpec(
        "disturbance_start_s", 0.0, "step disturbance start time [s]", 0.0, 1e6, tunable=True
    ),
    ParamSpec("sensor_noise_std_rad", 0.0, "joint-angle noise standard deviation [rad]", 0.0, 1.0),
    ParamSpec(
        "sensor_quantization_rad", 0.0, "joint-angle quantizer step (0: none) [rad]", 0.0, 1.0
    ),
    ParamSpec("sensor_seed", 0, "seed of the measurement noise [-]", 0, 2**31 - 1),
)


@dataclass(frozen=True)
class PlantSetup:
    """What a run needs from the plant's parameters."""

    robot: RobotParams  # the true robot (payload scaled)
    plant: Plant
    sensor: SensorModel
    x0: np.ndarray  # (6,) initial [q, qd]


def disturbance_config(values: Mapping[str, Any]) -> dict[str, Any]:
    """The disturbance mapping (delta_sim.disturbance) from the plant's flat parameters."""
    return {
        "type": values["disturbance_type"],
        "amplitude_nm": list(values["disturbance_amplitude_nm"]),
        "frequency_hz": values["disturbance_frequency_hz"],
        "phase_rad": list(values["disturbance_phase_rad"]),
        "start_s": values["disturbance_start_s"],
    }


def build_plant(values: Mapping[str, Any]) -> PlantSetup:
    """Build the plant from parameter values (missing ones take their defaults).

    Names that are not plant parameters are ignored (the node passes its own node-only
    parameters too; the node itself refuses unknown overrides at declaration).

    Raises
    ------
    ConfigError
        Value out of range, or a bad robot file, naming it.
    """
    values = resolve(
        PLANT_PARAMETERS,
        {k: v for k, v in values.items() if k in {s.name for s in PLANT_PARAMETERS}},
    )
    robot = load_robot_params(values["robot_config"] or None)
    if values["payload_kg"] >= 0.0:
        robot = robot.with_payload(values["payload_kg"])
    plant = Plant(
        robot,
        control_period_s=values["control_period_s"],
        substeps=values["physics_substeps"],
        disturbance=disturbance_from_config(disturbance_config(values)),
    )
    sensor = SensorModel(
        values["sensor_noise_std_rad"], values["sensor_quantization_rad"], values["sensor_seed"]
    )
    q0 = np.asarray(values["initial_positions_rad"], dtype=float)
    if q0.shape != (3,) or not np.all(np.isfinite(q0)):
        raise ConfigError(
            "parameter 'initial_positions_rad' must be 3 finite angles [rad], "
            f"got {values['initial_positions_rad']!r}"
        )
    return PlantSetup(robot, plant, sensor, np.concatenate([q0, np.zeros(3)]))


def plant_change(values: Mapping[str, Any]) -> tuple[RobotParams, Any]:
    """(robot, disturbance) a running plant switches to (``Plant.retune``) for ``values``, the
    plant's parameters after a change (payload, disturbance), checked as ``build_plant`` checks
    them at start.

    Raises
    ------
    ConfigError
        A value out of range or not valid for its disturbance, with a one-line reason.
    """
    for name in ("disturbance_amplitude_nm", "disturbance_phase_rad"):
        given = values.get(name, ())
        if not isinstance(given, (list, tuple)) or len(given) != 3:
            raise ConfigError(
                f"parameter '{name}' must be 3 numbers (one per joint), got {given!r}"
            )
    amplitude = np.asarray(values.get("disturbance_amplitude_nm"), dtype=float)
    if not np.all(np.abs(amplitude) <= MAX_DISTURBANCE_NM):
        raise ConfigError(
            f"parameter 'disturbance_amplitude_nm' = {amplitude.tolist()} out of range "
            f"[-{MAX_DISTURBANCE_NM:g}, {MAX_DISTURBANCE_NM:g}] N m"
        )
    setup = build_plant(values)
    return setup.robot, setup.plant.disturbance
