"""Running one plan of the node graph (``delta_bringup.plan``): start, supervise, stop.

``run_graph`` plans the run (its record first), writes the plan's parameter files, starts every
process from the colcon install as ``ros2 run`` would, relays the plant's progress, and stops
everything cleanly at the end (SIGINT, escalating to SIGTERM and SIGKILL), or as soon as any
node fails, naming it. Used by scripts/bringup, scripts/experiment, scripts/demo and the ROS
tests; ``launch/delta.launch.py`` starts the same plan under ``ros2 launch``.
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

from delta_bag.run_record import RunLayout
from delta_bringup.compose import controller_fqn
from delta_bringup.controllers import ControllerSpec
from delta_bringup.errors import ConfigError
from delta_bringup.floor import cpu_times, measure_floor, steal_fraction
from delta_bringup.netns import EmulatedLink, link_environment, remote_names
from delta_bringup.plan import (  # noqa: F401 - re-exported: the plan's names, where callers look
    CONTROLLER_PRIORITY,
    EXTERNAL_STARTUP_TIMEOUT_S,
    PLANT_PRIORITY,
    TRAJECTORY_PRIORITY,
    GraphPlan,
    NodeLaunch,
    cpu_plan,
    plan_graph,
    run_parameters,
    write_plan_files,
)
from delta_bringup.processes import NodeProcesses, claim_domain_id, lease_domain_id
from delta_bringup.scenario import Scenario
from delta_protocol.exit_codes import (
    EXIT_INTRUDER,
    EXIT_INVALID,
    EXIT_PARTICIPANT_LEFT,
    EXIT_STALE_COMMAND,
    EXIT_WRONG_STAMP,
)
from delta_protocol.run_end import ANNOUNCED
from delta_ros.execution import ExecutionOptions
from delta_ros.shm import remove_stale_port_segments
from delta_ros.teardown import HUNG_TEARDOWN, TEARDOWN_LIMIT_S
from delta_sim.plant_setup import JOINTS

_LOG_STAMP = re.compile(r"\[(\d+\.\d+)\]")  # an rcutils log line's wall-clock stamp
_PROGRESS = re.compile(r"progress: (.*)$")
_WAITING = re.compile(r"waiting for: (.*)$")
_LIVE_URL = re.compile(r"live view: (Foxglove WebSocket on ws://\S+)")
PLANT_VERDICT_WAIT_S = 3.0
"""After a node failed during the run, how long the runner waits for the plant's own verdict
(it sees a controller's publisher vanish) before it stops the graph [s]."""
END_EXIT_WAIT_S = 5.0
"""After the plant has announced the end of the run and exited, how long the runner waits for
the other nodes to exit by themselves (they follow /plant/run_end; the recorder closes its bag
once they have left) before it stops what is left with SIGINT [s]."""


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
    completed: bool = False  # the plant announced a completed run (whatever stopping took)
    participant_failed: bool = False  # a node (not the plant) failed during the run


def run_graph(
    scenario: Scenario,
    controller: str | ControllerSpec | None,
    run_dir: Path,
    record: bool | None = None,
    env: dict[str, str] | None = None,
    say: Callable[[str], None] = print,
    plant_overrides: dict | None = None,
    node_overrides: dict[str, dict] | None = None,
    timeout_s: float | None = None,
    stop: threading.Event | None = None,
    options: ExecutionOptions | None = None,
    live: bool = False,
    listeners: int = 0,
) -> GraphRun:
    """Run ``scenario`` through the node graph; returns when the run is over and all nodes stopped.

    ``controller``: a :class:`ControllerSpec` or its text (ladrc, pid, external, NAME=CMD, CMD;
    None: the scenario's). ``options``: the execution options, recorded in the run record.

    The graph runs on ``env``'s ROS_DOMAIN_ID if it has one, else on a leased free one.
    ``plant_overrides`` / ``node_overrides`` (by node name) change node parameters after they
    were composed from the scenario (tests use them, e.g. a short step timeout). Setting
    ``stop`` ends the run early (as Ctrl-C does), from another thread. ``options``: how the
    processes run (default the scenario's ``execution``; see ``plan_graph``). ``live``: serve
    the running graph over the Foxglove WebSocket protocol (delta_description's live view).
    ``listeners``: further listeners every node waits for (a test's probe that subscribes to
    every topic, ``delta_ros.participants``).
    """
    env = dict(os.environ if env is None else env)
    removed = remove_stale_port_segments()  # or a node that picks one waits for it forever
    if removed:
        say(f"[bringup] removed {len(removed)} stale Fast DDS port file(s): {', '.join(removed)}")
    pinned = env.get("ROS_DOMAIN_ID", "")
    if pinned and not pinned.isdigit():
        raise ConfigError(f"ROS_DOMAIN_ID={pinned!r} is not a domain id (an integer)")
    # a pinned domain is claimed as a leased one is: two runs never share one unknowingly
    with claim_domain_id(int(pinned)) if pinned else lease_domain_id() as domain:
        if not pinned:
            env["ROS_DOMAIN_ID"] = str(domain)
        plan = plan_graph(
            scenario,
            controller,
            run_dir,
            record,
            plant_overrides,
            node_overrides,
            options,
            live=live,
            listeners=listeners,
        )
        write_plan_files(plan)
        return _run_plan(plan, scenario, env, say, timeout_s, stop)


def _run_plan(
    plan: GraphPlan,
    scenario: Scenario,
    env: dict[str, str],
    say: Callable[[str], None],
    timeout_s: float | None,
    stop: threading.Event | None,
) -> GraphRun:
    """Start ``plan``'s processes, watch them until the run is over, stop them all."""
    run_dir = plan.run_dir
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    started = time.monotonic()
    result = GraphRun(returncode=1, run_dir=run_dir, bag_dir=plan.bag_dir)
    if scenario.mode == "realtime" and scenario.network is None:
        result.host = _probe_host(scenario, plan.options, env, say)
    host_cpu = cpu_times()
    limit = timeout_s if timeout_s is not None else 120.0 + 200.0 * scenario.duration_s
    link_context = (
        EmulatedLink(scenario.network, RunLayout(run_dir).network_dir)
        if scenario.network is not None
        else contextlib.nullcontext()
    )
    if scenario.network is not None:
        remote_names(scenario.network, [node.name for node in plan.nodes])
    with link_context as link, NodeProcesses(RunLayout(run_dir).logs_dir, env=env) as nodes:
        plant = _start_nodes(plan, nodes, link)
        if link is not None:
            say(f"[bringup] network: {link.describe()}")
        say(
            f"[bringup] {scenario.name}: {plan.controller}, {scenario.mode}, "
            f"{scenario.duration_s:g} s; {len(nodes.processes)} nodes started "
            f"(ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID', '0')}), logs in {run_dir / 'logs'}"
        )
        external = plan.spec is not None and plan.spec.kind == "external"
        if external:
            say(
                "[bringup] external controllers: start the nodes "
                + ", ".join(controller_fqn(j) for j in JOINTS)
                + f" on ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID', '0')} "
                "(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST), as docs/controller_interface.md "
                f"says; their parameters: {RunLayout(run_dir).params_dir}/jointN_controller.yaml"
            )
        watch = _RunWatch(nodes, plant, say, external, time.time())
        interrupted = _watch_until_over(watch, result, stop, started, limit)
        result.completed = watch.ended and plant.returncode == 0 and not interrupted
        result.participant_failed = bool(watch.failed)
        _report_stop(nodes, plant, result, say)
        result.startup_s = watch.startup_s
        if link is not None:
            result.network = {"link": link.describe(), "veth": link.counters()}
    if link is not None:  # the delay line writes its statistics when it stops
        result.network["delay_line"] = link.stats()
    result.wall_s = time.monotonic() - started
    if result.host is not None:
        result.host["steal_fraction_during_run"] = steal_fraction(host_cpu, cpu_times())
        say("[bringup] host: " + describe_host(result.host))
        (run_dir / "host.json").write_text(json.dumps(result.host, indent=1) + "\n")
    result.returncode = _exit_code(result, plant.returncode, interrupted)
    return result


def _start_nodes(plan: GraphPlan, nodes: NodeProcesses, link: EmulatedLink | None):
    """Start every process of ``plan`` in order; returns the last, the plant."""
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
            command=node.command,
            fifo_priority=node.fifo_priority,
            hold_signals=not node.command,  # ours unblock them in delta_ros.entry
        )
    return process


