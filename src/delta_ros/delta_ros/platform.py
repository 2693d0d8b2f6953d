"""Which platform piece is used when: the real ROS 2 one, or the project's stand-in.

The project runs on ROS 2 Jazzy's Python wheels, which bring no rosbag2_py, no ros2cli and no
launch; each of these has a stand-in here. With a sourced Jazzy installation the real ones are
used. Pure: nothing is imported at module level beyond the standard library, and rclpy only by
:func:`rosbag2_py_available` (importing rosbag2_py imports it).

- bag library, :func:`bag_backend`: what :mod:`delta_bag.rosbag2` exports, ``"rosbag2_py"``
  when ``import rosbag2_py`` succeeds, else ``"delta_bag"`` (``DELTA_BAG_BACKEND`` forces
  either; the same rule as ``delta_bag.rosbag2.choose_backend``, which this package may not
  import);
- ros2 command, :func:`ros2_command`: the first real ``ros2`` on PATH (:func:`real_ros2`), else
  the project's stand-in (:func:`standin_ros2`, scripts/standin/ros2, which hands over to a real
  one whenever there is one);
- launch, :func:`launch_available`: ``ros2 launch`` needs a real ``ros2`` and the ``launch``,
  ``launch_ros`` and ``ros2launch`` packages; the project's scripts run the graph with
  ``delta_bringup.graph.run_graph`` in either case (:data:`GRAPH_RUNNER`);
- rclpy, :func:`rclpy_origin`: where rclpy is imported from (the wheels in this interpreter's
  prefix, or an installation).

:func:`pieces` gives all four as :class:`Piece`, :func:`describe` one paragraph;
``python -m delta_ros.platform`` prints it (``--json``: the pieces).
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

__all__ = [
    "BAG_BACKEND_ENV",
    "BAG_BACKENDS",
    "STANDIN_MARK",
    "LAUNCH_PACKAGES",
    "GRAPH_RUNNER",
    "Piece",
    "rosbag2_py_available",
    "bag_backend",
    "real_ros2",
    "standin_ros2",
    "ros2_command",
    "launch_available",
    "rclpy_origin",
    "pieces",
    "describe",
    "main",
]

BAG_BACKEND_ENV = "DELTA_BAG_BACKEND"
"""Forces delta_bag.rosbag2's backend: ``rosbag2_py``, ``delta_bag`` or ``auto`` (the default)."""
BAG_BACKENDS = ("rosbag2_py", "delta_bag")
STANDIN_MARK = "The Delta LADRC project's stand-in for ros2"
"""Text in the stand-in script (scripts/standin/ros2) that tells it from a real ros2."""
LAUNCH_PACKAGES = ("launch", "launch_ros", "ros2launch")
"""What ``ros2 launch delta_bringup delta.launch.py`` imports besides ros2cli."""
GRAPH_RUNNER = "delta_bringup.graph.run_graph"
"""What scripts/bringup, scripts/demo and scripts/experiment run the node graph with."""

Environ = Mapping[str, str]
Importer = Callable[[str], ModuleType]
Finder = Callable[[str], Any]


@dataclass(frozen=True)
class Piece:
    """One platform piece: the real one, whether it is there, and what is used."""

    name: str  # "bag library", "ros2 command", "launch", "rclpy"
    real: str  # the real piece: "rosbag2_py", "ros2", "ros2 launch", "rclpy"
    real_available: bool
    used: str  # what is used: the real one's name, or the stand-in's
    detail: str  # one sentence: where, or why


def _environ(environ: Environ | None) -> Environ:
    return os.environ if environ is None else environ


def rosbag2_py_available(importer: Importer = importlib.import_module) -> bool:
    """Whether ``import rosbag2_py`` succeeds (it imports rclpy too)."""
    try:
        importer("rosbag2_py")
    except ImportError:
        return False
    return True


