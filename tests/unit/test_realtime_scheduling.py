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


LOCK_CHILD = r"""
import ctypes, json, mmap
from delta_ros.realtime import lock_memory

def area_kib(address):  # Rss and Locked [KiB] of the mapping holding ``address`` (smaps)
    found, fields = False, {}
    for line in open("/proc/self/smaps"):
        head = line.split()[0]
        if "-" in head and not head.endswith(":"):
            lo, hi = (int(x, 16) for x in head.split("-"))
            if found:
                break
            found = lo <= address < hi
        elif found and head in ("Rss:", "Locked:"):
            fields[head[:-1]] = int(line.split()[1])
    return fields

refusal = lock_memory()
area = mmap.mmap(-1, 64 << 20)  # a new mapping, untouched
address = ctypes.addressof(ctypes.c_char.from_buffer(area))
mapped = area_kib(address)
for offset in range(0, 16 << 20, mmap.PAGESIZE):  # touch its first 16 MiB
    area[offset] = 1
touched = area_kib(address)
print(json.dumps({"refusal": refusal, "mapped": mapped, "touched": touched}))
"""


def test_later_pages_are_locked_as_they_are_touched_not_all_at_once():
    out = subprocess.run(
        [sys.executable, "-c", LOCK_CHILD], capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout.strip().splitlines()[-1])
    if got["refusal"]:
        assert got["refusal"].startswith("memory not locked (mlockall: "), got["refusal"]
        return
    mapped, touched = got["mapped"], got["touched"]
    # a new 64 MiB mapping is not populated when it is made (MCL_FUTURE alone populates it)
    assert mapped["Rss"] < 1 << 10, mapped
    # the 16 MiB touched since are resident and locked, the rest not
    assert 16 << 10 <= touched["Rss"] < 17 << 10, touched
    assert touched["Locked"] >= 16 << 10, touched


BATCH_CHILD = r"""
import ctypes, json, os, threading
from delta_ros.realtime import MIDDLEWARE_THREADS, batch_calling_thread, batch_middleware

libc = ctypes.CDLL(None, use_errno=True)
PR_SET_NAME = 15
ready, done, tids = threading.Barrier(5), threading.Event(), {}

def worker(name, fifo):
    libc.prctl(PR_SET_NAME, name.encode(), 0, 0, 0)
    if fifo:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        except PermissionError:
            pass
    tids[name] = threading.get_native_id()
    ready.wait()
    done.wait(30)

for name, fifo in (("dds.ev.0", False), ("dds.ev.1", True), ("dds.shm.7411", False),
                   ("python3", False)):
    threading.Thread(target=worker, args=(name, fifo), daemon=True).start()
ready.wait()
before = {n: os.sched_getscheduler(t) for n, t in tids.items()}
changed = batch_middleware()
after = {n: os.sched_getscheduler(t) for n, t in tids.items()}
main_before = os.sched_getscheduler(0)
calling = batch_calling_thread()
others_after_calling = {n: os.sched_getscheduler(t) for n, t in tids.items()}
changed_all = batch_middleware(MIDDLEWARE_THREADS)
print(json.dumps({"before": before, "after": after, "changed": changed,
                  "main": [main_before, os.sched_getscheduler(0)], "calling": calling,
                  "others_after_calling": others_after_calling, "changed_all": changed_all,
                  "after_all": {n: os.sched_getscheduler(t) for n, t in tids.items()}}))
done.set()
"""


def test_only_the_middleware_threads_named_under_normal_scheduling_are_batched():
    out = subprocess.run(
        [sys.executable, "-c", BATCH_CHILD], capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout.strip().splitlines()[-1])
    before, after = got["before"], got["after"]
    assert before["dds.ev.0"] == os.SCHED_OTHER and after["dds.ev.0"] == os.SCHED_BATCH
    assert after["dds.ev.1"] == before["dds.ev.1"]  # a FIFO event thread (a realtime process)
    assert after["dds.shm.7411"] == after["python3"] == os.SCHED_OTHER  # receive thread, others
    assert got["changed"] == 1 + (before["dds.ev.1"] == os.SCHED_OTHER)
    assert got["main"] == [os.SCHED_OTHER, os.SCHED_BATCH] and got["calling"] is True
    assert got["others_after_calling"] == after  # the calling thread only
    # every middleware thread (the recorder's way): the receive thread too, nothing else
    after_all = got["after_all"]
    assert after_all["dds.shm.7411"] == os.SCHED_BATCH and got["changed_all"] == 1
    assert after_all["python3"] == os.SCHED_OTHER and after_all["dds.ev.1"] == after["dds.ev.1"]
