"""Plant simulator node: owns simulated time, integrates the Delta robot, publishes its state.

Lockstep (default), step k with t_k = k h: publish /clock = t_k and /joint_states stamped t_k;
wait for /jointN/effort_command stamped t_k from every joint; integrate one period with those
torques held (``delta_sim.plant.Plant.step``); k <- k + 1. Realtime: the wall clock advances the
plant period by period, each applying the newest admitted command (``delta_sim.stepping``).
Who must be connected before step 0 is the start gate's (``delta_sim.stepping.start_gate``);
the run ends with one announcement on /plant/run_end (``delta_ros.run_end``). The protocol in
full, with its history, is docs/stepping.md; the node's topics and parameters are
docs/interfaces.md.
"""

from __future__ import annotations

import json
import math
import os
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from delta_ros import environment
from delta_ros.admission import PublisherGuard, fully_qualified, parse_admitted
from delta_ros.exit_codes import EXIT_WRONG_STAMP
from delta_ros.interface import CONTROLLER_INTERFACE_PARAMETER, CONTROLLER_INTERFACE_VERSION
from delta_ros.live_params import LiveParameters
from delta_ros.node_defaults import load_node_defaults
from delta_ros.params import declare_parameters
from delta_ros.qos import CLOCK_QOS, CONTROL_QOS, LATCHED_QOS, volatile_readers
from delta_ros.realtime import apply_realtime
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
from delta_ros.schedule import parse_schedule
from delta_ros.wire import JointStateWire, WireError, encode_clock
from delta_sim.command_watchdog import CommandWatchdog
from delta_sim.description import DeltaDescription
from delta_sim.errors import DeltaSimError
from delta_sim.kinematics import DeltaKinematics
from delta_sim.plant_node_parameters import NODE_PARAMETERS, START_POSE_TOPIC
from delta_sim.plant_setup import JOINTS, PLANT_PARAMETERS, build_plant, plant_change
from delta_sim.realtime_stats import LoopTimingStats
from delta_sim.ros.auxiliary import AuxiliaryPublishers, every_steps
from delta_sim.ros.command_diagnostics import CommandDiagnostics
from delta_sim.ros.robot_tf import RobotStatePublisher
from delta_sim.step_answers import StepAnswers
from delta_sim.stepping.realtime import RealtimeSteps
from delta_sim.stepping.start_gate import GraphView, StartGate, start_pose_mismatch

__all__ = ["NODE_PARAMETERS", "START_POSE_TOPIC", "PlantNode", "main"]


