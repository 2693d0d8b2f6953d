"""Benchmark of the lockstep node graph: real-time factor and where each step's time goes.

Runs figure8 with LADRC through the real graph (five node processes; with ``+rec`` a recorder
too) once per variant, in one invocation so that the variants see the same machine load
(``--repeat N`` alternates them N times: paired runs). Variants (``--variants``):

- ``default``: the project's defaults (lean loop, plant and controllers pinned, parameter
  services served, references in windows of 100 steps, auxiliary topics every 10 steps);
- ``per-step``: one reference message per step and every auxiliary topic every step (the
  protocol before windows and decimation); ``window-only``: windows, auxiliaries every step;
- ``composed``: the three controllers in one process (``delta_ladrc controllers``);
  ``composed-events``: that, and every node on the EventsExecutor;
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
variant's run of the same round. The last lines are ``cpu_per_step_us=VALUE`` and
``lockstep_rtf=VALUE`` of the first variant, after ``startup_s=`` (first node process started to
the plant's step 0, from the plant's log stamp).
"""

import argparse
import math
import os
import re
import resource
import statistics
import sys
import tempfile
from pathlib import Path
from typing import Any

from delta_bringup.graph import run_graph
from delta_bringup.scenario import load_scenario
from delta_ros.execution import ExecutionOptions

FINISHED = re.compile(r"real-time factor ([0-9.]+)\); per step: ([0-9]+) us = (.*)$")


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
    "composed-events": ({"composed_controllers": True, "executor": "events"}, {}, {}),
    "nofreeze": ({"gc_freeze": False}, {}, {}),
    "async": ({}, {"RMW_FASTRTPS_PUBLICATION_MODE": "ASYNCHRONOUS"}, {}),
}
NODE_KEYS = {  # which node declares which of the variant parameters
    "/plant": ("aux_decimation",),
    "/trajectory": ("reference_window_steps", "aux_decimation"),
    **{f"/joint{j}/controller": ("aux_decimation",) for j in (1, 2, 3)},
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
    todo = [pid or os.getpid()]
    seen = set()
    while todo:
        parent = todo.pop()
        try:
            tasks = os.listdir(f"/proc/{parent}/task")
        except OSError:
            continue
        for task in tasks:
            try:
                with open(f"/proc/{parent}/task/{task}/children") as stream:
                    kids = [int(k) for k in stream.read().split()]
            except OSError:
                continue
            for kid in kids:
                if kid in seen:
                    continue
                seen.add(kid)
                todo.append(kid)
                try:
                    with open(f"/proc/{kid}/stat") as stream:
                        fields = stream.read().rsplit(")", 1)[1].split()
                    total += (int(fields[11]) + int(fields[12])) / tick
                except (OSError, IndexError, ValueError):
                    pass
    return total


def run_variant(scenario, name: str, workdir: Path) -> tuple[float, str, float, float]:
    """(real-time factor, the plant's split, CPU time of all node processes per step [us],
    from the moment the graph connected to the end of the run, its stop included, and the
    bring-up time: first process started to step 0 [s])."""
    options, extra_env, overrides, record = variant(name)
    env = dict(os.environ, **extra_env)
    cpu_before = children_cpu_s()
    at_start: list[float] = []

    def say(line: str) -> None:
        if "graph connected" in line and not at_start:
            at_start.append(running_descendants_cpu_s())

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
    used = children_cpu_s() - cpu_before - (at_start[0] if at_start else 0.0)
    cpu_us = used / scenario.steps * 1e6
    if result.returncode != 0:
        raise SystemExit(f"bench_graph: the {name} run failed: {result.failure}")
    log = (workdir / "logs" / "plant.log").read_text()
    match = FINISHED.search(log)
    if not match:
        raise SystemExit(f"bench_graph: no timing line in the plant log of the {name} run")
    split = f"{match.group(2)} us per step = {match.group(3)}"
    return float(match.group(1)), split, cpu_us, result.startup_s or math.nan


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
    with tempfile.TemporaryDirectory(prefix="bench_graph_") as tmp:
        for round_ in range(args.repeat):
            for name in variants:
                rtf, split, cpu_us, up_s = run_variant(
                    scenario, name, Path(tmp) / f"{name}-{round_}"
                )
                runs[name].append(rtf)
                cpu[name].append(cpu_us)
                startup[name].append(up_s)
                print(
                    f"{name:>16}: real-time factor {rtf:.2f}; {split}; CPU of all "
                    f"processes {cpu_us:.0f} us per step (after start-up); bring-up "
                    f"{up_s:.2f} s",
                    flush=True,
                )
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
    print(f"startup_s={statistics.median(startup[first]):.2f}")
    print(f"cpu_per_step_us={statistics.median(cpu[first]):.0f}")
    print(f"lockstep_rtf={statistics.median(runs[first]):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
