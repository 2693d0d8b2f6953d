"""A run's plan: its record first, then the processes that carry it out, then their files.

``plan_graph`` is pure (it writes nothing). It composes the run's record once
(:class:`delta_bag.run_record.RunRecord`: the scenario, every node's final parameters, who
controls each joint, the execution options, the run directory) and derives from that record
alone the node processes to start (:class:`NodeLaunch`, in start order, the plant last) and the
parameter files they read (:attr:`GraphPlan.files`). ``write_plan_files`` writes those files;
``delta_bringup.graph.run_graph`` and ``launch/delta.launch.py`` both call it, then start
exactly ``GraphPlan.nodes``. The recorder is given the record whole and stores it in the bag.

The run's one handshake value is ``listeners`` (``delta_ros.participants``): the recorder, when
recording, plus any further listener a caller names (a test's probe). It is a parameter of the
plant, the trajectory node and our controllers, and the plant, told of every node, skips its
discovery wait (``discovery_s`` = 0).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from delta_bag.run_record import JointController, RunLayout, RunRecord
from delta_bringup.compose import (
    PLANT,
    TRAJECTORY,
    controller_fqn,
    node_parameters,
    parameter_schedules,
)
from delta_bringup.controllers import ControllerSpec, given_parameters
from delta_bringup.errors import ConfigError
from delta_bringup.processes import write_node_blocks
from delta_bringup.scenario import Scenario
from delta_protocol.names import CONTROLLER_INTERFACE_VERSION, CONTROLLER_NAME, RECORDER
from delta_ros.execution import ExecutionOptions
from delta_ros.schedule import format_schedule
from delta_sim.plant_setup import JOINTS

EXTERNAL_STARTUP_TIMEOUT_S = 600.0
"""How long the plant waits for controllers the user starts by hand (--controller external) [s]."""
PLANT_PRIORITY = 80
CONTROLLER_PRIORITY = 70
RECORDER_PRIORITY = 65
TRAJECTORY_PRIORITY = 60
"""SCHED_FIFO priorities of a realtime run (``delta_ros.realtime``): the plant's period first;
the recorder above the trajectory node, whose look-ahead at the start would starve it."""


@dataclass(frozen=True)
class NodeLaunch:
    """One node process of the graph, as ``ros2 run PACKAGE EXECUTABLE --ros-args ...`` starts
    it."""

    name: str  # process name: its log is logs/NAME.log
    package: str
    executable: str
    ros_args: tuple[str, ...]  # after --ros-args: remaps, --params-file, -p overrides
    cpus: frozenset[int] | None = None
    niceness: int | None = None
    args: tuple[str, ...] = ()  # before --ros-args
    command: tuple[str, ...] = ()  # a user's controller: this command line, instead of ros2 run
    fifo_priority: int | None = None  # SCHED_FIFO set from outside (a user's realtime controller)


@dataclass(frozen=True)
class GraphPlan:
    """The node processes of one run, in start order (the plant last), and where things go."""

    controller: str  # the controllers' label
    run_dir: Path
    bag_dir: Path | None
    nodes: tuple[NodeLaunch, ...]
    options: ExecutionOptions = field(default_factory=ExecutionOptions)  # what built it
    spec: ControllerSpec | None = None
    record: RunRecord | None = None
    files: Mapping[Path, Mapping[str, Mapping[str, Any]]] = field(default_factory=dict)
    """Parameter files to write before starting: path -> {node name: parameters}."""


def run_parameters(scenario: Scenario, controller: str | None = None) -> dict[str, dict]:
    """Every node's parameters for a run of ``scenario``, by fully qualified name: the composed
    ones (``delta_bringup.compose.node_parameters``), each node's scheduled changes, the plant's
    step timeout and progress period, the trajectory node's end. What config/node_defaults.yaml
    holds for the default scenario (delta_bringup.node_defaults)."""
    params = node_parameters(scenario, controller or scenario.controller)
    # each node applies its own scheduled changes at their steps (see delta_bringup.compose)
    for name, schedule in parameter_schedules(scenario, params).items():
        params[name]["parameter_schedule"] = format_schedule(schedule)
    params[PLANT].update(step_timeout_s=scenario.step_timeout_s, progress_period_s=1.0)
    params[TRAJECTORY].update(duration_s=scenario.duration_s)
    return params


def plan_graph(
    scenario: Scenario,
    controller: str | ControllerSpec | None,
    run_dir: Path,
    record: bool | None = None,
    plant_overrides: dict | None = None,
    node_overrides: dict[str, dict] | None = None,
    options: ExecutionOptions | None = None,
    live: bool = False,
    listeners: int = 0,
) -> GraphPlan:
    """The plan of one run of ``scenario``: its record, its processes, their files.

    Parameters
    ----------
    controller
        A :class:`ControllerSpec` or its text (ladrc, pid, external, NAME=CMD, CMD); None: the
        scenario's.
    record
        Start a recorder (None: the scenario's ``record``).
    plant_overrides, node_overrides
        Parameters changed after composition (the plant's; any node's by name).
    options
        How the processes run (default ``scenario.execution``): composition, CPU pinning,
        realtime scheduling, the trajectory node's niceness here; the node-level fields go to
        every node as command-line arguments (``ExecutionOptions.node_arguments``).
    live
        Add the live view (best-effort subscriptions: the plant does not wait for it).
    listeners
        Listeners besides the recorder that every node must wait for (a test's probe).
    """
    options = _effective_options(scenario, options)
    spec = (
        controller
        if isinstance(controller, ControllerSpec)
        else ControllerSpec.parse(controller or scenario.controller)
    )
    recording = scenario.record if record is None else record
    layout = RunLayout(run_dir)
    run_record = compose_record(
        scenario,
        spec,
        layout,
        options,
        listeners + int(recording),
        plant_overrides or {},
        node_overrides or {},
    )
    files = {
        layout.params_file(name): {name: values} for name, values in run_record.parameters.items()
    }
    if spec.kind == "external" or (spec.kind == "command" and spec.per_joint):
        # a file per joint, read by one node: its block also under the bare node name, where
        # client libraries such as rclnodejs look (rclpy and rclcpp take the full name)
        for joint in JOINTS:
            fqn = controller_fqn(joint)
            files[layout.params_file(fqn)][CONTROLLER_NAME] = run_record.parameters[fqn]
    bag_dir = layout.bag_dir(scenario.name, spec.label) if recording else None
    nodes = launch_nodes(run_record, spec, options, layout, bag_dir, live)
    if recording:
        recorder = {
            **_realtime_parameters(RECORDER_PRIORITY, scenario.mode, options),
            **(node_overrides or {}).get(RECORDER, {}),
            "run_record": run_record.to_json(),
        }
        files[layout.params_file(RECORDER)] = {RECORDER: recorder}
    return GraphPlan(
        controller=spec.label,
        run_dir=layout.run_dir,
        bag_dir=bag_dir,
        nodes=nodes,
        options=options,
        spec=spec,
        record=run_record,
        files=files,
    )


def write_plan_files(plan: GraphPlan) -> None:
    """Write the plan's parameter files; one that cannot be written (a full disk, a read-only
    run directory) is a ConfigError of one line naming it."""
    for path, blocks in plan.files.items():
        try:
            write_node_blocks(path, blocks)
        except OSError as error:
            raise ConfigError(
                f"cannot write the parameter file {path}: {error.strerror or error}"
            ) from None


def _realtime_scheduled(mode: str, options: ExecutionOptions) -> bool:
    """Whether a run in ``mode`` asks for SCHED_FIFO (``ExecutionOptions.realtime_scheduling``)."""
    return mode == "realtime" and options.realtime_scheduling


def _realtime_parameters(priority: int, mode: str, options: ExecutionOptions) -> dict:
    """A node's ``realtime_priority`` and ``lock_memory`` (``delta_ros.realtime``) for a run in
    ``mode``: none unless it is scheduled as realtime."""
    if not _realtime_scheduled(mode, options):
        return {}
    return {"realtime_priority": priority, "lock_memory": True}


def _effective_options(scenario: Scenario, options: ExecutionOptions | None) -> ExecutionOptions:
    """``options`` (default the scenario's); controllers a network link puts on the other host
    run as processes of their own, as ``network.remote`` names them."""
    options = scenario.execution if options is None else options
    if (
        options.composed_controllers
        and scenario.network is not None
        and any(name.endswith("_controller") for name in scenario.network.remote)
    ):
        options = replace(options, composed_controllers=False)
    return options


def compose_record(
    scenario: Scenario,
    spec: ControllerSpec,
    layout: RunLayout,
    options: ExecutionOptions,
    listeners: int,
    plant_overrides: Mapping[str, Any],
    node_overrides: Mapping[str, Mapping[str, Any]],
) -> RunRecord:
    """The run's record: every node's final parameters (composed, then the realtime
    scheduling, the handshake, the overrides), who controls each joint, the options."""
    ours = spec.kind == "ours"
    # an outside controller is given what the contract says (delta_bringup.controllers), taken
    # from our controllers' composition (b0 of the nominal model, h, the torque limit)
    params = run_parameters(scenario, spec.label if ours else "ladrc")
    ours_names = [PLANT, TRAJECTORY] + [controller_fqn(j) for j in JOINTS if ours]
    for joint in () if ours else JOINTS:
        fqn = controller_fqn(joint)
        if "parameter_schedule" in params[fqn]:
            raise ConfigError(
                f"scenario {scenario.name}: parameter_changes of {fqn} need our "
                f"controller; {spec.label} is not ours (drop them or run ladrc/pid)"
            )
        params[fqn] = given_parameters(params[fqn])
    priorities = {PLANT: PLANT_PRIORITY, TRAJECTORY: TRAJECTORY_PRIORITY}
    for name in ours_names:
        params[name]["listeners"] = listeners
        priority = priorities.get(name, CONTROLLER_PRIORITY)
        params[name].update(_realtime_parameters(priority, scenario.mode, options))
    params[PLANT]["discovery_s"] = 0.0  # the plant is told of every listener
    if spec.kind == "external":
        params[PLANT].update(startup_timeout_s=EXTERNAL_STARTUP_TIMEOUT_S)
    params[PLANT].update(plant_overrides)
    for name, overrides in node_overrides.items():
        if name in params:
            params[name].update(overrides)
    commands = _controller_commands(spec, layout)
    return RunRecord(
        controller_interface_version=CONTROLLER_INTERFACE_VERSION,
        scenario=scenario.name,
        mode=scenario.mode,
        duration_s=scenario.duration_s,
        controllers={
            joint: JointController(
                label=spec.label,
                kind=spec.kind,
                node=controller_fqn(joint),
                command=commands.get(joint, ()),
                package="delta_ladrc" if ours else "",
                executable=("controllers" if options.composed_controllers else "controller")
                if ours
                else "",
            )
            for joint in JOINTS
        },
        parameters=params,
        options=options.to_dict(),
        run_dir=str(layout.run_dir.resolve()),
    )


def _controller_commands(spec: ControllerSpec, layout: RunLayout) -> dict[str, tuple[str, ...]]:
    """A user's controller command (``spec.kind == "command"``): its command line per joint,
    one process per joint or one for all three."""
    if spec.kind != "command":
        return {}
    groups = [[joint] for joint in JOINTS] if spec.per_joint else [list(JOINTS)]
    commands = {}
    for group in groups:
        argv = spec.argv(group, [layout.params_file(controller_fqn(j)) for j in group])
        commands |= {joint: tuple(argv) for joint in group}
    return commands


def launch_nodes(
    record: RunRecord,
    spec: ControllerSpec,
    options: ExecutionOptions,
    layout: RunLayout,
    bag_dir: Path | None,
    live: bool,
) -> tuple[NodeLaunch, ...]:
    """The processes that carry out ``record``, in start order: the recorder, the controllers
    (a user's commands, ours composed or one process each, none when external), the live view,
    the trajectory node, the plant last."""
    pinning = cpu_plan(pinning=options.cpu_pinning)
    node_args = options.node_arguments()

    def params_file(name: str) -> tuple[str, str]:
        return ("--params-file", str(layout.params_file(name)))

    def cpus_of(*names: str) -> frozenset[int] | None:
        cpus = set().union(*(pinning.get(name, set()) for name in names))
        return frozenset(cpus) if cpus else None

    nodes = []
    if bag_dir is not None:
        nodes.append(
            NodeLaunch(
                "recorder",
                "delta_bag",
                "record",
                (*params_file(RECORDER), "-p", f"output:={bag_dir}", "-p", "use_sim_time:=true"),
                args=node_args,
            )
        )
    fifo = CONTROLLER_PRIORITY if _realtime_scheduled(record.mode, options) else None
    seen: set[tuple[str, ...]] = set()
    for joint, controller in record.controllers.items() if spec.kind == "command" else ():
        if controller.command in seen:
            continue  # one process for every joint
        seen.add(controller.command)
        group = [j for j, c in record.controllers.items() if c.command == controller.command]
        nodes.append(
            NodeLaunch(
                f"{joint}_controller" if len(group) == 1 else "controllers",
                "",
                "",
                (),
                cpus=cpus_of(*(f"{j}_controller" for j in group)),
                command=controller.command,
                fifo_priority=fifo,  # the priority ours ask for themselves, given from outside
            )
        )
    if live:  # best-effort sampled subscriptions: the plant does not wait for it
        nodes.append(NodeLaunch("live_view", "delta_description", "live_view", ()))
    if spec.kind == "ours" and options.composed_controllers:
        nodes.append(
            NodeLaunch(
                "controllers",
                "delta_ladrc",
                "controllers",
                tuple(arg for j in JOINTS for arg in params_file(controller_fqn(j))),
                cpus=cpus_of(*(f"{j}_controller" for j in JOINTS)),
                args=(*JOINTS, *node_args),
            )
        )
    for joint in JOINTS if spec.kind == "ours" and not options.composed_controllers else ():
        nodes.append(
            NodeLaunch(
                f"{joint}_controller",
                "delta_ladrc",
                "controller",
                ("-r", f"__ns:=/{joint}", *params_file(controller_fqn(joint))),
                cpus=cpus_of(f"{joint}_controller"),
                args=node_args,
            )
        )
    # The trajectory node works one step ahead of the plant, off the critical path: it can
    # yield the CPU to the plant and the controllers (scripts/bench_graph measures this).
    nodes.append(
        NodeLaunch(
            "trajectory",
            "delta_trajectory",
            "trajectory",
            params_file(TRAJECTORY),
            niceness=options.trajectory_niceness,
            args=node_args,
        )
    )
    nodes.append(
        NodeLaunch(
            "plant", "delta_sim", "plant", params_file(PLANT), cpus=cpus_of("plant"), args=node_args
        )
    )
    return tuple(nodes)


def cpu_plan(available: set[int] | None = None, pinning: bool = True) -> dict[str, set[int]]:
    """CPUs to pin the plant and the controllers to (``pinning=False``, the option
    ``ExecutionOptions.cpu_pinning``: none).

    The plant and the controllers take turns on the lockstep critical path (the plant waits for
    the efforts, the controllers for the state), so the plant gets one CPU and the controllers
    the others (docs/performance.md has the measurement). The trajectory node and the recorder
    stay free.
    """
    cpus = sorted(available if available is not None else os.sched_getaffinity(0))
    if not pinning or len(cpus) < 2:
        return {}
    plan = {"plant": {cpus[0]}}
    rest = cpus[1:]
    for i, joint in enumerate(JOINTS):
        plan[f"{joint}_controller"] = {rest[i]} if len(rest) >= len(JOINTS) else set(rest)
    return plan
