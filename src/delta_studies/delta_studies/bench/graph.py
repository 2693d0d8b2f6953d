"""Benchmark of the lockstep node graph: real-time factor and where each step's time goes.

Runs figure8 with LADRC through the real graph (five node processes; with ``+rec`` a recorder
too) once per variant, in one invocation so that the variants see the same machine load
(``--repeat N`` alternates them N times: paired runs). Variants (``--variants``):

- ``default``: the project's defaults (lean loop, plant and controllers pinned, parameter
  services served, references in windows of 100 steps, auxiliary topics every 10 steps);
- ``per-step``: one reference message per step and every auxiliary topic every step (the
  protocol before windows and decimation); ``window-only``: windows, auxiliaries every step;
- ``composed``: the three controllers in one process (``delta_ladrc controllers``; the
  default layout); ``separate``: one process per controller node; ``composed-events`` and
  ``separate-events``: those, and every node on the EventsExecutor;
- ``nofreeze``: without ``gc.freeze()`` after start-up (``delta_ros.run``);
- ``noservices`` (no parameter services), ``unpinned``, ``single`` (rclpy's
  SingleThreadedExecutor), ``events`` (rclpy's EventsExecutor);
- ``async``: asynchronous publication (``RMW_FASTRTPS_PUBLICATION_MODE``). (Choosing Fast
  DDS's transports by ``FASTDDS_BUILTIN_TRANSPORTS`` or an XML profile is not a variant: with
  ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` rmw_fastrtps sets the participant's transports
  itself, shared memory plus UDPv4 on 127.0.0.1, and neither changes anything.)
- any of them with ``+rec``: with the recorder.

For each run it prints the real-time factor, the wall time per 1 ms step and its split as the
plant sees it (waiting for the three efforts after publishing the state - the DDS round trip
through the controllers -, its own integration, publishing the state, publishing the auxiliary
topics) and the CPU time all node processes used per step once connected (less sensitive to
other load than the wall clock), then per variant the medians and the ratio to the first
variant's run of the same round.

The floor (``delta_bringup.floor``): every round starts with the bare round trip between two
rclpy processes pinned as the plant and a controller are, on the same loop and wire format, so
that the graph's figures are read against what this machine can do at that moment:
``step_over_floor`` is the first variant's wall time per step over the round trip median of the
same round, ``cpu_over_floor`` its CPU per step over the CPU of one bare round trip, and
``recorder_ratio`` the wall time per step of ``default+rec`` over ``default`` (when both run).
The goals (issue "speed judged against the floor"): step_over_floor <= 1.5, recorder_ratio <=
1.2, cpu_over_floor <= 2.5. For the first variant, where its CPU goes: per process and per
thread, in us per step (``delta_bringup.bench.threads``, sampled at 4 Hz from /proc).

The last lines are ``startup_s=`` (first node process started to the plant's step 0, from the
plant's log stamp), ``cpu_per_step_us=``, ``lockstep_rtf=`` of the first variant, then
``floor_rtt_median_us=``, ``cpu_over_floor=``, ``recorder_ratio=`` (where measured) and
``step_over_floor=``.
"""

import argparse
import math
import os
import re
import resource
import statistics
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from delta_bringup.floor import measure_floor
from delta_bringup.graph import cpu_plan, run_graph
from delta_bringup.scenario import load_scenario
from delta_ros.execution import ExecutionOptions
from delta_ros.interface import JOINTS, PLANT, TRAJECTORY, controller_fqn
from delta_studies.bench.threads import ThreadSampler, breakdown_lines, descendants

FINISHED = re.compile(r"real-time factor ([0-9.]+)\); per step: ([0-9]+) us = (.*)$", re.MULTILINE)


