"""The bare step (delta_studies.bench.bare_step), the benches' yardstick: real processes on their
own domain. What it measures is not asserted; that it runs the graph's step is."""

from __future__ import annotations

import pytest

from delta_protocol.names import CLOCK_TOPIC, JOINTS, STATE_TOPIC, effort_topic
from delta_studies.bench.bare_step import measure_pingpong, run_bare_step

pytestmark = pytest.mark.ros
STEPS = 200


def test_lockstep_bare_step_answers_every_step_in_order(ros_env):
    run = run_bare_step(STEPS, env=ros_env)
    assert run.steps == STEPS
    assert run.plant["steps"] == STEPS and run.plant["finite"]
    # every joint answered each state 0..STEPS-1 once, one period apart, and the plant took
    # nothing stamped for another step
    assert run.controllers["answered"] == [STEPS] * len(JOINTS)
    assert run.controllers["first_stamp_ns"] == [0] * len(JOINTS)
    period_ns = run.plant["period_ns"]
    assert run.controllers["last_stamp_ns"] == [(STEPS - 1) * period_ns] * len(JOINTS)
    assert run.controllers["gaps"] == [0] * len(JOINTS)
    assert run.plant["unexpected"] == 0
    assert run.plant["answers"] == len(JOINTS) * STEPS + run.plant["repeats"]
    assert run.answered_every_step and run.consecutive
    assert run.recorder is None
    assert run.step_us > 0 and run.cpu_us > 0 and run.loop_cpu_us > 0
    assert set(run.split_us) == {"wait", "integrate", "publish"}


def test_the_recorder_takes_every_message_of_the_step(ros_env):
    run = run_bare_step(STEPS, record=True, env=ros_env)
    assert run.answered_every_step and run.consecutive
    received = run.recorder["received"]
    # step 0 may have been re-sent (and answered again) before every reader had it
    assert received[STATE_TOPIC] >= STEPS
    assert all(received[effort_topic(j)] >= STEPS for j in JOINTS)
    assert 0 < received[CLOCK_TOPIC] <= received[STATE_TOPIC]  # /clock: best effort, as recorded


def test_the_reader_in_the_plants_process_takes_every_message_of_the_step(ros_env):
    run = run_bare_step(STEPS, record=True, reader_in_plant=True, env=ros_env)
    assert run.answered_every_step and run.consecutive
    assert run.reader_in_plant and "recorder in the plant's process" in run.summary()
    received = run.recorder["received"]
    assert received[STATE_TOPIC] >= STEPS
    assert all(received[effort_topic(j)] >= STEPS for j in JOINTS)
    assert 0 < received[CLOCK_TOPIC] <= received[STATE_TOPIC]


def test_realtime_bare_step_judges_every_period(ros_env):
    run = run_bare_step(STEPS, mode="realtime", env=ros_env)
    assert run.steps == STEPS
    stats = run.stats
    assert stats["periods"] == STEPS
    assert stats["commands"] == len(JOINTS) * (STEPS - 1)  # judged from period 2, per joint
    assert 0.0 <= stats["deadline_miss_rate"] <= 1.0
    assert sum(run.plant["misses_per_block"]) == round(
        stats["deadline_miss_rate"] * stats["commands"]
    )
    assert run.controllers["first_stamp_ns"] == [0] * len(JOINTS)
    assert run.plant["unexpected"] == 0


def test_plain_pingpong_measures_every_round_trip(ros_env):
    pingpong = measure_pingpong(count=STEPS, warmup=20, env=ros_env)
    assert pingpong.count == STEPS
    assert 0 < pingpong.rtt_median_us <= pingpong.rtt_p99_us < 1e6
    assert pingpong.cpu_per_roundtrip_us > 0


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="lockstep or realtime"):
        run_bare_step(10, mode="sometimes")
    with pytest.raises(ValueError, match="steps >= 2"):
        run_bare_step(1)
    with pytest.raises(ValueError, match="reader_in_plant needs record"):
        run_bare_step(10, reader_in_plant=True)
