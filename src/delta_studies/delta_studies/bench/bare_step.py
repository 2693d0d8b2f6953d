"""The bare step: the graph's step and nothing else, the yardstick of the graph's benchmarks.

The floor (``delta_bringup.floor``) is one round trip between two processes; a step of the
graph is more: three answers, the model's step, a state of three joints, the clock. The bare
step is that step built from nothing but what it needs, so that ``scripts/bench_graph`` and
``scripts/bench_realtime`` can say how far the project's graph is from the leanest graph plain
rclpy allows on this machine, at this moment (``step_over_bare=``, ``cpu_over_bare=``,
``miss_over_bare=``), and ``floor_over_pingpong=`` says the same of the floor probe against a
plain two-process ping-pong.

Three processes (``delta_studies.bench.bare_step_node`` has the roles), pinned as the graph pins
the plant and the controllers (``delta_bringup.plan.cpu_plan``):

- the plant: ``Plant.step`` of the plant built from the default parameters
  (``delta_sim.plant_setup.build_plant``), the three-joint JointState on /joint_states and the
  Clock on /clock as CDR bytes (``delta_ros.wire``), on the graph's QoS and topics, waiting for
  the three answers on /jointN/effort_command;
- the controllers: the three joints' LADRC cores, built by ``delta_ladrc.factory`` from the
  parameters the graph's controllers get for figure8 (``delta_bringup.compose``), in one process
  as the default graph composes them (three nodes, three subscriptions), each decoding the
  state and answering with a one-joint JointState; the reference holds the start pose;
- with ``record=True``, a recorder-like process taking every message of the five topics with raw
  subscriptions of the recorder's QoS; with ``reader_in_plant=True`` too, the same reader as a
  thread of the plant's process instead (what composing the recorder with the plant would
  save, docs/performance.md).

Each process: one reused rcl wait set over the subscriptions' public handles, ``gc.freeze()``
after start-up, nothing else (no parameter services, supervision, watchdog, diagnostics,
auxiliary topics, live parameters). Lockstep: step k+1 goes out once the three answers of step k
are in. Realtime (``mode="realtime"``, SCHED_FIFO at the graph's priorities with ``fifo=True``):
after the handshake of step 0 the plant integrates one period at each absolute deadline with the
newest answers and publishes the next state; a period whose answer to the previous state was not
taken by its deadline is a deadline miss, per joint, as the plant counts them.

Measured as ``scripts/bench_graph`` measures the graph: the wall time per step from the end of
step 0's handshake to the last step, as the plant measures it (its own split: waiting for the
answers, integrating, publishing), and the CPU of all the processes per step from step 0 to
their exit (``cpu_us``, the graph's method: their teardown included), with their CPU inside the
loop alone beside it (``loop_cpu_us``).

``run_bare_step`` runs it once and returns a ``BareRun``; ``measure_pingpong`` runs the plain
ping-pong and returns a ``PingPong``; ``python -m delta_studies.bench.bare_step`` prints one of
each.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import resource
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from delta_bringup.floor import percentile
from delta_bringup.plan import CONTROLLER_PRIORITY, PLANT_PRIORITY, cpu_plan
from delta_bringup.processes import STACK_DUMP_SIGNAL, lease_domain_id
from delta_protocol.names import JOINTS
from delta_studies.bench.bare_step_node import RESULT, STARTED
from delta_studies.bench.threads import ThreadSampler, breakdown_lines, descendants

NODE_MODULE = "delta_studies.bench.bare_step_node"


def children_cpu_s() -> float:
    """User + system CPU time of every finished child process (and theirs) [s]."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def running_descendants_cpu_s(pid: int | None = None) -> float:
    """User + system CPU time so far of the running descendants of ``pid`` (this process) [s],
    from /proc (0 where it cannot be read)."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0.0
    for kid in descendants(pid or os.getpid()):
        try:
            with open(f"/proc/{kid}/stat") as stream:
                fields = stream.read().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / tick
        except (OSError, IndexError, ValueError):
            pass
    return total


@dataclass(frozen=True)
class BareRun:
    """One run of the bare step. ``plant``, ``controllers`` and ``recorder`` are the roles' own
    reports (``delta_studies.bench.bare_step_node``)."""

    mode: str  # lockstep | realtime
    steps: int  # steps (realtime: periods) the plant integrated after step 0
    record: bool
    fifo: bool
    step_us: float  # wall time per step (lockstep; realtime: the period, by construction)
    cpu_us: float  # CPU of all its processes per step, from step 0 to their exit
    loop_cpu_us: float  # their CPU per step inside the measured loop alone
    split_us: Mapping[str, float]  # the plant's split of a step: wait, integrate, publish
    plant: Mapping[str, Any]
    controllers: Mapping[str, Any]
    recorder: Mapping[str, Any] | None
    breakdown: tuple[str, ...]  # per process and thread, us per step
    reader_in_plant: bool = False  # the recorder-like reader ran as a thread of the plant

    @property
    def answered_every_step(self) -> bool:
        """Every step the plant published (0..steps-1) was answered by every joint, once."""
        c = self.controllers
        last = (self.steps - 1) * self.plant["period_ns"]
        return (
            self.plant["steps"] == self.steps
            and all(n == self.steps for n in c["answered"])
            and all(s == 0 for s in c["first_stamp_ns"])
            and all(s == last for s in c["last_stamp_ns"])
        )

    @property
    def consecutive(self) -> bool:
        """The controllers saw the stamps one period apart, none skipped, and the plant took
        no answer stamped for another step."""
        return all(g == 0 for g in self.controllers["gaps"]) and self.plant["unexpected"] == 0

    @property
    def stats(self) -> dict[str, Any]:
        """Realtime: the plant's timing figures, named as in the graph's timing report."""
        keys = (
            "periods",
            "commands",
            "deadline_miss_rate",
            "command_age_p50_us",
            "command_age_p99_us",
            "period_late_p50_us",
            "period_late_p99_us",
        )
        return {key: self.plant.get(key) for key in keys}

    def summary(self) -> str:
        reader = ", recorder in the plant's process" if self.reader_in_plant else ", recorder"
        label = f"bare step ({self.mode}{reader if self.record else ''}"
        label += f"{', SCHED_FIFO' if self.fifo else ''}, {self.steps} steps)"
        if self.mode == "realtime":
            rate = self.stats["deadline_miss_rate"]
            return (
                f"{label}: deadline_miss_rate={rate if rate is None else f'{rate:.4f}'}, CPU "
                f"{self.cpu_us:.0f} us per period ({self.loop_cpu_us:.0f} in the loop)"
            )
        parts = ", ".join(f"{k} {v:.0f} us" for k, v in self.split_us.items())
        return (
            f"{label}: {self.step_us:.0f} us per step = {parts}; CPU of its processes "
            f"{self.cpu_us:.0f} us per step ({self.loop_cpu_us:.0f} in the loop)"
        )


@dataclass(frozen=True)
class PingPong:
    """The plain two-process ping-pong (lockstep)."""

    count: int
    rtt_median_us: float
    rtt_p99_us: float
    cpu_per_roundtrip_us: float  # both processes, all their threads

    def summary(self) -> str:
        return (
            f"plain ping-pong ({self.count} round trips): round trip median "
            f"{self.rtt_median_us:.0f} us, p99 {self.rtt_p99_us:.0f} us, CPU "
            f"{self.cpu_per_roundtrip_us:.0f} us per round trip"
        )


class _Child:
    """One role's process; its result line and its ``bare_started`` line read as they come."""

    def __init__(
        self,
        role: str,
        args: Sequence[str],
        env: Mapping[str, str],
        on_started: Callable[[], None] | None = None,
    ) -> None:
        self.role = role
        command = [sys.executable, "-m", NODE_MODULE, role, *args]
        self.popen = subprocess.Popen(
            command, env=dict(env), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        self.on_started = on_started
        self.line: str | None = None
        self.printed = threading.Event()  # the result is in, or stdout has closed
        self.err: list[str] = []
        threading.Thread(target=self._read_out, daemon=True).start()
        self.err_reader = threading.Thread(target=self._read_err, daemon=True)
        self.err_reader.start()

    def _read_out(self) -> None:
        for text in self.popen.stdout:
            if text.startswith(RESULT) and self.line is None:
                self.line = text
                self.printed.set()
            elif text.strip() == STARTED and self.on_started is not None:
                self.on_started()
        self.printed.set()

    def _read_err(self) -> None:
        for text in self.popen.stderr:
            self.err.append(text)

    def result(self, deadline: float) -> dict:
        if not self.printed.wait(max(0.0, deadline - time.monotonic())):
            raise RuntimeError(f"bare step: no result from the {self.role} process in time")
        if self.line is None:
            self.popen.wait()
            self.err_reader.join(5.0)
            raise RuntimeError(
                f"bare step: the {self.role} process failed (exit {self.popen.returncode}): "
                f"{''.join(self.err).strip()[-600:]}"
            )
        return json.loads(self.line[len(RESULT) :])

    def stop(self) -> None:
        """Ask it to end (it prints its result first)."""
        if self.popen.poll() is None:
            self.popen.terminate()

    def finish(self, grace_s: float) -> None:
        """Wait up to ``grace_s`` for the exit; one still there is dumped and killed."""
        try:
            self.popen.wait(grace_s)
            return
        except subprocess.TimeoutExpired:
            pass
        self.popen.send_signal(STACK_DUMP_SIGNAL)
        time.sleep(0.5)
        self.popen.kill()
        self.popen.wait()
        self.err_reader.join(5.0)
        print(
            f"bare step: the {self.role} process had not exited {grace_s:g} s after its end "
            f"(killed). Its stacks:\n{''.join(self.err[-40:])}",
            file=sys.stderr,
            flush=True,
        )


@contextlib.contextmanager
def _domain(env: Mapping[str, str] | None):
    """The environment with a ROS_DOMAIN_ID of its own (leased unless ``env`` pins one)."""
    env = dict(os.environ if env is None else env)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if env.get("ROS_DOMAIN_ID"):
        yield env
        return
    with lease_domain_id() as domain:
        env["ROS_DOMAIN_ID"] = str(domain)
        yield env


def controller_values() -> dict[str, dict[str, Any]]:
    """The parameters the graph's three LADRC controllers get for figure8, by joint."""
    from delta_bringup.compose import node_parameters
    from delta_bringup.scenario import load_scenario
    from delta_protocol.names import controller_fqn

    params = node_parameters(load_scenario("figure8"), "ladrc", check_feasibility=False)
    return {joint: params[controller_fqn(joint)] for joint in JOINTS}


def _cpus(plan: Mapping[str, set[int]], *names: str) -> list[str]:
    cpus = sorted(set().union(*(plan.get(name, set()) for name in names)))
    return [f"--cpus={','.join(str(c) for c in cpus)}"] if cpus else []


def run_bare_step(
    steps: int = 5000,
    mode: str = "lockstep",
    record: bool = False,
    fifo: bool = False,
    pinning: bool = True,
    env: Mapping[str, str] | None = None,
    timeout_s: float = 120.0,
    controllers: Mapping[str, Mapping[str, Any]] | None = None,
    reader_in_plant: bool = False,
    batch: bool = True,
) -> BareRun:
    """Run the bare step once: ``steps`` lockstep steps (realtime: 1 kHz periods after the
    handshake of step 0), with the recorder-like process if ``record``, SCHED_FIFO at the
    graph's priorities and locked memory if ``fifo``, pinned as the graph pins its processes
    unless ``pinning`` is False. ``controllers``: the controllers' parameters by joint (default
    ``controller_values()``). ``reader_in_plant`` (with ``record``): the recorder-like reader as
    a thread of the plant's process, not a process of its own. ``batch``: the middleware's event
    threads and the reader's thread under SCHED_BATCH, as the graph's (its default
    ``batch_scheduling``). Raises RuntimeError when a process fails or does not finish within
    ``timeout_s``."""
    if mode not in ("lockstep", "realtime"):
        raise ValueError(f"mode must be lockstep or realtime, not {mode!r}")
    if steps < 2:
        raise ValueError("steps >= 2 are needed")
    if reader_in_plant and not record:
        raise ValueError("reader_in_plant needs record=True")
    values = dict(controllers or controller_values())
    plan = cpu_plan(pinning=pinning)
    common = [
        f"--steps={steps}",
        f"--mode={mode}",
        *(["--record"] if record else []),
        *([] if batch else ["--no-batch"]),
    ]
    at_start: list[float] = []
    marks: list[dict] = []
    with _domain(env) as child_env, ThreadSampler() as sampler:
        cpu_before = children_cpu_s()

        def started() -> None:
            if not at_start:
                at_start.append(running_descendants_cpu_s())
                marks.append(sampler.mark())

        children: dict[str, _Child] = {}
        try:
            if record and not reader_in_plant:
                children["recorder"] = _Child("recorder", common, child_env)
            children["controllers"] = _Child(
                "controllers",
                [
                    *common,
                    *_cpus(plan, *(f"{j}_controller" for j in JOINTS)),
                    *([f"--fifo={CONTROLLER_PRIORITY}"] if fifo else []),
                    f"--controllers={json.dumps(values)}",
                ],
                child_env,
            )
            children["plant"] = _Child(
                "plant",
                [
                    *common,
                    *(["--reader-thread"] if reader_in_plant else []),
                    *_cpus(plan, "plant"),
                    *([f"--fifo={PLANT_PRIORITY}"] if fifo else []),
                ],
                child_env,
                on_started=started,
            )
            deadline = time.monotonic() + timeout_s
            results = {"plant": children["plant"].result(deadline)}
            # the others end on their own at the last step; what a realtime plant skipped at
            # the end would keep them waiting for their idle time, so they are asked to stop
            settle = time.monotonic() + 2.0
            for role, child in children.items():
                if role != "plant" and not child.printed.wait(max(0.0, settle - time.monotonic())):
                    child.stop()
            for role, child in children.items():
                if role != "plant":
                    results[role] = child.result(deadline)
        finally:
            for child in children.values():
                if child.line is None:
                    child.stop()
                child.finish(10.0)
        threads = sampler.since(marks[0]) if marks else {}
    used = children_cpu_s() - cpu_before - (at_start[0] if at_start else 0.0)
    plant = results["plant"]
    n = max(1, plant["steps"])
    roles = {child.popen.pid: f"bare {role}" for role, child in children.items()}
    threads = {
        dataclasses.replace(key, process=roles.get(key.pid, key.process)): seconds
        for key, seconds in threads.items()
    }
    loop_cpu = sum(report["cpu_s"] for report in results.values())
    return BareRun(
        mode=mode,
        steps=plant["steps"],
        record=record,
        fifo=fifo,
        step_us=plant["wall_s"] / n * 1e6,
        cpu_us=used / n * 1e6,
        loop_cpu_us=loop_cpu / n * 1e6,
        split_us={k: v / n * 1e6 for k, v in plant["split_s"].items()},
        plant=plant,
        controllers=results["controllers"],
        recorder=plant.get("recorder") if reader_in_plant else results.get("recorder"),
        breakdown=tuple(breakdown_lines(threads, n)),
        reader_in_plant=reader_in_plant,
    )


def measure_pingpong(
    count: int = 3000,
    warmup: int = 200,
    cpus: tuple[int | None, int | None] = (None, None),
    env: Mapping[str, str] | None = None,
    timeout_s: float = 60.0,
) -> PingPong:
    """The plain ping-pong of the floor's messages: ``count`` round trips after ``warmup``,
    the ping pinned to ``cpus[0]`` and the pong to ``cpus[1]`` (None: not pinned)."""
    if count < 10 or warmup < 0:
        raise ValueError("count >= 10 and warmup >= 0 are needed")
    common = [f"--count={count}", f"--warmup={warmup}"]
    with _domain(env) as child_env:
        children: dict[str, _Child] = {}
        try:
            for role, cpu in (("pong", cpus[1]), ("ping", cpus[0])):
                pin = [f"--cpus={cpu}"] if cpu is not None else []
                children[role] = _Child(role, [*common, *pin], child_env)
            deadline = time.monotonic() + timeout_s
            results = {role: children[role].result(deadline) for role in ("ping", "pong")}
        finally:
            for child in children.values():
                if child.line is None:
                    child.stop()
                child.finish(10.0)
    rtts = results["ping"]["rtt_us"]
    cpu_s = results["ping"]["cpu_s"] + results["pong"]["cpu_s"]
    return PingPong(
        count=len(rtts),
        rtt_median_us=percentile(rtts, 0.5),
        rtt_p99_us=percentile(rtts, 0.99),
        cpu_per_roundtrip_us=cpu_s / max(1, len(rtts)) * 1e6,
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m delta_studies.bench.bare_step",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    parser.add_argument("--record", action="store_true")
    parser.add_argument(
        "--reader-in-plant",
        action="store_true",
        help="with --record: the recorder-like reader as a thread of the plant's process",
    )
    parser.add_argument("--fifo", action="store_true")
    parser.add_argument("--unpinned", action="store_true")
    parser.add_argument(
        "--no-batch",
        dest="batch",
        action="store_false",
        help="the middleware's event threads and the reader's under SCHED_OTHER, not SCHED_BATCH",
    )
    parser.add_argument("--pingpong", type=int, default=0, help="also N plain round trips")
    args = parser.parse_args(argv)
    try:
        run = run_bare_step(
            args.steps,
            args.mode,
            args.record or args.reader_in_plant,
            args.fifo,
            not args.unpinned,
            reader_in_plant=args.reader_in_plant,
            batch=args.batch,
        )
    except (RuntimeError, ValueError) as error:
        print(f"bare step: {error}", file=sys.stderr)
        return 2
    print(run.summary())
    print("\n".join(run.breakdown))
    print(f"answered_every_step={run.answered_every_step} consecutive={run.consecutive}")
    if args.pingpong:
        plan = cpu_plan()
        cpus = (min(plan["plant"]), min(plan["joint1_controller"])) if plan else (None, None)
        print(measure_pingpong(args.pingpong, cpus=cpus).summary())
    return 0


if __name__ == "__main__":
    sys.exit(main())
