"""delta_ros.params announces every node's parameters on /run/parameters, in-process on the
test's own domain: once per declare call, with every parameter declared so far and its value,
latched per writer (a reader created after two nodes announced gets both), and without the
node's parameter services (``--no-parameter-services``)."""

from __future__ import annotations

import time

import pytest
import rclpy
from in_process import shut_down
from rcl_interfaces.msg import ParameterEvent
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from delta_bag.run_record import announced_parameters
from delta_ros.param_spec import ParamSpec
from delta_ros.params import PARAMETERS_QOS, PARAMETERS_TOPIC, declare_parameters

pytestmark = pytest.mark.ros

READER_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


def test_every_node_announces_its_parameters_latched_without_parameter_services(ros_env):
    assert PARAMETERS_TOPIC == "/run/parameters"
    assert PARAMETERS_QOS.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert PARAMETERS_QOS.depth == 1
    context = Context()
    rclpy.init(context=context, domain_id=int(ros_env["ROS_DOMAIN_ID"]))
    try:
        plain = rclpy.create_node(
            "announcer", namespace="/joint1", context=context, start_parameter_services=False
        )
        assert not any("parameter" in s.srv_name for s in plain.services), "no services"
        declare_parameters(plain, (ParamSpec("controller_type", "ladrc", "law"),))
        declare_parameters(  # a second call: one more message, holding both parameters
            plain,
            (ParamSpec("b0", 0.5, "gain", 0.0, 10.0), ParamSpec("gains", [1.0, 2.0], "gains")),
        )
        other = rclpy.create_node("plant_like", context=context)
        declare_parameters(other, (ParamSpec("mode", "lockstep", "mode"),))
        # the reader comes after every announcement: transient local, keep last 1 per writer
        reader = rclpy.create_node("reader", context=context)
        got: list[ParameterEvent] = []
        reader.create_subscription(ParameterEvent, PARAMETERS_TOPIC, got.append, READER_QOS)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(reader)
        deadline = time.monotonic() + 20.0
        while len({m.node for m in got}) < 2 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        for _ in range(5):  # anything more would arrive now
            executor.spin_once(timeout_sec=0.1)
        assert sorted(m.node for m in got) == ["/joint1/announcer", "/plant_like"], got
        announced = announced_parameters(got)
        rclpy_own = {"use_sim_time": False, "start_type_description_service": True}
        assert announced["/joint1/announcer"] == {
            **rclpy_own,
            "controller_type": "ladrc",
            "b0": 0.5,
            "gains": [1.0, 2.0],
        }
        assert announced["/plant_like"] == {**rclpy_own, "mode": "lockstep"}
    finally:
        shut_down(context)
