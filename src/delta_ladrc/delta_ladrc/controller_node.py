"""Joint controller node: one joint's LADRC or PID, driven by the plant's state messages.

Run one per joint, in the joint's namespace:
    ros2 run delta_ladrc controller --ros-args -r __ns:=/joint1 -p joint:=joint1 ...

Protocol (identical in lockstep and realtime): when this node holds both /joint_states and
/joint_reference for the same stamp t_k, it calls the core controller once
(``update(y_k, r_k, rdot_k, rddot_k, h)``) and publishes ``effort_command`` (sensor_msgs/JointState,
one joint, torque in ``effort``) stamped t_k, then, for LADRC, ``eso_state`` (z1 in position,
z2 in velocity, z3 / b0 as an equivalent torque in effort). A state whose stamp was already
answered (the plant re-publishes an incomplete lockstep step) gets the same command again; the
controller is never updated twice for one stamp. The controller never reads a clock.

Runtime tuning (delta_ros.live_params): the tunable parameters of ``CONTROLLER_PARAMETERS``
(bandwidths, b0, gains form, feedforward, limits, PID gains and filter) accept ``ros2 param set``.
A change is checked as at start plus the nominal loop's stability (``factory.checked_change``),
refused with a one-line reason or accepted; an accepted change takes effect at the next step
this node computes, through ``retune`` (observer state and last command kept), and is published
on /parameter_applied stamped with that step. ``parameter_schedule`` (from the scenario's
``parameter_changes``) is applied the same way at its steps.

Start-up: it subscribes to /joint_states only once effort_command has matched the plant and
``extra_subscribers`` more (a recorder, a test's probe), and eso_state ``eso_subscribers``. The
plant starts only when every controller's /joint_states subscription has matched, so nobody
listening to this controller can miss a step.

Admission: /joint_states may come from ``state_publisher`` (the plant) and /joint_reference from
``reference_publisher`` (the trajectory node) alone, plus ``admit_publishers``; a foreign
publisher on either, found at start or when it appears (``delta_ros.admission``), is named and
the controller exits with code 3.
"""

from __future__ import annotations

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from delta_ladrc.factory import CONTROLLER_PARAMETERS, build_controller, checked_change
from delta_ros.admission import PublisherGuard, parse_admitted
from delta_ros.live_params import LiveParameters
from delta_ros.param_spec import ParamSpec
from delta_ros.params import declare_parameters
from delta_ros.qos import CONTROL_QOS
from delta_ros.run import EXIT_INTRUDER, node_options, run_node
from delta_ros.schedule import SCHEDULE_SPEC, parse_schedule

MATCH_POLL_S = 0.01
"""How often the node checks its publishers' matches before it follows /joint_states [s]."""
ADMISSION_POLL_S = 0.25
"""How often the node checks who publishes on its input topics [s]."""

NODE_PARAMETERS = (
    ParamSpec(
        "extra_subscribers",
        0,
        "effort_command subscribers besides the plant (a "
        "recorder, a probe) to match before this controller subscribes to "
        "/joint_states, so that the plant, which waits for that subscription, "
        "cannot start before they hear every step [-]",
        0,
        100,
    ),
    ParamSpec("state_publisher", "/plant", "the one node admitted on /joint_states"),
    ParamSpec("reference_publisher", "/trajectory", "the one node admitted on /joint_reference"),
    ParamSpec(
        "admit_publishers",
        "",
        "further nodes (fully qualified, comma-separated) admitted on the input topics",
    ),
    ParamSpec(
        "eso_subscribers",
        0,
        "eso_state subscribers (a recorder) to match likewise (LADRC only) [-]",
        0,
        100,
    ),
    SCHEDULE_SPEC,
)


