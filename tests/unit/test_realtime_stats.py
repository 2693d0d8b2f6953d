"""The realtime loop statistics (delta_protocol.timing) against an independent count."""

from __future__ import annotations

import math

import numpy as np
import pytest

from delta_protocol.timing import BLOCK_PERIODS, LoopTimingStats


def test_miss_rate_ages_and_the_timeline_against_numpy():
    rng = np.random.default_rng(7)
    periods = 2 * BLOCK_PERIODS + 37  # the last block is short
    fresh = rng.random((periods, 3)) > 0.2  # [period, joint]
    ages = rng.uniform(100e-6, 900e-6, (periods, 3))
    ages[5, 1] = math.nan  # a command without an age (the handshake's)
    stats = LoopTimingStats(1e-3)
    for k in range(periods):
        for j in range(3):
            stats.add_command(f"joint{j + 1}", bool(fresh[k, j]), float(ages[k, j]))
        stats.add_period(late_by_s=1e-6 * k)
    summary = stats.summary()
    assert summary["periods"] == periods and summary["commands"] == 3 * periods
    assert summary["deadline_miss_rate"] == pytest.approx(1.0 - fresh.mean(), rel=1e-12)
    finite = ages[np.isfinite(ages)]
    assert summary["command_age_p50_us"] == pytest.approx(np.percentile(finite, 50) * 1e6)
    assert summary["period_late_p99_us"] == pytest.approx(np.percentile(np.arange(periods), 99))
    timeline = stats.timeline()
    assert timeline["block_periods"] == BLOCK_PERIODS
    stale_per_period = (~fresh).sum(axis=1)
    expected = [
        int(stale_per_period[b : b + BLOCK_PERIODS].sum()) for b in range(0, periods, BLOCK_PERIODS)
    ]
    assert timeline["misses_per_block"] == expected and len(expected) == 3
    assert sum(expected) == summary["deadline_miss_rate"] * 3 * periods


def test_periods_without_judged_commands_count_no_miss():
    # the plant judges no command in periods 0 and 1 (the start's handshake)
    stats = LoopTimingStats(1e-3)
    stats.add_period(0.0)
    stats.add_period(0.0)
    stats.add_command("joint1", False, 1e-4)
    stats.add_period(0.0)
    assert stats.timeline()["misses_per_block"] == [1]
    assert math.isnan(LoopTimingStats(1e-3).summary()["deadline_miss_rate"])
