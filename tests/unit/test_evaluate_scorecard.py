"""The evaluation bench's rules (delta_studies.bench_suite.grade) and its bookkeeping: limits
from the robot and the task, verdicts named, the suite's id and selection, the frontier
placement, the cache key, the progress line."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from delta_studies import bench_suite
from delta_studies.bench_runs import classify_failure
from delta_studies.bench_suite import (
    BOUNDS,
    SUITE_ID,
    Limits,
    grade,
    robot_limits,
    select,
    suite_passed,
    suite_tests,
)
from delta_studies.evaluate import EXIT_SUITE_FAILED, Progress, code_version, place

REPO = Path(__file__).resolve().parents[2]
LIMITS = Limits(torque_limit_nm=300.0, torque_limit_source="robot.yaml")
TESTS = {t.name: t for t in suite_tests(realtime=True)}


def good(**changes) -> dict:
    metrics = {
        "cartesian_rms_mm": 0.5,
        "cartesian_max_mm": 1.0,
        "torque_peak_nm": 120.0,
        "saturation_time_s": 0.0,
        "divergence": "bounded",
        "recovery_time_s": 0.1,
    }
    metrics.update(changes)
    return {"verdict": "completed", "metrics": metrics}


def test_a_run_within_every_limit_passes() -> None:
    for test in TESTS.values():
        graded = grade(test, good(), LIMITS)
        assert graded["passed"], (test.name, graded)
        assert graded["failed"] == []


@pytest.mark.parametrize(
    ("changes", "failed"),
    [
        ({"cartesian_max_mm": 4.01}, ["tracking_max"]),
        ({"cartesian_rms_mm": 2.5}, ["tracking_rms"]),
        (
            {"cartesian_rms_mm": math.inf, "cartesian_max_mm": math.inf},
            ["tracking_rms", "tracking_max"],
        ),
        ({"torque_peak_nm": 300.5}, ["torque_peak"]),
        ({"saturation_time_s": 0.2}, ["saturation"]),
        ({"divergence": "error grows"}, ["bounded"]),
        ({"cartesian_max_mm": math.nan}, ["tracking_max"]),
    ],
)
def test_each_limit_fails_the_figure8_test_by_name(changes, failed) -> None:
    graded = grade(TESTS["figure8"], good(**changes), LIMITS)
    assert not graded["passed"]
    assert graded["failed"] == failed


def test_the_torque_limit_is_robot_yamls_and_a_peak_at_it_passes() -> None:
    robot = yaml.safe_load((REPO / "config" / "robot.yaml").read_text())["robot"]
    limits = robot_limits()
    assert limits.torque_limit_nm == float(robot["torque_limit_nm"])
    at = grade(TESTS["figure8"], good(torque_peak_nm=limits.torque_limit_nm), limits)
    assert at["passed"]
    check = next(c for c in at["checks"] if c["check"] == "torque_peak")
    assert check["limit"] == limits.torque_limit_nm


def test_the_bounds_are_the_tasks_tolerances() -> None:
    """Each bound follows from the geometry its reason names (config/trajectories.yaml), not
    from any controller's numbers."""
    paths = yaml.safe_load((REPO / "config" / "trajectories.yaml").read_text())["trajectories"]
    circle = 2 * paths["circle"]["radius_m"] * 1e3
    figure8 = 2 * paths["figure8"]["amplitude_x_m"] * 1e3
    lift = paths["adept"]["lift_m"] * 1e3
    assert BOUNDS["circle"][:2] == pytest.approx((0.005 * circle, 0.01 * circle))
    assert BOUNDS["figure8"][:2] == pytest.approx((0.005 * figure8, 0.01 * figure8))
    assert BOUNDS["adept"][:2] == pytest.approx((0.10 * lift, 0.20 * lift))
    assert BOUNDS["hold"][:2] == (1.0, 2.0)
    assert TESTS["payload_5kg"].bound == BOUNDS["figure8"]
    assert TESTS["step"].bound == BOUNDS["hold"]
    assert TESTS["adept_triangle"].bound == BOUNDS["adept"]


