"""delta_ros.platform: which piece (bag library, ros2 command, launch, rclpy) is used when.

Each rule is checked on a made environment (a PATH of temporary folders holding a real-looking
``ros2`` and the stand-in, importers and spec finders that find or miss rosbag2_py and launch),
both ways: the embedded set-up and a sourced installation. The bag rule is the same as
delta_bag.rosbag2's on every case; the stand-in's mark is the one scripts/standin/ros2 carries;
the module imports no rclpy; ``python -m delta_ros.platform`` prints the paragraph.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import types
from pathlib import Path

import pytest

from delta_bag import rosbag2 as seam
from delta_ros import platform

REPO = Path(__file__).resolve().parents[2]
STANDIN = REPO / "scripts" / "standin" / "ros2"


def importer(available: bool):
    def load(name: str) -> types.ModuleType:
        if not available:
            raise ModuleNotFoundError(f"No module named {name!r}")
        return types.ModuleType(name)

    return load


def finder(found: set[str], namespace: set[str] = frozenset()):
    """find_spec stand-in: regular packages in ``found``, namespace packages in ``namespace``."""

    def find(name: str):
        if name in found:
            return types.SimpleNamespace(origin=f"/opt/ros/jazzy/lib/{name}/__init__.py")
        if name in namespace:
            return types.SimpleNamespace(origin=None)
        return None

    return find


def executable(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    path.chmod(0o755)
    return path


@pytest.fixture()
def bins(tmp_path: Path) -> dict[str, Path]:
    """Folders: ``real`` with a real-looking ros2, ``standin`` with a copy of the stand-in,
    ``plain`` with a non-executable ros2 file, ``empty``."""
    real = executable(tmp_path / "real" / "ros2", "#!/usr/bin/python3\n# ros2cli entry point\n")
    standin = executable(tmp_path / "standin" / "ros2", STANDIN.read_text())
    plain = tmp_path / "plain" / "ros2"
    plain.parent.mkdir()
    plain.write_text("not executable\n")
    (tmp_path / "empty").mkdir()
    return {
        "real": real.parent,
        "standin": standin.parent,
        "plain": plain.parent,
        "empty": tmp_path / "empty",
    }


def env_path(bins: dict[str, Path], *names: str, **extra: str) -> dict[str, str]:
    return {"PATH": os.pathsep.join(str(bins[n]) for n in names), **extra}


# ------------------------------------------------------------------------------------------
# the bag library
# ------------------------------------------------------------------------------------------
CASES = [
    ({}, False, "delta_bag"),
    ({}, True, "rosbag2_py"),
    ({"DELTA_BAG_BACKEND": "auto"}, False, "delta_bag"),
    ({"DELTA_BAG_BACKEND": "auto"}, True, "rosbag2_py"),
    ({"DELTA_BAG_BACKEND": "delta_bag"}, True, "delta_bag"),
    ({"DELTA_BAG_BACKEND": "rosbag2_py"}, True, "rosbag2_py"),
    ({"DELTA_BAG_BACKEND": "rosbag2_py"}, False, None),  # refused
    ({"DELTA_BAG_BACKEND": "sqlite"}, True, None),  # refused
]


@pytest.mark.parametrize(("env", "available", "expected"), CASES)
def test_bag_backend_follows_the_seams_rule(env, available, expected):
    if expected is None:
        with pytest.raises(RuntimeError):
            platform.bag_backend(env, importer(available))
        with pytest.raises(seam.BagError):
            seam.choose_backend(env, importer(available))
    else:
        assert platform.bag_backend(env, importer(available)) == expected
        assert seam.choose_backend(env, importer(available)) == expected


def test_the_env_variable_is_the_seams():
    assert platform.BAG_BACKEND_ENV == seam.BACKEND_ENV
    assert set(platform.BAG_BACKENDS) == set(seam.BACKENDS)


def test_this_process_agrees_with_the_seam():
    assert platform.bag_backend() == seam.BACKEND


# ------------------------------------------------------------------------------------------
# the ros2 command
# ------------------------------------------------------------------------------------------
def test_the_stand_ins_mark_is_in_the_stand_in():
    assert platform.STANDIN_MARK in STANDIN.read_text()


def test_without_a_real_ros2_the_stand_in_is_used(bins):
    env = env_path(bins, "empty", "plain", "standin")
    assert platform.real_ros2(env) is None
    assert platform.standin_ros2(env) == bins["standin"] / "ros2"
    assert platform.ros2_command(env) == bins["standin"] / "ros2"


@pytest.mark.parametrize("order", [("standin", "real"), ("real", "standin")])
def test_a_real_ros2_anywhere_on_path_is_used(bins, order):
    env = env_path(bins, *order)
    assert platform.real_ros2(env) == bins["real"] / "ros2"
    assert platform.ros2_command(env) == bins["real"] / "ros2"
    assert platform.standin_ros2(env) == bins["standin"] / "ros2"


def test_the_stand_in_is_found_off_path_through_repo_root(bins):
    env = env_path(bins, "empty", REPO_ROOT=str(REPO))
    assert platform.standin_ros2(env) == STANDIN
    assert platform.ros2_command(env) == STANDIN


# ------------------------------------------------------------------------------------------
# launch and rclpy
# ------------------------------------------------------------------------------------------
def test_launch_needs_a_real_ros2_and_the_three_packages(bins):
    every = set(platform.LAUNCH_PACKAGES)
    real, embedded = env_path(bins, "real"), env_path(bins, "standin")
    assert platform.launch_available(real, finder(every))
    assert not platform.launch_available(embedded, finder(every))
    for name in platform.LAUNCH_PACKAGES:
        assert not platform.launch_available(real, finder(every - {name}))


def test_a_namespace_package_named_launch_is_not_launch(bins):
    """The build tree's delta_bringup/launch folder is on PYTHONPATH in this workspace."""
    found = finder({"launch_ros", "ros2launch"}, namespace={"launch"})
    assert not platform.launch_available(env_path(bins, "real"), found)


