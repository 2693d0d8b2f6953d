"""The Jazzy node ``main()`` skeleton, with configuration errors turned into one-line refusals."""

from __future__ import annotations

import faulthandler
import os
import signal
import sys
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from delta_sim.ros.lean_spin import spin_lean

EXIT_CONFIG = 2


def enable_stack_dumps() -> None:
    """On SIGUSR1, write every thread's Python stack to stderr (the node's log), even when the
    interpreter is stuck in C code: delta_sim.processes sends it to a node that will not stop."""
    faulthandler.register(signal.SIGUSR1, all_threads=True)


def executor_kind() -> str:
    """How the graph's nodes spin: DELTA_EXECUTOR = lean (default) | single | events."""
    return os.environ.get("DELTA_EXECUTOR", "lean")


def node_options() -> dict:
    """Node keyword arguments for the chosen executor (lean serves no parameter services)."""
    return {"start_parameter_services": executor_kind() != "lean"}


def run_node(factory: Callable[[], Node], args: list[str] | None = None,
             config_errors: tuple[type[BaseException], ...] = (ValueError,)) -> int:
    """Create the node with ``factory`` and spin it until shutdown.

    Returns the process exit code: the node's ``exit_code`` attribute (0 by default), or
    ``EXIT_CONFIG`` when construction raised one of ``config_errors`` (the message is printed as
    one line naming the parameter).
    """
    enable_stack_dumps()
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = factory()
        except config_errors as error:
            print(f"[refused] {error}", file=sys.stderr, flush=True)
            return EXIT_CONFIG
        kind = executor_kind()
        if kind == "lean":
            spin_lean(node)
        else:
            if kind == "events":
                from rclpy.experimental import EventsExecutor
                executor = EventsExecutor()
            else:
                executor = SingleThreadedExecutor()
            executor.add_node(node)
            executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return int(getattr(node, "exit_code", 0) or 0)