PER_STEP = {"reference_window_steps": 1, "aux_decimation": 1}
VARIANTS: dict[str, tuple[dict[str, Any], dict[str, str], dict[str, int]]] = {
    # name: (ExecutionOptions fields, environment, parameters for every node that has them)
    "default": ({}, {}, {}),
    "per-step": ({}, {}, PER_STEP),
    "window-only": ({}, {}, {"aux_decimation": 1}),
    "noservices": ({"parameter_services": False}, {}, {}),
    "unpinned": ({"cpu_pinning": False}, {}, {}),
    "single": ({"executor": "single"}, {}, {}),
    "events": ({"executor": "events"}, {}, {}),
    "composed": ({"composed_controllers": True}, {}, {}),
    "separate": ({"composed_controllers": False}, {}, {}),
    "composed-events": ({"composed_controllers": True, "executor": "events"}, {}, {}),
    "separate-events": ({"composed_controllers": False, "executor": "events"}, {}, {}),
    "nofreeze": ({"gc_freeze": False}, {}, {}),
    "async": ({}, {"RMW_FASTRTPS_PUBLICATION_MODE": "ASYNCHRONOUS"}, {}),
}
NODE_KEYS = {  # which node declares which of the variant parameters
    PLANT: ("aux_decimation",),
    TRAJECTORY: ("reference_window_steps", "aux_decimation"),
    **{controller_fqn(j): ("aux_decimation",) for j in JOINTS},
}


def variant(
    name: str,
) -> tuple[ExecutionOptions, dict[str, str], dict[str, dict[str, int]], bool]:
    """(execution options, environment, node overrides, record) of a variant name such as
    ``per-step+rec``."""
    base, _, suffix = name.partition("+")
    if base not in VARIANTS or suffix not in ("", "rec"):
        raise KeyError(name)
    options, env, values = VARIANTS[base]
    overrides = {
        node: {k: values[k] for k in keys if k in values} for node, keys in NODE_KEYS.items()
    }
    return (
        ExecutionOptions(**options),
        env,
        {n: o for n, o in overrides.items() if o},
        suffix == "rec",
    )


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


@dataclass
class VariantRun:
    rtf: float  # real-time factor
    step_us: float  # wall time per step, as the plant measured it
    split: str  # the plant's split of it
    cpu_us: float  # CPU of all node processes per step, from connection to the end
    startup_s: float  # first process started to step 0
    breakdown: list[str]  # per process and thread, us per step


def floor_cpus(pinning: bool = True) -> tuple[int | None, int | None]:
    """The CPUs of (the plant, the first controller) as the graph pins them, for the floor."""
    plan = cpu_plan(pinning=pinning)
    plant, controller = plan.get("plant"), plan.get("joint1_controller")
    return (min(plant) if plant else None, min(controller) if controller else None)


def run_variant(scenario, name: str, workdir: Path) -> VariantRun:
    """One run of the graph in variant ``name``: its timing, CPU and where the CPU went."""
    options, extra_env, overrides, record = variant(name)
    env = dict(os.environ, **extra_env)
    cpu_before = children_cpu_s()
    at_start: list[float] = []
    marks: list[dict] = []

    with ThreadSampler() as sampler:

        def say(line: str) -> None:
            if "graph connected" in line and not at_start:
                at_start.append(running_descendants_cpu_s())
                marks.append(sampler.mark())

        result = run_graph(
            scenario,
            "ladrc",
            workdir,
            record=record,
            env=env,
            say=say,
            node_overrides=overrides,
            options=options,
            plant_overrides={"tf_rate_hz": 0.0},  # TF off: scripts/bench_live measures it
        )
        threads = sampler.since(marks[0]) if marks else {}
    used = children_cpu_s() - cpu_before - (at_start[0] if at_start else 0.0)
    cpu_us = used / scenario.steps * 1e6
    if result.returncode != 0:
        raise SystemExit(f"bench_graph: the {name} run failed: {result.failure}")
    log = (workdir / "logs" / "plant.log").read_text()
    match = FINISHED.search(log)
    if not match:
        raise SystemExit(f"bench_graph: no timing line in the plant log of the {name} run")
    split = f"{match.group(2)} us per step = {match.group(3)}"
    return VariantRun(
        rtf=float(match.group(1)),
        step_us=float(match.group(2)),
        split=split,
        cpu_us=cpu_us,
        startup_s=result.startup_s or math.nan,
        breakdown=breakdown_lines(threads, scenario.steps),
    )


