"""Console entry points that a Ctrl-C cannot turn into a traceback, from the first instruction.

A node's module imports rclpy, numpy, scipy and numba before its ``main`` runs: 1-3 s on this
machine, during which Python's default SIGINT handler would raise KeyboardInterrupt inside some
import and print a traceback (exit 1), and ``ros2 launch``'s Ctrl-C lands exactly then when a
user stops a launch early. ``start(module)`` is what an entry point calls instead of importing
the node module itself:

1. SIGINT and SIGTERM raise ``StartInterrupted`` (a BaseException, so no library's ``except
   Exception`` swallows it) while the module is imported; the process then says so in one line
   and exits 0: nothing had started, nothing is lost.
2. From the end of the import until the node's own handlers are in place
   (``delta_ros.run.stop_on_signals``, which asks ``interrupted()``), a signal is remembered, and
   the node stops at once after start-up, cleanly, as if it had come a moment later.
3. Before this function runs (the interpreter's start and the console-script wrapper, which
   imports ``importlib.metadata`` and looks the entry point up: 0.1 s here, up to 0.8 s under
   load) nothing of ours can catch a signal. A runner of ours therefore starts the node with
   SIGINT and SIGTERM blocked (``delta_bringup.processes.NodeProcesses.start(hold_signals=
   True)``), and ``start`` unblocks them once its handlers are in place: a signal sent in that
   window is delivered then, and taken as in 1. A node started from a terminal (``ros2 run``)
   or by ``ros2 launch`` has nothing blocked, and a Ctrl-C in that first 0.1 s still ends it
   with Python's KeyboardInterrupt traceback.

No rclpy here (it is what is being imported).
"""

from __future__ import annotations

import importlib
import signal
from collections.abc import Callable

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_pending = False


class StartInterrupted(BaseException):
    """SIGINT or SIGTERM while the node's modules were being imported."""


def _raise(signum: int, frame: object) -> None:
    raise StartInterrupted(signum)


def _remember(signum: int, frame: object) -> None:
    global _pending
    _pending = True


def interrupted() -> bool:
    """Whether a stop signal arrived between the import and the node's own handlers."""
    return _pending


def start(module: str, function: str = "main") -> int:
    """Import ``module`` and return ``module.function()``, an interrupt during the import
    being a clean exit 0 (module docstring)."""
    for sig in _SIGNALS:
        signal.signal(sig, _raise)
    try:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _SIGNALS)  # held by a runner until now (3.)
        main: Callable[[], int] = getattr(importlib.import_module(module), function)
        for sig in _SIGNALS:
            signal.signal(sig, _remember)
    except StartInterrupted as stop:
        for sig in _SIGNALS:
            signal.signal(sig, signal.SIG_IGN)  # a second Ctrl-C (launch sends two) changes nothing
        name = signal.Signals(stop.args[0]).name
        print(f"[{module}] {name} while starting: stopped before the node started", flush=True)
        return 0
    return main()


def entry(module: str, function: str = "main") -> Callable[[], int]:
    """An entry-point function running ``module.function``: ``plant = entry("delta_sim.x")``."""

    def run() -> int:
        return start(module, function)

    run.__name__ = run.__qualname__ = function
    run.__doc__ = f"Run {module}.{function} (delta_ros.entry.start)."
    return run


# delta_bag's package __init__ imports numpy and mcap (its public API), so its nodes' entry
# points cannot live inside it: importing delta_bag.anything runs those imports before a
# handler of ours is in place. They live here, naming the modules by string only.
record = entry("delta_bag.recorder_node")
replay = entry("delta_bag.replay_node")