def test_rclpy_origin():
    assert platform.rclpy_origin(finder(set())) is None
    assert platform.rclpy_origin(finder({"rclpy"})) == Path("/opt/ros/jazzy/lib/rclpy")


# ------------------------------------------------------------------------------------------
# the pieces and the paragraph
# ------------------------------------------------------------------------------------------
def test_the_embedded_set_up(bins):
    env = env_path(bins, "standin")
    pieces = {p.name: p for p in platform.pieces(env, importer(False), finder({"rclpy"}))}
    assert [p.real_available for p in pieces.values()] == [False, False, False, True]
    assert pieces["bag library"].used == "delta_bag"
    assert pieces["ros2 command"].used == "the project's stand-in"
    assert pieces["launch"].used == platform.GRAPH_RUNNER
    text = platform.describe(env, importer(False), finder({"rclpy"}))
    assert text.startswith("No ROS 2 installation found: the embedded set-up")
    assert str(bins["standin"] / "ros2") in text
    assert "no real ros2, no launch, no launch_ros, no ros2launch" in text
    assert "\n" not in text


def test_a_sourced_installation(bins):
    env = env_path(bins, "standin", "real")
    found = finder({"rclpy", *platform.LAUNCH_PACKAGES})
    pieces = {p.name: p for p in platform.pieces(env, importer(True), found)}
    assert all(p.real_available for p in pieces.values())
    assert pieces["bag library"].used == "rosbag2_py"
    assert pieces["ros2 command"].used == "ros2"
    assert pieces["launch"].used == "ros2 launch"
    assert pieces["rclpy"].used == "from a ROS 2 installation"
    text = platform.describe(env, importer(True), found)
    assert text.startswith("A sourced ROS 2 installation: the real pieces are used.")
    assert str(bins["real"] / "ros2") in text


def test_a_forced_backend_that_cannot_be_had_is_said(bins):
    env = env_path(bins, "standin", DELTA_BAG_BACKEND="rosbag2_py")
    (bags, *_) = platform.pieces(env, importer(False), finder(set()))
    assert bags.used == "none" and "refuses" in bags.detail


# ------------------------------------------------------------------------------------------
# the module and its entry point
# ------------------------------------------------------------------------------------------
def _python(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, *args], capture_output=True, text=True, timeout=120, check=False
    )


def test_importing_the_module_imports_no_rclpy():
    code = (
        "import sys, delta_ros.platform; "
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rosbag2_py')))"
    )
    proc = _python("-c", code)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def test_python_m_prints_the_paragraph_and_the_pieces():
    proc = _python("-m", "delta_ros.platform")
    assert proc.returncode == 0, proc.stderr
    assert len(proc.stdout.strip().splitlines()) == 1
    assert "Bag library: " in proc.stdout and "Launch: " in proc.stdout
    proc = _python("-m", "delta_ros.platform", "--json")
    assert proc.returncode == 0, proc.stderr
    names = [p["name"] for p in json.loads(proc.stdout)]
    assert names == ["bag library", "ros2 command", "launch", "rclpy"]
    proc = _python("-m", "delta_ros.platform", "--help")
    assert proc.returncode == 0 and proc.stdout.startswith("usage: python -m delta_ros.platform")
