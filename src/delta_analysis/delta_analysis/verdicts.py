"""Verdicts a bag carries that the metrics alone would hide: a run that ended early, messages
the graph published that the bag lacks, non-finite commands, messages from publishers outside
the graph, and the parameter clients that tuned the run. Read from the bag alone.

Ended early. A run planned for D seconds (the plant's ``duration_s``; 0: until stopped) at
period h has its last state at t_N = N h with N = round(D / h). A bag whose last /joint_states
stamp is before t_N ended early: the run is INCOMPLETE, whatever its integrity; one that reached
t_N is not, whatever its verdict (``invalid`` completed with non-finite commands). Who stopped
it is the plant's end-of-run announcement in the bag (/plant/run_end: its ``reason`` and
one-line verdict), else unknown. With no plan known, a verdict other than ``completed`` and
``invalid`` marks the run as ended early.

Missing messages. In lockstep the plant publishes the state of every step and integrates step k
only with every joint's effort stamped t_k: a bag whose last state is before the last step the
plant announced (/plant/run_end's ``steps``) lacks the states in between (the recording stopped,
not the run), and one whose run went past step k without an effort of joint i stamped t_k lost
that message (not the last step's: its efforts come after the plant's last integration). In
realtime a late or skipped answer is legitimate (the plant's deadline statistics count it), so
only a joint with no effort at all marks the recording as incomplete. Either way the run is
INCOMPLETE. A NaN or infinite effort is a recorded command: present, and counted as non-finite
(per joint, with its first step), which the plant's verdict ``invalid`` names too.

Foreign messages. The graph publishes every per-step topic (/joint_states, the efforts,
/joint_reference, /clock) exactly once per step, stamped t_k = k h, and re-sends step 0 with
identical content. So, per topic, a message is foreign when its stamp is off the step grid, or
when an earlier message of the same stamp differs from it (the first of each stamp is taken as
the graph's own: which of two graphs on one domain was ours is not decidable from the bag).
/parameter_events from a node that is none of the graph's and none of the parameter tools' is
foreign too. Counts per topic.

The run's own announcement. A bag recorded beside a second graph can hold that graph's latched
/plant/run_end too: :func:`judge_run_ends` tells the plant's own from the others (its rules are
in docs/verdicts.md).

Parameter clients. ``ros2 param`` (the project's stand-in, node ``/delta_param_client``, or
ros2cli's hidden ``/_ros2cli_*`` nodes) is a node on the domain for as long as a call lasts, and
rclpy publishes its own parameter declarations on /parameter_events: a parameter client at a
time, not an intruder. The change itself is the graph node's (its /parameter_events entry, and
/parameter_applied with the step it took effect at). Pure: no rclpy.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from delta_protocol.run_end import RUN_END_NAME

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

PARAMETER_CLIENTS = frozenset({"/delta_param_client"})
"""Nodes of the project's parameter tool (``ros2 param``'s stand-in, ``delta_ros.param_cli``)."""
PARAMETER_CLIENT_PREFIXES = ("/_ros2cli",)
"""Name prefixes of ros2cli's own nodes (``ros2 param`` with a ROS 2 installation)."""


def is_parameter_client(node: str) -> bool:
    """Whether ``node`` (fully qualified) is a parameter tool's node (module docstring)."""
    name = node if node.startswith("/") else f"/{node}"
    return name in PARAMETER_CLIENTS or name.startswith(PARAMETER_CLIENT_PREFIXES)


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


def missing_efforts(
    command: np.ndarray, mode: str, present: np.ndarray | None = None
) -> dict[str, int]:
    """Per joint with missing effort commands (module docstring), how many steps lack one.

    Parameters
    ----------
    command : (N, 3) float array
        Each joint's effort command placed on the state grid by exact stamp; NaN where the bag
        has none.
    mode : str
        The plant's mode: lockstep counts every step but the last; any other mode counts a joint
        only when it has no effort at all (then all N steps).
    present : (N, 3) bool array, optional
        Whether the bag holds an effort of that joint stamped with that step, its value finite
        or not (a NaN command is a recorded command); default: where ``command`` is finite.
    """
    command = np.asarray(command, dtype=float)
    absent = ~(np.isfinite(command) if present is None else np.asarray(present, dtype=bool))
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


