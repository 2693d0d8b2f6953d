"""``ros2 topic`` / ``ros2 node`` of the stand-in (delta_ros.graph_cli), without a graph: the
YAML of ``topic echo``, the lines of ``topic hz`` and the QoS ``echo`` subscribes with."""

from __future__ import annotations

import time
from types import SimpleNamespace

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from delta_ros import graph_cli
from delta_ros.qos import CONTROL_QOS, LATCHED_QOS


def test_echo_prints_a_message_as_ros2_topic_echo_does():
    msg = JointState(name=["joint1", "joint2"], position=[0.5, -1.25], velocity=[], effort=[2.0])
    msg.header.stamp.sec, msg.header.stamp.nanosec = 3, 1000000
    assert graph_cli.message_yaml(msg) == (
        "header:\n  stamp:\n    sec: 3\n    nanosec: 1000000\n  frame_id: ''\n"
        "name:\n- joint1\n- joint2\nposition:\n- 0.5\n- -1.25\nvelocity: []\neffort:\n- 2.0\n"
    )
    cut = graph_cli.message_yaml(JointState(position=[float(i) for i in range(200)]))
    assert "- 127.0\n- '...'\n" in cut and "128.0" not in cut
    short = graph_cli.message_yaml(JointState(position=[1.0, 2.0]), no_arr=True)
    assert "position: '<sequence type: double, length: 2>'" in short


def test_hz_prints_rate_min_max_std_dev_and_window():
    window = graph_cli.RateWindow(10000)
    t = 1_000_000_000
    lines = []
    for k in range(3001):  # 1 kHz for 3 s, one 2 ms gap
        t += 2_000_000 if k == 1500 else 1_000_000
        window.add(t)
        if (text := window.report()) is not None:
            lines.append(text)
    assert len(lines) == 3  # once per second of arrivals
    rate, stats = lines[-1].split("\n")
    assert rate.startswith("average rate: 999.")
    assert stats.startswith("\tmin: 0.001s max: 0.002s std dev: 0.0000")
    assert stats.endswith("s window: 3000")


def _session(*offers: QoSProfile):
    node = SimpleNamespace(
        get_publishers_info_by_topic=lambda topic: [SimpleNamespace(qos_profile=q) for q in offers]
    )
    return SimpleNamespace(node=node)


def test_echo_subscribes_best_effort_except_to_a_latched_topic():
    qos = graph_cli.echo_qos(_session(CONTROL_QOS), "/joint_states", None, None)
    assert qos.reliability == ReliabilityPolicy.BEST_EFFORT
    assert qos.durability == DurabilityPolicy.VOLATILE
    qos = graph_cli.echo_qos(_session(LATCHED_QOS), "/plant/run_end", None, None)
    assert qos.reliability == ReliabilityPolicy.RELIABLE
    assert qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
    qos = graph_cli.echo_qos(_session(LATCHED_QOS, CONTROL_QOS), "/mixed", None, None)
    assert qos.reliability == ReliabilityPolicy.BEST_EFFORT
    assert qos.durability == DurabilityPolicy.VOLATILE
    qos = graph_cli.echo_qos(_session(CONTROL_QOS), "/joint_states", "reliable", None)
    assert qos.reliability == ReliabilityPolicy.RELIABLE


class _ScriptedGraph:
    """A node whose view of the graph is itself alone until ``joins_after_s``, then a plant."""

    def __init__(self, joins_after_s: float) -> None:
        self.start = time.monotonic()
        self.joins_after_s = joins_after_s

    def _joined(self) -> bool:
        return time.monotonic() - self.start >= self.joins_after_s

    def get_node_names_and_namespaces(self):
        own = [("_delta_ros2cli_1", "/")]
        return own + ([("plant", "/")] if self._joined() else [])

    def get_topic_names_and_types(self):
        own = [("/parameter_events", ["rcl_interfaces/msg/ParameterEvent"])]
        return own + ([("/joint_states", ["sensor_msgs/msg/JointState"])] if self._joined() else [])


def _discovering(node, spin_time_s: float):
    from delta_ros.graph_cli import Session

    session = Session.__new__(Session)  # no rclpy: the discovery wait alone
    session.node, session.spin_time_s = node, spin_time_s
    return session


def test_discovery_waits_past_a_quiet_graph_of_its_own_node_alone() -> None:
    """A discovery slower than a quarter of --spin-time is still waited for (CI: `ros2 topic
    list` against a running bring-up printed only /parameter_events)."""
    graph = _ScriptedGraph(joins_after_s=0.9)
    started = time.monotonic()
    _discovering(graph, 2.0).discover()
    assert graph._joined(), "returned before the plant was discovered"
    assert time.monotonic() - started < 2.0  # and settled after it, before --spin-time


def test_an_empty_domain_answers_after_the_spin_time() -> None:
    started = time.monotonic()
    _discovering(_ScriptedGraph(joins_after_s=99.0), 0.4).discover()
    assert 0.4 <= time.monotonic() - started < 1.0
