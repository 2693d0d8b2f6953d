"""Ending an in-process rclpy context so that it leaves nothing on the domain.

rmw_fastrtps keeps a context's DDS participant while any node of it exists, and shutting the
context down destroys no node: a test that only shuts down leaves a participant in the pytest
process, announcing itself on the domain for the rest of the session, where a later test that
leases the same domain sees it (CI: the emulated-link test's capture of the root loopback counted
1473 datagrams of its domain that none of its processes sent).
"""

from __future__ import annotations

import gc

import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.utilities import get_default_context


def shut_down(context: Context | None = None) -> None:
    """Destroy every node of ``context`` (default: rclpy's global one), then shut it down."""
    context = context or get_default_context()
    for obj in gc.get_objects():
        if isinstance(obj, Node) and obj.context is context:
            obj.destroy_node()
    rclpy.try_shutdown(context=context)
