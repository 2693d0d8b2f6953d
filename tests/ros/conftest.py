"""Fixtures for tests that start real node processes.

Each test gets its own ROS_DOMAIN_ID (held by an exclusive lock file, so concurrent test runs on
this machine never share one) and DDS discovery limited to localhost. Processes are started
through ``delta_sim.processes.NodeProcesses`` and always stopped at teardown, even on failure.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

import pytest

from delta_sim.processes import NodeProcesses

LOCK_DIR = Path("/tmp/delta_ladrc_domain_ids")


def _allocate_domain_id():
    LOCK_DIR.mkdir(exist_ok=True)
    for domain in range(20, 100):
        handle = open(LOCK_DIR / f"{domain}.lock", "w")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        return domain, handle
    raise RuntimeError("no free ROS_DOMAIN_ID in 20..99")


@pytest.fixture
def ros_env():
    """Environment for node processes: own ROS_DOMAIN_ID, localhost only."""
    domain, handle = _allocate_domain_id()
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    try:
        yield env
    finally:
        handle.close()


@pytest.fixture
def nodes(ros_env, tmp_path):
    """A NodeProcesses group on the test's domain; everything is stopped at teardown."""
    group = NodeProcesses(tmp_path / "logs", env=ros_env)
    try:
        yield group
    finally:
        group.stop_all()