class _RunWatch:
    """What the runner follows while the graph runs: the plant's log (connected, progress,
    the announced end), the live view's address, and every process's exit."""

    def __init__(
        self,
        nodes: NodeProcesses,
        plant,
        say: Callable[[str], None],
        external: bool,
        started_wall: float,
    ) -> None:
        self.nodes, self.plant, self.say, self.external = nodes, plant, say, external
        self.started_wall = started_wall
        self.seen = 0
        self.connected = False
        self.ended = False  # the plant announced the end of the run: the others leave with 0
        self.startup_s: float | None = None
        self.failed: list = []  # the processes (not the plant) that failed during the run
        self.live_view = next((p for p in nodes.processes if p.name == "live_view"), None)

    def read_logs(self) -> None:
        """Relay what the plant's log says since the last look, and the live view's address."""
        lines = self.plant.log_path.read_text(errors="replace").splitlines()
        for line in lines[self.seen :]:
            if not self.connected and "all participants connected" in line:
                self.connected = True
                stamp = _LOG_STAMP.search(line)
                if stamp:
                    self.startup_s = float(stamp.group(1)) - self.started_wall
                self.say(
                    "[bringup] graph connected"
                    + (f" {self.startup_s:.2f} s after start" if stamp else "")
                    + "; running"
                )
            if ANNOUNCED in line:
                self.ended = True
            match = _PROGRESS.search(line)
            if match:
                self.say(f"[bringup] {match.group(1)}")
            match = _WAITING.search(line) if self.external and not self.connected else None
            if match:
                self.say(f"[bringup] still waiting for: {match.group(1)}")
        self.seen = len(lines)
        if self.live_view is not None and (
            url := _LIVE_URL.search(self.live_view.log_path.read_text(errors="replace"))
        ):
            self.say(f"[bringup] live view: {url.group(1)} (Foxglove: Open connection)")
            self.live_view = None

    def failure(self) -> str | None:
        """Why the run is over ('' for a clean end), or None while it goes on."""
        plant = self.plant
        failed = [p for p in self.nodes.failed() if p is not plant]
        if failed:
            self.failed = failed
            return ", ".join(
                f"{p.name} exited with code {p.returncode}{_verdict(p.log_path)}" for p in failed
            )
        if plant.returncode is not None:
            if plant.returncode != 0:
                # the plant's verdict, and the failed nodes it may be about (a crashed
                # controller the plant saw leave before this look saw it exit)
                time.sleep(0.2)
                self.failed = [p for p in self.nodes.failed() if p is not plant]
                return "; ".join(
                    [f"plant exited with code {plant.returncode}" + _verdict(plant.log_path)]
                    + [f"{p.name} exited with code {p.returncode}" for p in self.failed]
                )
            return ""
        early = [
            p
            for p in self.nodes.processes
            if p.returncode is not None and not (self.ended and p.returncode == 0)
        ]
        if early:
            return ", ".join(f"{p.name} stopped early" for p in early)
        return None


