"""delta_ros.entry.start: a stop signal while the node's module is imported is a clean exit 0,
even when the signal handler runs where Python swallows exceptions. Each case runs in a child
process of its own, so that its signal handlers are not this one's."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

# A node module whose import sends this process SIGINT from inside a weakref callback, as an
# interrupt landing in importlib's module-lock callback does: the handler's exception is printed
# ("Exception ignored in ...") and dropped, and the import goes on.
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
    assert "Exception ignored in" in done.stderr  # the case: Python dropped the exception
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
