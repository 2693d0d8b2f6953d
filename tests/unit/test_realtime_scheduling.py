"""delta_ros.realtime in a child process: what it asks for, it gets or names as refused."""

import json
import os
import subprocess
import sys

CHILD = r"""
import json, os, threading
from delta_ros.realtime import apply_realtime
worker = threading.Thread(target=threading.Event().wait, args=(5,), daemon=True)
worker.start()
line = apply_realtime(int(os.environ["PRIORITY"]), os.environ["LOCK"] == "1")
policies = {}
for tid in os.listdir("/proc/self/task"):
    policies[tid] = (os.sched_getscheduler(int(tid)), os.sched_getparam(int(tid)).sched_priority)
print(json.dumps({"line": line, "me": threading.get_native_id(), "policies": policies}))
"""


def run_child(priority: int, lock: bool) -> dict:
    env = dict(os.environ, PRIORITY=str(priority), LOCK="1" if lock else "0")
    out = subprocess.run(
        [sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_nothing_asked_nothing_changed():
    got = run_child(0, False)
    assert got["line"] == "scheduling: normal (SCHED_OTHER), memory not locked"
    assert all(policy == os.SCHED_OTHER for policy, _ in got["policies"].values())


def test_fifo_for_every_thread_the_others_one_level_up_or_a_named_refusal():
    got = run_child(10, True)
    if "SCHED_FIFO refused" in got["line"]:
        assert all(policy == os.SCHED_OTHER for policy, _ in got["policies"].values())
        return
    assert got["line"].startswith("scheduling: SCHED_FIFO priority 10 on "), got["line"]
    for tid, (policy, level) in got["policies"].items():
        assert policy == os.SCHED_FIFO, tid
        assert level == (10 if int(tid) == got["me"] else 11), (tid, level)
    assert "memory locked" in got["line"] or "memory not locked (mlockall" in got["line"]