def _watch_until_over(
    watch: _RunWatch,
    result: GraphRun,
    stop: threading.Event | None,
    started: float,
    limit: float,
) -> bool:
    """Follow the run until it is over, then stop every process (the recorder last); sets
    ``result.failure`` and ``result.exit_codes``. Whether it was interrupted (Ctrl-C, SIGTERM,
    ``stop``)."""

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    previous = (
        {sig: signal.signal(sig, interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
        if threading.current_thread() is threading.main_thread()
        else {}
    )
    interrupted = False
    try:
        while True:
            time.sleep(0.2)
            watch.read_logs()
            failure = watch.failure()
            if failure is not None:
                result.failure = failure
                if watch.failed:
                    _let_the_plant_judge(watch)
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
            result.exit_codes = _stop_nodes(watch, interrupted)
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
    return interrupted


def _let_the_plant_judge(watch: _RunWatch, grace_s: float = PLANT_VERDICT_WAIT_S) -> None:
    """A node failed during the run: give the plant ``grace_s`` to find out by itself (a
    controller's publisher gone) and announce its verdict, which the bag then holds, before
    the runner stops everything."""
    deadline = time.monotonic() + grace_s
    while not watch.ended and watch.plant.returncode is None and time.monotonic() < deadline:
        time.sleep(0.1)
        watch.read_logs()
    if watch.plant.returncode is None and watch.ended:
        watch.nodes.wait_exit(END_EXIT_WAIT_S, only=[watch.plant.name])


def _stop_nodes(watch: _RunWatch, interrupted: bool) -> dict[str, int | None]:
    """Stop every process, the recorder last; their exit codes."""
    nodes = watch.nodes
    lingering = []
    if watch.ended and watch.plant.returncode is not None and not interrupted:
        # The others leave by themselves on the announcement (LINGER_S after it); a SIGINT
        # that reaches a Python node already in its interpreter's finalization, where
        # SIGINT's default action is back, kills it (exit -2). The live view does not follow
        # the run: it is stopped at once.
        lingering = nodes.wait_exit(
            END_EXIT_WAIT_S, only=[p.name for p in nodes.processes if p.name != "live_view"]
        )
    # The recorder goes last, so that it still takes the answers to the final state.
    nodes.stop_all(only=[p.name for p in nodes.processes if p.name != "recorder"])
    codes = nodes.stop_all()
    for process in nodes.processes:
        if process.ours and _teardown_hung(process):
            watch.say(
                f"[bringup] note: {process.name}'s middleware teardown hung (a Fast DDS deadlock "
                f"among peers stopping together); it ended {TEARDOWN_LIMIT_S:g} s after it began, "
                f"with its own exit code {process.returncode}, its threads' stacks in its log "
                "(docs/reliability.md, 'Stopping nodes')"
            )
    for process in lingering:
        if not process.ours and process.returncode == 0:
            watch.say(
                f"[bringup] note: {process.name} left only when stopped (SIGINT), not on the "
                "plant's /plant/run_end; a controller should leave by itself when the run ends "
                "(docs/controller_interface.md)"
            )
    return codes


def _teardown_hung(process) -> bool:
    """Whether the node's log says its teardown reached the bound (delta_ros.teardown)."""
    try:
        return HUNG_TEARDOWN.search(process.log_path.read_text(errors="replace")) is not None
    except OSError:
        return False


def _report_stop(nodes: NodeProcesses, plant, result: GraphRun, say: Callable[[str], None]) -> None:
    """Name what failed, with the log tails of the nodes that did (and the plant's)."""
    bad = {name: code for name, code in result.exit_codes.items() if code != 0}
    notes = {p.name: p.stop_note for p in nodes.processes if p.stop_note}
    if bad and not result.failure:
        result.failure = "nodes did not stop cleanly: " + ", ".join(
            f"{name} exit {code}" + (f" ({notes[name]})" if name in notes else "")
            for name, code in bad.items()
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


def _exit_code(result: GraphRun, plant_code: int | None, interrupted: bool) -> int:
    """The bring-up's exit code (docs/verdicts.md): 130 when interrupted, else the plant's
    verdict where it has one, else 1 for any failure."""
    if interrupted:
        return 130
    if EXIT_INTRUDER in result.exit_codes.values() or plant_code == EXIT_INTRUDER:
        return EXIT_INTRUDER
    if plant_code in (EXIT_INVALID, EXIT_STALE_COMMAND, EXIT_WRONG_STAMP, EXIT_PARTICIPANT_LEFT):
        return plant_code  # the plant's verdict (docs/verdicts.md)
    if result.participant_failed:
        return EXIT_PARTICIPANT_LEFT  # the same fault, whoever noticed it first
    return 1 if result.failure else 0


def _probe_host(
    scenario: Scenario,
    options: ExecutionOptions,
    env: dict[str, str],
    say: Callable[[str], None],
) -> dict:
    """The machine's realtime floor just before a realtime run (``delta_bringup.floor``): one
    second of bare round trips at the run's control rate, pinned and scheduled as the plant and
    a controller will be, so that the run's miss rate can be read against the host's own."""
    plan = cpu_plan(pinning=options.cpu_pinning)
    plant, controller = plan.get("plant"), plan.get("joint1_controller")
    periods = max(100, int(round(1.0 / scenario.control_period_s)))
    try:
        floor = measure_floor(
            "realtime",
            periods,
            scenario.control_period_s,
            fifo=options.realtime_scheduling,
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
        if any(
            word in line
            for word in (
                "foreign publisher",
                "run invalid",
                "stale command from",
                "timeout:",
                "controller left the graph",
            )
        ):
            return ": " + line.split("]: ", 1)[-1]
    return ""


def _say_stopping(signum, frame) -> None:
    os.write(sys.stderr.fileno(), b"[bringup] stopping the nodes, one at a time; please wait\n")


def default_run_dir(scenario: Scenario, controller: str | ControllerSpec | None) -> Path:
    """OUTPUT_DIR/NAME-LABEL-TIME (``RunLayout.timestamped``)."""
    if isinstance(controller, ControllerSpec):
        label = controller.label
    else:
        label = ControllerSpec.parse(controller or scenario.controller).label
    stamp = time.strftime("%Y%m%dT%H%M%S")
    return RunLayout.timestamped(scenario.output_dir, scenario.name, label, stamp).run_dir
