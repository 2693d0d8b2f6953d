"""The Jazzy node ``main()`` skeleton, with configuration errors turned into one-line refusals."""

from __future__ import annotations

import os
import sys
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

EXIT_CONFIG = 2


def make_executor():
    """The executor every node of the graph spins (DELTA_EXECUTOR=events|single, default single)."""
    if os.environ.get("DELTA_EXECUTOR", "single") == "events":
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    return SingleThreadedExecutor()


def run_node(factory: Callable[[], Node], args: list[str] | None = None,
             config_errors: tuple[type[BaseException], ...] = (ValueError,)) -> int:
    """Create the node with ``factory`` and spin it until shutdown.

    Returns the process exit code: the node's ``exit_code`` attribute (0 by default), or
    ``EXIT_CONFIG`` when construction raised one of ``config_errors`` (the message is printed as
    one line naming the parameter).
    """
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = factory()
        except config_errors as error:
            print(f"[refused] {error}", file=sys.stderr, flush=True)
            return EXIT_CONFIG
        executor = make_executor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return int(getattr(node, "exit_code", 0) or 0)
