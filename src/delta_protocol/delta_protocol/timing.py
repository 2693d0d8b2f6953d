"""Loop-timing statistics of the realtime mode: command age and deadline misses.

For each control period the plant integrates, and each joint:
  command age   = wall time from the plant handing the state a command answers to DDS (just
                  before its publish call) to applying the command (s);
  deadline miss = the period was integrated without the command computed for its own state
                  (the joint's latest command answers an older state: zero-order hold of stale
                  data).
Timer lateness (how late the period started against the ideal wall-clock schedule) is kept too,
and the misses over time: per block of ``BLOCK_PERIODS`` consecutive periods, how many commands
were stale (``timeline``), so that a disturbance of known time (a burst of requests) can be
compared with the periods around it.
"""

from __future__ import annotations

import math

import numpy as np

BLOCK_PERIODS = 100
"""Periods per block of the miss timeline (0.1 s at 1 kHz)."""


class LoopTimingStats:
    """Accumulates per-period timing samples; ``summary()`` gives percentiles and rates."""

    def __init__(self, control_period_s: float) -> None:
        self.control_period_s = control_period_s
        self.ages_s: list[float] = []
        self.fresh: list[bool] = []
        self.late_s: list[float] = []
        self.block_misses: list[int] = []  # stale commands per block of BLOCK_PERIODS periods
        self._misses = 0  # stale commands of the period being integrated

    def add_command(self, joint: str, fresh: bool, age_s: float) -> None:
        """One joint's command as applied to one period."""
        self.fresh.append(bool(fresh))
        self._misses += not fresh
        if math.isfinite(age_s):
            self.ages_s.append(age_s)

    def add_period(self, late_by_s: float) -> None:
        """One integrated period that started ``late_by_s`` after its ideal wall time (after
        its commands were added)."""
        if len(self.late_s) % BLOCK_PERIODS == 0:
            self.block_misses.append(0)
        self.block_misses[-1] += self._misses
        self._misses = 0
        self.late_s.append(late_by_s)

    def timeline(self) -> dict:
        """The misses over time: ``misses_per_block[b]`` stale commands in periods
        [b BLOCK_PERIODS, (b + 1) BLOCK_PERIODS) (the last block may be shorter)."""
        return {"block_periods": BLOCK_PERIODS, "misses_per_block": list(self.block_misses)}

    def summary(self) -> dict[str, float]:
        """Percentiles in microseconds, rates as fractions; NaN where there is no sample."""

        def pct(values: list[float], q: float) -> float:
            return float(np.percentile(values, q) * 1e6) if values else math.nan

        periods = len(self.late_s)
        misses = self.fresh.count(False)
        return {
            "periods": periods,
            "commands": len(self.fresh),
            "command_age_min_us": pct(self.ages_s, 0),
            "command_age_p50_us": pct(self.ages_s, 50),
            "command_age_p99_us": pct(self.ages_s, 99),
            "command_age_max_us": pct(self.ages_s, 100),
            "deadline_miss_rate": misses / len(self.fresh) if self.fresh else math.nan,
            "period_late_p50_us": pct(self.late_s, 50),
            "period_late_p99_us": pct(self.late_s, 99),
        }
