"""A node started as ``ros2 run`` starts it has its middleware's event thread under SCHED_BATCH
once it runs (delta_ros.run.batch_middleware_threads), its own thread and the receive threads
left under SCHED_OTHER; with ``--batch-scheduling=off`` every thread stays under SCHED_OTHER. The
recorder, off the step's critical path, batches every middleware thread and its own."""

from __future__ import annotations

import os
import time

import pytest

from delta_ros.realtime import NORMAL_THREADS

pytestmark = pytest.mark.ros


def policies(pid: int) -> dict[str, set[int]]:
    """Scheduling policies of a process's threads by thread name (``comm``)."""
    found: dict[str, set[int]] = {}
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            with open(f"/proc/{pid}/task/{tid}/comm") as stream:
                name = stream.read().strip()
            found.setdefault(name, set()).add(os.sched_getscheduler(int(tid)))
        except (OSError, ProcessLookupError):
            continue  # a thread that ended meanwhile
    return found


def wait_for(condition, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while not (got := condition()):
        assert time.monotonic() < deadline, what
        time.sleep(0.05)
    return got


@pytest.mark.parametrize("batch", [True, False])
def test_the_event_thread_runs_under_sched_batch_unless_turned_off(nodes, batch):
    node = nodes.start(
        "trajectory",
        "delta_trajectory",
        "trajectory",
        args=() if batch else ("--batch-scheduling=off",),
        ros_args=("-p", "duration_s:=30.0"),
    )
    pid = node.popen.pid
    wait_for(lambda: "ready" in node.log_tail(), 60.0, f"the node's start: {node.log_tail()}")
    if batch:
        wait_for(
            lambda: policies(pid).get("dds.ev.0") == {os.SCHED_BATCH},
            10.0,
            f"dds.ev.0 under SCHED_BATCH: {policies(pid)}",
        )
    else:
        time.sleep(3.0)  # well past the point where the node batches (the case above)
    got = policies(pid)
    assert got["dds.ev.0"] == ({os.SCHED_BATCH} if batch else {os.SCHED_OTHER}), got
    others = {p for name, ps in got.items() if not name.startswith("dds.ev.") for p in ps}
    assert others == {os.SCHED_OTHER}, got
    assert node.returncode is None, node.log_tail()


def test_the_recorder_batches_every_middleware_thread_and_its_own(nodes, tmp_path):
    recorder = nodes.start(
        "recorder", "delta_bag", "record", ros_args=("-p", f"output:={tmp_path / 'bag'}")
    )
    pid = recorder.popen.pid
    wait_for(lambda: "recording" in recorder.log_tail(), 60.0, recorder.log_tail())

    def settled() -> dict[str, set[int]] | None:
        got = policies(pid)
        middleware = [ps for name, ps in got.items() if name.startswith("dds.")]
        return got if middleware and all(ps == {os.SCHED_BATCH} for ps in middleware) else None

    got = wait_for(settled, 10.0, f"every dds.* thread under SCHED_BATCH: {policies(pid)}")
    assert {"dds.ev.0"} <= set(got) and any(n.startswith("dds.shm.") for n in got), got
    assert os.sched_getscheduler(pid) == os.SCHED_BATCH  # its own (main) thread
    assert recorder.returncode is None, recorder.log_tail()


def test_the_recorder_of_a_realtime_run_takes_sched_fifo_and_keeps_it(nodes, tmp_path):
    """With ``realtime_priority`` (a realtime bring-up sets it above the trajectory node's) every
    thread of the recorder runs under SCHED_FIFO, which SCHED_BATCH leaves alone; the threads
    ``apply_realtime`` leaves under normal scheduling (``NORMAL_THREADS``) are batched."""
    recorder = nodes.start(
        "recorder",
        "delta_bag",
        "record",
        ros_args=("-p", f"output:={tmp_path / 'bag'}", "-p", "realtime_priority:=65"),
    )
    pid = recorder.popen.pid
    wait_for(lambda: "recording" in recorder.log_tail(), 60.0, recorder.log_tail())
    assert "SCHED_FIFO priority 65" in recorder.log_tail(), recorder.log_tail()
    time.sleep(1.0)  # past the point where the recorder batches (the case above)
    got = policies(pid)
    normal = {n for n in got if n.startswith(NORMAL_THREADS)}
    assert {p for n, ps in got.items() if n not in normal for p in ps} == {os.SCHED_FIFO}, got
    assert {p for n in normal for p in got[n]} <= {os.SCHED_BATCH}, got
    assert os.sched_getparam(pid).sched_priority == 65
    assert recorder.returncode is None, recorder.log_tail()
