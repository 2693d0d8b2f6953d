"""Plant simulator node: owns simulated time, integrates the Delta robot, publishes its state.

Lockstep (default), step k with t_k = k h:
  publish /clock = t_k and /joint_states stamped t_k (measured angles, true velocities, the torque
  applied over the previous period); wait until /jointN/effort_command stamped t_k has arrived
  from every joint; integrate one period with those torques held (delta_sim.plant.Plant.step);
  k <- k + 1. If step 0 is not complete after ``resend_after_s`` it is published again: a
  participant whose reliable endpoints matched just after the first publication would otherwise
  never see it (the controllers and the trajectory node answer a repeated stamp with the message
  they already sent, so nothing is computed twice). From step 1 on every endpoint has matched and
  reliable delivery holds, so nothing is re-sent and every topic carries exactly one message per
  step. Step 0 is complete only when, besides, every recorder on the graph says it has heard
  each topic that carries step 0 (delta_ros.recording): a recorder whose readers another
  node's writer had not yet matched gets step 0 from a re-send instead of losing it. After
  ``step_timeout_s`` the plant names the joints whose effort is missing (or the recorders still
  waiting) and exits with code 1. A recorder is on the graph for the plant once discovered, and
  a participant started before the plant is found 0.4-0.6 s after the plant starts (Fast DDS
  here): step 0 goes out ``discovery_s`` after the plant's start at the earliest (the bring-up,
  which names every node by count, gives 0).
Realtime: state 0 goes out as in lockstep (re-sent after ``resend_after_s``, the step timeout
naming whoever is missing), and the wall clock starts (t = 0) when every joint has answered it
(and every recorder has heard step 0, as in lockstep):
one round trip with each controller shows that both ends of every link have matched. A reader
that the plant's writer had matched, but that had not yet matched the writer itself, otherwise
got its first states about 0.1 s late (repaired by the middleware), enough for the watchdog
below to stop one run in four of a quiet 1 kHz start. Period 0 is integrated with those
answers. From then on a wall-clock timer advances the plant by as many periods as the wall
clock says.
Period k (wall time [k h, (k+1) h) from the start) is integrated with, per joint, the latest
command that had *arrived* by the period's start: a zero-order hold with the one-sample
computational delay real hardware has, so the command answering state k acts over period k+1
at the earliest. Measured: command age (wall time from publishing the state a command answers to
the start of the period it is applied in) and deadline misses (a period k+1 that does not get
the command answering state k). Statistics are logged when the run ends, also on SIGINT, and
written as JSON when ``timing_report`` names a file. A per-joint watchdog
(delta_sim.command_watchdog) names a joint whose newest command leaves a published state
unanswered for more than ``command_timeout_periods`` periods (joint, time, age) and, as
``stale_command_action`` says, ends the run with exit code 5 before the stale command is applied
(stop, the default), keeps applying it (hold) or applies 0 N m (zero). A joint that sends
nothing for ``step_timeout_s`` is named and the plant exits 1, as in lockstep.
Lockstep: a command whose stamp answers no pending step is named with the stamp it carried and
the one expected, and a step timeout names each missing joint silent or answering the wrong
step (delta_sim.step_answers); exit code 6 when one was answering, else 1. The verdict's reason
(docs/verdicts.md) is kept in ``end_reason``.

Runtime tuning (delta_ros.live_params): the injected disturbance (type: on/off, amplitude,
frequency, phase, start) and the payload accept ``ros2 param set``; a change is checked as at
start and takes effect at the next step boundary (lockstep: before the state of step k is
published, so /plant/disturbance of t_k and the integration over [t_k, t_k+1) both use it;
realtime: before period k is integrated) through ``Plant.retune``, the robot's state kept. The
step is published on /parameter_applied. ``parameter_schedule`` is applied the same way.

The per-step messages (/joint_states, /clock, the efforts) travel as CDR bytes
(``delta_ros.wire``), never as Python messages. Off the critical path, after the state, every
``aux_decimation`` steps (default 10): /platform_pose (FK of the measured joints) and
/plant/disturbance (the injected torque d(t_k)); /robot_markers at ``marker_rate_hz``; /tf at
``tf_rate_hz``, after /robot_description and /tf_static at start (delta_sim.ros.robot_tf).

Admission: /jointN/effort_command may be published by /jointN/controller alone (plus the nodes
named in ``admit_publishers``). The plant checks the publishers it is matched with at start and
whenever their number changes (``delta_ros.admission``), and a foreign one stops the run, named,
with exit code 3 (before step 0: the run never starts). A non-finite command is applied as zero
torque (``Plant.saturate``), counted per joint, logged with its step, and reported on
/diagnostics (diagnostic_msgs/DiagnosticArray, level ERROR); a run that received one ends with
exit code 4: complete, recorded, and invalid.

End of the run (delta_ros.run_end): whatever ends it (the last step, a step timeout, an intruder,
a non-finite state, a refusal at start, SIGINT), the plant publishes one announcement on
/plant/run_end (reason, exit code, steps, simulated time; in realtime the loop-timing summary as
``timing``) and waits for its readers to acknowledge it before it exits; the trajectory node, the
controllers and the recorder leave when they receive it.

Start pose: the trajectory node publishes the start pose of its reference on
/trajectory/start_pose (latched). Before step 0 the plant waits for it (with
``wait_for_reference``) and refuses to start, naming both, when ``initial_positions_rad``
differs from it by more than ``start_pose_tolerance_rad`` on any joint: a plant that starts
elsewhere than the reference would show up as a tracking error at t = 0 instead.
The controller side of all this is docs/controller_interface.md; the plant declares the version
of that contract it speaks as the read-only parameter ``controller_interface_version``
(``delta_ros.interface``).
"""

