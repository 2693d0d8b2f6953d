"""Verdicts a bag carries that the metrics alone would hide: a run that ended early, messages
the graph published that the bag lacks, messages from publishers outside the graph.

Ended early. A run planned for D seconds (the plant's ``duration_s``; 0: until stopped) at
period h has its last state at t_N = N h with N = round(D / h). A bag whose last /joint_states
stamp is before t_N ended early: the run is INCOMPLETE, whatever its integrity. Who stopped it
is the plant's end-of-run announcement (/plant/run_end: its ``reason`` and one-line verdict)
when the bag holds one, else the plant's last error line in the bring-up's logs/plant.log
beside the bag, else unknown.

Missing messages. In lockstep the plant publishes the state of every step, so a bag whose last
state is before the last step the plant announced (/plant/run_end's ``steps``) lacks the states
in between: the run went on, the recording did not (the run did not end early then). And the
plant integrates step k only with every joint's effort
stamped t_k, so a bag whose run went past step k and holds no effort of joint i stamped t_k
lost that message (the last step is the exception: its efforts are computed after the plant's
last integration and may come after the recorder has stopped). In realtime a late or skipped
answer is legitimate (the plant's deadline statistics count it), so only a joint with no effort
in the bag at all marks the recording as incomplete. Either way the run is INCOMPLETE: its
torque metrics would cover a part of the run, or nothing (NaN).

Foreign messages. The graph publishes every per-step topic (/joint_states, the efforts,
/joint_reference, /clock) exactly once per step, stamped t_k = k h, and re-sends step 0 with
identical content (the plant while endpoints match, the controllers and the trajectory node
answering it again). So, per topic, a message is foreign when its stamp is off the step grid,
or when an earlier message of the same stamp differs from it (the first of each stamp is taken
as the graph's own: a second graph on the same domain, started at the same time, publishes
from the same grid, and which one was ours is not decidable from the bag). /parameter_events
from a node that is none of the graph's is foreign too. Counts per topic. Pure: no rclpy.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

GRAPH_NODES = frozenset(
    {
        "/plant",
        "/trajectory",
        "/recorder",
        "/joint1/controller",
        "/joint2/controller",
        "/joint3/controller",
    }
)
"""Fully qualified names of the graph's own nodes (their /parameter_events are its own)."""


def ended_early(
    last_stamp_ns: int, period_s: float, planned_duration_s: float | None
) -> tuple[float, float] | None:
    """``(ended_at_s, planned_s)`` when the last state (``last_stamp_ns``) is before the planned
    last step, else None (complete, or no plan known: ``planned_duration_s`` None or 0)."""
    if not planned_duration_s or planned_duration_s <= 0 or period_s <= 0:
        return None
    planned_steps = int(round(planned_duration_s / period_s))
    last_step = int(round(last_stamp_ns * 1e-9 / period_s))
    if last_step >= planned_steps:
        return None
    return last_step * period_s, planned_steps * period_s


def missing_efforts(command: np.ndarray, mode: str) -> dict[str, int]:
    """Per joint with missing effort commands (module docstring), how many steps lack one.

    Parameters
    ----------
    command : (N, 3) float array
        Each joint's effort command placed on the state grid by exact stamp; NaN where the bag
        has none.
    mode : str
        The plant's mode: lockstep counts every step but the last; any other mode counts a joint
        only when it has no effort at all (then all N steps).
    """
    command = np.asarray(command, dtype=float)
    absent = ~np.isfinite(command)
    counts = {}
    for i in range(command.shape[1]):
        if mode == "lockstep":
            n = int(np.count_nonzero(absent[:-1, i]))
        else:
            n = len(command) if absent[:, i].all() else 0
        if n:
            counts[f"joint{i + 1}"] = n
    return counts


def missing_states(
    last_stamp_ns: int, period_s: float, announced_steps: int | None, mode: str
) -> int:
    """States the plant published after the bag's last one (module docstring): lockstep, with
    the plant's announced last step known; else 0."""
    if mode != "lockstep" or announced_steps is None or period_s <= 0:
        return 0
    return max(0, int(announced_steps) - int(round(last_stamp_ns * 1e-9 / period_s)))


def describe_missing(
    counts: Mapping[str, int], steps: int, mode: str, states: int = 0, announced: int = 0
) -> str:
    """One line naming the missing states and effort commands, or '' when none are missing."""
    parts = []
    if states:
        parts.append(
            f"the last {states} state(s) the plant published (it announced {announced} steps; "
            f"the bag's states end at step {announced - states})"
        )
    if counts:
        listed = ", ".join(f"{joint} {n} of {steps} steps" for joint, n in counts.items())
        why = (
            "lockstep: the plant applied one at every step"
            if mode == "lockstep"
            else "no effort command of that joint at all"
        )
        parts.append(f"effort commands ({why}): {listed}")
    if not parts:
        return ""
    return "messages the graph published are not in the bag: " + "; ".join(parts)


def foreign_count(stamp_ns: np.ndarray, rows: np.ndarray, period_ns: int) -> int:
    """Messages of one per-step topic that the graph did not publish (module docstring).

    Parameters
    ----------
    stamp_ns : (N,) int array
        Header stamps in arrival order [ns].
    rows : (N, M) float array
        The content to compare (e.g. positions, velocities and efforts side by side); NaN
        compares equal to NaN.
    period_ns : int
        Control period h [ns].
    """
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
    rows = np.asarray(rows, dtype=float).reshape(len(stamp_ns), -1)
    if period_ns <= 0 or len(stamp_ns) == 0:
        return 0
    foreign = int(np.count_nonzero(stamp_ns % period_ns != 0))
    first: dict[int, np.ndarray] = {}
    for stamp, row in zip(stamp_ns.tolist(), rows, strict=True):
        if stamp % period_ns != 0:
            continue
        seen = first.get(stamp)
        if seen is None:
            first[stamp] = row
        elif not np.array_equal(seen, row, equal_nan=True):
            foreign += 1
    return foreign


def foreign_parameter_events(nodes: Iterable[str], graph: frozenset[str] = GRAPH_NODES) -> dict:
    """Per node outside ``graph``, how many /parameter_events it published."""
    counts: dict[str, int] = {}
    for node in nodes:
        name = node if node.startswith("/") else f"/{node}"
        if name not in graph:
            counts[name] = counts.get(name, 0) + 1
    return counts


def describe_foreign(counts: Mapping[str, int], events: Mapping[str, int]) -> str:
    """One line naming the foreign messages, or '' when there are none."""
    parts = [f"{n} on {topic}" for topic, n in counts.items() if n]
    parts += [f"{n} /parameter_events from {node}" for node, n in events.items() if n]
    if not parts:
        return ""
    return (
        "messages from publishers outside the graph (a second graph on the domain, or an "
        "intruder): " + ", ".join(parts)
    )


def run_end_verdict(messages: Sequence[Any]) -> dict[str, str] | None:
    """The plant's end-of-run announcement (/plant/run_end, diagnostic_msgs/DiagnosticStatus):
    ``{'message': ..., 'reason': ..., ...}`` from its last message, or None."""
    if not messages:
        return None
    last = messages[-1]
    values = {kv.key: kv.value for kv in getattr(last, "values", [])}
    return {"message": str(last.message), **values}


def plant_log_verdict(log_text: str) -> str:
    """The plant's last error line in its log (the bring-up's logs/plant.log), or ''."""
    for line in reversed(log_text.splitlines()):
        if "[ERROR]" in line and "[plant]" in line:
            return line.split("]: ", 1)[-1].strip()
    return ""
