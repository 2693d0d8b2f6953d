"""analyze's verdict marks: a run that ended before its planned duration is INCOMPLETE (with
who stopped it), so is a recording that lacks effort commands the graph published; messages
from publishers outside the graph are marked and counted, integrity warnings are printed; on
bags of real serialized messages, and the pure parts on their own."""

from __future__ import annotations

import copy

import numpy as np
import test_analysis_synthetic as syn

from delta_analysis.cli import main
from delta_analysis.runs import load_bag_run
from delta_analysis.verdicts import (
    describe_missing,
    ended_early,
    foreign_count,
    foreign_parameter_events,
    missing_efforts,
    missing_states,
)

H_NS = 1_000_000


def test_ended_early_against_the_planned_last_step():
    assert ended_early(2000 * H_NS, 1e-3, 2.0) is None  # the last step t_N = 2.000 s is there
    assert ended_early(290 * H_NS, 1e-3, 5.0) == (0.29, 5.0)
    assert ended_early(290 * H_NS, 1e-3, 0.0) is None  # "until stopped": no plan to miss
    assert ended_early(290 * H_NS, 1e-3, None) is None


def test_missing_efforts_by_mode():
    command = np.ones((6, 3))
    command[2, 0] = command[3, 0] = np.nan  # joint1 lost two steps
    command[5, 2] = np.nan  # joint3's last step: computed after the plant's last integration
    command[:, 1] = np.nan  # joint2: nothing at all
    assert missing_efforts(command, "lockstep") == {"joint1": 2, "joint2": 5}
    assert missing_efforts(command, "realtime") == {"joint2": 6}  # late answers are legitimate
    assert missing_efforts(np.ones((6, 3)), "lockstep") == {}
    assert describe_missing({}, 6, "lockstep") == ""
    assert describe_missing({"joint2": 6}, 6, "realtime") == (
        "messages the graph published are not in the bag: effort commands (no effort command "
        "of that joint at all): joint2 6 of 6 steps"
    )


def test_missing_states_after_the_bag_s_last_one():
    # lockstep: the plant announced step 300, the bag's states end at step 212
    assert missing_states(212 * H_NS, 1e-3, 300, "lockstep") == 88
    assert missing_states(300 * H_NS, 1e-3, 300, "lockstep") == 0
    assert missing_states(212 * H_NS, 1e-3, None, "lockstep") == 0  # no announcement
    assert missing_states(212 * H_NS, 1e-3, 300, "realtime") == 0  # skipped periods publish none
    assert describe_missing({}, 213, "lockstep", states=88, announced=300) == (
        "messages the graph published are not in the bag: the last 88 state(s) the plant "
        "published (it announced 300 steps; the bag's states end at step 212)"
    )


def test_foreign_count_by_stamp_grid_and_content():
    stamps = np.array([0, 0, 1, 2, 2, 3, 3, 3]) * H_NS
    rows = np.array([[1.0], [1.0], [2.0], [3.0], [9.0], [4.0], [np.nan], [4.0]])
    # step 0 repeated identically (a re-send): ours; step 2's and step 3's differing copies: not
    assert foreign_count(stamps, rows, H_NS) == 2
    off_grid = np.array([0, 1, H_NS + 7])
    assert foreign_count(off_grid, np.zeros((3, 1)), H_NS) == 2


def test_foreign_parameter_events():
    events = ["/plant", "joint1/controller", "/intruder", "/intruder", "/trajectory"]
    assert foreign_parameter_events(events) == {"/intruder": 2}


def _params(duration_s: float) -> dict:
    parameters = copy.deepcopy(syn.PARAMETERS)
    parameters["/plant"]["duration_s"] = duration_s
    return parameters


def test_a_run_cut_short_is_incomplete_and_names_who_stopped_it(tmp_path, capsys):
    root = tmp_path / "run"
    bag = syn.write_bag(
        root / "short",
        syn.cached_series(),
        run_end=("stale_command", "realtime: stale command from joint2 at t = 2.000 s"),
        parameters=_params(5.0),  # planned 5 s; the bag holds 2 s
    )
    run = load_bag_run(bag)
    assert run.incomplete
    assert "ended at t = 2.000 s of a planned 5.000 s" in run.ended_early
    assert "stopped by the plant: stale_command: realtime: stale command from joint2" in (
        run.ended_early
    )
    out = tmp_path / "out"
    assert main([str(bag), "--out", str(out), "--no-figures"]) == 0
    printed = capsys.readouterr().out
    assert "INCOMPLETE run: ended at t = 2.000 s of a planned 5.000 s" in printed
    report = (out / "report.md").read_text()
    assert "INCOMPLETE run: ended at t = 2.000 s" in report
    metrics = (out / "metrics.json").read_text()
    assert '"incomplete": true' in metrics