from __future__ import annotations

import json
import math
import os
import time
from collections import deque

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from delta_ros import environment
from delta_ros.admission import PublisherGuard, fully_qualified, parse_admitted
from delta_ros.exit_codes import EXIT_STALE_COMMAND, EXIT_WRONG_STAMP
from delta_ros.interface import CONTROLLER_INTERFACE_PARAMETER, CONTROLLER_INTERFACE_VERSION
from delta_ros.live_params import LiveParameters
from delta_ros.node_defaults import load_node_defaults
from delta_ros.param_spec import ParamSpec
from delta_ros.params import declare_parameters
from delta_ros.qos import CLOCK_QOS, CONTROL_QOS, LATCHED_QOS, MARKER_QOS, volatile_readers
from delta_ros.realtime import REALTIME_PARAMETERS, apply_realtime
from delta_ros.recording import (
    RECORDER_STATUS_READER_QOS,
    RECORDER_STATUS_TOPIC,
    parse_status,
    recorders_waiting,
)
from delta_ros.run import (
    EXIT_CONFIG,
    EXIT_INTRUDER,
    EXIT_INVALID,
    executor_kind,
    node_options,
    run_node,
)
from delta_ros.run_end import ANNOUNCED, RUN_END_TOPIC, RunEnd, build_run_end
from delta_ros.schedule import SCHEDULE_SPEC, parse_schedule
from delta_ros.stamps import stamp_from_ns
from delta_ros.wire import JointStateWire, WireError, encode_clock
from delta_sim.command_watchdog import STALE_ACTIONS, CommandWatchdog
from delta_sim.description import DeltaDescription
from delta_sim.errors import DeltaSimError
from delta_sim.kinematics import DeltaKinematics
from delta_sim.plant_setup import JOINTS, PLANT_PARAMETERS, build_plant, plant_change
from delta_sim.realtime_stats import LoopTimingStats
from delta_sim.ros.markers import robot_marker_array
from delta_sim.ros.robot_tf import RobotStatePublisher
from delta_sim.step_answers import StepAnswers

START_POSE_TOPIC = "/trajectory/start_pose"
"""The trajectory node's start pose (sensor_msgs/JointState, latched), checked at start."""

NODE_PARAMETERS = (
    ParamSpec(
        "step_timeout_s", 10.0, "lockstep: wall time to wait for a step's efforts [s]", 0.01, 3600.0
    ),
    ParamSpec(
        "resend_after_s",
        1.0,
        "lockstep: publish step 0 again if incomplete after [s]",
        0.001,
        3600.0,
    ),
    ParamSpec(
        "startup_timeout_s", 60.0, "wall time to wait for every participant [s]", 0.1, 3600.0
    ),
    ParamSpec(
        "settle_s", 0.2, "wall time between all participants matched and step 0 [s]", 0.0, 60.0
    ),
    ParamSpec(
        "discovery_s",
        1.5,
        "wall time after the plant's start before step 0 at the earliest, so that a node started "
        "before the plant that it is not told to wait for (a recorder started by hand) is "
        "discovered, and waited for, first (the bring-up, which tells it every node, gives 0) [s]",
        0.0,
        60.0,
    ),
    ParamSpec("wait_for_reference", True, "wait for the trajectory node before step 0"),
    ParamSpec("trajectory_node", "trajectory", "name of the trajectory node to wait for"),
    ParamSpec(
        "start_pose_tolerance_rad",
        1e-6,
        "largest difference per joint between initial_positions_rad and the trajectory's "
        "start pose (/trajectory/start_pose) accepted at start [rad]",
        0.0,
        10.0,
    ),
    ParamSpec(
        "extra_subscribers",
        0,
        "further /joint_states subscribers to wait for (for example a recorder) [-]",
        0,
        100,
    ),
    ParamSpec(
        "aux_subscribers",
        0,
        "subscribers (a recorder) that /platform_pose, "
        "/plant/disturbance, /clock (besides the trajectory node) and /tf (when on) must "
        "match before step 0 [-]",
        0,
        100,
    ),
    ParamSpec(
        "effort_subscribers",
        0,
        "subscribers (a recorder) that every /jointN/effort_command must have besides the "
        "plant before step 0, so that a controller need not know who listens to it [-]",
        0,
        100,
    ),
    ParamSpec(
        "aux_decimation",
        10,
        "publish /platform_pose and /plant/disturbance every this many steps [-]",
        1,
        1000000,
    ),
    ParamSpec(
        "marker_rate_hz", 20.0, "/robot_markers rate in simulated time (0: off) [Hz]", 0.0, 1000.0
    ),
    ParamSpec(
        "tf_rate_hz",
        50.0,
        "/tf rate in simulated time (0: no /robot_description, /tf_static, /tf) [Hz]",
        0.0,
        1000.0,
    ),
    ParamSpec(
        "progress_period_s", 0.0, "log progress every this much wall time (0: off) [s]", 0.0, 3600.0
    ),
    ParamSpec("timing_report", "", "realtime: write loop-timing statistics to this JSON file"),
    ParamSpec(
        "spin_margin_us",
        100.0,
        "realtime: poll for commands this long before each period starts, instead of sleeping [us]",
        0.0,
        100000.0,
    ),
    ParamSpec(
        "admit_publishers",
        "",
        "nodes (fully qualified, comma-separated) admitted on the effort topics besides "
        "/jointN/controller",
    ),
    ParamSpec(
        "command_timeout_periods",
        100,
        "realtime: a published state unanswered for longer than this many periods makes the "
        "joint's command stale (delta_sim.command_watchdog) [-]",
        1,
        10_000_000,
    ),
    ParamSpec(
        "stale_command_action",
        "stop",
        "realtime: on a stale command, end the run (stop), keep applying it (hold) or apply "
        "0 N m (zero)",
        choices=STALE_ACTIONS,
    ),
    SCHEDULE_SPEC,
    *REALTIME_PARAMETERS,
)


