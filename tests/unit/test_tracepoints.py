"""delta_ros.tracepoints in a child process: off without the variable, and with it the rows kept
(the collector's passes among them) written at exit."""

import os
import subprocess
import sys

CHILD = r"""
import gc, time
from delta_ros import tracepoints
before = time.monotonic_ns()
if tracepoints.ON:
    tracepoints.record("state", 3, 10, 20, 7)
gc.collect()
print(tracepoints.ON, before, time.monotonic_ns())
"""


def run_child(env_extra: dict) -> tuple[str, subprocess.CompletedProcess]:
    env = {k: v for k, v in os.environ.items() if k != "DELTA_TRACE_DIR"} | env_extra
    out = subprocess.run(
        [sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    return out.stdout.split(), out


def test_off_without_the_variable_writes_nothing(tmp_path):
    (on, _, _), _ = run_child({})
    assert on == "False"
    assert list(tmp_path.iterdir()) == []


def test_rows_and_the_collectors_passes_are_written_at_exit(tmp_path):
    (on, before, after), _ = run_child({"DELTA_TRACE_DIR": str(tmp_path)})
    assert on == "True"
    (path,) = tmp_path.glob("tracepoints_*.txt")
    rows = [line.split() for line in path.read_text().splitlines()]
    assert rows[0] == ["state", "3", "10", "20", "7"]
    full = [r for r in rows if r[0] == "gc" and r[1] == "2"]
    assert full, rows  # gc.collect() is a pass over generation 2
    start, stop = int(full[-1][2]), int(full[-1][3])
    assert int(before) <= start <= stop <= int(after)