def test_who_stopped_a_run_is_read_from_the_bag_alone(tmp_path):
    """Without /plant/run_end in the bag the one who stopped the run is unknown, whatever lies
    beside the bag: a plant log there naming a verdict is not read."""
    root = tmp_path / "run"
    (root / "logs").mkdir(parents=True)
    (root / "logs" / "plant.log").write_text(
        "[ERROR] [2.0] [plant]: realtime: stale command from joint2 at t = 2.000 s\n"
    )
    run = load_bag_run(syn.write_bag(root / "short", syn.cached_series(), parameters=_params(5.0)))
    assert run.ended_early == (
        "ended at t = 2.000 s of a planned 5.000 s; stopped by unknown (no /plant/run_end in "
        "the bag)"
    ), run.ended_early
    assert run.verdict == ""


def test_a_completed_run_whose_bag_lost_its_last_states_is_an_incomplete_recording(tmp_path):
    # the plant announced that it completed 2100 steps of a planned 2.1 s; the bag's states end
    # at step 2000 (a recorder that lost the tail): the recording is short, not the run
    root = tmp_path / "run"
    bag = syn.write_bag(
        root / "short_tail",
        syn.cached_series(),
        run_end=("completed", "run completed: t = 2.100 s", 2100),
        parameters=_params(2.1),
    )
    run = load_bag_run(bag)
    assert run.incomplete and not run.ended_early, run.ended_early
    assert "the last 100 state(s) the plant published" in run.missing, run.missing


def test_a_complete_run_is_not_marked(tmp_path):
    root = tmp_path / "run"
    run = load_bag_run(syn.write_bag(root / "full", syn.cached_series(), parameters=_params(2.0)))
    assert not run.incomplete and not run.ended_early and not run.foreign


def test_a_realtime_bag_without_one_joints_efforts_is_an_incomplete_recording(tmp_path, capsys):
    root = tmp_path / "run"
    parameters = _params(2.0)
    parameters["/plant"]["mode"] = "realtime"
    joint2_lost = frozenset((k, 1) for k in range(syn.N))
    bag = syn.write_bag(root / "lost", syn.cached_series(), drop=joint2_lost, parameters=parameters)
    run = load_bag_run(bag)
    assert run.incomplete and not run.ended_early
    assert f"joint2 {syn.N} of {syn.N} steps" in run.missing, run.missing
    out = tmp_path / "out"
    assert main([str(bag), "--out", str(out), "--no-figures"]) == 0
    assert "INCOMPLETE recording: messages the graph published are not" in capsys.readouterr().out
    assert "INCOMPLETE recording: " in (out / "report.md").read_text()
    metrics = (out / "metrics.json").read_text()
    assert '"incomplete": true' in metrics


def test_an_intruders_efforts_are_marked_and_counted(tmp_path, capsys):
    root = tmp_path / "run"
    intruder = tuple((k, 0, 123.0) for k in range(500, 514))  # 14 efforts on joint1
    bag = syn.write_bag(
        root / "intruded", syn.cached_series(), foreign=intruder, parameters=_params(2.0)
    )
    run = load_bag_run(bag)
    assert "14 on /joint1/effort_command" in run.foreign, run.foreign
    assert "joint2" not in run.foreign and "/joint_states" not in run.foreign
    out = tmp_path / "out"
    assert main([str(bag), "--out", str(out), "--no-figures"]) == 0
    assert "FOREIGN messages: " in capsys.readouterr().out
    assert "14 on /joint1/effort_command" in (out / "report.md").read_text()


def test_integrity_warnings_that_lost_nothing_are_printed_and_in_the_report(tmp_path, capsys):
    root = tmp_path / "run"
    bag = syn.write_bag(root / "warned", syn.cached_series(), parameters=_params(2.0))
    mcap_file = next(bag.glob("*.mcap"))
    data = bytearray(mcap_file.read_bytes())
    at = len(data) - 8 - 29 - 40  # inside the summary section: its CRC no longer matches
    data[at] ^= 0xFF
    mcap_file.write_bytes(bytes(data))
    out = tmp_path / "out"
    assert main([str(bag), "--out", str(out), "--no-figures"]) == 0
    printed = capsys.readouterr().out
    assert "integrity warning (no message lost): " in printed and "summary" in printed, printed
    assert "integrity warnings (no message lost): " in (out / "report.md").read_text()
    run = load_bag_run(bag)
    assert not run.incomplete, "a warning loses nothing: the run is complete"
