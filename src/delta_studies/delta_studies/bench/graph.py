"""Benchmark of the lockstep node graph: real-time factor and where each step's time goes.

Runs figure8 with LADRC through the real graph (five node processes; with ``+rec`` a recorder
too) once per variant and round, in one invocation so that the variants see the same machine
load (``--rounds N``, default 3: the variants run in turn N times, paired runs, medians).
Variants (``--variants``, default ``default,default+rec``):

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

Two yardsticks run in every round, so that the graph's figures are read against what this
machine can do at that moment:

- the bare step (``delta_studies.bench.bare_step``): the graph's step and nothing else (the
  plant's model step, the state and the clock, the three LADRC cores composed in one process
  answering, on the graph's topics, QoS, wire format and CPU pinning; with a recorder-like
  process taking every message for the ``+rec`` variants), as many steps as the graph runs,
  once per round right before the first variant it is set against. Beside every speed figure
  of a variant: ``step_over_bare=`` (its wall time per step over the bare step's of the same
  round) and ``cpu_over_bare=`` (its CPU per step over the bare step's, counted the same way:
  every process from step 0 to its exit); a ``+rec`` variant is set against the bare step with
  its recorder;
- the floor (``delta_bringup.floor``), at the start of the round: the bare round trip between
  two rclpy processes pinned as the plant and a controller are, on the graph's loop and wire
  format, and beside it a plain two-process ping-pong of the same messages
  (``bare_step.measure_pingpong``: a reused wait set, nothing of the project's loop):
  ``floor_over_pingpong`` is the floor's lockstep median over the ping-pong's.
  ``step_over_floor`` is the first variant's wall time per step over the round trip median of
  the same round, ``cpu_over_floor`` its CPU per step over the CPU of one bare round trip, and
  ``recorder_ratio`` the wall time per step of ``default+rec`` over ``default`` (when both run;
  ``bare_recorder_ratio`` the same of the bare step).

The goals (issue "speed judged against the floor"): step_over_floor <= 1.5, recorder_ratio <=
1.2, cpu_over_floor <= 2.5. For the first variant and the bare step, where the CPU goes: per
process and per thread, in us per step (``delta_studies.bench.threads``, sampled at 4 Hz from
/proc).

The last lines are ``startup_s=`` (first node process started to the plant's step 0, from the
plant's log stamp), ``cpu_per_step_us=``, ``lockstep_rtf=`` of the first variant, then
``floor_rtt_median_us=``, ``cpu_over_floor=``, ``recorder_ratio=`` (where measured),
``step_over_floor=``, ``pingpong_rtt_median_us=``, ``floor_over_pingpong=``,
``bare_step_us=``, ``bare_cpu_per_step_us=``, ``step_over_bare=`` and ``cpu_over_bare=`` (all
medians of the rounds; the ratios paired by round).
"""

import argparse
import math
import os
import re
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
from delta_studies.bench.bare_step import (
    BareRun,
    children_cpu_s,
    controller_values,
    measure_pingpong,
    run_bare_step,
    running_descendants_cpu_s,
)
from delta_studies.bench.threads import ThreadSampler, breakdown_lines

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


def over_bare(step_us: float, cpu_us: float, bare: BareRun) -> str:
    """``step_over_bare=`` and ``cpu_over_bare=`` of a run's wall time and CPU per step [us]
    against the bare step's."""
    return f"step_over_bare={step_us / bare.step_us:.2f} cpu_over_bare={cpu_us / bare.cpu_us:.2f}"


