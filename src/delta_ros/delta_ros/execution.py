"""How a run's processes execute: one typed, frozen options object, passed down, never read from
the environment.

``ExecutionOptions`` holds every choice that changes how the graph runs but not what it computes:

========================  =======  =========================================================
field                     default  meaning
========================  =======  =========================================================
``executor``              lean     how each node spins: lean (delta_ros.lean_spin), single
                                   (rclpy SingleThreadedExecutor) or events (EventsExecutor)
``composed_controllers``  True     the three joint controllers in one process (False: one
                                   process per node; docs/performance.md has the figures)
``cpu_pinning``           True     the plant on one CPU, the controllers on the others
``realtime_scheduling``   True     realtime runs ask for SCHED_FIFO and locked memory
``parameter_services``    True     every node serves its parameter services
``gc_freeze``             True     ``gc.freeze()`` after start-up (delta_ros.run)
``batch_scheduling``      True     the middleware's event threads of a process under normal
                                   scheduling (the recorder: every middleware thread, and its
                                   own) under SCHED_BATCH (delta_ros.realtime.batch_middleware)
``trajectory_niceness``   5        nice value of the trajectory node (it works a step ahead)
========================  =======  =========================================================

It is built in one of three places: a command line (``add_arguments`` / ``from_arguments`` of
scripts/bringup, scripts/experiment, the benchmarks), a scenario's ``execution:`` block
(``from_dict``), or in code. The bring-up (``delta_bringup.plan.plan_graph``) applies the
process-level fields itself and hands the node-level ones (executor, parameter services, GC
freeze, batch scheduling) to each node as command-line arguments before ``--ros-args``
(``node_arguments``), which ``delta_ros.run`` reads back (``split_node_arguments``).
``to_dict`` is what a run's record keeps.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

EXECUTORS = ("lean", "single", "events")

# The node-level fields, as each node process takes them on its command line.
_NODE_FLAGS = {
    "executor": "--executor",
    "parameter_services": "--parameter-services",
    "gc_freeze": "--gc-freeze",
    "batch_scheduling": "--batch-scheduling",
}


class ExecutionOptionsError(ValueError):
    """An execution option out of its range, or an unknown one (the message names it)."""


def _on_off(value: bool) -> str:
    return "on" if value else "off"


def _parse_on_off(name: str, text: str) -> bool:
    if text not in ("on", "off"):
        raise ExecutionOptionsError(f"{name} must be on or off, got {text!r}")
    return text == "on"


@dataclass(frozen=True)
class ExecutionOptions:
    """How the graph's processes run (module docstring)."""

    executor: str = "lean"
    composed_controllers: bool = True  # the fastest layout that keeps graph == offline
    cpu_pinning: bool = True
    realtime_scheduling: bool = True
    parameter_services: bool = True
    gc_freeze: bool = True
    batch_scheduling: bool = True
    trajectory_niceness: int = 5

    def __post_init__(self) -> None:
        if self.executor not in EXECUTORS:
            raise ExecutionOptionsError(
                f"execution.executor must be one of {EXECUTORS}, got {self.executor!r}"
            )
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type in ("bool", bool) and not isinstance(value, bool):
                raise ExecutionOptionsError(
                    f"execution.{f.name} must be true or false, got {value!r}"
                )
        nice = self.trajectory_niceness
        if isinstance(nice, bool) or not isinstance(nice, int) or not -20 <= nice <= 19:
            raise ExecutionOptionsError(
                f"execution.trajectory_niceness must be an integer in [-20, 19], got {nice!r}"
            )

    def to_dict(self) -> dict[str, Any]:
        """Every field by name (plain values: a run's record, a scenario's block)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None) -> ExecutionOptions:
        """The options of a mapping (a scenario's ``execution:`` block, a run's record); absent
        keys keep their defaults, an unknown key is refused by name."""
        if data is None:
            return cls()
        if not isinstance(data, Mapping):
            raise ExecutionOptionsError(f"execution must be a mapping, got {data!r}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(str(k) for k in data if k not in known)
        if unknown:
            raise ExecutionOptionsError(
                f"execution: unknown key(s) {unknown}; known: {sorted(known)}"
            )
        return cls(**dict(data))

    def node_arguments(self) -> tuple[str, ...]:
        """The node-level fields as a node's command-line arguments (before ``--ros-args``)."""
        return (
            f"{_NODE_FLAGS['executor']}={self.executor}",
            f"{_NODE_FLAGS['parameter_services']}={_on_off(self.parameter_services)}",
            f"{_NODE_FLAGS['gc_freeze']}={_on_off(self.gc_freeze)}",
            f"{_NODE_FLAGS['batch_scheduling']}={_on_off(self.batch_scheduling)}",
        )


