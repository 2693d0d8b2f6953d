"""Every executable answers ``--help``: the installed workspace's (every ``lib/PKG/EXE`` of the
packages the ament index finds under install/) and every script in scripts/, each run in an
empty temporary working directory: exit 0, a usage line on stdout, and the directory still
empty afterwards (a node prints its parameter table and starts nothing, creates nothing).

Also: user errors are one line on stderr with exit code 2 (the demo's bad duration, reindex's
refusal, an unknown argument to the set-up), and the ``ros2`` stand-in of scripts/env.sh runs
the workspace's tools under the ros2 command lines of the README.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
INSTALL = REPO / "install"
STANDIN = REPO / "scripts" / "standin" / "ros2"
STANDIN_MARK = "The Delta LADRC project's stand-in for ros2"


def installed_executables() -> list[tuple[str, Path]]:
    """(package, executable) of every package of this workspace on the ament index."""
    found = []
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        prefix_path = Path(prefix)
        if not prefix or INSTALL not in prefix_path.parents:
            continue
        index = prefix_path / "share" / "ament_index" / "resource_index" / "packages"
        for marker in sorted(index.glob("*")) if index.is_dir() else []:
            lib = prefix_path / "lib" / marker.name
            for exe in sorted(lib.glob("*")) if lib.is_dir() else []:
                if exe.is_file() and os.access(exe, os.X_OK):
                    found.append((marker.name, exe))
    return found


def scripts() -> list[Path]:
    out = [p for p in sorted((REPO / "scripts").iterdir()) if p.is_file() and os.access(p, os.X_OK)]
    return [*out, STANDIN]


EXECUTABLES = installed_executables()


def _run(cmd: list[str], cwd: Path, timeout: float = 180.0) -> subprocess.CompletedProcess:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


def test_the_workspace_is_installed_and_found() -> None:
    names = {exe.name for _, exe in EXECUTABLES}
    assert {"plant", "controller", "controllers", "trajectory", "record", "tune", "info"} <= names


@pytest.mark.parametrize(
    "exe", [e for _, e in EXECUTABLES], ids=lambda e: f"{e.parent.name}/{e.name}"
)
def test_every_installed_executable_answers_help(exe: Path, tmp_path: Path) -> None:
    proc = _run([str(exe), "--help"], tmp_path)
    assert proc.returncode == 0, f"{exe.name} --help: exit {proc.returncode}\n{proc.stderr[-2000:]}"
    assert "usage:" in proc.stdout.lower(), proc.stdout[:500]
    assert list(tmp_path.iterdir()) == [], f"{exe.name} --help created {list(tmp_path.iterdir())}"


@pytest.mark.parametrize("script", scripts(), ids=lambda p: p.relative_to(REPO).as_posix())
def test_every_script_answers_help(script: Path, tmp_path: Path) -> None:
    proc = _run([str(script), "--help"], tmp_path)
    assert proc.returncode == 0, (
        f"{script.name} --help: exit {proc.returncode}\n{proc.stderr[-2000:]}"
    )
    assert "usage:" in proc.stdout.lower(), proc.stdout[:500]
    assert list(tmp_path.iterdir()) == [], (
        f"{script.name} --help created {list(tmp_path.iterdir())}"
    )


def test_a_node_help_prints_its_whole_parameter_table(tmp_path: Path) -> None:
    from delta_bringup.interfaces import NODES, node_parameters

    tables = node_parameters()
    for node in NODES:
        exe = INSTALL / node.package / "lib" / node.package / node.executable
        proc = _run([str(exe), "--help"], tmp_path)
        assert proc.returncode == 0, proc.stderr[-1000:]
        assert f"usage: ros2 run {node.package} {node.executable}" in proc.stdout
        missing = [s.name for s in tables[node.name] if f"  {s.name}" not in proc.stdout]
        assert not missing, f"{node.executable} --help omits {missing}"
    assert list(tmp_path.iterdir()) == []


def _one_line_refusal(proc: subprocess.CompletedProcess) -> str:
    running = "[ros2 stand-in] the project's stand-in for ros2"  # the label, not the refusal
    lines = [ln for ln in proc.stderr.splitlines() if not ln.startswith(running)]
    assert proc.returncode == 2, f"exit {proc.returncode}: {proc.stderr[-1500:]}"
    assert len(lines) == 1, f"not one line: {lines}"
    return lines[0]


def test_user_errors_are_one_line_with_exit_2(tmp_path: Path) -> None:
    line = _one_line_refusal(_run([str(REPO / "scripts" / "demo"), "--duration", "-1"], tmp_path))
    assert "duration" in line
    reindex = INSTALL / "delta_bag" / "lib" / "delta_bag" / "reindex"
    line = _one_line_refusal(_run([str(reindex), str(tmp_path / "no-such-bag")], tmp_path))
    assert "no-such-bag" in line
    line = _one_line_refusal(_run([str(REPO / "scripts" / "setup"), "--bogus"], tmp_path))
    assert "--bogus" in line
    line = _one_line_refusal(_run([str(STANDIN), "run", "delta_sim", "no_such_exe"], tmp_path))
    assert "no_such_exe" in line
    assert list(tmp_path.iterdir()) == []


def test_the_standin_runs_the_workspace_under_ros2_command_lines(tmp_path: Path) -> None:
    env_path = os.environ.get("PATH", "")
    real = [
        d
        for d in env_path.split(os.pathsep)
        if (Path(d) / "ros2").is_file() and STANDIN_MARK not in (Path(d) / "ros2").read_text()
    ]
    if real:
        pytest.skip("a real ros2 is on PATH: the stand-in gives way to it")
    proc = _run([str(STANDIN), "run", "delta_ladrc", "tune", "--help"], tmp_path)
    assert proc.returncode == 0 and "usage: ros2 run delta_ladrc tune" in proc.stdout
    assert "project's stand-in for ros2" in proc.stderr
    proc = _run([str(STANDIN), "bag", "info", "--help"], tmp_path)
    assert proc.returncode == 0 and "usage: ros2 bag info" in proc.stdout
    proc = _run([str(STANDIN), "param", "--help"], tmp_path)
    assert proc.returncode == 0 and "list" in proc.stdout
    assert list(tmp_path.iterdir()) == []


def _standin_after(tmp_path: Path, first_ros2: str, *args: str) -> subprocess.CompletedProcess:
    """Run the stand-in with ``args``, PATH holding first a ``ros2`` of text ``first_ros2``,
    then the stand-in's own directory."""
    first = tmp_path / "bin" / "ros2"
    first.parent.mkdir()
    first.write_text(first_ros2)
    first.chmod(0o755)
    env = dict(
        os.environ, PATH=f"{first.parent}{os.pathsep}{STANDIN.parent}{os.pathsep}/usr/bin:/bin"
    )
    work = tmp_path / "work"
    work.mkdir()
    return subprocess.run(
        [str(STANDIN), *args], cwd=work, env=env, capture_output=True, text=True, timeout=60
    )


