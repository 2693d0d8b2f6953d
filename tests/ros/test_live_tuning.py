"""Live tuning of a running lockstep graph through the parameter services (what ``ros2 param``
does): every node answers them, accepted changes take effect at a recorded step and the offline
loop reproduces the run from that record; refused changes leave the node running and unchanged.
"""

from __future__ import annotations

import subprocess
import threading
from pathlib import Path

import numpy as np
import pytest
import yaml
from probe import Probe
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter, parameter_value_to_python
from type_description_interfaces.srv import GetTypeDescription

from delta_bag.reader import read_bag
from delta_bringup.compose import run_offline
from delta_bringup.graph import run_graph
from delta_bringup.processes import find_executable
from delta_bringup.scenario import load_scenario
from delta_ros.execution import ExecutionOptions

REPO = Path(__file__).resolve().parents[2]
FIGURE8 = REPO / "config" / "scenarios" / "figure8_triangle.yaml"
NODES = (
    "/plant",
    "/trajectory",
    "/joint1/controller",
    "/joint2/controller",
    "/joint3/controller",
    "/recorder",
)
pytestmark = pytest.mark.ros
SEPARATE = ExecutionOptions(composed_controllers=False)  # one process per controller


class GraphThread:
    """``run_graph`` in a background thread (it blocks until the run is over)."""

    def __init__(self, scenario, ros_env, run_dir: Path) -> None:
        self.stop = threading.Event()
        self.result = None
        self.thread = threading.Thread(
            target=self._run, args=(scenario, ros_env, run_dir), daemon=True
        )
        self.thread.start()

    def _run(self, scenario, ros_env, run_dir) -> None:
        self.result = run_graph(
            scenario,
            "ladrc",
            run_dir,
            record=True,
            env=ros_env,
            # the probe is one of the run's listeners: every node must wait for it too, or the
            # plant could start before it heard step 0
            plant_overrides={"resend_after_s": 10.0},
            listeners=1,
            say=lambda _: None,
            stop=self.stop,
            options=SEPARATE,  # joint1's controller logs to logs/joint1_controller.log
        )

    def wait_running(self, probe: Probe, states: int, timeout_s: float = 120.0) -> None:
        """Until the probe heard ``states`` joint states; fails at once if the run ended."""

        def running() -> bool:
            if self.result is not None:
                raise AssertionError(
                    f"the run ended early: {self.result.failure}\n{self.result.logs}"
                )
            return len(probe.received("/joint_states")) > states

        probe.wait_for(running, timeout_s, f"the graph to run ({states} joint states)")

    def join(self, timeout_s: float):
        self.thread.join(timeout_s)
        assert not self.thread.is_alive(), "the bring-up did not return"
        return self.result


def applied_events(bag) -> list[tuple[int, str, dict]]:
    """(stamp ns, node, {name: value}) of every /parameter_applied message in the bag."""
    if "/parameter_applied" not in bag:
        return []
    return [
        (
            m.stamp.sec * 1_000_000_000 + m.stamp.nanosec,
            m.node,
            {p.name: parameter_value_to_python(p.value) for p in m.changed_parameters},
        )
        for m in bag["/parameter_applied"]["messages"]
    ]


def bag_efforts(bag) -> np.ndarray:
    """(n, 3) efforts of the steps every joint's effort is in the bag for (a stopped run's last
    step may miss some)."""
    columns = [np.asarray(bag[f"/joint{i}/effort_command"]["effort"])[:, 0] for i in (1, 2, 3)]
    n = min(len(c) for c in columns)
    return np.column_stack([c[:n] for c in columns])


def test_live_bandwidth_change_is_recorded_and_reproduced_offline(ros_env, tmp_path):
    scenario = load_scenario(FIGURE8, duration_s=3.0)
    with Probe(int(ros_env["ROS_DOMAIN_ID"])) as probe:
        probe.listen_to_graph()  # one of the run's listeners (GraphThread's listeners=1)
        graph = GraphThread(scenario, ros_env, tmp_path / "run")
        graph.wait_running(probe, 300)
        seen = len(probe.received("/joint_states"))
        result = probe.set_parameter("/joint1/controller", "observer_bandwidth_rad_s", 350.0)
        assert result.successful, result.reason
        got = probe.get_parameters("/joint1/controller", ["observer_bandwidth_rad_s"])
        assert got == {"observer_bandwidth_rad_s": 350.0}
        run = graph.join(120.0 + 200.0 * scenario.duration_s)
    assert run.returncode == 0, f"{run.failure}\n{run.logs}"
    bag = read_bag(run.bag_dir)
    requests = [
        (m.node, p.name, parameter_value_to_python(p.value))
        for m in bag["/parameter_events"]["messages"]
        for p in m.changed_parameters
    ]
    assert ("/joint1/controller", "observer_bandwidth_rad_s", 350.0) in requests
    events = applied_events(bag)
    assert len(events) == 1, events
    stamp_ns, node, changes = events[0]
    assert (node, changes) == ("/joint1/controller", {"observer_bandwidth_rad_s": 350.0})
    step = stamp_ns // 1_000_000
    assert stamp_ns == step * 1_000_000, "applied at a step boundary"
    assert seen - 1 <= step <= scenario.steps, f"applied at step {step}, set after {seen}"
    log = (run.run_dir / "logs" / "joint1_controller.log").read_text()
    assert f"parameters applied at step {step} " in log
    # the offline loop with the same change scheduled at that step reproduces the run
    change = {
        "time_s": step * scenario.control_period_s,
        "node": "/joint1/controller",
        "parameter": "observer_bandwidth_rad_s",
        "value": 350.0,
    }
    offline = run_offline(load_scenario(FIGURE8, duration_s=3.0, parameter_changes=[change]))
    assert [c["step"] for c in offline.parameter_changes] == [step]
    efforts = bag_efforts(bag)
    assert efforts.shape == offline.command.shape
    np.testing.assert_allclose(efforts, offline.command, rtol=0, atol=1e-9)
    q = np.asarray(bag["/joint_states"]["position"])
    np.testing.assert_allclose(q, offline.measured, rtol=0, atol=1e-9)
    unchanged = run_offline(scenario)
    np.testing.assert_array_equal(efforts[:step], unchanged.command[:step])
    assert np.max(np.abs(efforts[step:, 0] - unchanged.command[step:, 0])) > 1e-3, (
        "the change had an effect on joint1's torque"
    )


