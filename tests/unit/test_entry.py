"""delta_ros.entry.start: a stop signal while the node's module is imported is a clean exit 0,
even when the signal handler runs where Python swallows exceptions. Each case runs in a child
process of its own, so that its signal handlers are not this one's.

delta_ros.entry.start_command, the runners' entry point (scripts/bringup, scripts/demo,
scripts/experiment, ros2 run delta_bringup bringup): the same signal is one line and exit code
130, never a KeyboardInterrupt traceback."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

# A node module whose import sends this process SIGINT from inside a weakref callback, as an
# interrupt landing in importlib's module-lock callback does: Python drops the handler's
# exception (through sys.unraisablehook) and the import goes on.
_SWALLOWING_MODULE = """
import os, signal, weakref

class _Lock:
    pass

def _callback(_ref):
    os.kill(os.getpid(), signal.SIGINT)
    for _ in range(100000):  # the Python handler runs here, inside the callback
        pass

_lock = _Lock()
_ref = weakref.ref(_lock, _callback)
del _lock

def main():
    print("main ran")
    return 42
"""

_PLAIN_MODULE = """
import os, signal
os.kill(os.getpid(), signal.SIGTERM)
for _ in range(100000):
    pass

def main():
    print("main ran")
    return 42
"""

# A node module whose import turns the interrupt into an error of its own, as numpy's C import
# does ("ImportError: ... PyCapsule_Import could not import module datetime").
_CONVERTING_MODULE = """
import os, signal
try:
    os.kill(os.getpid(), signal.SIGINT)
    for _ in range(100000):
        pass
except BaseException as error:
    raise ImportError(f"could not import module datetime ({error!r})") from None

def main():
    print("main ran")
    return 42
"""

_BROKEN_MODULE = """
raise ImportError("a real import error")
"""


def _start(tmp_path, source: str) -> subprocess.CompletedProcess:
    (tmp_path / "node_module.py").write_text(textwrap.dedent(source))
    env = dict(os.environ, PYTHONPATH=f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    code = "import sys; from delta_ros.entry import start; sys.exit(start('node_module'))"
    return subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60
    )


def test_a_signal_during_the_import_is_a_clean_exit(tmp_path):
    done = _start(tmp_path, _PLAIN_MODULE)
    assert done.returncode == 0, done.stderr
    assert "[node_module] SIGTERM while starting: stopped before the node started" in done.stdout
    assert "main ran" not in done.stdout and "Traceback" not in done.stderr


def test_a_signal_whose_exception_python_swallowed_still_stops_the_start(tmp_path):
    done = _start(tmp_path, _SWALLOWING_MODULE)
    # Python drops an exception raised in a weakref callback and reports it through
    # sys.unraisablehook ("Exception ignored in ... Traceback"); the start's hook keeps that
    # off the console: the node's output is the one line (seen in CI before the hook)
    assert "Exception ignored in" not in done.stderr and "Traceback" not in done.stderr, done.stderr
    assert done.returncode == 0, (done.stdout, done.stderr)
    assert "[node_module] SIGINT while starting: stopped before the node started" in done.stdout
    assert "main ran" not in done.stdout


def test_an_import_error_caused_by_the_signal_is_a_clean_exit_too(tmp_path):
    done = _start(tmp_path, _CONVERTING_MODULE)
    assert done.returncode == 0, (done.stdout, done.stderr)
    assert "[node_module] SIGINT while starting: stopped before the node started" in done.stdout
    assert "main ran" not in done.stdout and "Traceback" not in done.stderr


def test_an_import_error_without_a_signal_is_raised(tmp_path):
    done = _start(tmp_path, _BROKEN_MODULE)
    assert done.returncode == 1
    assert "ImportError: a real import error" in done.stderr
    assert "while starting" not in done.stdout


# --- command lines (delta_ros.entry.start_command): a stop during the imports is 130 ----------


def _start_command(tmp_path, source: str) -> subprocess.CompletedProcess:
    (tmp_path / "cli_module.py").write_text(textwrap.dedent(source))
    env = dict(os.environ, PYTHONPATH=f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    return subprocess.run(
        [sys.executable, "-m", "delta_ros.command", "cli_module", "--flag"],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
        # as from a terminal: a CI runner may hand SIGINT down ignored, and a command respects that
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )


_CLI_PRINTS_ARGV = """
import sys

