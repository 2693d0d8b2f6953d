"""The controllers' answer times in a realtime run, from the DDS publish times a bag holds.

A recording keeps, with every message, its publish time: the DDS source timestamp, the wall
clock of the publishing process when it handed the message to DDS (docs/recording.md). The
plant and the controllers run on one machine and stamp with the same system clock, so for the
state of step k (stamp t_k) and joint i

    a_k,i = (publish time of /jointN/effort_command stamped t_k)
            - (publish time of /joint_states stamped t_k)                [s]

is the controller's answer time: DDS carrying the state to the controller, the controller
taking it, computing u_k and publishing it. It is given here in control periods h. In
realtime the plant applies, at the start of each period, the newest command that has arrived
(docs/stepping.md), so an answer has about one period to arrive to act in the next period: 1 h
is the budget. The plant's own measurement (``plant_timing``, the /plant/run_end summary:
command age = wall time from handing the state to DDS to the start of the period that applies
the command, percentiles in us, and the deadline-miss rate) is carried along, converted to
periods, for the figure to mark (delta_analysis.figures ``timing.png``).

Which messages: per stamp the first message of the bag (the grid's rule, delta_analysis.runs);
efforts stamped with no state's stamp are not answers and are left out (counted). Step 0 is
left out: its state is the start's handshake, re-sent until every node has answered, and its
answer arrives before the realtime clock starts (the plant leaves it out of its statistics
too). Pure numbers, no drawing.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["PublishTimes", "AnswerTimes", "answer_times", "NO_SOURCE_TIMESTAMPS"]

NO_SOURCE_TIMESTAMPS = (
    "the bag's publish times are its receive times (no DDS source timestamps recorded)"
)
"""``AnswerTimes.unavailable`` of a bag whose publish times say nothing of the publishers."""


@dataclass(frozen=True)
class PublishTimes:
    """What a bag holds of when the state and the answers were published (every message)."""

    state_stamp_ns: np.ndarray  # (m,) int64: each /joint_states message's header stamp
    state_publish_ns: np.ndarray  # (m,) int64: its publish time (DDS source timestamp)
    state_log_ns: np.ndarray  # (m,) int64: its receive (log) time
    efforts: Mapping[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    # joint -> (stamp_ns (p,), publish_ns (p,)) of each /jointN/effort_command message


@dataclass(frozen=True)
class AnswerTimes:
    """Answer time per step and joint, in periods (module docstring)."""

    period_s: float  # h [s]
    joints: tuple[str, ...]
    t: np.ndarray  # (n,) t_k [s] of the states answered (step 0 left out)
    periods: np.ndarray  # (n, len(joints)) a_k,i / h; NaN where the joint has no answer to t_k
    unknown_stamps: Mapping[str, int] = field(default_factory=dict)  # efforts on no state stamp
    plant_age_p50_periods: float = math.nan  # the plant's command age p50 / h
    plant_age_p99_periods: float = math.nan
    deadline_miss_rate: float = math.nan  # the plant's: stale commands / commands
    unavailable: str = ""  # why there is no answer time at all ('' when there are some)

    @property
    def available(self) -> bool:
        return not self.unavailable

    def summary(self) -> dict[str, dict[str, float]]:
        """Per joint: ``answers``, ``median``, ``p99``, ``max`` [periods] (np.percentile, as
        the plant's percentiles), ``over_period`` (answers later than 1 h) and its fraction."""
        out: dict[str, dict[str, float]] = {}
        for i, joint in enumerate(self.joints):
            a = self.periods[:, i]
            a = a[np.isfinite(a)]
            over = int(np.count_nonzero(a > 1.0))
            out[joint] = {
                "answers": int(a.size),
                "median": float(np.percentile(a, 50)) if a.size else math.nan,
                "p99": float(np.percentile(a, 99)) if a.size else math.nan,
                "max": float(a.max()) if a.size else math.nan,
                "over_period": over,
                "over_period_fraction": over / a.size if a.size else math.nan,
            }
        return out


def _first_by_stamp(stamp_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(distinct stamps sorted, index of the first message of each in bag order)."""
    order = np.argsort(stamp_ns, kind="stable")
    unique, first = np.unique(stamp_ns[order], return_index=True)
    return unique, order[first]


def _plant_value(plant_timing: Mapping[str, Any] | None, key: str, h: float) -> float:
    try:
        value = float((plant_timing or {})[key])
    except (KeyError, TypeError, ValueError):
        return math.nan
    return value * 1e-6 / h if key.endswith("_us") else value


def answer_times(
    publish: PublishTimes,
    period_s: float,
    plant_timing: Mapping[str, Any] | None = None,
    joints: Sequence[str] = ("joint1", "joint2", "joint3"),
) -> AnswerTimes:
    """Each joint's answer time to each state of the bag, in periods (module docstring).

    Parameters
    ----------
    publish : PublishTimes
        The bag's stamps and publish times of /joint_states and the effort commands.
    period_s : float
        Control period h [s], > 0.
    plant_timing : mapping, optional
        The plant's timing summary from /plant/run_end (``command_age_p50_us``,
        ``command_age_p99_us``, ``deadline_miss_rate``), or None.
    joints : sequence of str
        The joints, in column order.

    Returns
    -------
    AnswerTimes
        ``unavailable`` names why there is none: no source timestamps in the bag (every state's
        publish time equals its log time), or no answer to a state after step 0.
    """
    if not (math.isfinite(period_s) and period_s > 0.0):
        raise ValueError(f"period_s must be > 0 s, got {period_s}")
    joints = tuple(joints)
    stamps = np.asarray(publish.state_stamp_ns, dtype=np.int64)
    grid, first = _first_by_stamp(stamps)
    keep = grid != 0  # step 0: the start's handshake
    grid, first = grid[keep], first[keep]
    state_pub = np.asarray(publish.state_publish_ns, dtype=np.int64)[first]
    periods = np.full((len(grid), len(joints)), np.nan)
    unknown: dict[str, int] = {}
    for i, joint in enumerate(joints):
        e_stamps, e_pub = publish.efforts.get(joint, (np.zeros(0, np.int64),) * 2)
        e_stamps = np.asarray(e_stamps, dtype=np.int64)
        e_pub = np.asarray(e_pub, dtype=np.int64)
        if not e_stamps.size:
            continue
        unique, e_first = _first_by_stamp(e_stamps)
        pos = np.searchsorted(grid, unique)
        on_grid = (pos < len(grid)) & (grid[np.minimum(pos, max(len(grid) - 1, 0))] == unique)
        unknown[joint] = int(np.count_nonzero(~on_grid & (unique != 0)))
        # int64 difference first: publish times are ~1.8e18 ns, beyond float64's ns
        delta_ns = e_pub[e_first[on_grid]] - state_pub[pos[on_grid]]
        periods[pos[on_grid], i] = delta_ns * 1e-9 / period_s
    unavailable = ""
    state_log = np.asarray(publish.state_log_ns, dtype=np.int64)
    if len(stamps) and np.array_equal(np.asarray(publish.state_publish_ns), state_log):
        unavailable = NO_SOURCE_TIMESTAMPS
        periods[:] = np.nan
    elif not np.any(np.isfinite(periods)):
        unavailable = "no effort command answers a state after step 0"
    return AnswerTimes(
        period_s=float(period_s),
        joints=joints,
        t=grid * 1e-9,
        periods=periods,
        unknown_stamps=unknown,
        plant_age_p50_periods=_plant_value(plant_timing, "command_age_p50_us", period_s),
        plant_age_p99_periods=_plant_value(plant_timing, "command_age_p99_us", period_s),
        deadline_miss_rate=_plant_value(plant_timing, "deadline_miss_rate", period_s),
        unavailable=unavailable,
    )
