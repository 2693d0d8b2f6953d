"""Core modules never import rclpy or message packages.

Walks src/*/<package>/ for every module that is not a ROS adapter, imports each one in a fresh
interpreter (the installed packages of the sourced workspace), and checks sys.modules after
each import. ROS adapters are: node modules (``*_node.py``), a ``ros/`` sub-package, the adapter
package delta_ros except its pure ``param_spec`` and ``schedule``, and the modules listed in
``ADAPTERS`` (each with its reason). New modules are covered automatically.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2] / "src"

ADAPTERS: set[str] = set()  # ROS adapters named otherwise than the rules above (none now)
PURE_IN_ADAPTER_PACKAGES = {
    "delta_ros.param_spec",
    "delta_ros.schedule",
    "delta_ros.wire",
}

_CHECK = r"""
import importlib, json, sys
modules = json.loads(sys.argv[1])

def forbidden():
    return {m for m in sys.modules
            if m.split('.')[0] == 'rclpy' or m.split('.')[0].endswith('_msgs')}

report = {}
for name in modules:
    before = forbidden()
    try:
        importlib.import_module(name)
    except Exception as exc:  # a core module that does not import is a failure too
        report[name] = "import failed: %s: %s" % (type(exc).__name__, exc)
        continue
    new = sorted(forbidden() - before)
    if new:
        report[name] = "imported " + ", ".join(new[:5])
print(json.dumps(report))
"""


def module_names() -> list[str]:
    """Every module of every package under src/, as a dotted name."""
    names: list[str] = []
    for pkg_root in sorted(p for p in SRC.iterdir() if p.is_dir()):
        for pkg in sorted(d for d in pkg_root.iterdir() if (d / "__init__.py").is_file()):
            for path in sorted(pkg.rglob("*.py")):
                rel = path.relative_to(pkg_root)
                if any(part == "__pycache__" for part in rel.parts):
                    continue
                parts = list(rel.with_suffix("").parts)
                if parts[-1] == "__init__":
                    parts = parts[:-1]
                names.append(".".join(parts))
    return names


def is_adapter(name: str) -> bool:
    parts = name.split(".")
    if name in PURE_IN_ADAPTER_PACKAGES:
        return False
    return (
        parts[-1].endswith("_node")
        or "ros" in parts[1:]
        or parts[0] == "delta_ros"
        or name in ADAPTERS
    )


def core_modules() -> list[str]:
    return [name for name in module_names() if not is_adapter(name)]


def test_walk_finds_the_core_modules_of_every_package() -> None:
    names = core_modules()
    for expected in (
        "delta_sim.kinematics",
        "delta_sim.dynamics",
        "delta_sim.plant",
        "delta_sim.params",
        "delta_sim.disturbance",
        "delta_ladrc.ladrc",
        "delta_ladrc.eso",
        "delta_trajectory.joint",
        "delta_bag.writer",
        "delta_bag.reader",
        "delta_analysis.metrics",
        "delta_bringup.compose",
        "delta_ros.param_spec",
        "delta_protocol.start_gate",
        "delta_protocol.realtime",
        "delta_protocol.lockstep",
        "delta_protocol.participants",
    ):
        assert expected in names
    assert not any(n.endswith("_node") for n in names)
    assert not any(n.startswith("delta_sim.ros") for n in names)
    assert "delta_ros.run" not in names and "delta_ros.params" not in names


def test_core_modules_do_not_import_rclpy_or_messages() -> None:
    names = core_modules()
    proc = subprocess.run(
        [sys.executable, "-c", _CHECK, json.dumps(names)],
        capture_output=True,
        text=True,
        timeout=300,
        env=dict(os.environ),
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    if report:
        pytest.fail(
            "core modules breaking the no-ROS rule:\n"
            + "\n".join(f"  {k}: {v}" for k, v in sorted(report.items()))
        )