def main():
    print("main ran", sys.argv)
    return 7
"""

_CLI_INTERRUPTED_IN_MAIN = """
import os, signal

def main():
    os.kill(os.getpid(), signal.SIGINT)
    for _ in range(100000):
        pass
    return 0
"""


def test_a_command_runs_its_main_with_its_arguments(tmp_path):
    done = _start_command(tmp_path, _CLI_PRINTS_ARGV)
    assert done.returncode == 7, done.stderr
    assert "main ran ['cli_module', '--flag']" in done.stdout


def test_a_signal_during_a_command_s_import_is_one_line_and_exit_130(tmp_path):
    for source in (_PLAIN_MODULE, _SWALLOWING_MODULE, _CONVERTING_MODULE):
        done = _start_command(tmp_path, source)
        assert done.returncode == 130, (done.stdout, done.stderr)
        assert "while starting: stopped before the command started" in done.stdout
        assert "main ran" not in done.stdout
        if source is not _SWALLOWING_MODULE:  # there Python itself prints what it swallowed
            assert "Traceback" not in done.stderr


def test_a_ctrl_c_a_command_lets_out_of_main_is_one_line_and_exit_130(tmp_path):
    done = _start_command(tmp_path, _CLI_INTERRUPTED_IN_MAIN)
    assert done.returncode == 130, (done.stdout, done.stderr)
    assert done.stderr.strip().splitlines() == [
        "[cli_module] interrupted (SIGINT or SIGTERM): stopped"
    ]


REPO = Path(__file__).resolve().parents[2]
_STANDIN = REPO / "scripts" / "standin" / "ros2"


def _importing_numpy(pid: int, timeout_s: float = 60.0) -> bool:
    """Whether process ``pid`` maps numpy's core extension within ``timeout_s``: it is then
    well inside the runner's imports (past the interpreter's own start and our entry point,
    before rclpy, scipy and numba), in the old entry point and the new one alike."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            maps = Path(f"/proc/{pid}/maps").read_text(errors="replace")
        except OSError:
            return False
        if "_multiarray_umath" in maps:
            return True
        time.sleep(0.002)
    return False


@pytest.mark.parametrize(
    "argv",
    [
        [str(REPO / "scripts" / "bringup"), "--scenario", "figure8_triangle"],
        [str(REPO / "scripts" / "demo"), "--duration", "1"],
        [str(REPO / "scripts" / "experiment"), "--limit", "1"],
        [str(_STANDIN), "run", "delta_bringup", "bringup", "--scenario", "circle"],
    ],
    ids=["scripts/bringup", "scripts/demo", "scripts/experiment", "ros2 run delta_bringup"],
)
def test_ctrl_c_during_a_runner_s_imports_is_one_line_and_exit_130(argv, tmp_path):
    """SIGINT once the runner's Python has loaded numpy: inside its imports (numpy, scipy,
    rclpy take 1-3 s), where Python's default handler printed a KeyboardInterrupt traceback."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    proc = subprocess.Popen(
        argv,
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        assert _importing_numpy(proc.pid), "the runner never imported numpy"
        os.kill(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    lines = [ln for ln in (out + err).splitlines() if ln and not ln.startswith("[ros2 stand-in]")]
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err[-3000:]
    assert proc.returncode == 130, (proc.returncode, out[-2000:], err[-2000:])
    assert len(lines) == 1 and "stopped" in lines[0], lines
    assert list(tmp_path.iterdir()) == [], "nothing was started, nothing created"


def test_the_start_s_unraisable_hook_passes_other_exceptions_on():
    from delta_ros.entry import StartInterrupted, _unraisable

    seen = []
    hook = _unraisable(seen.append)

    class Unraisable:
        def __init__(self, exc):
            self.exc_value = exc

    hook(Unraisable(StartInterrupted(2)))
    error = ValueError("a real one")
    hook(Unraisable(error))
    assert [u.exc_value for u in seen] == [error]
