"""Core modules never import rclpy or message packages.

Walks src/*/<package>/ for every module whose file name does not end in ``_node.py`` (and
skips a ``ros/`` sub-package of a delta_* package, the ROS adapters), imports each one in a
fresh interpreter, and checks sys.modules after each import. New modules are covered
automatically.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2] / "src"

_CHECK = r"""
import importlib, json, sys
sys.path[:0] = json.loads(sys.argv[1])
modules = json.loads(sys.argv[2])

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


def core_modules() -> tuple[list[str], list[str]]:
    """(module names, package source roots) of every core module under src/."""
    names: list[str] = []
    roots: list[str] = []
    for pkg_root in sorted(p for p in SRC.iterdir() if p.is_dir()):
        for pkg in sorted(d for d in pkg_root.iterdir() if (d / "__init__.py").is_file()):
            roots.append(str(pkg_root))
            for path in sorted(pkg.rglob("*.py")):
                rel = path.relative_to(pkg_root)
                if path.name.endswith("_node.py"):
                    continue
                if pkg.name.startswith("delta_") and rel.parts[1:2] == ("ros",):
                    continue
                if any(part == "__pycache__" for part in rel.parts):
                    continue
                parts = list(rel.with_suffix("").parts)
                if parts[-1] == "__init__":
                    parts = parts[:-1]
                names.append(".".join(parts))
    return names, roots


def test_walk_finds_the_model_modules() -> None:
    names, _ = core_modules()
    for expected in ("delta_sim.kinematics", "delta_sim.dynamics", "delta_sim.plant",
                     "delta_sim.params", "delta_sim.disturbance"):
        assert expected in names
    assert not any(n.endswith("_node") for n in names)
    assert not any(n.startswith("delta_sim.ros") for n in names)


def test_core_modules_do_not_import_rclpy_or_messages() -> None:
    names, roots = core_modules()
    env = dict(os.environ)
    proc = subprocess.run(
        [sys.executable, "-c", _CHECK, json.dumps(roots), json.dumps(names)],
        capture_output=True, text=True, timeout=300, env=env,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    if report:
        pytest.fail("core modules breaking the no-ROS rule:\n" +
                    "\n".join(f"  {k}: {v}" for k, v in sorted(report.items())))
