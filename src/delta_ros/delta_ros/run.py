"""The Jazzy node ``main()`` skeleton: configuration errors turned into one-line refusals, SIGINT
and SIGTERM turned into a stop that the main thread alone carries out."""

from __future__ import annotations

import faulthandler
import gc
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from delta_protocol.exit_codes import EXIT_CONFIG, EXIT_INTRUDER, EXIT_INVALID  # noqa: F401 - re-exported for the nodes
from delta_ros import environment, ros_args
from delta_ros.entry import interrupted
from delta_ros.execution import ExecutionOptions, ExecutionOptionsError, split_node_arguments
from delta_ros.lean_spin import POLL_S, spin_lean
from delta_ros.param_spec import ParamSpec
from delta_ros.realtime import EVENT_THREADS, batch_calling_thread, batch_middleware
from delta_ros.teardown import end_nodes

TYPE_DESCRIPTION_PARAMETER = "start_type_description_service"
"""rclpy's switch of the ~/get_type_description service (on by default)."""


def enable_stack_dumps() -> None:
    """On SIGUSR1, write every thread's Python stack to stderr (the node's log), even when the
    interpreter is stuck in C code: delta_bringup.processes sends it to a node that will not
    stop."""
    faulthandler.register(signal.SIGUSR1, all_threads=True)


_process_options = ExecutionOptions()
"""This process's execution options: set by ``run_nodes`` from its command line
(``delta_ros.execution.split_node_arguments``), the defaults until then."""


def process_options() -> ExecutionOptions:
    """The execution options this node process was started with."""
    return _process_options


def executor_kind() -> str:
    """How the graph's nodes spin: ``--executor=lean`` (default) | single | events."""
    return _process_options.executor


def parameter_services() -> bool:
    """Whether nodes serve their parameter services: always, unless ``--parameter-services=off``.

    The switch exists for ``scripts/bench_graph`` only (its ``noservices`` variant measures
    what serving them costs); every executor, the lean loop included, answers them.
    """
    return _process_options.parameter_services


def node_options(services: bool = True) -> dict:
    """Node keyword arguments: its parameter services on (see ``parameter_services``).

    ``services=False`` is for a node whose own loop answers no service (the replay tool): it is
    created without parameter services and without ``~/get_type_description``, so that it
    advertises nothing it would leave unanswered.
    """
    if not services:
        return {
            "start_parameter_services": False,
            "parameter_overrides": [Parameter(TYPE_DESCRIPTION_PARAMETER, value=False)],
        }
    return {"start_parameter_services": parameter_services()}


class StopFlag:
    """Set by a signal handler, read by the main thread; no lock anywhere.

    Not a ``threading.Event``: ``Event.set`` takes a lock that ``Event.wait`` holds for a moment,
    and a Python signal handler runs on the very thread it interrupts, so a signal landing in
    that moment would deadlock the node (cpython#126434 describes it for multiprocessing).
    """

    def __init__(self) -> None:
        self._set = False
        self.reason = ""  # what stopped it: "SIGINT", "SIGHUP: its terminal closed", ...

    def set(self, reason: str = "") -> None:
        global _STOP_REASON
        if not self._set:
            self.reason = _STOP_REASON = reason or _STOP_REASON
        self._set = True

    def is_set(self) -> bool:
        return self._set

    def clear(self) -> None:
        self._set = False

    def wait(self, timeout_s: float) -> bool:
        """Sleep up to ``timeout_s`` in slices of at most POLL_S; True if set (at once, then)."""
        deadline = time.monotonic() + timeout_s
        while not self._set and (left := deadline - time.monotonic()) > 0.0:
            time.sleep(min(left, POLL_S))
        return self._set


@contextmanager
def stop_on_signals(restore: bool = True) -> Iterator[StopFlag]:
    """SIGINT, SIGTERM and SIGHUP (a closed terminal) set the returned flag, for the main
    thread to stop at its next poll; ``StopFlag.reason`` (and :func:`stop_reason`) names it.

    Used with ``rclpy.init(signal_handler_options=SignalHandlerOptions.NO)``: rclpy's own handlers
    shut the context down from a second thread while the main thread, woken by the signal too,
    shuts it down and destroys the node, a known race (ros2/rclpy#1352; here it made a
    controller exit 1 now and then, and is a suspect for a node that hung at exit in CI). With
    this, the main thread alone leaves its spin loop, destroys the node and shuts down. Python
    handlers replace whatever the node inherited, so a node started with SIGINT ignored (a
    background job) still stops on it, as it does under rclpy's handlers.

    ``restore=False`` (a node's ``main``, which is stopping for good): SIGINT is ignored from
    here to the end of the process. A terminal Ctrl-C under ``ros2 launch`` sends SIGINT twice,
    once from the terminal to the whole process group and once, 10-50 ms later, from launch to
    each process. Python's finalization puts its handled signals back to the default action
    before the slow rclpy and DDS clean-up, and the second SIGINT, landing in that window,
    killed a node that had stopped cleanly (exit code -2; seen in 5 of 9 Ctrl-Cs with the real
    ``ros2 launch``). An ignored signal is not a Python handler, so finalization leaves it
    alone. SIGTERM keeps its default action: a teardown that hangs still dies on it.
    """
    stop = StopFlag()
    if interrupted():  # a Ctrl-C between the node's imports and here (delta_ros.entry)
        stop.set()
    previous = {
        sig: signal.signal(sig, lambda signum, _frame: stop.set(STOP_SIGNALS[signum]))
        for sig in STOP_SIGNALS
    }
    watch_parent(stop)
    try:
        yield stop
    finally:
        if restore:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
        else:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
            signal.signal(signal.SIGHUP, signal.SIG_DFL)