def main() -> int:
    parser = argparse.ArgumentParser(
        prog="scripts/bench_graph",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--duration", type=float, default=5.0, help="simulated seconds per run")
    parser.add_argument(
        "--variants",
        default="default,per-step,default+rec",
        help=f"comma-separated, the first is the reference: {', '.join(VARIANTS)} "
        "(each also with +rec)",
    )
    parser.add_argument(
        "--repeat", type=int, default=1, help="run the variants in turn this many times (paired)"
    )
    parser.add_argument(
        "--floor-count", type=int, default=3000, help="bare round trips per floor measurement"
    )
    args = parser.parse_args()
    variants = args.variants.split(",")
    unknown = []
    for name in variants:
        try:
            variant(name)
        except KeyError:
            unknown.append(name)
    if unknown or args.repeat < 1:
        parser.error(f"unknown variant(s) {unknown} (known: {', '.join(VARIANTS)}) or --repeat < 1")
    scenario = load_scenario("figure8", duration_s=args.duration)
    runs: dict[str, list[float]] = {v: [] for v in variants}
    cpu: dict[str, list[float]] = {v: [] for v in variants}
    startup: dict[str, list[float]] = {v: [] for v in variants}
    step: dict[str, list[float]] = {v: [] for v in variants}
    floors = []
    pinned = variant(variants[0])[0].cpu_pinning  # the floor pinned as the first variant is
    with tempfile.TemporaryDirectory(prefix="bench_graph_") as tmp:
        for round_ in range(args.repeat):
            floor = measure_floor("lockstep", args.floor_count, cpus=floor_cpus(pinned))
            floors.append(floor)
            print(f"{'floor':>16}: {floor.summary()}", flush=True)
            for name in variants:
                run = run_variant(scenario, name, Path(tmp) / f"{name}-{round_}")
                runs[name].append(run.rtf)
                cpu[name].append(run.cpu_us)
                startup[name].append(run.startup_s)
                step[name].append(run.step_us)
                print(
                    f"{name:>16}: real-time factor {run.rtf:.2f}; {run.split}; CPU of all "
                    f"processes {run.cpu_us:.0f} us per step (after start-up); bring-up "
                    f"{run.startup_s:.2f} s; {run.step_us / floor.rtt_median_us:.2f}x the "
                    "floor's round trip",
                    flush=True,
                )
                if name == variants[0]:
                    print(f"{'':>16}  where its CPU went (us per step, main threads first):")
                    print("\n".join(run.breakdown), flush=True)
    first = variants[0]
    print(f"medians of {args.repeat} round(s); ratios are paired (same round) to {first}:")
    for name in variants:
        rtf_ratio = statistics.median(a / b for a, b in zip(runs[name], runs[first]))
        cpu_ratio = statistics.median(a / b for a, b in zip(cpu[name], cpu[first]))
        print(
            f"{name:>16}: real-time factor {statistics.median(runs[name]):.2f} "
            f"(x{rtf_ratio:.2f}), CPU {statistics.median(cpu[name]):.0f} us per step "
            f"(x{cpu_ratio:.2f}), bring-up {statistics.median(startup[name]):.2f} s"
        )
    step_over_floor = statistics.median(s / f.rtt_median_us for s, f in zip(step[first], floors))
    cpu_over_floor = statistics.median(
        c / f.cpu_per_roundtrip_us for c, f in zip(cpu[first], floors)
    )
    print(f"startup_s={statistics.median(startup[first]):.2f}")
    print(f"cpu_per_step_us={statistics.median(cpu[first]):.0f}")
    print(f"lockstep_rtf={statistics.median(runs[first]):.3f}")
    print(f"floor_rtt_median_us={statistics.median(f.rtt_median_us for f in floors):.0f}")
    print(f"floor_rtt_p99_us={statistics.median(f.rtt_p99_us for f in floors):.0f}")
    floor_cpu = statistics.median(f.cpu_per_roundtrip_us for f in floors)
    print(f"floor_cpu_per_roundtrip_us={floor_cpu:.0f}")
    print(f"cpu_over_floor={cpu_over_floor:.2f} (goal <= 2.5)")
    if "default" in step and "default+rec" in step:
        ratio = statistics.median(a / b for a, b in zip(step["default+rec"], step["default"]))
        print(f"recorder_ratio={ratio:.2f} (goal <= 1.2)")
    print(f"step_over_floor={step_over_floor:.2f} (goal <= 1.5; {first})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
