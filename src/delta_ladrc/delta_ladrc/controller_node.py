"""Joint controller node: one joint's LADRC or PID, driven by the plant's state messages.

Run one per joint, in the joint's namespace:
    ros2 run delta_ladrc controller --ros-args -r __ns:=/joint1 -p joint:=joint1 ...

For each stamp t_k of which it holds both /joint_states and /joint_reference (which stamps to
answer, and when, is ``delta_protocol.pairing``'s), the node calls the core controller once
(``update(y_k, r_k, rdot_k, rddot_k, h)``) and publishes ``effort_command``
(sensor_msgs/JointState, one joint, the torque in ``effort``) stamped t_k, then, for LADRC,
``eso_state`` (z1 in position, z2 in velocity, z3 / b0 in effort). A stamp already answered
gets the same messages again; the node never reads a clock.

The tunable parameters of ``CONTROLLER_PARAMETERS`` accept ``ros2 param set``: a change is
checked by ``factory.checked_change`` and applied at the next step through ``retune``;
``parameter_schedule`` is applied the same way at its steps (delta_ros.live_params).

Exit codes: 0 on the plant's /plant/run_end (unless ``stay_after_run``), 2 when ``joint`` or
``effort_command`` contradicts the plant, 3 for a foreign publisher on /joint_states or
/joint_reference.

The protocol in full (start-up, admission, contradictions, tuning, the end of the run):
docs/stepping.md, "The controller's side".
"""

from __future__ import annotations

import sys
import threading
import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from delta_ladrc.factory import CONTROLLER_PARAMETERS, build_controller, checked_change
from delta_protocol.held_references import HeldReferences
from delta_protocol.names import REFERENCE_TOPIC, STATE_TOPIC
from delta_protocol.pairing import StepPairing, Update
from delta_protocol.participants import Participants, shortfall
from delta_ros import tracepoints
from delta_ros.admission import PublisherGuard, parse_admitted
from delta_ros.execution import split_node_arguments
from delta_ros.live_params import LiveParameters
from delta_ros.node_defaults import load_node_defaults
from delta_ros.param_spec import ParamSpec
from delta_ros.params import declare_parameters
from delta_ros.participants import LISTENERS
from delta_ros.qos import CONTROL_QOS, volatile_readers
from delta_ros.realtime import REALTIME_PARAMETERS, apply_realtime
from delta_ros.run import (
    EXIT_CONFIG,
    EXIT_INTRUDER,
    node_help,
    node_options,
    run_node,
    run_nodes,
)
from delta_ros.run_end import LINGER_S, STAY_AFTER_RUN, follow_run_end
from delta_ros.schedule import SCHEDULE_SPEC, parse_schedule
from delta_ros.wire import (
    JointStateWire,
    WireError,
    decode_joint_state,
    decode_joint_trajectory,
    header_stamp_ns,
)

MATCH_POLL_S = 0.01
"""How often the node checks its publishers' matches before it follows /joint_states [s]."""
ADMISSION_POLL_S = 0.25
"""How often the node checks who publishes on its input topics [s]."""
DECODE_AHEAD_STEPS = 20
"""A held reference message is decoded once a state comes within this many steps of its
stamp (delta_protocol.held_references), plus ``DECODE_STAGGER_STEPS`` per joint index, so
that composed controllers decode a window in different periods [-]."""
DECODE_STAGGER_STEPS = 5
DECODE_DELAY_S = 0.0001
"""The due messages are decoded this long after the answer that found them due, in a wake of
their own (a one-shot timer): after every answer of that wake has gone out [s]."""

NODE_PARAMETERS = (
    LISTENERS,
    ParamSpec("state_publisher", "/plant", "the one node admitted on /joint_states"),
    ParamSpec("reference_publisher", "/trajectory", "the one node admitted on /joint_reference"),
    ParamSpec(
        "admit_publishers",
        "",
        "further nodes (fully qualified, comma-separated) admitted on the input topics",
    ),
    ParamSpec(
        "aux_decimation",
        10,
        "publish eso_state every this many steps (LADRC) [-]",
        1,
        1000000,
    ),
    SCHEDULE_SPEC,
    STAY_AFTER_RUN,
    *REALTIME_PARAMETERS,
)