def test_the_step_test_needs_a_recovery_within_the_limit() -> None:
    step = TESTS["step"]
    assert grade(step, good(recovery_time_s=0.49), LIMITS)["passed"]
    for value in (0.51, math.inf, math.nan):
        graded = grade(step, good(recovery_time_s=value), LIMITS)
        assert graded["failed"] == ["recovery"], value
    # other tests do not judge a recovery
    assert grade(TESTS["circle"], good(recovery_time_s=math.inf), LIMITS)["passed"]


@pytest.mark.parametrize("verdict", ["crash", "stale_command", "wrong_stamp", "invalid"])
def test_a_run_that_ended_with_a_verdict_fails_with_that_verdict(verdict) -> None:
    graded = grade(TESTS["circle"], {"verdict": verdict, "metrics": good()["metrics"]}, LIMITS)
    assert not graded["passed"]
    assert graded["verdict"] == verdict
    assert graded["failed"] == [verdict]
    assert graded["checks"][0]["check"] == "completed"
    assert graded["checks"][0]["verdict"] == verdict


def test_a_suite_passes_only_when_every_test_does() -> None:
    ok = {"passed": True}
    assert suite_passed({"a": ok, "b": ok})
    assert not suite_passed({"a": ok, "b": {"passed": False}})
    assert not suite_passed({})
    assert EXIT_SUITE_FAILED not in range(0, 7)  # the nodes' and bring-up's codes are 0-6


@pytest.mark.parametrize(
    ("failure", "verdict"),
    [
        ("joint1_controller exited with code 1 (attempt 1 on vm, ROS_DOMAIN_ID=3)", "crash"),
        ("controllers exited with code -11", "crash"),
        ("joint2_controller stopped early", "stopped_early"),
        ("plant exited with code 5: t = 1.8 s: joint2: stale command ...", "stale_command"),
        ("plant exited with code 6: lockstep timeout: ... answering the wrong step", "wrong_stamp"),
        ("plant exited with code 4: run invalid: 3 non-finite effort command(s)", "invalid"),
        ("plant exited with code 3: foreign publisher(s) on the control topics", "intruder"),
        ("plant exited with code 1: lockstep timeout: no effort for step 7", "step_timeout"),
        ("run exceeded 720 s wall time", "timeout"),
        ("recording incomplete: /joint1/effort_command 3 of 3000", "recording_incomplete"),
        ("interrupted (SIGINT or SIGTERM)", "interrupted"),
        ("KilledWorker: something", "failed"),
    ],
)
def test_failures_are_named_by_their_verdict(failure, verdict) -> None:
    assert classify_failure(failure) == verdict


def test_the_suite_is_named_and_covers_the_issue() -> None:
    assert SUITE_ID == "delta-bench-1"
    lockstep = suite_tests()
    names = [t.name for t in lockstep]
    assert {"circle", "figure8", "adept"} <= set(names)
    for base in ("circle", "figure8", "adept"):
        disturbed = TESTS[f"{base}_triangle"]
        assert disturbed.pair == base and disturbed.disturbance["type"] == "triangle"
    payloads = {t.payload_scale * t.scenario().payload_kg for t in lockstep if t.kind == "model"}
    assert payloads == {0.0, 5.0}
    noise = sorted(t.noise_std_rad for t in lockstep if t.kind == "noise")
    assert len(noise) == 2 and noise[0] < noise[1]
    assert TESTS["step"].disturbance["type"] == "step"
    assert all(t.mode == "lockstep" for t in lockstep)
    realtime = [t for t in TESTS.values() if t.mode == "realtime"]
    assert realtime and all(t.name not in names for t in realtime)
    definition = bench_suite.definition(lockstep, LIMITS)
    assert definition["id"] == SUITE_ID and len(definition["tests"]) == len(lockstep)


