"""Shared test set-up: keep DDS local. The packages under test are the installed ones of the
sourced workspace (scripts/test sources it; nothing here changes sys.path)."""

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("MPLBACKEND", "Agg")


def pytest_sessionstart(session):
    """Remove the shared-memory ports a killed process left half made (delta_ros.shm): every
    node that picked such a port would wait for it forever at its start."""
    from delta_ros.shm import remove_stale_port_segments

    removed = remove_stale_port_segments()
    if removed:
        print(f"[tests] removed {len(removed)} stale Fast DDS port file(s): {', '.join(removed)}")
