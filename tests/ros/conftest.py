"""Fixtures for tests that start real node processes.

Each test gets its own ROS_DOMAIN_ID (held by an exclusive lock file, so concurrent test runs on
this machine never share one) and DDS discovery limited to localhost. Processes are started
through ``delta_bringup.processes.NodeProcesses`` and always stopped at teardown, even on failure.
"""

from __future__ import annotations

import os

import pytest

from delta_bringup.processes import NodeProcesses, lease_domain_id


@pytest.fixture
def ros_env():
    """Environment for node processes: own ROS_DOMAIN_ID, localhost only."""
    with lease_domain_id() as domain:
        env = dict(os.environ)
        env["ROS_DOMAIN_ID"] = str(domain)
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        env["PYTHONUNBUFFERED"] = "1"
        yield env


@pytest.fixture
def nodes(ros_env, tmp_path):
    """A NodeProcesses group on the test's domain; everything is stopped at teardown."""
    group = NodeProcesses(tmp_path / "logs", env=ros_env)
    try:
        yield group
    finally:
        group.stop_all()