def bag_backend(
    environ: Environ | None = None, importer: Importer = importlib.import_module
) -> str:
    """``"rosbag2_py"`` or ``"delta_bag"``: what delta_bag.rosbag2 exports in this environment.

    Raises
    ------
    RuntimeError
        ``DELTA_BAG_BACKEND`` names no backend, or forces rosbag2_py and it does not import
        (delta_bag.rosbag2 refuses the same).
    """
    wanted = _environ(environ).get(BAG_BACKEND_ENV, "").strip()
    if wanted not in ("", "auto", *BAG_BACKENDS):
        raise RuntimeError(
            f"{BAG_BACKEND_ENV}={wanted!r}: expected one of {[*BAG_BACKENDS, 'auto']}"
        )
    if wanted == "delta_bag":
        return "delta_bag"
    if rosbag2_py_available(importer):
        return "rosbag2_py"
    if wanted == "rosbag2_py":
        raise RuntimeError(f"{BAG_BACKEND_ENV}=rosbag2_py but rosbag2_py does not import")
    return "delta_bag"


def _ros2_candidates(environ: Environ) -> list[Path]:
    out = []
    for folder in environ.get("PATH", "").split(os.pathsep):
        candidate = Path(folder or ".") / "ros2"
        if candidate.is_file() and os.access(candidate, os.X_OK):
            out.append(candidate)
    return out


def _is_standin(path: Path) -> bool:
    try:
        with open(path, "rb") as stream:
            return STANDIN_MARK.encode() in stream.read(1 << 16)
    except OSError:
        return False


def real_ros2(environ: Environ | None = None) -> Path | None:
    """The first ``ros2`` on PATH that is not the project's stand-in (None: none)."""
    return next((p for p in _ros2_candidates(_environ(environ)) if not _is_standin(p)), None)


def standin_ros2(environ: Environ | None = None) -> Path | None:
    """The project's stand-in: the first on PATH, else ``$REPO_ROOT/scripts/standin/ros2``
    (scripts/env.sh sets REPO_ROOT), else the one of the checkout this module lies in."""
    env = _environ(environ)
    on_path = next((p for p in _ros2_candidates(env) if _is_standin(p)), None)
    if on_path is not None:
        return on_path
    roots = [Path(env["REPO_ROOT"])] if env.get("REPO_ROOT") else []
    roots.append(Path(__file__).resolve().parents[3])  # src/delta_ros/delta_ros/platform.py
    for root in roots:
        candidate = root / "scripts" / "standin" / "ros2"
        if candidate.is_file() and _is_standin(candidate):
            return candidate
    return None


def ros2_command(environ: Environ | None = None) -> Path | None:
    """The ``ros2`` that runs: the real one if on PATH, else the stand-in (None: neither)."""
    return real_ros2(environ) or standin_ros2(environ)


def _missing_launch_packages(finder: Finder) -> list[str]:
    missing = []
    for name in LAUNCH_PACKAGES:
        try:
            found = finder(name)
        except (ImportError, ValueError):
            found = None
        if found is None or found.origin is None:  # None: a namespace package, such as the
            missing.append(name)  # build tree's delta_bringup/launch folder on PYTHONPATH
    return missing


def launch_available(
    environ: Environ | None = None, finder: Finder = importlib.util.find_spec
) -> bool:
    """Whether ``ros2 launch`` can run: a real ros2 on PATH and :data:`LAUNCH_PACKAGES` found."""
    return real_ros2(environ) is not None and not _missing_launch_packages(finder)


def rclpy_origin(finder: Finder = importlib.util.find_spec) -> Path | None:
    """The directory rclpy is imported from (None: not importable); not imported here."""
    try:
        spec = finder("rclpy")
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.origin:
        return None
    return Path(spec.origin).parent


def _in_prefix(path: Path) -> bool:
    try:
        path.resolve().relative_to(Path(sys.prefix).resolve())
    except ValueError:
        return False
    return True


