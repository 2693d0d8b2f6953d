"""The end-of-run announcement's message (delta_ros.run_end): the shape COMMON to every node."""

from __future__ import annotations

import json

import pytest
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

from delta_ros.qos import LATCHED_QOS
from delta_ros.run_end import REASONS, RunEnd, build_run_end, parse_run_end


def test_completed_run_is_level_ok_with_the_four_keys_as_text() -> None:
    msg = build_run_end(RunEnd("completed", 0, 5000, 5.0, "run completed: t = 5.000 s"))
    assert msg.level == b"\x00" and msg.name == "plant"
    assert msg.message == "run completed: t = 5.000 s"
    assert [(kv.key, kv.value) for kv in msg.values] == [
        ("exit_code", "0"),
        ("reason", "completed"),
        ("steps", "5000"),
        ("sim_time_s", "5.0"),
    ]


@pytest.mark.parametrize("reason", [r for r in REASONS if r != "completed"])
def test_every_other_reason_is_level_error_and_round_trips(reason: str) -> None:
    end = RunEnd(reason, 1, 17, 0.017, f"stopped: {reason}")
    msg = build_run_end(end)
    assert msg.level == b"\x02"
    assert parse_run_end(msg) == end


def test_realtime_timing_travels_as_json() -> None:
    timing = {"periods": 1000, "miss_rate": 0.002, "age_p99_s": None}
    msg = build_run_end(RunEnd("completed", 0, 1000, 1.0, "ok", timing))
    (value,) = [kv.value for kv in msg.values if kv.key == "timing"]
    assert json.loads(value) == timing
    assert parse_run_end(msg).timing == timing


def test_the_verdict_is_one_line() -> None:
    msg = build_run_end(RunEnd("failed", 1, 0, 0.0, "two\nlines"))
    assert msg.message == "two lines"


def test_an_unknown_reason_is_refused() -> None:
    with pytest.raises(ValueError, match="reason"):
        RunEnd("done", 0, 1, 0.001, "x")


def _status(level: bytes, name: str = "plant", **values: str) -> DiagnosticStatus:
    return DiagnosticStatus(
        level=level, name=name, values=[KeyValue(key=k, value=v) for k, v in values.items()]
    )


@pytest.mark.parametrize(
    "msg,words",
    [
        (
            _status(
                b"\x00",
                name="other",
                exit_code="0",
                reason="completed",
                steps="1",
                sim_time_s="0.001",
            ),
            "name",
        ),
        (_status(b"\x00", exit_code="0", reason="completed", steps="1"), "sim_time_s"),
        (
            _status(b"\x00", exit_code="x", reason="completed", steps="1", sim_time_s="0"),
            "unreadable",
        ),
        (_status(b"\x02", exit_code="0", reason="completed", steps="1", sim_time_s="0"), "level"),
        (_status(b"\x00", exit_code="1", reason="failed", steps="1", sim_time_s="0"), "level"),
    ],
)
def test_a_malformed_announcement_is_refused_naming_what(msg, words) -> None:
    with pytest.raises(ValueError, match=words):
        parse_run_end(msg)


def test_a_bag_readers_integer_level_is_read_too() -> None:
    class Decoded:  # what mcap_ros2 hands back: the level as an int
        level = 2
        name = "plant"
        message = "lockstep timeout"
        values = build_run_end(RunEnd("step_timeout", 1, 3, 0.003, "x")).values

    assert parse_run_end(Decoded()).reason == "step_timeout"


def test_qos_is_reliable_transient_local_keep_last_one() -> None:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

    assert LATCHED_QOS.reliability == ReliabilityPolicy.RELIABLE
    assert LATCHED_QOS.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert LATCHED_QOS.history == HistoryPolicy.KEEP_LAST and LATCHED_QOS.depth == 1