def non_finite_efforts(
    command: np.ndarray, present: np.ndarray, t: np.ndarray
) -> dict[str, tuple[int, int, float]]:
    """Per joint with recorded non-finite effort commands: (how many, first step, its time [s]).

    ``command`` (N, 3) holds the efforts on the state grid, ``present`` (N, 3) whether the bag
    has one there, ``t`` (N,) the step times; the step number is round(t / h) as the stamps
    give it, so the first row of the grid need not be step 0.
    """
    command = np.asarray(command, dtype=float)
    bad = np.asarray(present, dtype=bool) & ~np.isfinite(command)
    h = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    out = {}
    for i in range(command.shape[1]):
        rows = np.flatnonzero(bad[:, i])
        if rows.size:
            first = int(rows[0])
            step = int(round(t[first] / h)) if h > 0 else first
            out[f"joint{i + 1}"] = (int(rows.size), step, float(t[first]))
    return out


def describe_non_finite(counts: Mapping[str, tuple[int, int, float]], steps: int) -> str:
    """One line naming the joints with non-finite commands, or ''."""
    if not counts:
        return ""
    return "non-finite effort commands in the bag (recorded; the plant applies them as 0 N m): " + (
        ", ".join(
            f"{joint} {n} of {steps} steps, the first at step {step} (t = {t:.3f} s)"
            for joint, (n, step, t) in counts.items()
        )
    )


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
    """Per node outside ``graph`` that is no parameter client (:func:`is_parameter_client`),
    how many /parameter_events it published."""
    counts: dict[str, int] = {}
    for node in nodes:
        name = node if node.startswith("/") else f"/{node}"
        if name not in graph and not is_parameter_client(name):
            counts[name] = counts.get(name, 0) + 1
    return counts


def parameter_clients(events: Iterable[tuple[str, float]]) -> dict[str, list[float]]:
    """Per parameter client (:func:`is_parameter_client`), the times [s] of its
    /parameter_events, from ``(node, time)`` pairs; in time order."""
    out: dict[str, list[float]] = {}
    for node, t in events:
        name = node if node.startswith("/") else f"/{node}"
        if is_parameter_client(name):
            out.setdefault(name, []).append(float(t))
    return {name: sorted(times) for name, times in out.items()}


def describe_parameter_clients(clients: Mapping[str, Sequence[float]]) -> str:
    """One line naming the parameter clients seen on the domain and when, or ''."""
    if not clients:
        return ""
    parts = []
    for name, times in clients.items():
        shown = ", ".join(f"{t:.3f}" for t in sorted(set(round(t, 3) for t in times))[:5])
        more = " ..." if len(set(round(t, 3) for t in times)) > 5 else ""
        parts.append(f"{name} at t = {shown}{more} s")
    return (
        "parameter client(s) on the domain (ros2 param; their own parameter declarations on "
        "/parameter_events): " + ", ".join(parts)
    )


def describe_foreign(
    counts: Mapping[str, int], events: Mapping[str, int], run_ends: Sequence[str] = ()
) -> str:
    """One line naming the foreign messages, or '' when there are none; ``run_ends``: another
    plant's announcements, each described (:func:`describe_foreign_run_end`)."""
    parts = [f"{n} on {topic}" for topic, n in counts.items() if n]
    parts += [f"{n} /parameter_events from {node}" for node, n in events.items() if n]
    parts += list(run_ends)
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


def describe_run_end(announced: Mapping[str, str] | None) -> str:
    """The plant's verdict of a ``run_end_verdict`` as one line, e.g. ``intruder (plant exit
    code 3, 0 steps, t = 0.000 s): foreign publisher(s) ...``; '' for None."""
    if not announced:
        return ""
    facts = []
    if "exit_code" in announced:
        facts.append(f"plant exit code {announced['exit_code']}")
    if "steps" in announced:
        facts.append(f"{announced['steps']} steps")
    with contextlib.suppress(KeyError, ValueError):
        facts.append(f"t = {float(announced['sim_time_s']):.3f} s")
    head = announced.get("reason", "unknown reason")
    if facts:
        head += f" ({', '.join(facts)})"
    return f"{head}: {announced.get('message', '')}"