def split_node_arguments(argv: Sequence[str]) -> tuple[ExecutionOptions, list[str]]:
    """The node-level options of a node's command line, and the command line without them.

    Reads ``--executor=KIND``, ``--parameter-services=on|off``, ``--gc-freeze=on|off`` and
    ``--batch-scheduling=on|off`` (``node_arguments``) wherever they stand before
    ``--ros-args``; absent ones keep their defaults. Raises ExecutionOptionsError for a bad value.
    """
    values: dict[str, Any] = {}
    rest: list[str] = []
    flags = {flag: name for name, flag in _NODE_FLAGS.items()}
    in_ros_args = False
    for arg in argv:
        if arg == "--ros-args":
            in_ros_args = True
        flag, _, value = arg.partition("=")
        if not in_ros_args and flag in flags:
            name = flags[flag]
            values[name] = value if name == "executor" else _parse_on_off(flag, value)
            continue
        if arg == "--":
            in_ros_args = False
        rest.append(arg)
    return ExecutionOptions(**values), rest


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options as command-line flags (scripts/bringup, scripts/experiment, benchmarks)."""
    group = parser.add_argument_group("execution (how the processes run, not what they compute)")
    group.add_argument("--executor", choices=EXECUTORS, help="how each node spins (default: lean)")
    group.add_argument(
        "--composed-controllers",
        action="store_const",
        const=True,
        help="the three joint controllers in one process (the default)",
    )
    group.add_argument(
        "--separate-controllers",
        dest="composed_controllers",
        action="store_const",
        const=False,
        help="one process per controller node, as `ros2 run` starts them one by one",
    )
    group.add_argument(
        "--no-cpu-pinning",
        dest="cpu_pinning",
        action="store_const",
        const=False,
        help="leave the plant and the controllers unpinned",
    )
    group.add_argument(
        "--no-realtime-scheduling",
        dest="realtime_scheduling",
        action="store_const",
        const=False,
        help="realtime runs without SCHED_FIFO and locked memory",
    )
    group.add_argument(
        "--no-parameter-services",
        dest="parameter_services",
        action="store_const",
        const=False,
        help="nodes without parameter services",
    )
    group.add_argument(
        "--no-gc-freeze",
        dest="gc_freeze",
        action="store_const",
        const=False,
        help="no gc.freeze() after start-up",
    )
    group.add_argument(
        "--no-batch-scheduling",
        dest="batch_scheduling",
        action="store_const",
        const=False,
        help="leave the middleware's event threads and the recorder under SCHED_OTHER",
    )
    group.add_argument(
        "--trajectory-niceness", type=int, help="nice value of the trajectory node (default 5)"
    )


def from_arguments(
    args: argparse.Namespace, base: ExecutionOptions | None = None
) -> ExecutionOptions:
    """``base`` (a scenario's options, default the defaults) with the flags of ``add_arguments``
    that were given on the command line."""
    given = {
        f.name: getattr(args, f.name)
        for f in fields(ExecutionOptions)
        if getattr(args, f.name, None) is not None
    }
    return replace(base or ExecutionOptions(), **given)
