"""ros2 launch file of the node graph, for a real ROS 2 Jazzy installation.

    ros2 launch scripts/delta.launch.py scenario:=config/scenarios/figure8_triangle.yaml \
        [controller:=pid] [record:=true]

Starts the same nodes with the same parameters as scripts/bringup (both take them from
scripts/delta_compose.node_parameters): the plant, the trajectory node, one controller per joint
in /joint1../joint3 and, with record:=true, the recorder writing runs/NAME-CONTROLLER-TIME/. When
the plant finishes (or fails) the whole launch shuts down. DDS is kept on localhost.
"""

import sys
import time
from pathlib import Path

from launch import LaunchDescription
from launch.actions import (DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction,
                            RegisterEventHandler, SetEnvironmentVariable)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


from delta_bringup.compose import PLANT, TRAJECTORY, controller_fqn, node_parameters
from delta_sim.plant_setup import JOINTS
from delta_bringup.scenario import load_scenario

REPO = Path(__file__).resolve().parents[1]


def _nodes(context):
    scenario = load_scenario(LaunchConfiguration("scenario").perform(context))
    controller = LaunchConfiguration("controller").perform(context) or scenario.controller
    record = LaunchConfiguration("record").perform(context).lower() in ("true", "1", "yes")
    params = node_parameters(scenario, controller)
    params[PLANT].update(step_timeout_s=scenario.step_timeout_s, progress_period_s=1.0,
                         extra_subscribers=1 if record else 0, aux_subscribers=1 if record else 0)
    params[TRAJECTORY].update(expected_subscribers=3 + (1 if record else 0),
                              platform_subscribers=1 if record else 0)
    for joint in JOINTS:
        params[controller_fqn(joint)].update(extra_subscribers=1 if record else 0,
                                             eso_subscribers=1 if record else 0)
    params[TRAJECTORY].update(duration_s=scenario.duration_s)
    actions = []
    if record:
        bag = REPO / scenario.output_dir / (f"{scenario.name}-{controller}-"
                                            f"{time.strftime('%Y%m%dT%H%M%S')}") / \
            f"{scenario.name}-{controller}"
        bag.parent.mkdir(parents=True, exist_ok=True)
        actions.append(Node(package="delta_bag", executable="record", name="recorder",
                            parameters=[{"output": str(bag), "use_sim_time": True}],
                            output="screen"))
    for joint in JOINTS:
        actions.append(Node(package="delta_ladrc", executable="controller", name="controller",
                            namespace=f"/{joint}", parameters=[params[controller_fqn(joint)]],
                            output="screen"))
    actions.append(Node(package="delta_trajectory", executable="trajectory", name="trajectory",
                        parameters=[params[TRAJECTORY]], output="screen"))
    plant = Node(package="delta_sim", executable="plant", name="plant",
                 parameters=[params[PLANT]], output="screen")
    actions.append(plant)
    actions.append(RegisterEventHandler(OnProcessExit(target_action=plant, on_exit=_plant_exited)))
    return actions


def _plant_exited(event, context):
    """The run is over when the plant exits: report how, then shut the launch down."""
    outcome = "finished" if event.returncode == 0 else f"FAILED (exit code {event.returncode})"
    return [LogInfo(msg=f"plant {outcome}; shutting down"),
            EmitEvent(event=Shutdown(reason=f"plant {outcome}"))]


def generate_launch_description():
    return LaunchDescription([
        SetEnvironmentVariable("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"),
        DeclareLaunchArgument("scenario", default_value=str(
            REPO / "config" / "scenarios" / "figure8_triangle.yaml"),
            description="scenario file (config/scenarios/NAME.yaml)"),
        DeclareLaunchArgument("controller", default_value="",
                              description="ladrc | pid (default: the scenario's)"),
        DeclareLaunchArgument("record", default_value="true",
                              description="record every topic to a rosbag2 MCAP bag"),
        OpaqueFunction(function=_nodes),
    ])
