"""ros2 launch file of the node graph, for a real ROS 2 Jazzy installation.

    ros2 launch delta_bringup delta.launch.py scenario:=figure8_triangle controller:=ladrc \
        mode:=lockstep duration:=2.0 record:=true

    ros2 launch delta_bringup delta.launch.py \
        controller_command:="python3 examples/pd_controller.py --joint {joint}"
    ros2 launch delta_bringup delta.launch.py controller:=external   # you start the controllers

Starts the processes of ``delta_bringup.plan.plan_graph``, exactly those ``scripts/bringup``
starts, with the same parameter files: the recorder (record:=true), the controllers (ours, one
per joint in /joint1../joint3; a user's command; none with controller:=external;
docs/controller_interface.md), the trajectory node and the plant. The run directory is the
bring-up's (delta_bag.run_record.RunLayout):
RUN_DIR/params/ (one ros__parameters file per node), RUN_DIR/logs/ (each node's ROS log, through
ROS_LOG_DIR) and the bag RUN_DIR/NAME-CONTROLLER/. When the plant finishes (or fails) the other
nodes get a moment to deliver the last step's messages to the recorder, then the launch shuts
down. On a terminal Ctrl-C every node stops cleanly (exit 0) and the recorder closes its bag.
DDS is kept on localhost.

Exit status: Jazzy's launch ends with 0 whatever its processes' exit codes, and non-zero (1)
only when an action or event handler raises. So when the plant, or any other node, exits with a
non-zero code, the verdict is printed (``[delta] VERDICT: plant exit code 5: stale_command
...``) and, once the drain is over, an action raises: ``ros2 launch`` then ends with exit code
1. Launch cannot carry the node's own code (5 here): the printed verdict gives it, and
docs/verdicts.md lists them. The verdict is the first non-zero exit; the nodes that exit after
it, stopped by the shutdown it began, are named on ``[delta] after the verdict:`` lines.
"""

import time
from pathlib import Path

from launch import LaunchDescription
from launch.actions import (
    DeclareLaunchArgument,
    EmitEvent,
    ExecuteProcess,
    LogInfo,
    OpaqueFunction,
    RegisterEventHandler,
    SetEnvironmentVariable,
    TimerAction,
)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from delta_bag.run_record import RunLayout
from delta_bringup.controllers import ControllerSpec
from delta_bringup.plan import plan_graph, write_plan_files
from delta_bringup.scenario import load_scenario
from delta_protocol.exit_codes import FirstExit

# After the plant exits: time for the controllers' answers to its last state to reach the
# recorder before every node is stopped (scripts/bringup stops the recorder last instead).
DRAIN_S = 1.0


def _truthy(text: str) -> bool:
    return text.strip().lower() in ("true", "1", "yes", "on")


