"""Bring-up of the node graph for one scenario: every node its own process, as `ros2 run` starts it.

``plan_graph`` writes one ros__parameters file per node (``delta_bringup.compose``) into
RUN_DIR/params/ and lists the node processes: the plant, the trajectory node, three controllers
(namespaces /joint1../joint3) and, when recording, the recorder. ``run_graph`` starts them from
the colcon install, relays the plant's progress, and stops everything cleanly at the end
(SIGINT, escalating to SIGTERM and SIGKILL), or as soon as any node fails, naming it. Used by
scripts/bringup, scripts/experiment, scripts/demo and the ROS tests; ``launch/delta.launch.py``
starts the same plan under ``ros2 launch``.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import sys
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from delta_bringup.compose import (
    PLANT,
    TRAJECTORY,
    controller_fqn,
    node_parameters,
    parameter_schedules,
)
from delta_bringup.errors import ConfigError
from delta_bringup.floor import cpu_times, measure_floor, steal_fraction
from delta_bringup.netns import EmulatedLink, link_environment, remote_names
from delta_bringup.processes import NodeProcesses, lease_domain_id, write_params_file
from delta_bringup.scenario import Scenario
from delta_ros.exit_codes import EXIT_INTRUDER, EXIT_INVALID
from delta_ros.schedule import format_schedule
from delta_sim.plant_setup import JOINTS

_LOG_STAMP = re.compile(r"\[(\d+\.\d+)\]")  # an rcutils log line's wall-clock stamp
_PROGRESS = re.compile(r"progress: (.*)$")


@dataclass
class GraphRun:
    """Outcome of one bring-up."""

    returncode: int  # 0: every node finished cleanly
    run_dir: Path
    bag_dir: Path | None
    exit_codes: dict[str, int | None] = field(default_factory=dict)
    failure: str = ""  # what went wrong, naming the node
    logs: str = ""  # on failure: the log tails of the failed nodes
    wall_s: float = 0.0
    startup_s: float | None = None  # first node started -> the plant's step 0 (its log stamp)
    network: dict | None = None  # across an emulated link: its description, counters, delays
    host: dict | None = None  # realtime: the machine's floor before the run, steal during it


def run_graph(
    scenario: Scenario,
    controller: str | None,
    run_dir: Path,
    record: bool | None = None,
    env: dict[str, str] | None = None,
    say: Callable[[str], None] = print,
    plant_overrides: dict | None = None,
    node_overrides: dict[str, dict] | None = None,
    timeout_s: float | None = None,
    stop: threading.Event | None = None,
) -> GraphRun:
    """Run ``scenario`` through the node graph; returns when the run is over and all nodes stopped.

    The graph runs on ``env``'s ROS_DOMAIN_ID if it has one, else on a leased free one.
    ``plant_overrides`` / ``node_overrides`` (by node name) change node parameters after they
    were composed from the scenario (tests use them, e.g. a short step timeout). Setting
    ``stop`` ends the run early (as Ctrl-C does), from another thread.
    """
    env = dict(os.environ if env is None else env)
    pinned = bool(env.get("ROS_DOMAIN_ID"))
    with contextlib.nullcontext() if pinned else lease_domain_id() as domain:
        if not pinned:
            env["ROS_DOMAIN_ID"] = str(domain)
        return _run_graph(
            scenario,
            controller,
            run_dir,
            record,
            env,
            say,
            plant_overrides,
            node_overrides,
            timeout_s,
            stop,
        )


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


@dataclass(frozen=True)
class GraphPlan:
    """The node processes of one run, in start order (the plant last), and where things go."""

    controller: str
    run_dir: Path
    bag_dir: Path | None
    nodes: tuple[NodeLaunch, ...]


def plan_graph(
    scenario: Scenario,
    controller: str | None,
    run_dir: Path,
    record: bool | None = None,
    plant_overrides: dict | None = None,
    node_overrides: dict[str, dict] | None = None,
    env: Mapping[str, str] | None = None,
) -> GraphPlan:
    """Compose the node parameters of ``scenario``, write them to ``run_dir/params/``, and return
    the processes to start: the recorder (when recording), three controllers, the trajectory
    node, the plant. ``run_graph`` and ``launch/delta.launch.py`` both start exactly these."""
    controller = controller or scenario.controller
    record = scenario.record if record is None else record
    run_dir = Path(run_dir)
    params = node_parameters(scenario, controller)
    # each node applies its own scheduled changes at their steps (see delta_bringup.compose)
    for name, schedule in parameter_schedules(scenario, params).items():
        params[name]["parameter_schedule"] = format_schedule(schedule)
    params[PLANT].update(step_timeout_s=scenario.step_timeout_s, progress_period_s=1.0)
    params[TRAJECTORY].update(duration_s=scenario.duration_s)
    env = os.environ if env is None else env
    if scenario.mode == "realtime" and realtime_scheduling(env):
        params[PLANT].update(realtime_priority=PLANT_PRIORITY, lock_memory=True)
        params[TRAJECTORY].update(realtime_priority=TRAJECTORY_PRIORITY, lock_memory=True)
        for joint in JOINTS:
            params[controller_fqn(joint)].update(
                realtime_priority=CONTROLLER_PRIORITY, lock_memory=True
            )
    params[PLANT].update(plant_overrides or {})
    for name, overrides in (node_overrides or {}).items():
        params[name].update(overrides)
    # What depends on the recorder goes on the command line, not into the parameter files, so
    # that the files repeat the run node by node with or without a recorder.
    recorders = 1 if record else 0

    def extra(name: str, key: str = "extra_subscribers") -> list[str]:
        return ["-p", f"{key}:={params[name].pop(key, 0) + recorders}"]

    plant_extra = extra(PLANT) + ["-p", f"aux_subscribers:={recorders}"]
    controller_extra = {
        joint: extra(controller_fqn(joint)) + extra(controller_fqn(joint), "eso_subscribers")
        for joint in JOINTS
    }
    trajectory_extra = [
        "-p",
        f"expected_subscribers:={3 + recorders}",
        "-p",
        f"platform_subscribers:={recorders}",
    ]
    files = {
        name: write_params_file(
            run_dir / "params" / (name.strip("/").replace("/", "_") + ".yaml"), name, values
        )
        for name, values in params.items()
    }
    bag_dir = run_dir / f"{scenario.name}-{controller}" if record else None
    pinning = cpu_plan(env=env)
    nodes = []
    if record:
        nodes.append(
            NodeLaunch(
                "recorder",
                "delta_bag",
                "record",
                ("-p", f"output:={bag_dir}", "-p", "use_sim_time:=true"),
            )
        )
    if composed_controllers(env):
        cpus = set().union(*(pinning.get(f"{joint}_controller", set()) for joint in JOINTS))
        overrides = controller_extra[JOINTS[0]]  # -p applies to every node of the process
        if any(controller_extra[joint] != overrides for joint in JOINTS):
            raise ConfigError(
                "composed controllers take one set of command-line overrides: "
                f"{ {joint: controller_extra[joint] for joint in JOINTS} } differ"
            )
        nodes.append(
            NodeLaunch(
                "controllers",
                "delta_ladrc",
                "controllers",
                tuple(
                    arg
                    for joint in JOINTS
                    for arg in ("--params-file", str(files[controller_fqn(joint)]))
                )
                + tuple(overrides),
                cpus=frozenset(cpus) if cpus else None,
                args=tuple(JOINTS),
            )
        )
    for joint in JOINTS if not composed_controllers(env) else ():
        cpus = pinning.get(f"{joint}_controller")
        nodes.append(
            NodeLaunch(
                f"{joint}_controller",
                "delta_ladrc",
                "controller",
                (
                    "-r",
                    f"__ns:=/{joint}",
                    "--params-file",
                    str(files[controller_fqn(joint)]),
                    *controller_extra[joint],
                ),
                cpus=frozenset(cpus) if cpus else None,
            )
        )
    # The trajectory node works one step ahead of the plant, off the critical path: it can
    # yield the CPU to the plant and the controllers (scripts/bench_graph measures this).
    nodes.append(
        NodeLaunch(
            "trajectory",
            "delta_trajectory",
            "trajectory",
            ("--params-file", str(files[TRAJECTORY]), *trajectory_extra),
            niceness=int(env.get("DELTA_TRAJECTORY_NICE", "5")),
        )
    )
    cpus = pinning.get("plant")
    nodes.append(
        NodeLaunch(
            "plant",
            "delta_sim",
            "plant",
            ("--params-file", str(files[PLANT]), *plant_extra),
            cpus=frozenset(cpus) if cpus else None,
        )
    )
    return GraphPlan(controller=controller, run_dir=run_dir, bag_dir=bag_dir, nodes=tuple(nodes))


def _run_graph(
    scenario,
    controller,
    run_dir,
    record,
    env,
    say,
    plant_overrides,
    node_overrides,
    timeout_s,
    stop,
) -> GraphRun:
    plan = plan_graph(scenario, controller, run_dir, record, plant_overrides, node_overrides, env)
    controller, run_dir, bag_dir = plan.controller, plan.run_dir, plan.bag_dir
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    started = time.monotonic()
    started_wall = time.time()
    result = GraphRun(returncode=1, run_dir=run_dir, bag_dir=bag_dir)
    if scenario.mode == "realtime" and scenario.network is None:
        result.host = _probe_host(scenario, env, say)
    host_cpu = cpu_times()
    limit = timeout_s if timeout_s is not None else 120.0 + 200.0 * scenario.duration_s
    link_context = (
        EmulatedLink(scenario.network, run_dir / "network")
        if scenario.network is not None
        else contextlib.nullcontext()
    )
    if scenario.network is not None:
        remote_names(scenario.network, [node.name for node in plan.nodes])
    with link_context as link, NodeProcesses(run_dir / "logs", env=env) as nodes:
        for node in plan.nodes:
            prefix, node_env = link_environment(link, node.name, {})
            process = nodes.start(
                node.name,
                node.package,
                node.executable,
                args=list(node.args),
                ros_args=list(node.ros_args),
                cpus=set(node.cpus) if node.cpus else None,
                niceness=node.niceness or 0,
                prefix=prefix,
                extra_env=node_env,
            )
        if link is not None:
            say(f"[bringup] network: {link.describe()}")
        plant = process
        say(
            f"[bringup] {scenario.name}: {controller}, {scenario.mode}, {scenario.duration_s:g} s; "
            f"{len(nodes.processes)} nodes started "
            f"(ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID', '0')}), "
            f"logs in {run_dir / 'logs'}"
        )
        seen = 0
        connected = False
        interrupted = False

        def interrupt(signum, frame):
            raise KeyboardInterrupt

        previous = (
            {sig: signal.signal(sig, interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
            if threading.current_thread() is threading.main_thread()
            else {}
        )
        try:
            while True:
                time.sleep(0.2)
                lines = plant.log_path.read_text(errors="replace").splitlines()
                for line in lines[seen:]:
                    if not connected and "all participants connected" in line:
                        connected = True
                        stamp = _LOG_STAMP.search(line)
                        if stamp:
                            result.startup_s = float(stamp.group(1)) - started_wall
                        say(
                            "[bringup] graph connected"
                            + (f" {result.startup_s:.2f} s after start" if stamp else "")
                            + "; running"
                        )
                    match = _PROGRESS.search(line)
                    if match:
                        say(f"[bringup] {match.group(1)}")
                seen = len(lines)
                failed = [p for p in nodes.failed() if p is not plant]
                if failed:
                    result.failure = ", ".join(
                        f"{p.name} exited with code {p.returncode}{_verdict(p.log_path)}"
                        for p in failed
                    )
                    break
                if plant.returncode is not None:
                    if plant.returncode != 0:
                        result.failure = f"plant exited with code {plant.returncode}" + (
                            _verdict(plant.log_path)
                        )
                    break
                early = [p for p in nodes.processes if p.returncode is not None]
                if early:
                    result.failure = ", ".join(f"{p.name} stopped early" for p in early)
                    break
                if stop is not None and stop.is_set():
                    raise KeyboardInterrupt
                if time.monotonic() - started > limit:
                    result.failure = f"run exceeded {limit:.0f} s wall time"
                    break
        except KeyboardInterrupt:
            interrupted = True
            result.failure = "interrupted (SIGINT or SIGTERM)"
        finally:
            # A second Ctrl-C must not cut the stop short (nodes run in their own sessions and
            # would be orphaned): while stopping, signals only say so.
            for sig in previous:
                signal.signal(sig, _say_stopping)
            try:
                # The recorder goes last, so that it still takes the answers to the final state.
                nodes.stop_all(only=[p.name for p in nodes.processes if p.name != "recorder"])
                result.exit_codes = nodes.stop_all()
            finally:
                for sig, handler in previous.items():
                    signal.signal(sig, handler)
        bad = {name: code for name, code in result.exit_codes.items() if code != 0}
        if bad and not result.failure:
            result.failure = "nodes did not stop cleanly: " + ", ".join(
                f"{name} exit {code}" for name, code in bad.items()
            )
        if result.failure:
            say(f"[bringup] FAILED: {result.failure}")
            # A node killed at the end of stop_all wrote its threads' stacks first: show them.
            tails = [
                f"--- {p.name} (exit {p.returncode}) ---\n{p.log_tail(40 if p.name in bad else 8)}"
                for p in nodes.processes
                if p.name in bad or p is plant
            ]
            result.logs = "\n".join(tails)
            say("[bringup] " + result.logs)
        if link is not None:
            result.network = {"link": link.describe(), "veth": link.counters()}
    if link is not None:  # the delay line writes its statistics when it stops
        result.network["delay_line"] = link.stats()
    result.wall_s = time.monotonic() - started
    if result.host is not None:
        result.host["steal_fraction_during_run"] = steal_fraction(host_cpu, cpu_times())
        say("[bringup] host: " + describe_host(result.host))
        (run_dir / "host.json").write_text(json.dumps(result.host, indent=1) + "\n")
    if interrupted:
        result.returncode = 130
    elif EXIT_INTRUDER in result.exit_codes.values() or plant.returncode == EXIT_INTRUDER:
        result.returncode = EXIT_INTRUDER
    elif plant.returncode == EXIT_INVALID:
        result.returncode = EXIT_INVALID
    else:
        result.returncode = 1 if result.failure else 0
    return result


def _probe_host(scenario: Scenario, env: dict[str, str], say: Callable[[str], None]) -> dict:
    """The machine's realtime floor just before a realtime run (``delta_bringup.floor``): one
    second of bare round trips at the run's control rate, pinned and scheduled as the plant and
    a controller will be, so that the run's miss rate can be read against the host's own."""
    plan = cpu_plan(env=env)
    plant, controller = plan.get("plant"), plan.get("joint1_controller")
    periods = max(100, int(round(1.0 / scenario.control_period_s)))
    try:
        floor = measure_floor(
            "realtime",
            periods,
            scenario.control_period_s,
            fifo=realtime_scheduling(env),
            cpus=(min(plant) if plant else None, min(controller) if controller else None),
            warmup=100,
            env=env,
        )
    except RuntimeError as error:
        say(f"[bringup] host floor not measured: {error}")
        return {"floor": None}
    say(f"[bringup] host {floor.summary()}")
    return {"floor": floor.to_dict()}


def describe_host(host: Mapping) -> str:
    """One line: the floor's miss rate and round trip before the run, the steal during it."""
    parts = []
    floor = host.get("floor")
    if floor:
        parts.append(
            f"the bare round trip missed {100 * floor['miss_rate']:.2f} % of "
            f"{floor['period_us']:.0f} us periods just before the run (median "
            f"{floor['rtt_median_us']:.0f} us, p99 {floor['rtt_p99_us']:.0f} us)"
        )
    steal = host.get("steal_fraction_during_run")
    if steal is not None:
        parts.append(f"{100 * steal:.1f} % of the machine's CPU time was stolen during the run")
    return "; ".join(parts) or "nothing measured"