STOP_SIGNALS = {
    signal.SIGINT: "SIGINT",
    signal.SIGTERM: "SIGTERM",
    signal.SIGHUP: "SIGHUP: its terminal closed",
}
"""The signals that stop a node cleanly, and how its stop is then named."""
_STOP_REASON = ""


def stop_reason() -> str:
    """What stopped this process's node (``StopFlag.reason``), or '' (nothing yet, or a
    shutdown of its own)."""
    return _STOP_REASON


PARENT_PID_ENV = environment.PARENT_PID


def watch_parent(stop: StopFlag, period_s: float = 0.5) -> None:
    """Set ``stop`` once the process that started this node is gone (DELTA_PARENT_PID names it).

    ``delta_bringup.processes.NodeProcesses`` sets it: a supervisor killed outright (a Dask
    worker lost mid-run, a SIGKILLed bring-up) cannot stop its nodes, which run in their own
    sessions, and lockstep peers would wait for each other forever. The check is on
    ``os.getppid()``, which changes when the parent dies (the child is re-parented), so it holds
    whichever thread of the parent started the node. Without the variable nothing is watched.
    """
    parent = environment.parent_pid()
    if parent is None:
        return

    def watch() -> None:
        while not stop.is_set():
            if os.getppid() != parent:
                print(
                    f"[delta_ros] parent process {parent} is gone: stopping",
                    file=sys.stderr,
                    flush=True,
                )
                stop.set(f"the process that started it ({parent}) is gone")
                return
            time.sleep(period_s)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def freeze_start_up_objects() -> None:
    """Move every object alive after start-up (modules, rclpy, numpy, numba, the node) out of
    the garbage collector's reach (``gc.freeze``), unless ``--gc-freeze=off``.

    The collector's full passes scan every tracked object; with numba or scipy loaded that is
    hundreds of thousands, and perf showed ``gc_collect_main`` and its visitors taking about half
    of the plant's and a controller's CPU in a lockstep run. What the loop allocates afterwards
    is still collected; what start-up built is never freed anyway."""
    if not _process_options.gc_freeze:
        return
    gc.collect()
    gc.freeze()


def batch_middleware_threads(
    prefixes: tuple[str, ...] = EVENT_THREADS, calling_thread: bool = False
) -> int:
    """The middleware threads named ``prefixes...`` (by default the event threads), and the
    calling thread if ``calling_thread``, under SCHED_BATCH (``delta_ros.realtime``, after
    start-up, when they all exist), unless ``--batch-scheduling=off``; how many changed."""
    if not _process_options.batch_scheduling:
        return 0
    return batch_middleware(prefixes) + int(calling_thread and batch_calling_thread())


def init_ros(args: list[str] | None) -> None:
    """``rclpy.init`` without rclpy's signal handlers (see ``stop_on_signals``), after taking
    this process's execution options (``--executor=``, ``--parameter-services=``,
    ``--gc-freeze=``, ``--batch-scheduling=``) off the command line
    (``delta_ros.execution.split_node_arguments``; raises its ExecutionOptionsError for a bad
    value).

    ROS arguments rcl cannot take (a missing or unparsable ``--params-file``, a malformed
    ``-p``) are a command-line error, as argparse treats its own: one line ``[refused] ...`` on
    stderr and ``SystemExit(EXIT_CONFIG)``, for every node whatever its ``main`` catches
    (``delta_ros.ros_args``)."""
    global _process_options
    _process_options, rest = split_node_arguments(sys.argv if args is None else args)
    try:
        ros_args.init(
            rest, lambda argv: rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
        )
    except ros_args.RosArgumentsError as error:
        print(f"[refused] {error}", file=sys.stderr, flush=True)
        raise SystemExit(EXIT_CONFIG) from None