def main() -> int:
    parser = argparse.ArgumentParser(
        prog="scripts/bench_graph",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--duration", type=float, default=5.0, help="simulated seconds per run")
    parser.add_argument(
        "--variants",
        default="default,default+rec",
        help=f"comma-separated, the first is the reference: {', '.join(VARIANTS)} "
        "(each also with +rec)",
    )
    parser.add_argument(
        "--rounds",
        "--repeat",
        dest="rounds",
        type=int,
        default=3,
        help="rounds: the yardsticks and the variants in turn, this many times (paired)",
    )
    parser.add_argument(
        "--floor-count",
        type=int,
        default=3000,
        help="round trips per floor and ping-pong measurement",
    )
    args = parser.parse_args()
    variants = args.variants.split(",")
    unknown = []
    for name in variants:
        try:
            variant(name)
        except KeyError:
            unknown.append(name)
    if unknown or args.rounds < 1:
        parser.error(f"unknown variant(s) {unknown} (known: {', '.join(VARIANTS)}) or --rounds < 1")
    scenario = load_scenario("figure8", duration_s=args.duration)
    runs: dict[str, list[float]] = {v: [] for v in variants}
    cpu: dict[str, list[float]] = {v: [] for v in variants}
    startup: dict[str, list[float]] = {v: [] for v in variants}
    step: dict[str, list[float]] = {v: [] for v in variants}
    against: dict[str, list[tuple[float, float]]] = {v: [] for v in variants}  # over the bare
    floors, pingpongs = [], []
    bares: dict[bool, list[BareRun]] = {False: [], True: []}  # by recorder
    recording = sorted({variant(v)[3] for v in variants})  # the bare steps the variants need
    pinned = variant(variants[0])[0].cpu_pinning  # the yardsticks pinned as the first variant
    controllers = controller_values()
    with tempfile.TemporaryDirectory(prefix="bench_graph_") as tmp:
        for round_ in range(args.rounds):
            floor = measure_floor("lockstep", args.floor_count, cpus=floor_cpus(pinned))
            floors.append(floor)
            print(f"{'floor':>16}: {floor.summary()}", flush=True)
            pingpong = measure_pingpong(args.floor_count, cpus=floor_cpus(pinned))
            pingpongs.append(pingpong)
            print(
                f"{'ping-pong':>16}: {pingpong.summary()}; floor_over_pingpong="
                f"{floor.rtt_median_us / pingpong.rtt_median_us:.2f}",
                flush=True,
            )
            for name in variants:
                record = variant(name)[3]
                if len(bares[record]) <= round_:  # its bare step, right before it
                    bare = run_bare_step(
                        scenario.steps, record=record, pinning=pinned, controllers=controllers
                    )
                    if not (bare.answered_every_step and bare.consecutive):
                        raise SystemExit(
                            f"bench_graph: the bare step missed answers: {bare.summary()}"
                        )
                    bares[record].append(bare)
                    label = "bare+rec" if record else "bare"
                    print(f"{label:>16}: {bare.summary()}", flush=True)
                    print("\n".join(bare.breakdown), flush=True)
                run = run_variant(scenario, name, Path(tmp) / f"{name}-{round_}")
                runs[name].append(run.rtf)
                cpu[name].append(run.cpu_us)
                startup[name].append(run.startup_s)
                step[name].append(run.step_us)
                bare = bares[variant(name)[3]][-1]
                against[name].append((run.step_us / bare.step_us, run.cpu_us / bare.cpu_us))
                print(
                    f"{name:>16}: real-time factor {run.rtf:.2f}; {run.split}; "
                    f"{over_bare(run.step_us, run.cpu_us, bare)}; CPU of all "
                    f"processes {run.cpu_us:.0f} us per step (after start-up); bring-up "
                    f"{run.startup_s:.2f} s; {run.step_us / floor.rtt_median_us:.2f}x the "
                    "floor's round trip",
                    flush=True,
                )
                if name == variants[0]:
                    print(f"{'':>16}  where its CPU went (us per step, main threads first):")
                    print("\n".join(run.breakdown), flush=True)
    first = variants[0]
    median = statistics.median
    print(f"medians of {args.rounds} round(s); ratios are paired (same round) to {first}:")
    for record in recording:
        runs_ = bares[record]
        label = "bare+rec" if record else "bare"
        print(
            f"{label:>16}: {median(b.step_us for b in runs_):.0f} us per step, CPU "
            f"{median(b.cpu_us for b in runs_):.0f} us per step "
            f"({median(b.loop_cpu_us for b in runs_):.0f} in the loop)"
        )
    for name in variants:
        rtf_ratio = median(a / b for a, b in zip(runs[name], runs[first]))
        cpu_ratio = median(a / b for a, b in zip(cpu[name], cpu[first]))
        print(
            f"{name:>16}: real-time factor {median(runs[name]):.2f} "
            f"(x{rtf_ratio:.2f}), CPU {median(cpu[name]):.0f} us per step "
            f"(x{cpu_ratio:.2f}), bring-up {median(startup[name]):.2f} s; "
            f"step_over_bare={median(a for a, _ in against[name]):.2f} "
            f"cpu_over_bare={median(c for _, c in against[name]):.2f}"
            + (" (against the bare step with its recorder)" if variant(name)[3] else "")
        )
    step_over_floor = median(s / f.rtt_median_us for s, f in zip(step[first], floors))
    cpu_over_floor = median(c / f.cpu_per_roundtrip_us for c, f in zip(cpu[first], floors))
    print(f"startup_s={median(startup[first]):.2f}")
    print(f"cpu_per_step_us={median(cpu[first]):.0f}")
    print(f"lockstep_rtf={median(runs[first]):.3f}")
    print(f"floor_rtt_median_us={median(f.rtt_median_us for f in floors):.0f}")
    print(f"floor_rtt_p99_us={median(f.rtt_p99_us for f in floors):.0f}")
    floor_cpu = median(f.cpu_per_roundtrip_us for f in floors)
    print(f"floor_cpu_per_roundtrip_us={floor_cpu:.0f}")
    print(f"cpu_over_floor={cpu_over_floor:.2f} (goal <= 2.5)")
    if "default" in step and "default+rec" in step:
        ratio = median(a / b for a, b in zip(step["default+rec"], step["default"]))
        print(f"recorder_ratio={ratio:.2f} (goal <= 1.2)")
    if bares[True] and bares[False]:
        ratio = median(a.step_us / b.step_us for a, b in zip(bares[True], bares[False]))
        print(f"bare_recorder_ratio={ratio:.2f}")
    print(f"step_over_floor={step_over_floor:.2f} (goal <= 1.5; {first})")
    print(f"pingpong_rtt_median_us={median(p.rtt_median_us for p in pingpongs):.0f}")
    over_pingpong = median(f.rtt_median_us / p.rtt_median_us for f, p in zip(floors, pingpongs))
    print(f"floor_over_pingpong={over_pingpong:.2f}")
    reference = bares[variant(first)[3]]
    print(f"bare_step_us={median(b.step_us for b in reference):.0f}")
    print(f"bare_cpu_per_step_us={median(b.cpu_us for b in reference):.0f}")
    print(f"step_over_bare={median(a for a, _ in against[first]):.2f} ({first})")
    print(f"cpu_over_bare={median(c for _, c in against[first]):.2f} ({first})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