def _verdict(log_path: Path) -> str:
    """The plant's own words on why a run failed or is invalid (its last error line), or ''."""
    for line in reversed(log_path.read_text(errors="replace").splitlines()):
        if "foreign publisher" in line or "run invalid" in line:
            return ": " + line.split("]: ", 1)[-1]
    return ""


def _say_stopping(signum, frame) -> None:
    os.write(sys.stderr.fileno(), b"[bringup] stopping the nodes, one at a time; please wait\n")


PLANT_PRIORITY = 80
CONTROLLER_PRIORITY = 70
TRAJECTORY_PRIORITY = 60
"""SCHED_FIFO priorities of a realtime run (``delta_ros.realtime``): the plant's period first."""


def composed_controllers(env: Mapping[str, str]) -> bool:
    """Whether the three controllers run in one process (DELTA_COMPOSED_CONTROLLERS=on; the
    default is one process each; scripts/bench_graph compares the two)."""
    return env.get("DELTA_COMPOSED_CONTROLLERS", "off") == "on"


def realtime_scheduling(env: Mapping[str, str]) -> bool:
    """Whether realtime runs ask for SCHED_FIFO and locked memory (DELTA_REALTIME_SCHEDULING=off:
    no; scripts/bench_realtime compares the two)."""
    return env.get("DELTA_REALTIME_SCHEDULING", "on") != "off"