REFUSALS = [
    # (node, parameter, value, words of the reason)
    ("/joint2/controller", "observer_bandwidth_rad_s", -5.0, "out of range"),
    ("/joint2/controller", "observer_bandwidth_rad_s", "fast", "Wrong parameter type"),
    ("/joint2/controller", "joint", "joint3", "read-only"),
    ("/joint2/controller", "b0", "b0/10", "predicted unstable"),
    ("/joint2/controller", "gains", "fastest", "must be one of"),
    ("/plant", "mode", "realtime", "read-only"),
    ("/plant", "disturbance_amplitude_nm", [1e6, 0.0, 0.0], "out of range"),
]


def test_parameter_services_on_every_node_and_refused_changes(ros_env, tmp_path):
    scenario = load_scenario(FIGURE8, duration_s=60.0)
    with Probe(int(ros_env["ROS_DOMAIN_ID"])) as probe:
        probe.listen_to_graph()  # one of the run's listeners (GraphThread's listeners=1)
        graph = GraphThread(scenario, ros_env, tmp_path / "run")
        try:
            graph.wait_running(probe, 200)
            # list, get, describe, types (ros2 param list/get/describe/dump) on every node
            for node in NODES:
                client = probe.parameter_client(node)
                names = probe.result(client.list_parameters()).result.names
                assert "use_sim_time" in names, (node, names)
                values = probe.result(client.get_parameters(names)).values
                assert len(values) == len(names)
                assert all(v.type != ParameterType.PARAMETER_NOT_SET for v in values), node
                described = probe.result(client.describe_parameters(names)).descriptors
                assert [d.name for d in described] == list(names), node
                types = probe.result(client.get_parameter_types(names)).types
                assert list(types) == [v.type for v in values], node
                # the other service every node advertises answers too
                described = probe.call_service(
                    f"{node}/get_type_description",
                    GetTypeDescription,
                    GetTypeDescription.Request(type_name="sensor_msgs/msg/JointState"),
                )
                assert described is not None, f"{node}/get_type_description answered nothing"
            controller = probe.parameter_client("/joint2/controller")
            described = {
                d.name: d
                for d in probe.result(
                    controller.describe_parameters(["observer_bandwidth_rad_s", "joint", "b0"])
                ).descriptors
            }
            assert not described["observer_bandwidth_rad_s"].read_only
            assert not described["b0"].read_only
            assert described["joint"].read_only
            assert described["observer_bandwidth_rad_s"].floating_point_range[0].from_value > 0
            b0 = probe.get_parameters("/joint2/controller", ["b0"])["b0"]
            atomic = probe.result(
                controller.set_parameters_atomically(
                    [
                        Parameter("observer_bandwidth_rad_s", value=300.0),
                        Parameter("b0", value=b0 / 10),
                    ]
                )
            ).result
            assert not atomic.successful and "predicted unstable" in atomic.reason, atomic
            assert probe.get_parameters("/joint2/controller", ["observer_bandwidth_rad_s"]) == {
                "observer_bandwidth_rad_s": 200.0
            }, "an atomic set refused as a whole"
            for node, name, value, words in REFUSALS:
                if value == "b0/10":
                    value = b0 / 10.0
                before = probe.get_parameters(node, [name])
                count = len(probe.received("/joint_states"))
                result = probe.set_parameter(node, name, value)
                assert not result.successful, (node, name, value)
                assert words in result.reason, (node, name, result.reason)
                assert "\n" not in result.reason, "a one-line reason"
                assert probe.get_parameters(node, [name]) == before, "unchanged"
                probe.wait_for(
                    lambda c=count: len(probe.received("/joint_states")) > c + 20,
                    30.0,
                    f"the graph to keep running after refusing {name}",
                )
            # the same through `ros2 run delta_ros param` (ros2 param's stand-in)
            tool = [str(find_executable("delta_ros", "param")), "--timeout", "20"]
            done = subprocess.run(
                [*tool, "set", "/joint2/controller", "gains", "fast"],
                env=ros_env,
                capture_output=True,
                text=True,
                timeout=60,
            )
            assert done.returncode == 1 and "must be one of" in done.stderr, done
            done = subprocess.run(
                [*tool, "dump", "/plant"], env=ros_env, capture_output=True, text=True, timeout=60
            )
            assert done.returncode == 0, done.stderr
            dumped = yaml.safe_load(done.stdout)["/plant"]["ros__parameters"]
            assert dumped["mode"] == "lockstep" and dumped["control_period_s"] == 0.001
        finally:
            graph.stop.set()
            run = graph.join(120.0)
    assert run.returncode == 130, f"stopped by the test: {run.failure}"
    assert run.exit_codes == {name: 0 for name in run.exit_codes}, run.exit_codes
    bag = read_bag(run.bag_dir)
    assert applied_events(bag) == [], "nothing refused was applied"
    efforts = bag_efforts(bag)
    n = len(efforts)
    assert n > 200
    offline = run_offline(load_scenario(FIGURE8, duration_s=(n + 1) * 1e-3))
    np.testing.assert_allclose(efforts, offline.command[:n], rtol=0, atol=1e-9)
