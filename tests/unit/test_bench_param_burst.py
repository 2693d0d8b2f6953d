"""The burst benchmark's arithmetic (delta_studies.bench.param_burst) against independent
computations: the confidence interval, the burst's window on the plant's clock, the rates."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from delta_studies.bench.param_burst import burst_blocks, mean_ci, window_rates


def test_mean_ci_is_students_t_interval():
    values = [0.4, -1.2, 2.5, 0.9, -0.3, 1.1]
    mean, half = mean_ci(values)
    low, high = stats.t.interval(0.95, len(values) - 1, np.mean(values), stats.sem(values))
    assert mean == pytest.approx(np.mean(values), rel=1e-12)
    assert (mean - half, mean + half) == pytest.approx((low, high), rel=1e-12)
    assert math.isnan(mean_ci([1.0])[1])


def test_the_burst_window_on_the_plant_clock():
    run = {
        "clock_start_monotonic_s": 1000.0,
        "block_periods": 100,  # 0.1 s blocks at 1 kHz
        "burst": {"sent_at_monotonic_s": 1002.05, "target_answered_in_s": 1.3},
    }
    # from t = 2.05 s (block 20) to t = 3.35 s (inside block 33): blocks 20..33
    assert burst_blocks(run) == (20, 34)
    assert burst_blocks({**run, "burst": {}}) is None  # a quiet run has none


def test_window_rates_count_the_blocks_inside_and_around():
    misses = [9, 0, 3, 6, 30, 30, 6, 3, 0, 9]  # the first and the last block are left out
    run = {"block_periods": 10, "misses_per_block": misses}  # 30 commands per block
    during, around = window_rates(run, 4, 6)  # around: blocks 2, 3 and 6, 7
    assert during == pytest.approx(60 / 60)
    assert around == pytest.approx((3 + 6 + 6 + 3) / 120)
    during, around = window_rates(run, 2, 4)  # before it: blocks 0 (left out) and 1
    assert during == pytest.approx(9 / 60) and around == pytest.approx((0 + 30 + 30) / 90)
    assert all(math.isnan(v) for v in window_rates(run, 9, 12))  # nothing inside the run