class ControllerNode(Node):
    """Thin adapter: messages in, one core ``update`` per stamp, messages out."""

    def __init__(self, namespace: str | None = None) -> None:
        super().__init__("controller", namespace=namespace, **node_options())
        values = declare_parameters(
            self,
            CONTROLLER_PARAMETERS + NODE_PARAMETERS,
            load_node_defaults("delta_ladrc", __file__, self.get_fully_qualified_name()),
        )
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
        self.index = 0
        self.state_names: tuple[str, ...] = ()
        self.pairing = StepPairing(self.h, self.period_ns)  # which stamps to answer
        self.held = HeldReferences(DECODE_AHEAD_STEPS * self.period_ns)  # references undecoded
        self.decode_until_ns = 0  # decode_due takes the held messages due by this stamp [ns]
        self.decode_timer = self.create_timer(
            DECODE_DELAY_S, self.decode_due, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        self.decode_timer.cancel()
        self.aux_every = values["aux_decimation"]
        # effort_command and eso_state go out as CDR bytes (delta_ros.wire)
        self.effort_wire = JointStateWire([self.joint])
        # /joint_states is read with the layout of its first message (delta_ros.wire)
        self.state_wire: JointStateWire | None = None
        self.effort_bytes = b""
        self.eso_bytes = b""  # the observer state published with the last command, if any
        self.pub_effort = self.create_publisher(JointState, "effort_command", CONTROL_QOS)
        self.pub_eso = (
            self.create_publisher(JointState, "eso_state", CONTROL_QOS) if self.is_ladrc else None
        )
        self.participants = Participants(listeners=values["listeners"])
        self.state_subscription = None  # see subscribe_when_matched
        self.match_timer = self.create_timer(
            MATCH_POLL_S, self.subscribe_when_matched, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        self.create_subscription(  # CDR bytes as well (delta_ros.wire)
            JointTrajectory, REFERENCE_TOPIC, self.on_reference, CONTROL_QOS, raw=True
        )
        self.exit_code = 0
        admitted = parse_admitted(values["admit_publishers"])
        self.guard = PublisherGuard(
            self,
            {
                STATE_TOPIC: {values["state_publisher"]} | admitted,
                REFERENCE_TOPIC: {values["reference_publisher"]} | admitted,
            },
        )
        self.create_timer(
            ADMISSION_POLL_S, self.check_publishers, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        self.run_end = follow_run_end(self, values["stay_after_run"])
        self.get_logger().info(
            f"{values['controller_type']} controller for {self.joint} ready; "
            + apply_realtime(values["realtime_priority"], values["lock_memory"])
        )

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
        """Subscribe to /joint_states once effort_command has matched the plant and the run's
        ``listeners``, and eso_state the ``listeners``; True once subscribed.
        Called by a steady-clock timer until it succeeds (the plant's /clock does not run yet)."""
        if self.state_subscription is not None:
            return True
        # the counted ones (the plant, and a recorder the runner counts), and every reader
        # already on the graph (a recorder started by hand, which nobody counts, would
        # otherwise miss the first answers while its endpoints are still being matched)
        waiting = [
            shortfall(
                pub.topic_name,
                pub.get_subscription_count(),
                wanted,
                volatile_readers(self, pub.topic_name),
            )
            for pub, wanted in (
                (self.pub_effort, self.participants.effort_readers()),
                (self.pub_eso, self.participants.aux_readers()),
            )
            if pub is not None
        ]
        if any(waiting):
            self.get_logger().info(
                f"{self.joint}: waiting for {'; '.join(w for w in waiting if w)} (the plant "
                "among the effort_command subscribers)",
                throttle_duration_sec=2.0,
            )
            return False
        self.state_subscription = self.create_subscription(
            JointState, STATE_TOPIC, self.on_state, CONTROL_QOS, raw=True
        )
        self.destroy_timer(self.match_timer)
        self.get_logger().info(
            f"{self.joint}: effort_command matched the plant and {self.participants.listeners} "
            f"listener(s){', eso_state as many' if self.pub_eso else ''}; following /joint_states"
        )
        return True

    def on_state(self, data: bytes) -> None:
        entered_ns = time.monotonic_ns() if tracepoints.ON else 0
        try:
            if self.state_wire is not None:
                msg = self.state_wire.decode(data)
            else:
                msg = decode_joint_state(data)
                counts = (len(msg.position), len(msg.velocity), len(msg.effort))
                self.state_wire = JointStateWire(msg.name, expect=[counts])
        except WireError as error:
            self.get_logger().error(
                f"{self.joint}: unreadable /joint_states message ({error}); ignored",
                throttle_duration_sec=1.0,
            )
            return
        if msg.name != self.state_names:
            contradiction = self.contradiction(msg.name)
            if contradiction:
                self.get_logger().error(f"[refused] {contradiction}")
                self.exit_code = EXIT_CONFIG
                self.context.try_shutdown()
                return
            self.state_names, self.index = msg.name, msg.name.index(self.joint)
            # leave after the trajectory node, one joint after the other: peers tearing down
            # their DDS participants at the same moment have deadlocked Fast DDS (see
            # delta_bringup.processes.NodeProcesses.stop_all)
            self.run_end.linger_s = LINGER_S * (2 + self.index)
        update = self.pairing.state(msg.stamp_ns, msg.position[self.index])
        if update is True:  # a repeated step: answer it again, unchanged
            self.publish()
            if self.eso_bytes:  # and its observer state (a recorder may need it)
                self.pub_eso.publish(self.eso_bytes)
        elif update:
            self.answer(update)
            if tracepoints.ON:
                tracepoints.record(
                    "answer",
                    self.joint,
                    update.stamp_ns,
                    entered_ns,
                    time.monotonic_ns(),
                    threading.get_native_id(),
                )
        elif update is None:
            self.release_held()  # its reference may be in a message held undecoded
            if self.pairing.waiting_for_reference(msg.stamp_ns):
                self.report_reference_gap(msg.stamp_ns)
        due_ns = msg.stamp_ns + DECODE_STAGGER_STEPS * self.index * self.period_ns
        if self.held.has_due(due_ns):  # the next states' points: decoded once the wake is over
            # with those of the next DECODE_AHEAD_STEPS steps (one wake for twenty one-step
            # messages)
            self.decode_until_ns = due_ns + DECODE_AHEAD_STEPS * self.period_ns
            if self.decode_timer.is_canceled():
                self.decode_timer.reset()
        self.report_dropped()

    def contradiction(self, names: tuple[str, ...]) -> str | None:
        """Why this controller's ``joint`` contradicts the plant's /joint_states ``names``
        (not among them, or another joint's effort topic), or None."""
        listed = ", ".join(names)
        if self.joint not in names:
            return (
                f"parameter 'joint' = {self.joint!r} of {self.get_fully_qualified_name()} is "
                f"not in /joint_states (names: {listed}); give -p joint:=NAME with one of them"
            )
        topic = self.pub_effort.topic_name
        owner = next((n for n in names if topic == f"/{n}/effort_command"), None)
        if owner is not None and owner != self.joint:
            return (
                f"parameter 'joint' = {self.joint!r} of {self.get_fully_qualified_name()} "
                f"contradicts its topic {topic}, which the plant applies to {owner}; start it "
                f"in namespace /{self.joint} or with -p joint:={owner}"
            )
        return None

    def on_reference(self, data: bytes) -> None:
        """Hold a reference message (one step or a window ahead) undecoded until a state comes
        near its stamp (delta_protocol.held_references); a state waiting for its reference
        has the held messages decoded at once."""
        try:
            stamp_ns = header_stamp_ns(data)
        except WireError as error:
            self.report_unreadable_reference(error)
            return
        if not self.held.hold(stamp_ns, data):
            self.pairing.dropped = "state"  # the oldest held message: no state came for it
        self.release_held()  # for a state waiting for its reference, if any
        self.report_dropped()

    def report_unreadable_reference(self, error: WireError) -> None:
        self.get_logger().error(
            f"{self.joint}: unreadable /joint_reference message ({error}); ignored",
            throttle_duration_sec=1.0,
        )

    def decode_due(self) -> None:
        """The one-shot timer: decode the held messages due by ``decode_until_ns``."""
        self.decode_timer.cancel()
        for data in self.held.due(self.decode_until_ns):
            self.take_reference(data)
        self.report_dropped()

    def release_held(self) -> None:
        """Decode the held reference messages, oldest first, while a state waits for its
        reference."""
        while self.pairing.states and len(self.held):
            self.take_reference(self.held.next())

    def take_reference(self, data: bytes) -> None:
        """Buffer every point of a reference message, keyed by its time: header stamp +
        time_from_start; points of steps already answered are ignored, and a state waiting for
        one of them is answered."""
        try:
            window = decode_joint_trajectory(data)
            if self.joint not in window.joint_names or not window.offsets_ns:
                return
            if not (window.positions and window.velocities and window.accelerations):
                raise WireError("points without positions, velocities, accelerations")
        except WireError as error:
            self.report_unreadable_reference(error)
            return
        i = window.joint_names.index(self.joint)
        columns = window.positions[i], window.velocities[i], window.accelerations[i]
        points = list(zip(window.offsets_ns, *columns))
        for update in self.pairing.reference(window.start_ns, points):
            self.answer(update)

    def report_reference_gap(self, stamp_ns: int) -> None:
        """Say so when the state of a step arrives before its reference: in lockstep the step
        waits for the reference; a window that comes late shows up here."""
        ahead = self.pairing.reference_ahead_ns()
        self.get_logger().warning(
            f"{self.joint}: ran out of reference at t = {stamp_ns * 1e-9:.4f} s ("
            + (
                f"buffered up to t = {ahead * 1e-9:.4f} s"
                if ahead is not None and ahead > stamp_ns
                else "nothing buffered ahead"
            )
            + "); waiting for /joint_reference",
            throttle_duration_sec=1.0,
        )

    def answer(self, update: Update) -> None:
        """One core update for ``update``'s step, its command and observer state published."""
        self.live.at_step(update.step, update.stamp_ns)  # the step boundary
        if update.first:
            self.controller.reset(update.y)
        u = self.controller.update(update.y, update.r, update.rd, update.rdd, update.dt)
        self.effort_bytes = self.effort_wire.encode(update.stamp_ns, effort=(u,))
        self.publish()
        self.eso_bytes = b""
        if self.pub_eso is not None and update.step % self.aux_every == 0:
            z1, z2, z3 = self.controller.observer_state
            self.eso_bytes = self.effort_wire.encode(
                update.stamp_ns, (z1,), (z2,), (z3 / self.controller.b0,)
            )
            self.pub_eso.publish(self.eso_bytes)
        if self.controller.fault:
            self.get_logger().warning(
                f"{self.joint}: {self.controller.fault}", throttle_duration_sec=1.0
            )

    def report_dropped(self) -> None:
        """Say so when unmatched inputs were dropped: the other stream may be absent."""
        if self.pairing.dropped:
            other = REFERENCE_TOPIC if self.pairing.dropped == "reference" else STATE_TOPIC
            self.pairing.dropped = ""
            self.get_logger().warning(
                f"{self.joint}: no matching {other} message; waiting", throttle_duration_sec=5.0
            )

    def publish(self) -> None:
        self.pub_effort.publish(self.effort_bytes)


def main(args: list[str] | None = None) -> int:
    return run_node(ControllerNode, args, parameters=CONTROLLER_PARAMETERS + NODE_PARAMETERS)


def main_composed(args: list[str] | None = None) -> int:
    """Several joint controllers in one process, spun by one thread (an option beside one
    process per joint, the default; ``scripts/bench_graph`` measures both):

        ros2 run delta_ladrc controllers joint1 joint2 joint3 --ros-args \
            --params-file joint1_controller.yaml --params-file joint2_controller.yaml ...

    Each joint's node is /JOINT/controller and takes its parameters from the block of that name;
    each behaves exactly as the node of ``main`` (same topics, same updates)."""
    argv = sys.argv if args is None else args
    specs = CONTROLLER_PARAMETERS + NODE_PARAMETERS
    summary = (
        "Several joint controllers in one process, each /JOINT/controller: "
        "ros2 run delta_ladrc controllers joint1 joint2 joint3 --ros-args --params-file ..."
    )
    if (code := node_help(argv, specs, summary)) is not None:
        return code
    joints = remove_ros_args(split_node_arguments(argv)[1])[1:]
    if not joints:
        print("[refused] controllers: name the joints, e.g. controllers joint1 joint2 joint3")
        return EXIT_CONFIG
    return run_nodes(lambda: [ControllerNode(namespace=f"/{joint}") for joint in joints], argv)


if __name__ == "__main__":
    raise SystemExit(main())
