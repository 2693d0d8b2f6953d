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


def test_a_period_shorter_than_any_round_trip_misses_every_time(ros_env):
    # 20 us is far below one DDS round trip between processes: nearly every period misses (a
    # period whose start the loop reaches late may find its answer in: the plant's rule too)
    floor = measure_floor("realtime", count=200, period_s=20e-6, warmup=20, env=ros_env)
    assert floor.count == 200
    assert floor.miss_rate > 0.5