def pieces(
    environ: Environ | None = None,
    importer: Importer = importlib.import_module,
    finder: Finder = importlib.util.find_spec,
) -> list[Piece]:
    """The bag library, the ros2 command, launch and rclpy, as used in this environment."""
    env = _environ(environ)
    out = []

    real_bags = rosbag2_py_available(importer)
    forced = env.get(BAG_BACKEND_ENV, "").strip()
    if forced not in ("", "auto"):
        why = f"{BAG_BACKEND_ENV}={forced}"
    else:
        why = "rosbag2_py imports" if real_bags else "rosbag2_py does not import"
    try:
        used = bag_backend(env, importer)
        detail = f"what delta_bag.rosbag2 exports: {why}"
    except RuntimeError as error:
        used, detail = "none", f"delta_bag.rosbag2 refuses: {error}"
    out.append(Piece("bag library", "rosbag2_py", real_bags, used, detail))

    real = real_ros2(env)
    standin = standin_ros2(env)
    if real is not None:
        used, detail = "ros2", f"{real}; the stand-in hands over to it"
    elif standin is not None:
        used, detail = "the project's stand-in", f"{standin}: no real ros2 on PATH"
    else:
        used, detail = "none", "no ros2 on PATH and no stand-in found (. scripts/env.sh)"
    out.append(Piece("ros2 command", "ros2", real is not None, used, detail))

    missing = _missing_launch_packages(finder)
    if real is not None and not missing:
        detail = f"delta.launch.py runs under it; the scripts use {GRAPH_RUNNER} all the same"
        out.append(Piece("launch", "ros2 launch", True, "ros2 launch", detail))
    else:
        why = ", ".join((["no real ros2"] if real is None else []) + [f"no {m}" for m in missing])
        detail = f"{why}; the scripts run the graph with it"
        out.append(Piece("launch", "ros2 launch", False, GRAPH_RUNNER, detail))

    origin = rclpy_origin(finder)
    if origin is None:
        out.append(Piece("rclpy", "rclpy", False, "none", "rclpy is not importable"))
    else:
        source = "from the Python wheels" if _in_prefix(origin) else "from a ROS 2 installation"
        out.append(Piece("rclpy", "rclpy", True, source, str(origin)))
    return out


_LABELS = {
    "bag library": "Bag library",
    "ros2 command": "The ros2 command",
    "launch": "Launch",
    "rclpy": "rclpy",
}


def describe(
    environ: Environ | None = None,
    importer: Importer = importlib.import_module,
    finder: Finder = importlib.util.find_spec,
) -> str:
    """One paragraph: the set-up, and per piece what is used and why."""
    found = {p.name: p for p in pieces(environ, importer, finder)}
    real = [p.name for p in found.values() if p.real_available and p.name != "rclpy"]
    if len(real) == 3:
        setup = "A sourced ROS 2 installation: the real pieces are used."
    elif not real:
        setup = (
            "No ROS 2 installation found: the embedded set-up (ROS 2 Jazzy from its Python "
            "wheels) with the project's stand-ins."
        )
    else:
        setup = f"Partly a ROS 2 installation (real: {', '.join(real)}); stand-ins for the rest."
    parts = [setup]
    for piece in found.values():
        parts.append(f"{_LABELS[piece.name]}: {piece.used} ({piece.detail}).")
    return " ".join(parts)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m delta_ros.platform [--json]``: print :func:`describe` (or the pieces)."""
    parser = argparse.ArgumentParser(
        prog="python -m delta_ros.platform",
        description="Say which platform piece is used: the real ROS 2 one (rosbag2_py, ros2, "
        "ros2 launch) or the project's stand-in.",
    )
    parser.add_argument("--json", action="store_true", help="print the pieces as JSON")
    options = parser.parse_args(argv)
    if options.json:
        print(json.dumps([asdict(p) for p in pieces()], indent=2))
    else:
        print(describe())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