def test_select_adds_the_undisturbed_pair_and_refuses_unknown_names() -> None:
    tests = suite_tests()
    assert [t.name for t in select(tests, ["adept_triangle"])] == ["adept", "adept_triangle"]
    assert select(tests, None) == tests
    with pytest.raises(ValueError, match="unknown test"):
        select(tests, ["nope"])


def test_the_code_version_changes_with_the_suite() -> None:
    tests = suite_tests()
    a = code_version(tests, LIMITS)
    assert a == code_version(tests, LIMITS)
    assert a != code_version(tests[:-1], LIMITS)
    assert a != code_version(tests, Limits(250.0, "robot.yaml"))


def test_placement_against_a_frontier() -> None:
    front = [
        {"noise_torque_nm": 0.1, "error_measured_mm": 1.0},
        {"noise_torque_nm": 1.0, "error_measured_mm": 0.1},
    ]
    on = place({"noise_torque_nm": math.sqrt(0.1), "error_measured_mm": math.sqrt(0.1)}, front)
    # the log-log line through both points passes through (10^-0.5, 10^-0.5)
    assert on["error_ratio"] == pytest.approx(1.0)
    assert on["noise_ratio"] == pytest.approx(1.0)
    above = place({"noise_torque_nm": 1.0, "error_measured_mm": 0.4}, front)
    assert above["error_ratio"] == pytest.approx(4.0)
    assert above["dominated"]
    outside = place({"noise_torque_nm": 5.0, "error_measured_mm": 0.05}, front)
    assert math.isnan(outside["error_ratio"]) and not outside["dominated"]


def test_progress_counts_done_and_estimates_the_rest_by_duration() -> None:
    from types import SimpleNamespace

    tasks = [
        SimpleNamespace(key=("me", "a"), scenario=SimpleNamespace(duration_s=4.0)),
        SimpleNamespace(key=("me", "b"), scenario=SimpleNamespace(duration_s=14.0)),
    ]
    progress = Progress(tasks, started=100.0)
    line = progress.line(("me", "a"), "PASS", now=110.0)
    # 10 s for a weight of 4 + 6; the rest weighs 14 + 6: 20 s expected
    assert line.startswith("[evaluate] 1/2 me a: PASS")
    assert "elapsed 10 s, ~20 s remaining" in line


def test_the_error_figure_keeps_its_ticks_when_an_error_is_nearly_zero(tmp_path):
    """A held pose with a perfect sensor tracks to 1e-10 mm: the log axis must still be ticked
    and labelled (11 decades left matplotlib with no tick at all)."""
    import matplotlib.figure

    from delta_analysis.evaluate_figures import LOG_FLOOR, plot_errors

    def outcome(value):
        return {
            "verdict": "completed",
            "metrics": {"cartesian_rms_mm": value, "cartesian_max_mm": value},
        }

    results = {
        "hold": {"mine": outcome(2.6), "ladrc": outcome(1.7e-10)},
        "circle": {"mine": outcome(3.0), "ladrc": outcome(0.15)},
    }
    seen = []
    original = matplotlib.figure.Figure.savefig

    def spy(self, *args, **kwargs):
        seen.extend((ax.get_ylim(), list(ax.get_yticks())) for ax in self.axes)
        return original(self, *args, **kwargs)

    matplotlib.figure.Figure.savefig = spy
    try:
        plot_errors(
            ["hold", "circle"],
            ["mine", "ladrc"],
            results,
            {"hold": (1, 2), "circle": (1.5, 3)},
            tmp_path / "e.png",
            "t",
        )
    finally:
        matplotlib.figure.Figure.savefig = original
    assert len(seen) == 2
    for (low, _high), ticks in seen:
        assert low >= LOG_FLOOR * 0.999 and len(ticks) >= 3, (low, ticks)
