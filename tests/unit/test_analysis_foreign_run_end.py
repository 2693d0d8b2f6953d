"""Analysis believes only the run's own plant's /plant/run_end (issue 30, item 10).

A bag recorded on a domain where a second graph's plant also announced holds that plant's
latched /plant/run_end too: received when the recorder joined (log time 0 on simulated time),
published before this run's first state, and saying nothing about this run ("interrupted at
t = 0.000 s, step 0" for a run that reached 2 s). The bags here are the synthetic run of
test_analysis_synthetic (2001 lockstep steps, h = 1 ms) with announcements added as the
recorder stores them: log time on the run's simulated time, publish time the publisher's wall
clock (DDS source timestamp).
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest
import test_analysis_synthetic as syn
from rclpy.serialization import serialize_message

from delta_analysis.cli import main
from delta_analysis.runs import load_bag_run
from delta_bag import BagWriter, open_bag
from delta_ros.run_end import RunEnd, build_run_end

RUN_END = "/plant/run_end"
RUN_END_TYPE = "diagnostic_msgs/msg/DiagnosticStatus"
WALL0 = 1_760_000_000 * 10**9  # the wall clock when this run's plant published state 0
LAST_NS = 2_000_000_000  # the run's last state, step 2000

OWN = RunEnd("completed", 0, 2000, 2.0, "run completed: t = 2.000 s")
OTHER = RunEnd(
    "interrupted",
    0,
    0,
    0.0,
    "interrupted (SIGINT or SIGTERM) at t = 0.000 s, step 0",
    {"deadline_miss_rate": 0.5},  # another plant's timing must not become this run's
)


def _params(duration_s: float) -> dict:
    parameters = copy.deepcopy(syn.PARAMETERS)
    parameters["/plant"]["duration_s"] = duration_s
    return parameters


def _bag(tmp_path: Path, ends: list[tuple[RunEnd, int, int]], duration_s: float = 2.0) -> Path:
    """The synthetic run with ``ends``: (announcement, log time, publish time - WALL0) each;
    every message of the run published at WALL0 + its log time."""
    base = syn.write_bag(tmp_path / "base", syn.cached_series(), parameters=_params(duration_s))
    contents = open_bag(base)
    extra = [
        (log_ns, RUN_END, serialize_message(build_run_end(end)), WALL0 + publish_ns)
        for end, log_ns, publish_ns in ends
    ]
    messages = [
        (m.log_time_ns, m.topic, m.data, WALL0 + m.log_time_ns) for m in contents.messages()
    ]
    path = tmp_path / "run" / "bag"
    with BagWriter(path, custom_data=contents.metadata.custom_data) as bag:
        for topic in contents.topics:
            bag.add_topic(topic.name, topic.type, topic.offered_qos_profiles)
        bag.add_topic(RUN_END, RUN_END_TYPE, [])
        # in log-time order, an announcement before the run's messages of the same log time
        for log_ns, topic, data, publish_ns in sorted(
            [*messages, *extra], key=lambda m: (m[0], m[1] != RUN_END)
        ):
            bag.write(topic, data, log_ns, publish_ns)
    return path


def _analyze(bag: Path, tmp_path: Path, capsys) -> tuple[str, dict]:
    out = tmp_path / "out"
    assert main([str(bag), "--out", str(out), "--no-figures"]) == 0
    printed = capsys.readouterr().out
    return printed, json.loads((out / "metrics.json").read_text())["runs"]["bag"]["run"]


# the other plant's announcement, latched: received as the recorder joined (log time 0, on
# simulated time) and published 3 s before this run's first state
LATCHED = (OTHER, 0, -3_000_000_000)


@pytest.mark.parametrize("order", ["other_first", "other_last"])
def test_the_run_s_own_verdict_is_believed_and_the_other_plant_s_is_foreign(
    tmp_path, capsys, order
):
    """Both announcements in the bag: the other plant's first (latched, at the start) or last
    (received after ours: the other run ended later, 'the last message' was taken)."""
    own = (OWN, LAST_NS + 1, LAST_NS + 500_000)
    other = LATCHED if order == "other_first" else (OTHER, LAST_NS + 2, LAST_NS + 900_000)
    bag = _bag(tmp_path, [other, own] if order == "other_first" else [own, other])
    run = load_bag_run(bag)
    assert run.verdict.startswith("completed (plant exit code 0, 2000 steps, t = 2.000 s)"), (
        run.verdict
    )
    assert not run.ended_early and not run.missing and not run.incomplete
    assert run.plant_timing is None  # lockstep: ours announced no timing; the other's is not ours
    assert RUN_END in run.foreign and "interrupted (SIGINT or SIGTERM) at t = 0.000 s" in (
        run.foreign
    ), run.foreign
    assert "the bag's states reach t = 2.000 s" in run.foreign, run.foreign
    printed, metrics = _analyze(bag, tmp_path, capsys)
    lines = [line for line in printed.splitlines() if line.startswith("[analyze]")]
    verdict = [line for line in lines if "the plant's verdict:" in line]
    assert len(verdict) == 1 and "the plant's verdict: completed" in verdict[0], printed
    (foreign,) = [line for line in lines if "FOREIGN messages:" in line]
    assert RUN_END in foreign and "interrupted" in foreign, foreign
    assert not any("interrupted" in line for line in lines if line != foreign), printed
    assert metrics["verdict"].startswith("completed") and RUN_END in metrics["foreign"]
    assert len(metrics["foreign_run_end"]) == 1


def test_only_the_other_plant_s_announcement_gives_no_verdict_and_a_foreign_line(tmp_path, capsys):
    """The recorder closed before this run's plant announced: the bag's one /plant/run_end is
    the other plant's (issue 30: 'interrupted at t = 0.000 s, step 0' for a run that went on)."""
    bag = _bag(tmp_path, [LATCHED], duration_s=30.0)
    run = load_bag_run(bag)
    assert run.verdict == "", run.verdict
    assert run.plant_timing is None, run.plant_timing
    assert "interrupted" not in run.ended_early, run.ended_early
    assert run.ended_early.startswith("ended at t = 2.000 s of a planned 30.000 s; stopped by")
    assert "unknown" in run.ended_early, run.ended_early
    assert RUN_END in run.foreign and "published 3.000 s before the run's first state" in (
        run.foreign
    ), run.foreign
    printed, _ = _analyze(bag, tmp_path, capsys)
    assert "the plant's verdict: no verdict recorded" in printed, printed
    assert printed.index("no verdict recorded") < printed.index("FOREIGN messages:")
    assert "stopped by the plant" not in printed, printed


