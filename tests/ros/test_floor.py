"""The machine's floor (delta_bringup.floor): two real rclpy processes on their own domain."""

from __future__ import annotations

import pytest

from delta_bringup.floor import measure_floor

pytestmark = pytest.mark.ros


def test_lockstep_floor_measures_every_round_trip(ros_env):
    floor = measure_floor("lockstep", count=300, warmup=50, env=ros_env)
    assert floor.count == 300
    assert 0 < floor.rtt_median_us <= floor.rtt_p99_us < 1e6
    assert floor.cpu_per_roundtrip_us > 0
    assert floor.miss_rate is None


def test_realtime_floor_counts_periods_and_misses(ros_env):
    floor = measure_floor("realtime", count=400, period_s=1e-3, warmup=50, env=ros_env)
    assert floor.count == 400  # one verdict per measured period
    assert 0.0 <= floor.miss_rate <= 1.0
    assert floor.period_us == pytest.approx(1000.0)
    assert len(floor.summary()) > 0


def test_a_period_whose_answer_never_comes_is_a_miss(ros_env):
    # the echo takes every ping and never answers: each period starts before its pong, so every
    # measured period is a miss, whatever the machine's timing (a check of the plant's rule that
    # a short period would make only likely: one whose start the loop reaches late finds its
    # answer in)
    floor = measure_floor(
        "realtime", count=200, period_s=1e-3, warmup=20, env=ros_env, answer=False
    )
    assert floor.count == 200
    assert floor.miss_rate == 1.0


def test_a_lockstep_ping_without_answers_is_refused():
    with pytest.raises(ValueError, match="answer=False needs mode='realtime'"):
        measure_floor("lockstep", answer=False)
