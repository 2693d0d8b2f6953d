"""NodeProcesses stops what it started, escalating, and makes a node that will not stop say where
it hangs (its threads' stacks, written to its log before SIGKILL); stop_on_signals turns SIGINT
into a stop even where SIGINT was inherited as ignored.

The "node" here is a stand-in executable in a throw-away ament prefix, found through the ament
index exactly as the real ones are; it calls the same enable_stack_dumps as every node's main.
"""

from __future__ import annotations

import os
import signal
import sys
import time

import pytest

from delta_bringup.processes import NodeProcesses

STUBBORN = """\
import signal, subprocess, sys, time
from delta_ros.run import enable_stack_dumps

def stuck_in_shutdown():
    while True:
        time.sleep(0.05)

enable_stack_dumps()
signal.signal(signal.SIGINT, signal.SIG_IGN)
signal.signal(signal.SIGTERM, signal.SIG_IGN)
child = subprocess.Popen([sys.executable, "-c", "import signal, time; "
                          "signal.signal(signal.SIGINT, signal.SIG_IGN); "
                          "signal.signal(signal.SIGTERM, signal.SIG_IGN); time.sleep(600)"])
print(f"child {child.pid}", flush=True)
stuck_in_shutdown()
"""

POLITE = """\
import signal
from delta_ros.run import stop_on_signals

signal.signal(signal.SIGINT, signal.SIG_IGN)    # as a background job inherits it
with stop_on_signals() as stop:
    print("running", flush=True)
    stop.wait(600)
print("stopped" if stop.is_set() else "timed out", flush=True)
"""


@pytest.fixture
def fake_prefix(tmp_path, monkeypatch):
    """An ament prefix holding package 'fakepkg' with executables 'stubborn' and 'polite'."""
    prefix = tmp_path / "prefix"
    (prefix / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
    (prefix / "share" / "ament_index" / "resource_index" / "packages" / "fakepkg").touch()
    lib = prefix / "lib" / "fakepkg"
    lib.mkdir(parents=True)
    for name, body in (("stubborn", STUBBORN), ("polite", POLITE)):
        path = lib / name
        path.write_text(f"#!{sys.executable}\n{body}")
        path.chmod(0o755)
    monkeypatch.setenv(
        "AMENT_PREFIX_PATH", f"{prefix}{os.pathsep}{os.environ.get('AMENT_PREFIX_PATH', '')}"
    )
    return prefix


def wait_for_line(process, text, timeout_s=30.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for line in process.log_path.read_text(errors="replace").splitlines():
            if text in line:
                return line
        time.sleep(0.05)
    raise AssertionError(f"{process.name} never printed {text!r}:\n{process.log_tail()}")


def test_node_using_stop_on_signals_stops_on_sigint_even_if_started_ignoring_it(
    fake_prefix, tmp_path
):
    with NodeProcesses(tmp_path / "logs") as nodes:
        polite = nodes.start("polite", "fakepkg", "polite")
        wait_for_line(polite, "running")
        codes = nodes.stop_all(sigint_timeout_s=10.0)
    assert codes == {"polite": 0}
    assert "stopped" in polite.log_path.read_text().splitlines()


def test_stubborn_node_is_killed_with_its_child_after_dumping_its_stack(fake_prefix, tmp_path):
    with NodeProcesses(tmp_path / "logs") as nodes:
        stubborn = nodes.start("stubborn", "fakepkg", "stubborn")
        child_pid = int(wait_for_line(stubborn, "child ").split()[1])
        started = time.monotonic()
        codes = nodes.stop_all(sigint_timeout_s=0.5, sigterm_timeout_s=0.5)
        elapsed = time.monotonic() - started
    assert codes == {"stubborn": -signal.SIGKILL}
    assert elapsed < 10.0
    log = stubborn.log_path.read_text()
    assert "stuck_in_shutdown" in log, f"no stack dump in the log:\n{log}"
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        try:
            os.kill(child_pid, 0)
        except ProcessLookupError:
            break
        # A zombie (killed, not yet reaped by init) still answers kill(0): check its state.
        try:
            with open(f"/proc/{child_pid}/stat") as stat:
                if stat.read().split(") ")[1].startswith("Z"):
                    break
        except FileNotFoundError:
            break
        time.sleep(0.05)
    else:
        os.kill(child_pid, signal.SIGKILL)
        raise AssertionError("the stubborn node's child outlived the group")


def test_wait_exit_waits_for_processes_to_leave_by_themselves_and_signals_none(tmp_path):
    with NodeProcesses(tmp_path / "logs") as nodes:
        quick = nodes.start(
            "quick", "", "", command=[sys.executable, "-c", "import time; time.sleep(0.3)"]
        )
        slow = nodes.start(
            "slow", "", "", command=[sys.executable, "-c", "import time; time.sleep(600)"]
        )
        started = time.monotonic()
        assert nodes.wait_exit(1.0) == [slow]
        assert 1.0 <= time.monotonic() - started < 5.0
        assert quick.returncode == 0 and slow.returncode is None  # the slow one not signalled
        assert nodes.wait_exit(0.5, only=["quick"]) == []
    assert slow.returncode is not None  # stopped by stop_all, on leaving the block