class ControllerNode(Node):
    """Thin adapter: messages in, one core ``update`` per stamp, messages out."""

    def __init__(self) -> None:
        super().__init__("controller", **node_options())
        values = declare_parameters(self, CONTROLLER_PARAMETERS + NODE_PARAMETERS)
        core_values = {spec.name: values[spec.name] for spec in CONTROLLER_PARAMETERS}
        self.controller = build_controller(core_values)
        # the plant a change is checked against: the nominal model's, else the start b0
        plant_gain = values["nominal_plant_gain"] or values["b0"] or None
        self.live = LiveParameters(
            self,
            CONTROLLER_PARAMETERS,
            core_values,
            check=lambda v: checked_change(v, plant_gain),
            apply=lambda params, _changes: self.controller.retune(params),
            schedule=parse_schedule(values["parameter_schedule"], CONTROLLER_PARAMETERS),
        )
        self.joint = values["joint"]
        self.h = values["control_period_s"]
        self.period_ns = int(round(self.h * 1e9))
        self.is_ladrc = values["controller_type"] == "ladrc"
        self.index: int | None = None
        self.states: dict[tuple[int, int], float] = {}
        self.references: dict[tuple[int, int], tuple[float, float, float]] = {}
        self.last_stamp: tuple[int, int] | None = None
        self.started = False
        self.effort_msg = JointState(name=[self.joint])
        self.eso_msg = JointState(name=[self.joint])
        self.pub_effort = self.create_publisher(JointState, "effort_command", CONTROL_QOS)
        self.pub_eso = (
            self.create_publisher(JointState, "eso_state", CONTROL_QOS) if self.is_ladrc else None
        )
        self.extra_subscribers = values["extra_subscribers"]
        self.eso_subscribers = values["eso_subscribers"]
        self.state_subscription = None  # see subscribe_when_matched
        self.match_timer = self.create_timer(
            MATCH_POLL_S, self.subscribe_when_matched, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        self.create_subscription(
            JointTrajectory, "/joint_reference", self.on_reference, CONTROL_QOS
        )
        self.exit_code = 0
        admitted = parse_admitted(values["admit_publishers"])
        self.guard = PublisherGuard(
            self,
            {
                "/joint_states": {values["state_publisher"]} | admitted,
                "/joint_reference": {values["reference_publisher"]} | admitted,
            },
        )
        self.create_timer(
            ADMISSION_POLL_S, self.check_publishers, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        self.get_logger().info(f"{values['controller_type']} controller for {self.joint} ready")

    def check_publishers(self) -> None:
        """Stop, naming it, when a foreign node publishes on /joint_states or /joint_reference."""
        intruders = self.guard.check()
        if intruders:
            self.get_logger().error(
                f"{self.joint}: foreign publisher(s) on the controller's inputs: "
                f"{'; '.join(intruders)}; stopping"
            )
            self.exit_code = EXIT_INTRUDER
            self.context.try_shutdown()

    def subscribe_when_matched(self) -> bool:
        """Subscribe to /joint_states once effort_command has matched the plant and
        ``extra_subscribers`` more, and eso_state ``eso_subscribers``; True once subscribed.
        Called by a steady-clock timer until it succeeds (the plant's /clock does not run yet)."""
        if self.state_subscription is not None:
            return True
        efforts = self.pub_effort.get_subscription_count()
        esos = self.pub_eso.get_subscription_count() if self.pub_eso is not None else 0
        if efforts < 1 + self.extra_subscribers or (
            self.pub_eso is not None and esos < self.eso_subscribers
        ):
            self.get_logger().info(
                f"{self.joint}: waiting for effort_command subscribers ({efforts} of "
                f"{1 + self.extra_subscribers} matched, the plant among them)"
                + (
                    f" and eso_state subscribers ({esos} of {self.eso_subscribers})"
                    if self.pub_eso is not None and self.eso_subscribers
                    else ""
                ),
                throttle_duration_sec=2.0,
            )
            return False
        self.state_subscription = self.create_subscription(
            JointState, "/joint_states", self.on_state, CONTROL_QOS
        )
        self.destroy_timer(self.match_timer)
        self.get_logger().info(
            f"{self.joint}: effort_command matched the plant and "
            f"{self.extra_subscribers} more, eso_state "
            f"{self.eso_subscribers if self.pub_eso else 'n/a'}; "
            "following /joint_states"
        )
        return True

    def on_state(self, msg: JointState) -> None:
        if self.index is None:
            if self.joint not in msg.name:
                return
            self.index = list(msg.name).index(self.joint)
        stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        if self.last_stamp is not None and stamp <= self.last_stamp:
            if stamp == self.last_stamp:
                self.publish()  # a repeated step: answer it again, unchanged
            return
        self.states[stamp] = msg.position[self.index]
        self.try_update(stamp)
        self.bound(self.states, "/joint_reference")

    def on_reference(self, msg: JointTrajectory) -> None:
        if not msg.points or self.joint not in msg.joint_names:
            return
        i = list(msg.joint_names).index(self.joint)
        point = msg.points[0]
        stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        if self.last_stamp is not None and stamp <= self.last_stamp:
            return
        self.references[stamp] = (point.positions[i], point.velocities[i], point.accelerations[i])
        self.try_update(stamp)
        self.bound(self.references, "/joint_states")

    def try_update(self, stamp: tuple[int, int]) -> None:
        if stamp not in self.states or stamp not in self.references:
            return
        y = self.states.pop(stamp)
        r, rd, rdd = self.references.pop(stamp)
        stamp_ns = stamp[0] * 1_000_000_000 + stamp[1]
        self.live.at_step(stamp_ns // self.period_ns, stamp_ns)  # the step boundary
        if not self.started:
            self.controller.reset(y)
            self.started = True
        # The step is the stamp difference: h in lockstep; more when a realtime plant skipped
        # periods (the core recomputes its discretisation for that dt).
        dt = self.h
        if self.last_stamp is not None:
            elapsed_ns = stamp_ns - (self.last_stamp[0] * 1_000_000_000 + self.last_stamp[1])
            if elapsed_ns != self.period_ns:
                dt = elapsed_ns * 1e-9
        u = self.controller.update(y, r, rd, rdd, dt)
        self.last_stamp = stamp
        self.effort_msg.header.stamp.sec, self.effort_msg.header.stamp.nanosec = stamp
        self.effort_msg.effort = [u]
        self.publish()
        if self.pub_eso is not None:
            z1, z2, z3 = self.controller.observer_state
            self.eso_msg.header.stamp = self.effort_msg.header.stamp
            self.eso_msg.position = [z1]
            self.eso_msg.velocity = [z2]
            self.eso_msg.effort = [z3 / self.controller.b0]
            self.pub_eso.publish(self.eso_msg)
        for old in [s for s in self.states if s < stamp]:
            del self.states[old]
        for old in [s for s in self.references if s < stamp]:
            del self.references[old]
        if self.controller.fault:
            self.get_logger().warning(
                f"{self.joint}: {self.controller.fault}", throttle_duration_sec=1.0
            )

    def bound(self, pending: dict, other: str) -> None:
        """Keep at most 1000 unmatched messages: the other stream may be absent."""
        if len(pending) > 1000:
            del pending[min(pending)]
            self.get_logger().warning(
                f"{self.joint}: no matching {other} message; waiting", throttle_duration_sec=5.0
            )

    def publish(self) -> None:
        self.pub_effort.publish(self.effort_msg)


def main(args: list[str] | None = None) -> int:
    return run_node(ControllerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