def test_a_second_checkout_s_standin_on_path_is_not_a_real_ros2(tmp_path: Path) -> None:
    """Two workspaces sourced: each stand-in would hand over to the other for ever."""
    proc = _standin_after(tmp_path, STANDIN.read_text(), "--help")
    assert proc.returncode == 0 and STANDIN_MARK in proc.stdout, proc.stdout + proc.stderr


def test_the_standin_gives_way_to_a_real_ros2_on_path(tmp_path: Path) -> None:
    proc = _standin_after(tmp_path, '#!/bin/sh\necho "the real ros2: $*"\n', "bag", "info", "x")
    assert proc.returncode == 0 and proc.stdout.strip() == "the real ros2: bag info x"
    assert "stand-in" not in proc.stderr


def test_the_standin_has_the_topic_and_node_verbs_and_bag_play_clock(tmp_path: Path) -> None:
    env_path = os.environ.get("PATH", "")
    if any(
        (Path(d) / "ros2").is_file() and STANDIN_MARK not in (Path(d) / "ros2").read_text()
        for d in env_path.split(os.pathsep)
    ):
        pytest.skip("a real ros2 is on PATH: the stand-in gives way to it")
    for verb in (["topic", "list"], ["topic", "echo"], ["topic", "hz"], ["node", "list"]):
        proc = _run([str(STANDIN), *verb, "--help"], tmp_path)
        assert proc.returncode == 0, proc.stderr[-1500:]
        assert f"usage: ros2 {verb[0]} {verb[1]}" in proc.stdout, proc.stdout[:500]
    # --clock [HZ] is passed on to the replay (/clock at HZ of the playback time, as rosbag2
    # does) and what it does is said, not refused
    proc = _run([str(STANDIN), "bag", "play", "--clock", "100", "--help"], tmp_path)
    assert proc.returncode == 0 and "usage: ros2 run delta_bag replay" in proc.stdout
    assert "bag play --clock 100: /clock at 100 Hz of the playback time" in proc.stderr
    assert list(tmp_path.iterdir()) == []