class PlantNode(Node):
    """The plant: physics from delta_sim.plant, the step protocol from delta_sim.stepping,
    messages here."""

    def __init__(self) -> None:
        super().__init__("plant", **node_options())
        self.exit_code = 0
        defaults = load_node_defaults("delta_sim", __file__, self.get_fully_qualified_name())
        p = self.p = declare_parameters(self, PLANT_PARAMETERS + NODE_PARAMETERS, defaults)
        self.declare_parameter(  # the controller interface this plant speaks: read-only
            CONTROLLER_INTERFACE_PARAMETER,
            CONTROLLER_INTERFACE_VERSION,
            ParameterDescriptor(
                description="version of the controller interface (docs/controller_interface.md)",
                read_only=True,
            ),
        )
        setup = build_plant(p)
        self.plant = setup.plant
        self.live = LiveParameters(
            self,
            PLANT_PARAMETERS,
            p,
            check=plant_change,
            apply=lambda staged, _changes: self.plant.retune(*staged),
            schedule=parse_schedule(p["parameter_schedule"], PLANT_PARAMETERS),
        )
        self.realtime = p["mode"] == "realtime"
        self.h = p["control_period_s"]
        self.period_ns = int(round(self.h * 1e9))
        self.sensor = setup.sensor.make()
        self.x = setup.x0.copy()
        # Compile (or load from numba's cache) the integrator now: the first call costs ~0.3 s,
        # which would be a stall at t = 0 in realtime mode.
        self.plant.step(0.0, self.x.copy(), np.zeros(3))
        self.applied = self.measured = np.zeros(3)
        self.last_steps = int(round(p["duration_s"] / self.h)) if p["duration_s"] > 0 else None
        self.k = 0
        tf_every = every_steps(p["tf_rate_hz"], self.h)
        robot_tf = RobotStatePublisher(self, DeltaDescription(setup.robot)) if tf_every else None
        self.pub_clock = self.create_publisher(ClockMsg, "/clock", CLOCK_QOS)
        self.pub_state = self.create_publisher(JointState, "/joint_states", CONTROL_QOS)
        self.aux = AuxiliaryPublishers(
            self,
            JOINTS,
            DeltaKinematics(setup.robot),
            self.plant,
            p["aux_decimation"],
            every_steps(p["marker_rate_hz"], self.h),
            robot_tf,
            tf_every,
        )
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
        self.gate = StartGate(
            JOINTS,
            self.effort_topics,
            p["listeners"],
            p["wait_for_reference"],
            p["trajectory_node"],
        )
        self.efforts: dict[str, float | None] = {j: None for j in JOINTS}
        self.reported = self.finished = False
        admitted = parse_admitted(p["admit_publishers"])
        self.guard = PublisherGuard(
            self, {self.effort_topics[j]: {f"/{j}/controller"} | admitted for j in JOINTS}
        )
        self.held: list[tuple[str, bytes]] = []  # commands waiting for admission to settle
        self.diagnostics = CommandDiagnostics(self, JOINTS, self.period_ns)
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
        self.state_bytes = self.clock_bytes = b""
        self.wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.started = self.clock_started = False  # clock: realtime, every joint answered 0
        self.t_all_seen: float | None = None
        self.t_step_published = self.t_step_first = self.t_missing_logged = 0.0
        self.t_wait_from = self.t_run_start = self.t_last_progress = 0.0
        self.timing = LoopTimingStats(self.h)
        self.watchdog = CommandWatchdog(
            JOINTS, self.period_ns, p["command_timeout_periods"], p["stale_command_action"]
        )
        self.steps = RealtimeSteps(JOINTS, self.period_ns, self.watchdog, self.timing)
        self.answers = StepAnswers(JOINTS, self.period_ns)
        self.end_reason = ""  # the verdict's reason (docs/verdicts.md), set when the run ends
        # Lockstep cost split, seconds summed over steps: state published -> last effort in,
        # integration, publishing (state and auxiliary topics).
        self.split = {"wait": 0.0, "integrate": 0.0, "publish_state": 0.0, "publish_aux": 0.0}
        self.supervisor = self.create_timer(0.05, self.supervise, clock=self.wall)
        # realtime: the period by absolute deadlines in the lean loop (``due_ns``, ``on_due``),
        # by a timer under the other executors
        self.deadline = self if self.realtime and executor_kind() == "lean" else None
        self.spin_margin_ns = int(p["spin_margin_us"] * 1e3)
        self.get_logger().info(apply_realtime(p["realtime_priority"], p["lock_memory"]))
        self.t_wait_start = time.monotonic()  # the start-up timeout and discovery_s count from here
        self.get_logger().info(
            f"plant ready: mode={p['mode']}, h={self.h * 1e3:g} ms, substeps="
            f"{p['physics_substeps']}, duration={p['duration_s']:g} s, "
            f"disturbance={p['disturbance_type']}, payload={setup.robot.payload_mass_kg:g} kg"
        )

    # ----------------------------------------------------------------- start-up and supervision
    def graph_view(self) -> GraphView:
        """What the start gate judges: endpoint counts as this node sees them now."""
        aux = [self.aux.pub_pose, self.aux.pub_dist, self.pub_clock]
        aux += [self.aux.robot_tf.pub_tf] if self.aux.robot_tf else []
        clock_readers = self.get_subscriptions_info_by_topic("/clock")
        return GraphView(
            effort_publishers={
                j: sub.get_publisher_count() for j, sub in self.effort_subscriptions.items()
            },
            unsettled=self.guard.unsettled(),
            state_matched=self.pub_state.get_subscription_count(),
            state_discovered=volatile_readers(self, self.pub_state.topic_name),
            effort_listeners={
                t: self.count_subscribers(t) - 1 for t in self.effort_topics.values()
            },
            aux_matched={pub.topic_name: pub.get_subscription_count() for pub in aux},
            clock_reliable=sum(
                1 for i in clock_readers if i.qos_profile.reliability == ReliabilityPolicy.RELIABLE
            ),
            trajectory_on_clock=self.pub_clock.get_subscription_count() >= 1
            and any(i.node_name == self.p["trajectory_node"] for i in clock_readers),
            start_pose=self.reference_start,
        )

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
        if self.realtime:
            self.start_clock()
        else:
            self.complete_step(np.array([self.efforts[j] for j in JOINTS]))

    def supervise(self) -> None:
        now = time.monotonic()
        if self.recorder_subscription is not None and (self.k > 0 or self.clock_started):
            # step 0 is over: out of the loop's wait set (not from its own callback)
            self.destroy_subscription(self.recorder_subscription)
            self.recorder_subscription = None
        self.supervise_admission()
        if self.finished:
            return
        if self.started:
            self.diagnostics.publish_due(self.k)
            self.supervise_run(now)
        else:
            self.supervise_start(now)

    def supervise_start(self, now: float) -> None:
        """Before step 0: the start gate, the start-up timeout, the settle and discovery waits,
        the start pose."""
        missing = self.gate.missing(self.graph_view())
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
            return  # an older participant (a recorder started by hand) is found only by then
        mismatch = start_pose_mismatch(
            JOINTS,
            self.x[:3],
            self.reference_start if self.p["wait_for_reference"] else None,
            self.p["start_pose_tolerance_rad"],
            self.p["trajectory_node"],
        )
        if mismatch:
            self.fail(f"[refused] {mismatch}", EXIT_CONFIG)
            return
        self.started = True
        self.destroy_subscription(self.start_pose_subscription)
        self.t_run_start_ns = time.monotonic_ns()
        self.t_run_start = self.t_last_progress = self.t_run_start_ns * 1e-9
        self.get_logger().info("all participants connected; starting at t = 0")
        self.publish_state()

    def supervise_run(self, now: float) -> None:
        """During the run: progress, silent joints (realtime), step timeouts, step-0 re-sends."""
        if (
            self.p["progress_period_s"] > 0
            and now - self.t_last_progress >= self.p["progress_period_s"]
        ):
            self.t_last_progress = now
            sim_t = self.k * self.h
            rtf = sim_t / max(now - self.t_run_start, 1e-9)
            self.get_logger().info(f"progress: t = {sim_t:.3f} s, real-time factor {rtf:.2f}")
        if self.realtime and self.clock_started:
            last = {j: self.steps.arrivals[j] for j in JOINTS}
            silent = [
                j
                for j in JOINTS
                if now - (last[j][-1][0] * 1e-9 if last[j] else self.t_run_start)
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
        kind = "realtime start" if self.realtime else "lockstep timeout"
        if waited > self.p["step_timeout_s"] and self.step0_held:
            self.fail(
                f"{kind}: every joint answered step 0, but after {waited:.1f} s still waiting "
                f"for: {', '.join(self.recorders_waiting())}",
                reason="step_timeout",
            )
        elif waited > self.p["step_timeout_s"]:
            missing = [j for j, v in self.efforts.items() if v is None]
            reason, named = self.answers.timeout(missing, self.k)
            self.fail(
                f"{kind}: no effort for step {self.k} (t = {self.k * self.h:.3f} s) "
                f"after {waited:.1f} s from: {named}",
                EXIT_WRONG_STAMP if reason == "wrong_stamp" else 1,
                reason=reason,
            )
        elif self.k == 0 and now - self.t_step_published > self.p["resend_after_s"]:
            self.publish_state(resend=True)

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

    # ----------------------------------------------------------------- the end of the run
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
        if self.diagnostics.total:
            verdict_invalid = (
                f"run invalid: {self.diagnostics.total} non-finite effort command(s) applied as "
                f"0 N m ({self.diagnostics.summary()})"
            )
            self.get_logger().error(verdict_invalid)
            if not code:
                code, reason, verdict = EXIT_INVALID, "invalid", verdict_invalid
        self.diagnostics.publish(self.k)
        self.end_reason = reason
        self.announce_end(code, reason, verdict)
        # Reliable delivery needs the writer alive until its readers have acknowledged:
        # without this wait a recorder could miss the last messages of the run.
        for publisher in (
            self.pub_state,
            self.pub_clock,
            self.diagnostics.publisher,
            self.pub_run_end,
            *self.aux.publishers,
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
        verdict = (verdict or f"run completed: t = {sim_t:.3f} s").removeprefix("[refused] ")
        end = RunEnd(reason, int(code), self.k, sim_t, verdict, self.timing_summary)
        self.pub_run_end.publish(build_run_end(end))
        self.get_logger().info(f"{ANNOUNCED}: {end.summary()}")

    def report_timing(self) -> None:
        """Log (and write) the realtime loop statistics, once; NaN is written as null."""
        if not self.realtime or self.reported:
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

    # ----------------------------------------------------------------- the step
    def publish_state(self, resend: bool = False) -> None:
        stamp_ns = self.k * self.period_ns
        if not resend and not self.realtime:
            self.live.at_step(self.k, stamp_ns)  # the step boundary, before step k goes out
        if not resend:
            self.measured = self.sensor.measure(self.x[:3])
            self.state_bytes = self.state_wire.encode(
                stamp_ns, self.measured.tolist(), self.x[3:].tolist(), self.applied.tolist()
            )
            self.clock_bytes = encode_clock(stamp_ns)
        if self.realtime:
            self.steps.published(self.k)
        t0 = time.perf_counter()
        handed_ns = time.monotonic_ns()  # the state handed to DDS: command ages count from here
        self.pub_state.publish(self.state_bytes)  # the controllers' input first
        self.pub_clock.publish(self.clock_bytes)  # the trajectory node's tick
        t1 = time.perf_counter()
        self.t_step_published = time.monotonic()
        if not resend:
            self.t_step_first = self.t_step_published
            if self.realtime and self.clock_started:
                self.watchdog.state_published(self.k, handed_ns)
        self.aux.publish(self.k, self.k * self.h, self.measured, stamp_ns, resend)
        self.t_wait_from = time.perf_counter()
        self.split["publish_state"] += t1 - t0
        self.split["publish_aux"] += self.t_wait_from - t1

    def admitted(self, joint: str, data: bytes) -> bool:
        """Whether a command may be taken: the topic's publishers are the ones admission has
        identified. A new publisher is judged at once, before its command can be applied: an
        intruder (or an impersonator of the controller's name) stops the run; a command that
        comes while a publisher is still unnamed waits until admission has settled."""
        topic = self.effort_topics[joint]
        if self.effort_subscriptions[joint].get_publisher_count() == self.guard.counts.get(topic):
            return True
        self.supervise_admission()
        if self.finished:
            return False
        if topic in self.guard.unsettled():
            self.held.append((joint, data))
            return False
        return True

    def supervise_admission(self) -> None:
        """Stop the run on an intruder; once every publisher is identified, take the commands
        held back meanwhile."""
        intruders = self.guard.check()
        if intruders:
            self.fail(
                f"foreign publisher(s) on the control topics: {'; '.join(intruders)} "
                f"(ROS_DOMAIN_ID {os.environ.get('ROS_DOMAIN_ID', '0')}); stopping the run",
                EXIT_INTRUDER,
                reason="intruder",
            )
        elif self.held and not self.guard.unsettled():
            held, self.held = self.held, []
            for joint, data in held:
                self.on_effort(joint, data)

    def on_effort(self, joint: str, data: bytes) -> None:
        if not self.admitted(joint, data):
            return
        try:
            msg = self.effort_wires[joint].decode(data)
        except WireError as error:
            self.get_logger().error(
                f"{joint}: unreadable effort command ({error}); ignored", throttle_duration_sec=1.0
            )
            return
        if not msg.effort:
            return
        stamp_ns, effort = msg.stamp_ns, msg.effort[0]
        if self.realtime:
            rejected = self.steps.arrive(joint, time.monotonic_ns(), effort, stamp_ns)
            if rejected:
                self.get_logger().error(rejected)
            if not math.isfinite(effort):
                self.diagnostics.count(joint, effort, stamp_ns, self.k)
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
            self.diagnostics.count(joint, effort, stamp_ns, self.k)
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
        that had arrived by its start (delta_sim.stepping.realtime); the state is published
        once, after the last of them (states of periods the plant fell behind on are never
        seen, as samples a real bus drops)."""
        due = (time.monotonic_ns() - self.t_run_start_ns) // self.period_ns
        if self.last_steps is not None:
            due = min(due, self.last_steps)
        if self.rt_next > due:
            return
        while self.rt_next <= due:
            start_ns = self.t_run_start_ns + self.k * self.period_ns
            outcome = self.steps.period(self.k, start_ns, self.h)
            for error, line in outcome.events:
                (self.get_logger().error if error else self.get_logger().warn)(line)
            if outcome.stop:
                self.fail(outcome.stop, outcome.exit_code, outcome.reason)
                return
            self.timing.add_period(
                late_by_s=(time.monotonic() - self.t_run_start) - self.rt_next * self.h
            )
            self.rt_next += 1
            self.live.at_step(self.k, self.k * self.period_ns)  # before period k is integrated
            self.advance(np.array(outcome.tau))
        self.after_step()


def main(args: list[str] | None = None) -> int:
    return run_node(
        PlantNode,
        args,
        config_errors=(ValueError, DeltaSimError),
        parameters=PLANT_PARAMETERS + NODE_PARAMETERS,
    )


if __name__ == "__main__":
    raise SystemExit(main())
