"""The trajectory node's parameter table and the joint reference it builds from it.

The trajectory node declares ``TRAJECTORY_PARAMETERS``; the offline closed loop builds the same
reference from the same values with ``build_reference``. Before anything runs, the reference is
checked for feasibility over ``check_duration_s`` (reachability, singularity margin, joint speed
and acceleration, truth-model torque against the robot's limit); an infeasible trajectory is
refused with the time, the point and the reason.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from delta_ros.param_spec import ParamSpec, resolve
from delta_sim.dynamics import TruthDynamics
from delta_sim.kinematics import DeltaKinematics
from delta_sim.params import RobotParams, load_robot_params
from delta_trajectory.config import TrajectorySpec, load_trajectory
from delta_trajectory.feasibility import FeasibilityReport, check_feasibility
from delta_trajectory.joint import JointReference

TRAJECTORY_PARAMETERS = (
    ParamSpec("robot_config", "", "robot parameter file; empty: config/robot.yaml"),
    ParamSpec("trajectories_config", "", "trajectory file; empty: config/trajectories.yaml"),
    ParamSpec("trajectory", "figure8", "name of the trajectory in the trajectories file"),
    ParamSpec(
        "entry_time_s",
        -1.0,
        "blend time from the start pose (-1: the file's value) [s]",
        -1.0,
        60.0,
    ),
    ParamSpec("control_period_s", 0.001, "reference sample time h [s]", 1e-5, 0.1),
    ParamSpec("check_duration_s", 10.0, "feasibility check horizon [s]", 0.0, 3600.0),
    ParamSpec(
        "payload_kg", -1.0, "payload for the torque check (-1: robot.yaml's) [kg]", -1.0, 1000.0
    ),
)


@dataclass(frozen=True)
class ReferenceSetup:
    """A checked joint reference and what it was built from."""

    spec: TrajectorySpec
    reference: JointReference
    kinematics: DeltaKinematics
    robot: RobotParams
    report: FeasibilityReport | None


def build_reference(values: Mapping[str, Any], check: bool = True) -> ReferenceSetup:
    """Build (and by default check) the joint reference described by ``values``.

    Names that are not trajectory parameters are ignored (the node refuses unknown overrides
    at declaration).

    Raises
    ------
    TrajectoryConfigError, InfeasibleTrajectoryError, ConfigError
        A bad parameter or file, or an infeasible trajectory (time, point, reason).
    """
    names = {s.name for s in TRAJECTORY_PARAMETERS}
    v = resolve(TRAJECTORY_PARAMETERS, {k: val for k, val in values.items() if k in names})
    robot = load_robot_params(v["robot_config"] or None)
    if v["payload_kg"] >= 0.0:
        robot = robot.with_payload(v["payload_kg"])
    kinematics = DeltaKinematics(robot)
    spec = load_trajectory(v["trajectory"], v["trajectories_config"] or None)
    entry = None if v["entry_time_s"] < 0 else v["entry_time_s"]
    reference = spec.joint_reference(kinematics, entry_time_s=entry)
    report = None
    if check and v["check_duration_s"] > 0:
        report = check_feasibility(
            reference,
            kinematics,
            TruthDynamics(robot),
            duration_s=v["check_duration_s"],
            dt_s=v["control_period_s"],
            torque_limit_nm=robot.torque_limit_nm,
        )
    return ReferenceSetup(spec, reference, kinematics, robot, report)