def test_an_announcement_published_before_the_run_s_first_state_is_foreign(tmp_path):
    """One that does not contradict the states (another plant that ran 5 s and ended before
    this run began) is still not this run's: this plant publishes state 0 before it can end."""
    earlier = RunEnd("completed", 0, 5000, 5.0, "run completed: t = 5.000 s")
    bag = _bag(tmp_path, [(earlier, 0, -1_000_000), (OWN, LAST_NS + 1, LAST_NS + 500_000)])
    run = load_bag_run(bag)
    assert run.verdict.startswith("completed (plant exit code 0, 2000 steps"), run.verdict
    assert "5000 steps" in run.foreign and "before the run's first state" in run.foreign


def test_of_two_announcements_that_fit_the_one_at_the_run_s_last_state_is_taken(tmp_path):
    """The plant announces once; a second graph's plant that started after this one and ran on
    to t = 2.5 s fits the bag as well by time, but this run's states end at 2.000 s."""
    later = RunEnd("stale_command", 5, 2500, 2.5, "realtime: stale command from joint2")
    bag = _bag(
        tmp_path,
        [(OWN, LAST_NS + 1, LAST_NS + 500_000), (later, LAST_NS + 2, LAST_NS + 600_000_000)],
    )
    run = load_bag_run(bag)
    assert run.verdict.startswith("completed (plant exit code 0, 2000 steps"), run.verdict
    assert "stale_command" in run.foreign and "second announcement" in run.foreign, run.foreign
    assert not run.missing, run.missing  # 500 states 'lost' would come from the other's steps


def test_the_run_s_own_announcement_alone_is_not_foreign(tmp_path):
    """An interrupted run of this plant: its announcement is its own (no FOREIGN line)."""
    own = RunEnd("interrupted", 0, 2000, 2.0, "interrupted (SIGINT or SIGTERM) at t = 2.000 s")
    bag = _bag(tmp_path, [(own, LAST_NS, LAST_NS + 100_000)], duration_s=30.0)
    run = load_bag_run(bag)
    assert run.verdict.startswith("interrupted (plant exit code 0, 2000 steps"), run.verdict
    assert RUN_END not in run.foreign, run.foreign
    assert "stopped by the plant: interrupted" in run.ended_early, run.ended_early