def _nodes(context):
    def arg(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    duration = arg("duration")
    command = arg("controller_command")
    if command and arg("controller"):
        raise ValueError("controller and controller_command: give one of them")
    spec = (
        ControllerSpec.parse(command or arg("controller")) if command or arg("controller") else None
    )
    scenario = load_scenario(
        arg("scenario"),
        controller=spec.label if spec is not None and spec.kind == "ours" else None,
        mode=arg("mode") or None,
        duration_s=float(duration) if duration else None,
    )
    spec = spec or ControllerSpec.parse(scenario.controller)
    controller = spec.label
    layout = (
        RunLayout(Path(arg("run_dir")).resolve())
        if arg("run_dir")
        else RunLayout.timestamped(
            Path(scenario.output_dir).resolve(),
            scenario.name,
            controller,
            time.strftime("%Y%m%dT%H%M%S"),
        )
    )
    run_dir = layout.run_dir
    plan = plan_graph(scenario, spec, run_dir, record=_truthy(arg("record")))
    write_plan_files(plan)
    logs = layout.logs_dir
    logs.mkdir(parents=True, exist_ok=True)
    actions = [
        LogInfo(
            msg=f"{scenario.name}: {controller}, {scenario.mode}, "
            f"{scenario.duration_s:g} s; run directory {run_dir}"
        )
    ]
    if spec.kind == "external":
        actions.append(
            LogInfo(
                msg="external controllers: start /joint1/controller, /joint2/controller, "
                f"/joint3/controller (parameters: {layout.params_dir}/jointN_controller.yaml)"
            )
        )
    plant = None
    verdict = FirstExit()
    for node in plan.nodes:
        env = {"ROS_LOG_DIR": str(logs / node.name)}
        if node.command:  # a user's controller: its own command line, judged as ours are
            action = ExecuteProcess(
                cmd=list(node.command), output="screen", additional_env=env, name=node.name
            )
            actions.append(action)
            actions.append(
                RegisterEventHandler(
                    OnProcessExit(target_action=action, on_exit=_node_exited(node.name, verdict))
                )
            )
            continue
        action = Node(
            package=node.package,
            executable=node.executable,
            arguments=[*node.args, "--ros-args", *node.ros_args],
            output="screen",
            additional_env=env,
        )
        actions.append(action)
        if node.name == "plant":
            plant = action
        else:
            actions.append(
                RegisterEventHandler(
                    OnProcessExit(target_action=action, on_exit=_node_exited(node.name, verdict))
                )
            )
    plant_exit = OnProcessExit(target_action=plant, on_exit=_plant_exited(verdict))
    actions.append(RegisterEventHandler(plant_exit))
    return actions


class RunFailed(RuntimeError):
    """Raised by an action so that ``ros2 launch`` ends non-zero (see the module docstring)."""


def _fail(verdict: str):
    def raise_(_context):
        raise RunFailed(verdict)

    return OpaqueFunction(function=raise_)


def _plant_exited(verdict: FirstExit):
    """The run is over when the plant exits: report how, then shut the launch down (and make
    the launch fail if the plant did)."""

    def on_exit(event, context):
        if event.returncode == 0:
            return [
                LogInfo(msg=f"plant finished; stopping the other nodes in {DRAIN_S:g} s"),
                TimerAction(
                    period=DRAIN_S, actions=[EmitEvent(event=Shutdown(reason="plant finished"))]
                ),
            ]
        line, first = verdict.judge("plant", event.returncode)
        if not first:
            return [LogInfo(msg=line)]
        return [
            LogInfo(msg=f"{line}; stopping the other nodes in {DRAIN_S:g} s"),
            TimerAction(period=DRAIN_S, actions=[_fail(verdict.given)]),
        ]

    return on_exit


def _node_exited(name: str, verdict: FirstExit):
    """A node other than the plant exited: the first non-zero code fails the launch, with its
    verdict."""

    def on_exit(event, context):
        if event.returncode == 0:
            return None
        line, first = verdict.judge(name, event.returncode)
        return [LogInfo(msg=line), _fail(verdict.given)] if first else [LogInfo(msg=line)]

    return on_exit


def generate_launch_description():
    return LaunchDescription(
        [
            SetEnvironmentVariable("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"),
            DeclareLaunchArgument(
                "scenario",
                default_value="figure8_triangle",
                description="scenario: a name of config/scenarios/ (figure8_triangle, circle, ...) "
                "or the path of a scenario file",
            ),
            DeclareLaunchArgument(
                "controller",
                default_value="",
                description="joint controller: ladrc, pid, external (you start the "
                "/jointN/controller nodes) or NAME=CMD (empty: the scenario's)",
            ),
            DeclareLaunchArgument(
                "controller_command",
                default_value="",
                description="your controller's command, with {joint} (started once per joint) "
                "or {joints} (once for all); see docs/controller_interface.md",
            ),
            DeclareLaunchArgument(
                "mode",
                default_value="",
                description="time mode, lockstep or realtime (empty: the scenario's)",
            ),
            DeclareLaunchArgument(
                "duration",
                default_value="",
                description="simulated seconds to run (empty: the scenario's duration_s)",
            ),
            DeclareLaunchArgument(
                "record",
                default_value="true",
                description="record every topic to a rosbag2 MCAP bag in the run directory",
            ),
            DeclareLaunchArgument(
                "run_dir",
                default_value="",
                description="run directory for params/, logs/ and the bag (empty: "
                "OUTPUT_DIR/NAME-CONTROLLER-TIME under the current directory)",
            ),
            OpaqueFunction(function=_nodes),
        ]
    )
