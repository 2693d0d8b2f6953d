"""The bounded teardown (delta_ros.teardown): a process whose main thread hangs in C code
holding Python's lock, as a Fast DDS deadlock in a participant's destruction does, still ends
by the limit with the exit code it was given, its threads' stacks written first."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time

import pytest

from delta_ros.teardown import HUNG_TEARDOWN

HANG = textwrap.dedent(
    """
    import ctypes, sys
    from delta_ros.teardown import bound_exit

    def destroy_participant():
        # libc's sleep through PyDLL keeps the GIL: no Python thread can run meanwhile
        ctypes.PyDLL(None).sleep(60)

    print("tearing down", flush=True)
    bound_exit(int(sys.argv[1]), float(sys.argv[2]))
    destroy_participant()
    print("not reached", flush=True)
    """
)


def run_hang(code: int, limit_s: float) -> tuple[subprocess.CompletedProcess, float]:
    t0 = time.monotonic()
    done = subprocess.run(
        [sys.executable, "-c", HANG, str(code), str(limit_s)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    return done, time.monotonic() - t0


@pytest.mark.parametrize("code", [0, 3, 8])
def test_a_teardown_hung_in_c_with_the_gil_ends_by_the_limit_with_its_own_exit_code(code):
    done, took = run_hang(code, 1.5)
    assert done.returncode == code, done.stderr
    assert "tearing down" in done.stdout and "not reached" not in done.stdout
    assert took < 15.0  # the interpreter's start, then 1.5 s (60 s without the bound)
    # the stacks, written before the end: faulthandler's header and the hung function
    assert HUNG_TEARDOWN.search(done.stderr), done.stderr  # what the bring-up looks for
    assert "destroy_participant" in done.stderr, done.stderr


def test_a_teardown_that_finishes_exits_at_once_with_the_interpreters_code():
    script = "from delta_ros.teardown import bound_exit\nbound_exit(5, 30.0)\nraise SystemExit(0)"
    t0 = time.monotonic()
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert time.monotonic() - t0 < 15.0  # not the 30 s of the bound
    assert not HUNG_TEARDOWN.search(done.stderr)
