"""The recorder on a full disk: one line (where, what is kept, how to salvage), no traceback,
and a bag that salvages. The disk is a small tmpfs mounted by the test (as root; skipped where
mounting is refused)."""

from __future__ import annotations

import contextlib
import shutil
import subprocess
import time
import uuid
from pathlib import Path

import pytest
from sensor_msgs.msg import JointState

from delta_bag import open_bag

pytestmark = pytest.mark.ros


@pytest.fixture
def small_disk():
    mount = Path("/tmp") / f"delta_full_disk_{uuid.uuid4().hex[:8]}"
    mount.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mount)],
        capture_output=True,
        text=True,
    )
    if done.returncode != 0:
        mount.rmdir()
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", str(mount)], check=False)
        with contextlib.suppress(OSError):
            mount.rmdir()


def test_full_disk_gives_one_line_and_a_bag_that_salvages(nodes, ros_env, small_disk):
    bag_dir = small_disk / "bag"
    recorder = nodes.start(
        "recorder",
        "delta_bag",
        "record",
        ros_args=["-p", f"output:={bag_dir}", "-p", "topics:=['/joint_states']"],
    )
    import rclpy
    from rclpy.context import Context

    from delta_ros.qos import CONTROL_QOS

    context = Context()
    rclpy.init(context=context, domain_id=int(ros_env["ROS_DOMAIN_ID"]))
    node = rclpy.create_node("disk_filler", context=context)
    try:
        publisher = node.create_publisher(JointState, "/joint_states", CONTROL_QOS)
        deadline = time.monotonic() + 60
        while publisher.get_subscription_count() < 1:
            assert time.monotonic() < deadline, recorder.log_tail()
            time.sleep(0.1)
        names = [f"j{i}" for i in range(200)]
        msg = JointState(name=names, position=[0.1] * 200, velocity=[0.2] * 200)
        for k in range(20000):  # ~4 KB each: 80 MB, far more than the 1 MB disk
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 1_000_000, 10**9)
            publisher.publish(msg)
            if recorder.returncode is not None:
                break
            if k % 200 == 0:
                time.sleep(0.01)
        code = recorder.popen.wait(timeout=60)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    log = recorder.log_path.read_text()
    assert code == 1, log[-3000:]
    assert "Traceback" not in log, log[-3000:]
    lines = [line for line in log.splitlines() if "disk full" in line]
    assert len(lines) == 1, log[-3000:]
    line = lines[0]
    assert str(bag_dir) in line and "keeps the" in line and "reindex" in line, line
    kept = int(line.split("keeps the ")[1].split(" ")[0])
    # the bag salvages: its intact chunks are read (copied off the full disk first)
    copy = Path(ros_env.get("TMPDIR", "/tmp")) / f"salvaged_{uuid.uuid4().hex[:8]}"
    shutil.copytree(bag_dir, copy)
    try:
        contents = open_bag(copy, salvage=True)
        found = contents.integrity.found.get("/joint_states", 0)
        assert found >= kept > 0, (found, kept, contents.integrity.summary())
    finally:
        shutil.rmtree(copy, ignore_errors=True)
