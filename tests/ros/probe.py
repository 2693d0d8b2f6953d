"""A test-side rclpy participant on the test's own domain: subscribes, collects, lists the graph,
and calls nodes' parameter services (rclpy's AsyncParameterClient, what ``ros2 param`` uses).

It runs in the pytest process with its own rclpy Context (domain id passed explicitly), spun in
a background thread, and is shut down by ``close()`` (use it as a context manager).
"""

from __future__ import annotations

import threading
import time
from collections import defaultdict

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy


class Probe:
    def __init__(self, domain_id: int, name: str = "test_probe", namespace: str = "") -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node(name, namespace=namespace, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.messages: dict[str, list] = defaultdict(list)
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:
                if not self.context.ok():
                    return

    def subscribe(self, topic: str, msg_type, depth: int = 10000) -> None:
        """Collect every message on ``topic`` (reliable, keep-last ``depth``)."""
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE
        )

        def collect(msg, topic=topic):
            with self._lock:
                self.messages[topic].append(msg)

        self.node.create_subscription(msg_type, topic, collect, qos)

    def listen_to_graph(self) -> None:
        """Subscribe to every per-step and auxiliary topic of the graph, as a recorder does, so
        that the probe may be counted as one of the run's ``listeners``
        (``run_graph(..., listeners=1)``, delta_ros.participants)."""
        from geometry_msgs.msg import PointStamped
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from tf2_msgs.msg import TFMessage
        from trajectory_msgs.msg import JointTrajectory

        types = {
            "/clock": Clock,
            "/joint_states": JointState,
            "/joint_reference": JointTrajectory,
            "/platform_reference": PointStamped,
            "/platform_pose": PointStamped,
            "/plant/disturbance": JointState,
            "/tf": TFMessage,
        }
        for joint in ("joint1", "joint2", "joint3"):
            types[f"/{joint}/effort_command"] = types[f"/{joint}/eso_state"] = JointState
        for topic, msg_type in types.items():
            self.subscribe(topic, msg_type)

    def received(self, topic: str) -> list:
        with self._lock:
            return list(self.messages[topic])

    def topic_types(self) -> dict[str, list[str]]:
        return dict(self.node.get_topic_names_and_types())

    def wait_for(self, condition, timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if condition():
                return
            time.sleep(0.1)
        raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")

    def parameter_client(self, node_name: str, timeout_s: float = 20.0) -> AsyncParameterClient:
        """A parameter client of ``node_name`` whose services are all available.

        Keep-all: rclpy's default service QoS keeps the last 10 requests and responses, so a
        burst of requests whose responses this thread takes more slowly than they come would
        lose them here, on the client's side, not at the node under test."""
        keep_all = QoSProfile(
            history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE
        )
        client = AsyncParameterClient(self.node, node_name, qos_profile=keep_all)
        assert client.wait_for_services(timeout_s), f"{node_name}: parameter services not found"
        return client

    def result(self, future, timeout_s: float = 10.0, what: str = "a service answer"):
        """The result of a client ``future`` (the probe's thread spins it)."""
        self.wait_for(future.done, timeout_s, what)
        return future.result()

    def call_service(self, name: str, srv_type, request, timeout_s: float = 20.0):
        """The response of one call of service ``name`` (None if it is not there in time)."""
        client = self.node.create_client(srv_type, name)
        try:
            if not client.wait_for_service(timeout_sec=timeout_s):
                return None
            return self.result(client.call_async(request), timeout_s, f"an answer of {name}")
        finally:
            self.node.destroy_client(client)

    def set_parameter(self, node_name: str, name: str, value):
        """SetParametersResult of setting one parameter on ``node_name``."""
        client = self.parameter_client(node_name)
        response = self.result(
            client.set_parameters([Parameter(name, value=value)]), what=f"set {name}"
        )
        return response.results[0]

    def get_parameters(self, node_name: str, names: list[str]) -> dict:
        """Values of ``names`` on ``node_name`` (plain Python values)."""
        from rclpy.parameter import parameter_value_to_python

        client = self.parameter_client(node_name)
        response = self.result(client.get_parameters(names), what=f"get {names}")
        return {n: parameter_value_to_python(v) for n, v in zip(names, response.values)}

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._thread.join(timeout=2.0)

    def __enter__(self) -> Probe:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