class PlantNode(Node):
    """The plant: physics from delta_sim.plant, time and I/O here."""

    def __init__(self) -> None:
        super().__init__("plant", **node_options())
        self.exit_code = 0
        p = declare_parameters(
            self,
            PLANT_PARAMETERS + NODE_PARAMETERS,
            load_node_defaults("delta_sim", __file__, self.get_fully_qualified_name()),
        )
        self.p = p
        # the controller interface this plant speaks (docs/controller_interface.md): read-only
        self.declare_parameter(
            CONTROLLER_INTERFACE_PARAMETER,
            CONTROLLER_INTERFACE_VERSION,
            ParameterDescriptor(
                description="version of the controller interface (docs/controller_interface.md)",
                read_only=True,
            ),
        )
        setup = build_plant(p)
        robot = setup.robot
        self.plant = setup.plant
        self.live = LiveParameters(
            self,
            PLANT_PARAMETERS,
            p,
            check=plant_change,
            apply=lambda staged, _changes: self.plant.retune(*staged),
            schedule=parse_schedule(p["parameter_schedule"], PLANT_PARAMETERS),
        )
        self.h = p["control_period_s"]
        self.period_ns = int(round(self.h * 1e9))
        self.kinematics = DeltaKinematics(robot)
        self.sensor = setup.sensor.make()
        self.x = setup.x0.copy()
        # Compile (or load from numba's cache) the integrator now: the first call costs ~0.3 s,
        # which would be a stall at t = 0 in realtime mode.
        self.plant.step(0.0, self.x.copy(), np.zeros(3))
        self.applied = np.zeros(3)
        self.last_steps = int(round(p["duration_s"] / self.h)) if p["duration_s"] > 0 else None
        self.k = 0
        self.marker_every = (
            max(1, int(round(1.0 / (p["marker_rate_hz"] * self.h))))
            if p["marker_rate_hz"] > 0
            else 0
        )
        self.path: list[np.ndarray] = []
        # /robot_description, /tf_static and /tf (delta_sim.ros.robot_tf), every tf_every steps
        self.tf_every = max(1, round(1.0 / (p["tf_rate_hz"] * self.h))) if p["tf_rate_hz"] else 0
        self.robot_tf = (
            RobotStatePublisher(self, DeltaDescription(robot)) if self.tf_every else None
        )

        self.pub_clock = self.create_publisher(ClockMsg, "/clock", CLOCK_QOS)
        self.pub_state = self.create_publisher(JointState, "/joint_states", CONTROL_QOS)
        self.pub_pose = self.create_publisher(PointStamped, "/platform_pose", CONTROL_QOS)
        self.pub_dist = self.create_publisher(JointState, "/plant/disturbance", CONTROL_QOS)
        self.pub_markers = self.create_publisher(MarkerArray, "/robot_markers", MARKER_QOS)
        self.pub_run_end = self.create_publisher(DiagnosticStatus, RUN_END_TOPIC, LATCHED_QOS)
        self.reference_start: list[float] | None = None  # /trajectory/start_pose, once received
        self.start_pose_subscription = self.create_subscription(
            JointState, START_POSE_TOPIC, self.on_reference_start, LATCHED_QOS
        )  # checked before step 0, then destroyed (not in the loop's wait set during the run)
        # what each recorder has heard (delta_ros.recording); until step 0 is complete
        self.recorder_statuses: dict[str, dict[str, int]] = {}
        self.recorder_subscription = self.create_subscription(
            DiagnosticStatus,
            RECORDER_STATUS_TOPIC,
            self.on_recorder_status,
            RECORDER_STATUS_READER_QOS,
        )
        self.step0_held = False  # every joint answered step 0; a recorder has not heard it all
        self.timing_summary: dict | None = None
        self.effort_topics = {j: f"/{j}/effort_command" for j in JOINTS}
        self.efforts: dict[str, float | None] = {j: None for j in JOINTS}
        # realtime: per joint, recent (arrival wall ns, effort, stamp ns), oldest first
        self.arrivals: dict[str, deque] = {j: deque(maxlen=256) for j in JOINTS}
        self.reported = False
        self.finished = False
        admitted = parse_admitted(p["admit_publishers"])
        self.guard = PublisherGuard(
            self, {self.effort_topics[j]: {f"/{j}/controller"} | admitted for j in JOINTS}
        )
        self.non_finite = {j: 0 for j in JOINTS}
        self.first_non_finite_step: int | None = None
        self.t_diagnostics = 0.0
        self.pub_diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", CONTROL_QOS)
        # The per-step messages travel as CDR bytes (delta_ros.wire): no Python message.
        self.effort_subscriptions = {
            joint: self.create_subscription(
                JointState,
                self.effort_topics[joint],
                lambda data, j=joint: self.on_effort(j, data),
                CONTROL_QOS,
                raw=True,
            )
            for joint in JOINTS
        }

        self.state_wire = JointStateWire(JOINTS)
        self.effort_wires = {j: JointStateWire([j], expect=[(0, 0, 1)]) for j in JOINTS}
        self.state_bytes = b""
        self.clock_bytes = b""
        self.measured = np.zeros(3)
        self.aux_every = p["aux_decimation"]
        self.wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.started = False
        self.clock_started = False  # realtime: every joint has answered state 0
        self.t_all_seen: float | None = None
        self.t_step_published = 0.0
        self.t_step_first = 0.0  # first publication of the current step (no resends)
        self.t_missing_logged = 0.0
        self.t_wait_from = 0.0
        self.t_run_start = 0.0
        self.t_last_progress = 0.0
        self.timing = LoopTimingStats(self.h)
        self.watchdog = CommandWatchdog(
            JOINTS, self.period_ns, p["command_timeout_periods"], p["stale_command_action"]
        )
        self.answers = StepAnswers(JOINTS, self.period_ns)
        self.end_reason = ""  # the verdict's reason (docs/verdicts.md), set when the run ends
        # Lockstep cost split, seconds summed over steps: state published -> last effort in,
        # integration, publishing (state and auxiliary topics).
        self.split = {"wait": 0.0, "integrate": 0.0, "publish_state": 0.0, "publish_aux": 0.0}
        self.supervisor = self.create_timer(0.05, self.supervise, clock=self.wall)
        # realtime: the period by absolute deadlines in the lean loop (``due_ns``, ``on_due``),
        # by a timer under the other executors
        self.deadline = self if p["mode"] == "realtime" and executor_kind() == "lean" else None
        self.spin_margin_ns = int(p["spin_margin_us"] * 1e3)
        self.get_logger().info(apply_realtime(p["realtime_priority"], p["lock_memory"]))
        self.t_wait_start = time.monotonic()  # the start-up timeout and discovery_s count from here
        self.get_logger().info(
            f"plant ready: mode={p['mode']}, h={self.h * 1e3:g} ms, substeps="
            f"{p['physics_substeps']}, duration={p['duration_s']:g} s, "
            f"disturbance={p['disturbance_type']}, payload={robot.payload_mass_kg:g} kg"
        )

    # ----------------------------------------------------------------- start-up and supervision
    def missing_participants(self) -> list[str]:
        """Who is not yet connected, judged by matched endpoints (not just discovered ones).

        Step 0 goes out only when it cannot be missed: every effort topic has a matched
        publisher and ``effort_subscribers`` subscriptions besides the plant's (a recorder, so
        that a controller need not count who listens to it), /joint_states has matched all
        controllers (plus ``extra_subscribers``), the
        auxiliary topics ``aux_subscribers`` (a recorder; /robot_markers is best effort), and
        the trajectory node has subscribed to /clock, which it does only after its own
        /joint_reference publisher has matched every controller (other /clock subscribers, such
        as a recorder's, do not count).
        """
        missing = [
            f"{joint} (no matched publisher on {self.effort_topics[joint]})"
            for joint, sub in self.effort_subscriptions.items()
            if sub.get_publisher_count() < 1
        ]
        missing += [f"{topic} (publishers not yet identified)" for topic in self.guard.unsettled()]
        wanted = len(JOINTS) + self.p["extra_subscribers"]
        have = self.pub_state.get_subscription_count()
        if have < wanted:
            missing.append(f"/joint_states subscribers ({have} of {wanted} matched)")
        # Every /joint_states reader already on the graph that can match (a volatile one) must
        # have matched too: a recorder started by hand before the plant, which nothing counts,
        # would otherwise miss the first states while its endpoints are still being matched.
        known = volatile_readers(self, self.pub_state.topic_name)
        if have < known:
            missing.append(f"/joint_states subscribers ({have} of {known} discovered matched)")
        # A recorder must hear each controller's first answer: its effort subscriptions must be
        # on the graph before step 0 (seen from here; the controller need not count them).
        for topic in self.effort_topics.values():
            have = self.count_subscribers(topic) - 1
            if have < self.p["effort_subscribers"]:
                missing.append(
                    f"{topic} subscribers besides the plant ({have} of "
                    f"{self.p['effort_subscribers']} discovered)"
                )
        aux = self.p["aux_subscribers"]
        for publisher, wanted in (
            (self.pub_pose, aux),
            (self.pub_dist, aux),
            (self.pub_clock, aux + int(self.p["wait_for_reference"])),
            *(((self.robot_tf.pub_tf, aux),) if self.robot_tf else ()),
        ):
            have = publisher.get_subscription_count()
            if have < wanted:
                missing.append(f"{publisher.topic_name} subscribers ({have} of {wanted} matched)")
        # rclpy's time source subscribes to /clock best effort, so a recorder's time source
        # alone must not count as the recorder: its own subscription (and the trajectory
        # node's) is reliable. A bag once lost 10 of 1501 /clock messages to this gap.
        wanted = aux + int(self.p["wait_for_reference"])
        reliable = sum(
            1
            for info in self.get_subscriptions_info_by_topic("/clock")
            if info.qos_profile.reliability == ReliabilityPolicy.RELIABLE
        )
        if reliable < wanted:
            missing.append(f"/clock reliable subscribers ({reliable} of {wanted} discovered)")
        if self.p["wait_for_reference"] and (
            self.pub_clock.get_subscription_count() < 1
            or not any(
                info.node_name == self.p["trajectory_node"]
                for info in self.get_subscriptions_info_by_topic("/clock")
            )
        ):
            missing.append(f"{self.p['trajectory_node']} (no matched /clock subscription yet)")
        if self.p["wait_for_reference"] and self.reference_start is None:
            missing.append(f"the trajectory's start pose ({START_POSE_TOPIC})")
        return missing

    def on_reference_start(self, msg: JointState) -> None:
        """The trajectory's start pose, by joint name (the plant's order)."""
        by_name = dict(zip(msg.name, msg.position))
        if all(j in by_name for j in JOINTS):
            self.reference_start = [float(by_name[j]) for j in JOINTS]

    def on_recorder_status(self, msg: DiagnosticStatus) -> None:
        name, received = parse_status(msg)
        self.recorder_statuses[name] = received
        if self.step0_held:
            self.complete_step_zero()

    def recorders_waiting(self) -> list[str]:
        """What the recorders on the graph have not heard of step 0 yet (delta_ros.recording)."""
        recorders = sorted(
            {
                fully_qualified(info.node_namespace, info.node_name)
                for info in self.get_publishers_info_by_topic(RECORDER_STATUS_TOPIC)
            }
        )
        return recorders_waiting(
            recorders, self.recorder_statuses, lambda topic: self.count_publishers(topic) > 0
        )

    def complete_step_zero(self) -> None:
        """Every joint has answered state 0: go on, once every recorder has heard step 0 too
        (until then state 0 is re-sent, and its answers with it)."""
        waiting = self.recorders_waiting()
        now = time.monotonic()
        if waiting:
            if not self.step0_held or now - self.t_missing_logged >= 2.0:
                self.t_missing_logged = now
                self.get_logger().info(
                    f"step 0 answered by every joint; waiting for: {', '.join(waiting)}"
                )
            self.step0_held = True
            return
        if self.step0_held:
            self.get_logger().info(
                f"every recorder has heard step 0, {(now - self.t_step_first) * 1e3:.0f} ms "
                "after its first publication"
            )
        self.step0_held = False
        if self.p["mode"] == "realtime":
            self.start_clock()
        else:
            self.complete_step(np.array([self.efforts[j] for j in JOINTS]))

    def start_pose_mismatch(self) -> str | None:
        """Why ``initial_positions_rad`` contradicts the trajectory's start pose, or None."""
        if not self.p["wait_for_reference"] or self.reference_start is None:
            return None
        mine = self.x[:3]
        off = [abs(a - b) for a, b in zip(mine, self.reference_start)]
        worst = max(range(len(off)), key=off.__getitem__)
        if off[worst] <= self.p["start_pose_tolerance_rad"]:
            return None
        wanted = ", ".join(repr(v) for v in self.reference_start)
        return (
            f"parameter 'initial_positions_rad' = {[float(v) for v in mine]} does not match "
            f"the start pose of {self.p['trajectory_node']}'s reference ({START_POSE_TOPIC}: "
            f"[{wanted}]): {JOINTS[worst]} is {off[worst]:.6g} rad off (tolerance "
            f"start_pose_tolerance_rad = {self.p['start_pose_tolerance_rad']:g} rad); start "
            f"the plant with -p initial_positions_rad:='[{wanted}]', or the trajectory node "
            "with the trajectory this start pose belongs to"
        )

    def supervise(self) -> None:
        now = time.monotonic()
        if self.recorder_subscription is not None and (self.k > 0 or self.clock_started):
            # step 0 is over: out of the loop's wait set (not from its own callback)
            self.destroy_subscription(self.recorder_subscription)
            self.recorder_subscription = None
        intruders = self.guard.check()
        if intruders:
            self.fail(
                f"foreign publisher(s) on the control topics: {'; '.join(intruders)} "
                f"(ROS_DOMAIN_ID {os.environ.get('ROS_DOMAIN_ID', '0')}); stopping the run",
                EXIT_INTRUDER,
                reason="intruder",
            )
            return
        if self.started and sum(self.non_finite.values()) and now - self.t_diagnostics >= 1.0:
            self.publish_diagnostics()
        if not self.started:
            missing = self.missing_participants()
            if missing:
                self.t_all_seen = None
                if now - self.t_wait_start > self.p["startup_timeout_s"]:
                    self.fail(
                        f"start-up timeout after {self.p['startup_timeout_s']:g} s; "
                        f"missing: {', '.join(missing)}"
                    )
                elif now - self.t_missing_logged >= 2.0:
                    self.t_missing_logged = now
                    self.get_logger().info(f"waiting for: {', '.join(missing)}")
                return
            if self.t_all_seen is None:
                self.t_all_seen = now
            if now - self.t_all_seen < self.p["settle_s"]:
                return
            if now - self.t_wait_start < self.p["discovery_s"]:
                # A participant older than the plant is found 0.4-0.6 s after the plant's start
                # here, and a recorder it is not told of is waited for (step 0) only once found.
                return
            mismatch = self.start_pose_mismatch()
            if mismatch:
                self.fail(f"[refused] {mismatch}", EXIT_CONFIG)
                return
            self.start()
            return
        if (
            self.p["progress_period_s"] > 0
            and now - self.t_last_progress >= self.p["progress_period_s"]
        ):
            self.t_last_progress = now
            sim_t = self.k * self.h
            rtf = sim_t / max(now - self.t_run_start, 1e-9)
            self.get_logger().info(f"progress: t = {sim_t:.3f} s, real-time factor {rtf:.2f}")
        if self.p["mode"] != "lockstep" and self.clock_started:
            silent = [
                j
                for j in JOINTS
                if now - (self.arrivals[j][-1][0] * 1e-9 if self.arrivals[j] else self.t_run_start)
                > self.p["step_timeout_s"]
            ]
            if silent:
                self.fail(
                    f"realtime: no effort for {self.p['step_timeout_s']:g} s from: "
                    f"{', '.join(silent)}",
                    reason="step_timeout",
                )
            return
        if self.step0_held:
            self.complete_step_zero()  # a recorder may have left the graph
            if not self.step0_held:
                return
        waited = now - self.t_step_first
        if waited > self.p["step_timeout_s"] and self.step0_held:
            self.fail(
                f"{'lockstep timeout' if self.p['mode'] == 'lockstep' else 'realtime start'}: "
                f"every joint answered step 0, but after {waited:.1f} s still waiting for: "
                f"{', '.join(self.recorders_waiting())}",
                reason="step_timeout",
            )
        elif waited > self.p["step_timeout_s"]:
            missing = [j for j, v in self.efforts.items() if v is None]
            reason, named = self.answers.timeout(missing, self.k)
            self.fail(
                f"{'lockstep timeout' if self.p['mode'] == 'lockstep' else 'realtime start'}: "
                f"no effort for step {self.k} (t = {self.k * self.h:.3f} s) "
                f"after {waited:.1f} s from: {named}",
                EXIT_WRONG_STAMP if reason == "wrong_stamp" else 1,
                reason=reason,
            )
        elif self.k == 0 and now - self.t_step_published > self.p["resend_after_s"]:
            self.publish_state(resend=True)

    def start(self) -> None:
        self.started = True
        self.destroy_subscription(self.start_pose_subscription)
        self.t_run_start_ns = time.monotonic_ns()
        self.t_run_start = self.t_last_progress = self.t_run_start_ns * 1e-9
        self.get_logger().info("all participants connected; starting at t = 0")
        self.publish_state()

    def start_clock(self) -> None:
        """Realtime: every joint has answered state 0; the wall clock starts now (t = 0)."""
        self.clock_started = True
        self.t_run_start_ns = time.monotonic_ns()
        self.t_run_start = self.t_last_progress = self.t_run_start_ns * 1e-9
        self.watchdog.state_published(0, self.t_run_start_ns)  # ages count from the clock's start
        self.efforts = {j: None for j in JOINTS}
        self.get_logger().info(
            f"every joint answered state 0 "
            f"{(self.t_run_start - self.t_step_first) * 1e3:.1f} ms after its first publication; "
            "the realtime clock starts (t = 0)"
        )
        self.rt_next = 1
        if self.deadline is None:
            self.rt_timer = self.create_timer(self.h, self.realtime_tick, clock=self.wall)

    def fail(self, message: str, code: int = 1, reason: str = "failed") -> None:
        if self.finished:
            return
        self.get_logger().error(message)
        self.finish(code, reason, message)

    def finish(self, code: int, reason: str = "completed", verdict: str = "") -> None:
        if self.finished:
            return
        self.finished = True
        self.report_timing()
        bad = sum(self.non_finite.values())
        if bad:
            verdict_invalid = (
                f"run invalid: {bad} non-finite effort command(s) applied as 0 N m "
                f"({self.non_finite_summary()})"
            )
            self.get_logger().error(verdict_invalid)
            if not code:
                code, reason, verdict = EXIT_INVALID, "invalid", verdict_invalid
        self.publish_diagnostics()
        self.end_reason = reason
        self.announce_end(code, reason, verdict)
        # Reliable delivery needs the writer alive until its readers have acknowledged:
        # without this wait a recorder could miss the last messages of the run.
        for publisher in (
            self.pub_state,
            self.pub_clock,
            self.pub_pose,
            self.pub_dist,
            self.pub_diagnostics,
            self.pub_run_end,
            *(self.robot_tf.publishers if self.robot_tf else ()),
        ):
            if not publisher.wait_for_all_acked(Duration(seconds=2.0)):
                self.get_logger().warning(
                    f"{publisher.topic_name}: not acknowledged by every reader within 2 s of "
                    "the end; a recorder may lack the run's last messages on it"
                )
        self.exit_code = code
        self.context.try_shutdown()

    def announce_end(self, code: int, reason: str, verdict: str = "") -> None:
        """Publish the end of the run on /plant/run_end (delta_ros.run_end), once."""
        sim_t = self.k * self.h
        if not verdict:
            verdict = f"run completed: t = {sim_t:.3f} s"
        verdict = verdict.removeprefix("[refused] ")
        end = RunEnd(reason, int(code), self.k, sim_t, verdict, self.timing_summary)
        self.pub_run_end.publish(build_run_end(end))
        self.get_logger().info(f"{ANNOUNCED}: {end.summary()}")

    # ----------------------------------------------------------------- diagnostics
    def non_finite_summary(self) -> str:
        counts = ", ".join(f"{j}: {n}" for j, n in self.non_finite.items())
        return f"{counts}; first at step {self.first_non_finite_step}"

    def count_non_finite(self, joint: str, effort: float, stamp_ns: int) -> None:
        """A non-finite command: count it, log it with its step, report it on /diagnostics."""
        self.non_finite[joint] += 1
        step = stamp_ns // self.period_ns
        if self.first_non_finite_step is None:
            self.first_non_finite_step = step
        if self.non_finite[joint] == 1:
            self.get_logger().error(
                f"{joint}: non-finite effort {effort} for step {step} "
                f"(t = {step * self.h:.3f} s), applied as 0 N m; the run is invalid"
            )
            self.publish_diagnostics()
        else:
            self.get_logger().error(
                f"{joint}: {self.non_finite[joint]} non-finite efforts so far (step {step})",
                throttle_duration_sec=1.0,
            )

    def publish_diagnostics(self) -> None:
        """/diagnostics: the command check, OK or ERROR with the counts (a recorded verdict)."""
        self.t_diagnostics = time.monotonic()
        bad = sum(self.non_finite.values())
        status = DiagnosticStatus(
            level=DiagnosticStatus.ERROR if bad else DiagnosticStatus.OK,
            name="plant: effort commands",
            hardware_id="delta_sim",
            message=(f"{bad} non-finite effort command(s): run invalid" if bad else "all finite"),
            values=[
                KeyValue(key=f"{j} non-finite", value=str(n)) for j, n in self.non_finite.items()
            ]
            + [
                KeyValue(key="first non-finite step", value=str(self.first_non_finite_step)),
                KeyValue(key="run valid", value="false" if bad else "true"),
            ],
        )
        array = DiagnosticArray(status=[status])
        array.header.stamp = stamp_from_ns(self.k * self.period_ns)
        self.pub_diagnostics.publish(array)

    # ----------------------------------------------------------------- publishing
    def publish_state(self, resend: bool = False) -> None:
        stamp_ns = self.k * self.period_ns
        if not resend and self.p["mode"] == "lockstep":
            self.live.at_step(self.k, stamp_ns)  # the step boundary, before step k goes out
        if not resend:
            self.measured = self.sensor.measure(self.x[:3])
            self.state_bytes = self.state_wire.encode(
                stamp_ns, self.measured.tolist(), self.x[3:].tolist(), self.applied.tolist()
            )
            self.clock_bytes = encode_clock(stamp_ns)
        t0 = time.perf_counter()
        handed_ns = time.monotonic_ns()  # the state handed to DDS: command ages count from here
        self.pub_state.publish(self.state_bytes)  # the controllers' input first
        self.pub_clock.publish(self.clock_bytes)  # the trajectory node's tick
        t1 = time.perf_counter()
        self.t_step_published = time.monotonic()
        if not resend:
            self.t_step_first = self.t_step_published
            if self.p["mode"] == "realtime" and self.clock_started:
                self.watchdog.state_published(self.k, handed_ns)
        self.publish_auxiliary(stamp_ns, resend)
        self.t_wait_from = time.perf_counter()
        self.split["publish_state"] += t1 - t0
        self.split["publish_aux"] += self.t_wait_from - t1

    def publish_auxiliary(self, stamp_ns: int, resend: bool = False) -> None:
        """/platform_pose and /plant/disturbance of step k every ``aux_decimation`` steps, and
        /robot_markers at ``marker_rate_hz``: off the critical path, after the state. A re-sent
        step publishes the first two again, not the pictures."""
        pose_due = self.k % self.aux_every == 0
        markers_due = self.marker_every and self.k % self.marker_every == 0 and not resend
        tf_due = self.tf_every and self.k % self.tf_every == 0 and not resend
        if not (pose_due or markers_due or tf_due):
            return
        stamp = stamp_from_ns(stamp_ns)
        try:
            p = self.kinematics.forward(self.measured)
        except DeltaSimError:
            p = np.full(3, np.nan)
        if pose_due:
            pose = PointStamped()
            pose.header.stamp = stamp
            pose.header.frame_id = "base"
            pose.point.x, pose.point.y, pose.point.z = (float(v) for v in p)
            self.pub_pose.publish(pose)
            dist = JointState(name=list(JOINTS))
            dist.header.stamp = stamp
            dist.effort = [float(v) for v in self.plant.disturbance.torque(self.k * self.h)]
            self.pub_dist.publish(dist)
        if markers_due and np.all(np.isfinite(p)):
            self.path.append(p)
            del self.path[:-400]
            self.pub_markers.publish(
                robot_marker_array(self.kinematics, self.measured, p, self.path, stamp)
            )
        if tf_due and np.all(np.isfinite(p)):
            self.robot_tf.publish(self.measured, p, stamp)

    # ----------------------------------------------------------------- lockstep
    def on_effort(self, joint: str, data: bytes) -> None:
        try:
            msg = self.effort_wires[joint].decode(data)
        except WireError as error:
            self.get_logger().error(
                f"{joint}: unreadable effort command ({error}); ignored", throttle_duration_sec=1.0
            )
            return
        if not msg.effort:
            return
        stamp_ns = msg.stamp_ns
        effort = msg.effort[0]
        if self.p["mode"] == "realtime":
            self.arrivals[joint].append((time.monotonic_ns(), effort, stamp_ns))
            if not math.isfinite(effort):
                self.count_non_finite(joint, effort, stamp_ns)
            if self.started and not self.clock_started:
                if stamp_ns != 0:
                    self.note_unexpected_stamp(joint, stamp_ns)
                else:
                    self.efforts[joint] = effort
                    if all(v is not None for v in self.efforts.values()):
                        self.complete_step_zero()
            return
        if not self.started:
            return
        if stamp_ns != self.k * self.period_ns:
            self.note_unexpected_stamp(joint, stamp_ns)
            return  # a repeat of an earlier step, or a wrong stamp
        if not math.isfinite(effort):
            self.count_non_finite(joint, effort, stamp_ns)
        self.efforts[joint] = effort
        if all(v is not None for v in self.efforts.values()):
            if self.k == 0:
                self.complete_step_zero()
            else:
                self.complete_step(np.array([self.efforts[j] for j in JOINTS]))

    def complete_step(self, tau: np.ndarray) -> None:
        """Lockstep: every joint has answered step k; integrate it and publish step k + 1."""
        t0 = time.perf_counter()
        self.split["wait"] += t0 - self.t_wait_from
        self.advance(tau)
        self.split["integrate"] += time.perf_counter() - t0
        for j in JOINTS:
            self.efforts[j] = None
        self.after_step()

    def note_unexpected_stamp(self, joint: str, stamp_ns: int) -> None:
        """A command stamped other than the pending step: a repeat passes, a wrong stamp is
        named (delta_sim.step_answers)."""
        kind, message = self.answers.classify(joint, stamp_ns, self.k)
        if message:
            self.get_logger().error(message)
        elif kind == "wrong":
            self.get_logger().error(
                f"{joint}: {self.answers.by_joint[joint].wrong_total} commands answering no "
                f"pending step so far (the last stamped {stamp_ns} ns, expected "
                f"{self.k * self.period_ns} ns)",
                throttle_duration_sec=1.0,
            )

    def advance(self, tau: np.ndarray) -> None:
        self.applied = self.plant.saturate(tau)
        self.x = self.plant.step(self.k * self.h, self.x, tau)
        self.k += 1

    def after_step(self) -> None:
        if not np.all(np.isfinite(self.x)):
            self.publish_state()
            self.fail(f"plant state became non-finite at t = {self.k * self.h:.4f} s")
            return
        self.publish_state()
        if self.last_steps is not None and self.k >= self.last_steps:
            wall = time.monotonic() - self.t_run_start
            parts = ", ".join(
                f"{name} {seconds / self.k * 1e6:.0f} us" for name, seconds in self.split.items()
            )
            self.get_logger().info(
                f"finished: t = {self.k * self.h:.3f} s simulated in "
                f"{wall:.2f} s wall (real-time factor {self.k * self.h / wall:.2f})"
                f"; per step: {wall / self.k * 1e6:.0f} us = {parts}"
                + (f"; link: {link}" if (link := environment.link_description()) else "")
            )
            self.finish(0)

    # ----------------------------------------------------------------- realtime
    def due_ns(self) -> int | None:
        """The start of the next period (monotonic ns), once running (lean loop deadline)."""
        if not self.clock_started or self.finished:
            return None
        return self.t_run_start_ns + self.rt_next * self.period_ns

    def on_due(self) -> None:
        self.realtime_tick()

    def realtime_tick(self) -> None:
        """Advance to the wall clock: every period that is due is integrated with the commands
        that had arrived by its start (module docstring); the state is published once, after
        the last of them (states of periods the plant fell behind on are never seen, as samples
        a real bus drops)."""
        due = (time.monotonic_ns() - self.t_run_start_ns) // self.period_ns
        if self.last_steps is not None:
            due = min(due, self.last_steps)
        if self.rt_next > due:
            return
        while self.rt_next <= due:
            start_ns = self.t_run_start_ns + self.k * self.period_ns
            wanted_ns = (self.k - 1) * self.period_ns  # the answer to the previous state
            tau = np.zeros(3)
            for i, joint in enumerate(JOINTS):
                effort, stamp_ns = 0.0, -1
                for arrival_ns, value, stamp in reversed(self.arrivals[joint]):
                    if arrival_ns <= start_ns:
                        effort, stamp_ns = value, stamp
                        break
                judged = self.watchdog.judge(
                    joint, stamp_ns // self.period_ns if stamp_ns >= 0 else -1, effort, start_ns
                )
                if judged.event:
                    log = self.get_logger().error if judged.stale else self.get_logger().warn
                    log(f"t = {self.k * self.h:.3f} s: {judged.event}")
                if judged.stop:
                    self.fail(
                        f"realtime: stale command from {joint} at t = {self.k * self.h:.3f} s "
                        f"(age {judged.unanswered_ns * 1e-9:.3f} s > command_timeout_periods "
                        f"{self.watchdog.timeout_periods} x {self.h * 1e3:g} ms); stopping the "
                        "run before a stale command is applied",
                        EXIT_STALE_COMMAND,
                        "stale_command",
                    )
                    return
                tau[i] = judged.effort
                sent = self.watchdog.sent_ns(stamp_ns // self.period_ns) if stamp_ns >= 0 else None
                # Periods 0 and 1 apply the answers to state 0, the start's handshake, which
                # arrived before the clock started: not judged. A later period that still
                # applies one is a miss, but its age is not a realtime answer's (the plant
                # waited for it), so it has none.
                if self.k > 1:
                    self.timing.add_command(
                        joint,
                        fresh=stamp_ns == wanted_ns,
                        age_s=(start_ns - sent) * 1e-9 if sent and stamp_ns > 0 else math.nan,
                    )
            self.timing.add_period(
                late_by_s=(time.monotonic() - self.t_run_start) - self.rt_next * self.h
            )
            self.rt_next += 1
            self.live.at_step(self.k, self.k * self.period_ns)  # before period k is integrated
            self.advance(tau)
        self.after_step()

    def report_timing(self) -> None:
        """Log (and write) the realtime loop statistics, once; NaN is written as null."""
        if self.p["mode"] != "realtime" or self.reported:
            return
        self.reported = True
        self.timing_summary = summary = {
            key: (None if isinstance(value, float) and math.isnan(value) else value)
            for key, value in (self.timing.summary() | self.watchdog.summary()).items()
        }
        self.get_logger().info("realtime loop timing: " + json.dumps(summary))
        if self.p["timing_report"]:
            # the file also has the misses over time and when period 0 started (the system's
            # CLOCK_MONOTONIC, comparable with other processes' time.monotonic())
            timeline = self.timing.timeline() | {"clock_start_monotonic_s": self.t_run_start}
            with open(self.p["timing_report"], "w") as stream:
                json.dump(summary | {"timeline": timeline}, stream, indent=2, allow_nan=False)

    def destroy_node(self) -> None:
        self.report_timing()  # a run stopped by SIGINT still reports
        if not self.finished and self.context.ok():  # stopped from outside (SIGINT, SIGTERM)
            self.finished = True
            self.announce_end(
                self.exit_code,
                "interrupted",
                f"interrupted (SIGINT or SIGTERM) at t = {self.k * self.h:.3f} s, step {self.k}",
            )
            self.pub_run_end.wait_for_all_acked(Duration(seconds=1.0))
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(
        PlantNode,
        args,
        config_errors=(ValueError, DeltaSimError),
        parameters=PLANT_PARAMETERS + NODE_PARAMETERS,
    )


if __name__ == "__main__":
    raise SystemExit(main())
