"""What the README and docs/by_hand.md tell a reader to run does what they say.

- The by-hand recorder line writes its bag under runs/ (ignored by git), not into the
  repository's root; a recorder started without ``output`` writes ``rosbag2_DATE/``, which git
  ignores too.
- The live example runs long enough to open Foxglove before it ends.
- The README carries no count of the suite's tests (no test could keep it in step; ``scripts/test
  --collect-only -q`` counts them).
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
README = (REPO / "README.md").read_text()
BY_HAND = (REPO / "docs" / "by_hand.md").read_text()


def _recorder_lines(text: str) -> list[str]:
    return [
        line.split("#", 1)[0].strip()
        for line in text.splitlines()
        if line.startswith("ros2 run delta_bag record")
    ]


@pytest.mark.parametrize("page", ["README.md", "docs/by_hand.md"])
def test_the_by_hand_recorder_line_writes_under_runs(page: str) -> None:
    lines = _recorder_lines((REPO / page).read_text())
    assert lines, f"{page} has no recorder line"
    for line in lines:
        match = re.search(r"-p output:=(\S+)", line)
        assert match, f"{page}: '{line}' writes rosbag2_DATE/ into the working directory"
        assert match.group(1).startswith("runs/"), line


@pytest.mark.parametrize("path", ["runs/by-hand", "rosbag2_2026_01_02-03_04_05"])
def test_git_ignores_the_bags_of_a_session_by_hand(path: str) -> None:
    git = shutil.which("git")
    if git is None or not (REPO / ".git").exists():
        pytest.skip("not a git checkout")
    done = subprocess.run(
        [git, "check-ignore", "-q", "--no-index", f"{path}/metadata.yaml"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert done.returncode == 0, f"git does not ignore {path}/ ({done.stderr.strip()})"


def test_the_live_example_runs_long_enough_to_connect() -> None:
    (line,) = [
        ln for ln in README.splitlines() if ln.startswith("scripts/bringup") and "--live" in ln
    ]
    match = re.search(r"--duration (\d+(?:\.\d+)?)", line)
    assert match, f"'{line}': the scenario's 5 s are over before Foxglove is open"
    assert float(match.group(1)) >= 30


def test_the_readme_carries_no_test_count() -> None:
    assert not re.search(r"\b\d+ tests\b", README), "a test count no test can keep in step"