def spin(nodes: Node | Sequence[Node], stop: StopFlag) -> None:
    """Spin ``nodes`` (one node or several in this process) with the chosen executor until
    ``stop`` is set or their context shuts down.

    The lean loop also keeps a node's ``deadline`` (``delta_ros.lean_spin.Deadline``), when it
    has one; a node that has one must use a timer instead under the other executors
    (``executor_kind() != "lean"``)."""
    nodes = [nodes] if isinstance(nodes, Node) else list(nodes)
    kind = executor_kind()
    if kind == "lean":
        deadlines = [d for d in (getattr(n, "deadline", None) for n in nodes) if d is not None]
        spin_lean(nodes, stop, deadlines[0] if deadlines else None)
        return
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        executor = EventsExecutor()
    else:
        executor = SingleThreadedExecutor()
    for node in nodes:
        executor.add_node(node)
    while nodes[0].context.ok() and not stop.is_set():
        executor.spin_once(timeout_sec=POLL_S)


HELP_FLAGS = ("-h", "--help")


def node_help(
    args: list[str] | None, parameters: Sequence[ParamSpec], summary: str = ""
) -> int | None:
    """Print the node's usage and parameter table and return 0 if ``args`` ask for ``--help``
    (or ``-h``) before ``--ros-args``; else None. Nothing is initialised or created.

    The usage names the command as the user types it, ``ros2 run PKG EXE``: the executable is
    installed as ``PREFIX/lib/PKG/EXE`` (the ament layout), so PKG is its directory's name.
    """
    argv = list(sys.argv if args is None else args)
    own = argv[1 : argv.index("--ros-args")] if "--ros-args" in argv else argv[1:]
    if not any(flag in own for flag in HELP_FLAGS):
        return None
    exe = os.path.basename(argv[0]) if argv else "node"
    package = os.path.basename(os.path.dirname(os.path.abspath(argv[0]))) if argv else ""
    command = f"ros2 run {package} {exe}" if package.startswith("delta_") else exe
    lines = [f"usage: {command} [--ros-args -p NAME:=VALUE ... --params-file FILE]"]
    if summary:
        lines += ["", summary]
    lines += ["", "parameters (name, type, default, accepted values; * = tunable while running):"]
    for spec in parameters:
        accepted = (
            f"one of {list(spec.choices)}"
            if spec.choices
            else f"[{spec.low}, {spec.high}]"
            if spec.low is not None
            else ""
        )
        kind = type(spec.default).__name__
        lines.append(
            f"  {spec.name}{'*' if spec.tunable else ''} ({kind}, default {spec.default!r})"
            f"{' ' + accepted if accepted else ''}: {spec.description}"
        )
    print("\n".join(lines), flush=True)
    return 0


def run_node(
    factory: Callable[[], Node],
    args: list[str] | None = None,
    config_errors: tuple[type[BaseException], ...] = (ValueError,),
    parameters: Sequence[ParamSpec] = (),
) -> int:
    """Create the node with ``factory`` and spin it until SIGINT, SIGTERM or its own shutdown.

    Returns the process exit code: the node's ``exit_code`` attribute (0 by default), or
    ``EXIT_CONFIG`` when construction raised one of ``config_errors`` (the message is printed as
    one line naming the parameter).
    """
    summary = (factory.__doc__ or "").strip().split("\n\n")[0].replace("\n", " ")
    if (code := node_help(args, parameters, summary)) is not None:
        return code
    return run_nodes(lambda: [factory()], args, config_errors, parameters)


def run_nodes(
    factory: Callable[[], Sequence[Node]],
    args: list[str] | None = None,
    config_errors: tuple[type[BaseException], ...] = (ValueError,),
    parameters: Sequence[ParamSpec] = (),
) -> int:
    """``run_node`` for several nodes in one process (composed), spun by one thread; the exit
    code is the highest of the nodes' ``exit_code``. ``--help`` prints ``parameters`` and
    returns 0 before anything starts (``node_help``)."""
    if (code := node_help(args, parameters)) is not None:
        return code
    enable_stack_dumps()
    nodes: list[Node] = []
    with stop_on_signals(restore=False) as stop:
        try:
            init_ros(args)
        except ExecutionOptionsError as error:
            print(f"[refused] {error}", file=sys.stderr, flush=True)
            return EXIT_CONFIG
        try:
            try:
                nodes = list(factory())
            except config_errors as error:
                print(f"[refused] {error}", file=sys.stderr, flush=True)
                return EXIT_CONFIG
            freeze_start_up_objects()
            batch_middleware_threads()
            spin(nodes, stop)
        except ExternalShutdownException:
            pass
        finally:
            end_nodes(nodes, exit_code(nodes))
    return exit_code(nodes)


def exit_code(nodes: Sequence[Node]) -> int:
    """The process's exit code: the highest ``exit_code`` attribute of ``nodes`` (0 without)."""
    return max((int(getattr(node, "exit_code", 0) or 0) for node in nodes), default=0)
