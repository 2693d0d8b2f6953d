"""Node executables that a Ctrl-C cannot turn into a traceback, from their first instruction.

A node's module imports rclpy, numpy, scipy and numba before its ``main`` runs: 1-3 s on this
machine, during which Python's default SIGINT handler would raise KeyboardInterrupt inside some
import and print a traceback (exit 1), and ``ros2 launch``'s Ctrl-C lands exactly then when a
user stops a launch early. Each node executable (PACKAGE/bin/EXECUTABLE, installed into
lib/PACKAGE as ``ros2 run`` expects) is a three-line script that calls ``start(module)``:

1. SIGINT and SIGTERM raise ``StartInterrupted`` (a BaseException, so no library's ``except
   Exception`` swallows it) while the module is imported; the process then says so in one line
   and exits 0: nothing had started, nothing is lost. An import that fails after such a signal
   fails because of it (numpy's C import turns it into an ImportError) and is taken the same
   way; one that fails with no signal is a real error and raises.
2. From the end of the import until the node's own handlers are in place
   (``delta_ros.run.stop_on_signals``, which asks ``interrupted()``), a signal is remembered, and
   the node stops at once after start-up, cleanly, as if it had come a moment later.
3. Before this function runs, nothing of ours can catch a signal: the interpreter's own start
   (the site module and the ROS wheels' .pth hook: about 33 ms here, 49 ms under load). That is
   why the executables are plain scripts: setuptools' console-script wrapper imports
   ``importlib.metadata`` and searches the installed distributions for its entry point first,
   which doubled that window (70 ms idle, 110 ms under load, from exec to the handlers being
   in place: scripts/bench_startup). A runner of ours starts the node with SIGINT and SIGTERM
   blocked (``delta_bringup.processes.NodeProcesses.start(hold_signals=True)``), and ``start``
   unblocks them once its handlers are in place: a signal sent in that window is delivered
   then, and taken as in 1. A node started from a terminal (``ros2 run``) or by ``ros2 launch`` has
   nothing blocked, and a Ctrl-C in the interpreter's first 30-50 ms still ends it with
   Python's KeyboardInterrupt traceback.

No rclpy here (it is what is being imported), and nothing that imports much: the scripts import
this module before anything else.
"""

from __future__ import annotations

import importlib
import signal
import sys
from collections.abc import Callable
from typing import Any

from delta_protocol.exit_codes import EXIT_CONFIG

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_pending = False
_raised: int | None = None  # the signal _raise turned into StartInterrupted, if any


class StartInterrupted(BaseException):
    """SIGINT or SIGTERM while the node's modules were being imported."""


def _raise(signum: int, frame: object) -> None:
    # Remembered as well as raised: a handler that runs inside a weakref callback or a __del__
    # (importlib's module locks have one) raises where Python prints the exception and goes on,
    # and the import would then finish as if no signal had come (seen in CI: a recorder that
    # ran on after a SIGINT 0.06 s after exec).
    global _raised
    _raised = signum
    raise StartInterrupted(signum)


def _remember(signum: int, frame: object) -> None:
    global _pending
    _pending = True


def interrupted() -> bool:
    """Whether a stop signal arrived between the import and the node's own handlers."""
    return _pending


def _unraisable(hook: Callable[[Any], object]) -> Callable[[Any], object]:
    """A ``sys.unraisablehook`` that drops StartInterrupted silently (raised where Python
    cannot propagate it: it is remembered in ``_raised`` and stops the start all the same) and
    hands anything else to ``hook``."""

    def quiet(unraisable: Any) -> object:
        if isinstance(unraisable.exc_value, StartInterrupted):
            return None
        return hook(unraisable)

    return quiet


def _import(module: str, function: str, what: str) -> Callable[[], int] | None:
    """``module.function`` imported under the handlers of the module docstring (1. and 2.), or
    None, after one line naming ``what`` was stopped, when a signal came during the import."""
    previous_hook = sys.unraisablehook
    sys.unraisablehook = _unraisable(previous_hook)  # no "Exception ignored in" traceback
    try:
        return _import_under_handlers(module, function, what)
    finally:
        sys.unraisablehook = previous_hook


def _import_under_handlers(module: str, function: str, what: str) -> Callable[[], int] | None:
    try:  # the handlers are set inside: a signal right after the first one is caught too
        for sig in _SIGNALS:
            signal.signal(sig, _raise)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _SIGNALS)  # held by a runner until now (3.)
        main: Callable[[], int] = getattr(importlib.import_module(module), function)
        for sig in _SIGNALS:
            signal.signal(sig, _remember)
        if _raised is not None:  # raised where Python swallowed it: a stop all the same
            raise StartInterrupted(_raised)
    except (StartInterrupted, Exception):
        # An extension module's import may turn the interrupt into its own error (numpy, hit
        # in its C import of datetime: "ImportError: ... PyCapsule_Import could not import
        # module datetime"); after a signal, whatever failed the import is that signal.
        if _raised is None:
            raise
        for sig in _SIGNALS:
            signal.signal(sig, signal.SIG_IGN)  # a second Ctrl-C (launch sends two) changes nothing
        name = signal.Signals(_raised).name
        print(f"[{module}] {name} while starting: stopped before {what} started", flush=True)
        return None
    return main


def start(module: str, function: str = "main") -> int:
    """Import ``module`` and return ``module.function()``, an interrupt during the import
    being a clean exit 0 (module docstring). ROS arguments rcl cannot parse (a missing
    ``--params-file``) are refused in one line with exit code 2 before ``main`` runs
    (``delta_ros.ros_args.check``)."""
    main = _import(module, function, "the node")
    if main is None:
        return 0
    from delta_ros import ros_args  # rclpy is imported by now: the node's module imports it

    try:
        ros_args.check(sys.argv)  # before main: some read their arguments through rcl first
    except ros_args.RosArgumentsError as error:
        print(f"[refused] {error}", file=sys.stderr, flush=True)
        return EXIT_CONFIG
    return main()


EXIT_INTERRUPTED = 130
"""A command line stopped by SIGINT or SIGTERM (128 + SIGINT, as the shell reports a Ctrl-C)."""


def start_command(module: str, function: str = "main") -> int:
    """The entry point of a command line (scripts/bringup, scripts/demo, scripts/experiment,
    ``ros2 run delta_bringup bringup``): ``module.function()``, imported as ``start`` imports a
    node, a stop signal during the import being one line and exit code 130 (docs/verdicts.md:
    an interrupted bring-up exits 130) rather than a KeyboardInterrupt traceback.

    Once imported, the command handles signals as it did before (the handlers it inherited are
    put back: Python's KeyboardInterrupt for SIGINT); a signal between the import and that
    moment, or a KeyboardInterrupt that the command lets out of ``function``, is the same one
    line and 130."""
    previous = {sig: signal.getsignal(sig) for sig in _SIGNALS}
    main = _import(module, function, "the command")
    if main is None:
        return EXIT_INTERRUPTED
    for sig, handler in previous.items():
        signal.signal(sig, handler if handler is not None else signal.SIG_DFL)
    try:
        if _pending:
            raise KeyboardInterrupt
        return main()
    except KeyboardInterrupt:
        for sig in _SIGNALS:
            signal.signal(sig, signal.SIG_IGN)
        print(f"[{module}] interrupted (SIGINT or SIGTERM): stopped", file=sys.stderr, flush=True)
        return EXIT_INTERRUPTED