def cpu_plan(
    available: set[int] | None = None, env: Mapping[str, str] | None = None
) -> dict[str, set[int]]:
    """CPUs to pin the plant and the controllers to (DELTA_CPU_PINNING=off: none).

    The plant and the controllers take turns on the lockstep critical path (the plant waits for
    the efforts, the controllers for the state), so giving the plant one CPU and the controllers
    the others keeps each side's caches warm and stops them from migrating: scripts/bench_graph
    measured 0.98 against 0.85 unpinned (paired runs, 2 cores). The trajectory node and the
    recorder stay free.
    """
    cpus = sorted(available if available is not None else os.sched_getaffinity(0))
    env = os.environ if env is None else env
    if env.get("DELTA_CPU_PINNING", "on") == "off" or len(cpus) < 2:
        return {}
    plan = {"plant": {cpus[0]}}
    rest = cpus[1:]
    for i, joint in enumerate(JOINTS):
        plan[f"{joint}_controller"] = {rest[i]} if len(rest) >= len(JOINTS) else set(rest)
    return plan


def default_run_dir(scenario: Scenario, controller: str | None) -> Path:
    stamp = time.strftime("%Y%m%dT%H%M%S")
    return (
        Path(scenario.output_dir) / f"{scenario.name}-{controller or scenario.controller}-{stamp}"
    )