@dataclass(frozen=True)
class Announcement:
    """One /plant/run_end message of a bag: its content (:func:`run_end_verdict`'s dict), its
    DiagnosticStatus name, and when it was received (log time) and published (DDS source
    timestamp) [ns]."""

    values: Mapping[str, str]
    name: str
    log_time_ns: int
    publish_time_ns: int

    def end_ns(self, period_s: float) -> int | None:
        """The simulated time it announces the run reached [ns]: ``sim_time_s``, else
        ``steps`` x ``period_s``; None when it says neither."""
        with contextlib.suppress(KeyError, ValueError, OverflowError):
            return int(round(float(self.values["sim_time_s"]) * 1e9))
        with contextlib.suppress(KeyError, ValueError):
            if period_s > 0:
                return int(round(int(self.values["steps"]) * period_s * 1e9))
        return None


def announcements(messages: Sequence[Any], log_ns: Sequence[int], publish_ns: Sequence[int]):
    """The :class:`Announcement` of each decoded /plant/run_end message, in bag order."""
    return [
        Announcement(
            run_end_verdict([m]) or {},
            str(getattr(m, "name", "")),
            int(log),
            int(published),
        )
        for m, log, published in zip(messages, log_ns, publish_ns, strict=True)
    ]


def judge_run_ends(
    found: Sequence[Announcement],
    first_state_publish_ns: int | None,
    last_state_ns: int | None,
    period_s: float,
) -> tuple[int | None, dict[int, str]]:
    """Which of a bag's announcements is the run's own (module docstring): (its index or None,
    {index: why it is another plant's} for the others).

    ``first_state_publish_ns``: the earliest publish time of the bag's /joint_states;
    ``last_state_ns``: their latest header stamp (None, both, for a bag without states);
    ``period_s``: the control period, for an announcement that gives steps but no time.
    """
    tolerance_ns = 1_000  # the announced time is steps x h as a float: 1 us is far above that
    foreign: dict[int, str] = {}
    fits: list[int] = []
    for i, a in enumerate(found):
        end_ns = a.end_ns(period_s)
        why = []
        if a.name != RUN_END_NAME:
            why.append(f"not a plant's announcement (name {a.name!r})")
        if (
            end_ns is not None
            and last_state_ns is not None
            and end_ns + tolerance_ns < last_state_ns
        ):
            why.append(
                f"it announces the end at t = {end_ns * 1e-9:.3f} s, but the bag's states "
                f"reach t = {last_state_ns * 1e-9:.3f} s"
            )
        if first_state_publish_ns is not None and a.publish_time_ns < first_state_publish_ns:
            early = (first_state_publish_ns - a.publish_time_ns) * 1e-9
            why.append(f"published {early:.3f} s before the run's first state")
        if why:
            foreign[i] = "; ".join(why)
        else:
            fits.append(i)
    if not fits:
        return None, foreign

    def distance(i: int) -> tuple[float, int]:
        end_ns = found[i].end_ns(period_s)
        if end_ns is None or last_state_ns is None:
            return 0.0, -i
        return abs(end_ns - last_state_ns), -i

    own = min(fits, key=distance)
    for i in fits:
        if i != own:
            foreign[i] = (
                "a second announcement (the plant announces once): the run's own is the one "
                "whose end is nearest the bag's last state"
                if last_state_ns is not None
                else "a second announcement (the plant announces once; with no state in the "
                "bag, the last one received is taken)"
            )
    return own, foreign


def describe_foreign_run_end(announced: Announcement, why: str) -> str:
    """One announcement of another plant, for the FOREIGN line."""
    return (
        f"/plant/run_end received at t = {announced.log_time_ns * 1e-9:.3f} s that is not this "
        f"run's plant's ({why}): {describe_run_end(announced.values) or 'empty'}"
    )
