"""scripts/evaluate through the real node graph: a controller that crashes in every run fails
every test with the crash named and the suite's exit code; LADRC and PID pass the suite by the
same rules (from the baseline cache of this code version when it holds them, else computed on
a reduced suite here)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from delta_bringup.controllers import ControllerSpec
from delta_studies.bench_runs import outcome_of
from delta_studies.bench_suite import SUITE_ID, grade, robot_limits, select, suite_tests
from delta_studies.engine import run_serial
from delta_studies.evaluate import (
    EXIT_SUITE_FAILED,
    QUICK_TESTS,
    BaselineCache,
    code_version,
    default_cache,
    make_tasks,
)

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[2]
CRASHING = f"python3 {REPO / 'tests' / 'ros' / 'crashing_controller.py'} --joint {{joint}}"


def test_a_controller_that_crashes_fails_each_test_with_the_crash_named(tmp_path, ros_env):
    out = tmp_path / "eval"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "delta_studies.evaluate",
            "--controller-command",
            CRASHING,
            "--tests",
            "step,hold",
            "--baselines",
            "none",
            "--retries",
            "0",
            "--serial",
            "--out",
            str(out),
            "--cache",
            str(tmp_path / "cache"),
        ],
        cwd=tmp_path,
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == EXIT_SUITE_FAILED, proc.stdout[-3000:] + proc.stderr[-3000:]
    card = json.loads((out / "scorecard.json").read_text())
    assert card["suite_id"] == SUITE_ID and card["suite"]["id"] == SUITE_ID
    assert card["exit_code"] == EXIT_SUITE_FAILED and card["suite_passed"] is False
    assert set(card["tests"]) == {"step", "hold"}
    for name, test in card["tests"].items():
        result = test["results"]["crashing_controller"]
        assert result["verdict"] == "crash", (name, result["failure"])
        assert "controller exited with code 1" in result["failure"]
        assert result["grade"]["failed"] == ["crash"]
        assert "crashing on purpose at step 500" in result["logs"]
    assert "1/2" in proc.stdout and "2/2" in proc.stdout
    assert "FAIL crash" in proc.stdout
    report = (out / "report.md").read_text()
    assert "FAILED the suite" in report and SUITE_ID in report
    for figure in ("errors.png", "torque.png", "worst_joint_errors.png"):
        assert (out / figure).stat().st_size > 0


@pytest.mark.slow
def test_ladrc_and_pid_pass_the_suite_by_its_rules(tmp_path, ros_env):
    """The cached baselines of this code version if the cache holds every test (copied: the
    test writes nothing outside its directory), else the quick suite computed here."""
    limits = robot_limits()
    tests = suite_tests()
    version = code_version(tests, limits)
    cached = BaselineCache(default_cache(), version)
    if (cached.dir / "outcomes.json").is_file():
        shutil.copytree(cached.dir, BaselineCache(tmp_path, version).dir)
    cache = BaselineCache(tmp_path, version)
    have = all(cache.get(label, t.name)[0] for label in ("ladrc", "pid") for t in tests)
    if not have:
        tests = select(tests, list(QUICK_TESTS))
    by_name = {t.name: t for t in tests}
    outcomes = {}
    for label in ("ladrc", "pid"):
        missing = [t for t in tests if not cache.get(label, t.name)[0]]
        tasks = make_tasks(missing, ControllerSpec.parse(label), tmp_path, False)
        for result in run_serial(tasks, lambda _: None):
            outcome, series = outcome_of(by_name[result.key[1]], result, limits)
            cache.put(label, result.key[1], outcome, series)
        outcomes[label] = {t.name: cache.get(label, t.name)[0] for t in tests}
    for label, by_test in outcomes.items():
        for name, outcome in by_test.items():
            graded = grade(by_name[name], outcome, limits)
            assert graded["passed"], (label, name, graded["failed"], outcome.get("failure"))
