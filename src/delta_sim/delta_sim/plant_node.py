"""Plant simulator node: owns simulated time, integrates the Delta robot, publishes its state.

Lockstep (default), step k with t_k = k h: publish /clock = t_k and /joint_states stamped t_k;
wait for /jointN/effort_command stamped t_k from every joint; integrate one period with those
torques held (``delta_sim.plant.Plant.step``); k <- k + 1. Realtime: the wall clock advances the
plant period by period, each applying the newest admitted command (``delta_protocol.realtime``).
Who must be connected before step 0 is the start gate's (``delta_protocol.start_gate``);
the run ends with one announcement on /plant/run_end (``delta_ros.run_end``). The protocol in
full, with its history, is docs/stepping.md; the node's topics and parameters are
docs/interfaces.md.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from delta_protocol.lockstep import PendingStep
from delta_protocol.names import (
    CLOCK_TOPIC,
    STATE_TOPIC,
    effort_topic,
)
from delta_protocol.realtime import RealtimeSteps
from delta_protocol.timing import LoopTimingStats
from delta_protocol.watchdog import CommandWatchdog
from delta_ros import tracepoints
from delta_ros.admission import parse_admitted
from delta_ros.live_params import LiveParameters
from delta_ros.node_defaults import load_node_defaults
from delta_ros.params import declare_interface_version, declare_parameters
from delta_ros.qos import CLOCK_QOS, CONTROL_QOS
from delta_ros.realtime import apply_realtime
from delta_ros.run import executor_kind, node_options, run_node, stop_reason
from delta_ros.schedule import parse_schedule
from delta_ros.wire import JointStateWire, WireError, encode_clock
from delta_sim.description import DeltaDescription
from delta_sim.errors import DeltaSimError
from delta_sim.kinematics import DeltaKinematics
from delta_sim.plant_node_parameters import NODE_PARAMETERS, START_POSE_TOPIC
from delta_sim.plant_setup import (
    JOINTS,
    PLANT_PARAMETERS,
    PlantSetup,
    build_plant,
    plant_change,
)
from delta_sim.ros.auxiliary import AuxiliaryPublishers, every_steps
from delta_sim.ros.command_diagnostics import CommandDiagnostics
from delta_sim.ros.effort_admission import EffortAdmission
from delta_sim.ros.robot_tf import RobotStatePublisher
from delta_sim.ros.run_ending import PlantRunEnd, RealtimeReport, finished_line
from delta_sim.ros.start_up import TWIN_LOOK_S, PlantStartUp, wait_for_twin
from delta_sim.ros.step_sources import LockstepSource, RealtimeSource

__all__ = ["NODE_PARAMETERS", "START_POSE_TOPIC", "PlantNode", "main"]


class PlantNode(Node):
    """The plant: physics from delta_sim.plant, the step protocol's decisions from
    delta_protocol, messages here."""

    def __init__(self) -> None:
        super().__init__("plant", **node_options())
        self.exit_code = 0
        defaults = load_node_defaults("delta_sim", __file__, self.get_fully_qualified_name())
        p = self.p = declare_parameters(self, PLANT_PARAMETERS + NODE_PARAMETERS, defaults)
        # before any publisher exists: a second graph's plant must not disturb the first's nodes
        if twin := wait_for_twin(self, min(p["discovery_s"], TWIN_LOOK_S)):
            raise DeltaSimError(twin)
        declare_interface_version(self)  # the controller interface this plant speaks
        setup = build_plant(p)
        self._model(setup)
        self._topics(setup)
        self._protocol()
        self.get_logger().info(apply_realtime(p["realtime_priority"], p["lock_memory"]))
        self.start_up.begin()
        self.get_logger().info(
            f"plant ready: mode={p['mode']}, h={self.h * 1e3:g} ms, substeps="
            f"{p['physics_substeps']}, duration={p['duration_s']:g} s, "
            f"disturbance={p['disturbance_type']}, payload={setup.robot.payload_mass_kg:g} kg"
        )

    def _model(self, setup: PlantSetup) -> None:
        """The plant, its sensor, state and live parameters."""
        p = self.p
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

    def _topics(self, setup: PlantSetup) -> None:
        """Publishers and subscriptions, admission, the start-up adapter."""
        p = self.p
        tf_every = every_steps(p["tf_rate_hz"], self.h)
        robot_tf = RobotStatePublisher(self, DeltaDescription(setup.robot)) if tf_every else None
        self.pub_clock = self.create_publisher(ClockMsg, CLOCK_TOPIC, CLOCK_QOS)
        self.pub_state = self.create_publisher(JointState, STATE_TOPIC, CONTROL_QOS)
        self.aux = AuxiliaryPublishers(
            self,
            JOINTS,
            DeltaKinematics(setup.robot),
            self.plant,
            p["aux_decimation"],
            every_steps(p["marker_rate_hz"], self.h),
            robot_tf,
            tf_every,
            max_wait_ns=p["aux_decimation"] * self.period_ns,
        )
        self.joints = JOINTS
        self.effort_topics = {j: effort_topic(j) for j in JOINTS}
        self.admission = EffortAdmission(
            self, self.effort_topics, parse_admitted(p["admit_publishers"])
        )
        self.diagnostics = CommandDiagnostics(self, JOINTS, self.period_ns)
        # The per-step messages travel as CDR bytes (delta_ros.wire): no Python message.
        self.effort_subscriptions = self.admission.subscriptions = {
            joint: self.create_subscription(
                JointState,
                self.effort_topics[joint],
                lambda data, j=joint: self.on_effort(j, data),
                CONTROL_QOS,
                raw=True,
            )
            for joint in JOINTS
        }
        counted = [self.aux.pub_pose, self.aux.pub_dist, self.pub_clock]
        self.start_up = PlantStartUp(
            self,
            JOINTS,
            self.effort_topics,
            self.effort_subscriptions,
            self.admission.guard,
            self.pub_state,
            self.pub_clock,
            counted + ([robot_tf.pub_tf] if robot_tf else []),
            p,
            on_recorder_status=lambda: self.pending.held and self.complete_step_zero(),
        )
        self.state_wire = JointStateWire(JOINTS)
        self.effort_wires = {j: JointStateWire([j], expect=[(0, 0, 1)]) for j in JOINTS}
        self.state_bytes = self.clock_bytes = b""

    def _protocol(self) -> None:
        """The protocol's objects: the pending step, the realtime steps and watchdog, the step
        source, the run's end; the supervision timer."""
        p = self.p
        self.pending = PendingStep(JOINTS, self.period_ns, self.h)  # the step waited on
        self.started = self.clock_started = False  # clock: realtime, every joint answered 0
        self.t_step_published = self.t_step_first = 0.0
        self.t_wait_from = self.t_run_start = self.t_last_progress = 0.0
        self.timing = LoopTimingStats(self.h)
        self.watchdog = CommandWatchdog(
            JOINTS, self.period_ns, p["command_timeout_periods"], p["stale_command_action"]
        )
        self.steps = RealtimeSteps(JOINTS, self.period_ns, self.watchdog, self.timing)
        self.realtime_report = RealtimeReport(
            self.timing, self.watchdog, p["timing_report"], self.get_logger().info
        )
        self.ending = PlantRunEnd(self, self.diagnostics, self.report_timing)
        # Lockstep cost split, seconds summed over steps: state published -> last effort in,
        # integration, publishing (state and auxiliary topics).
        self.split = {"wait": 0.0, "integrate": 0.0, "publish_state": 0.0, "publish_aux": 0.0}
        self.supervisor = self.create_timer(0.05, self.supervise, clock=self.wall_clock())
        self.source = (
            RealtimeSource(self, int(p["spin_margin_us"] * 1e3))
            if self.realtime
            else LockstepSource(self)
        )
        # realtime: the period by absolute deadlines in the lean loop, by a timer otherwise
        self.deadline = self.source if self.realtime and executor_kind() == "lean" else None

    @staticmethod
    def wall_clock() -> Clock:
        return Clock(clock_type=ClockType.STEADY_TIME)

    @property
    def finished(self) -> bool:
        return self.ending.finished

    # ----------------------------------------------------------------- start-up and supervision
    def complete_step_zero(self) -> None:
        """Every joint has answered state 0: go on, once every recorder has heard step 0 too
        (until then state 0 is re-sent, and its answers with it)."""
        waiting = self.start_up.recorders_waiting()
        now = time.monotonic()
        if waiting:
            self.start_up.log_recorders_waiting(waiting, not self.pending.held, now)
            self.pending.held = True
            return
        if self.pending.held:
            self.get_logger().info(
                f"every recorder has heard step 0, {(now - self.t_step_first) * 1e3:.0f} ms "
                "after its first publication"
            )
        self.pending.held = False
        self.source.step_zero_heard()

    def supervise(self) -> None:
        if self.k > 0 or self.clock_started:
            self.start_up.close()  # step 0 is over (not from the subscription's own callback)
        self.supervise_admission()
        if self.finished:
            return
        if self.started:
            self.diagnostics.publish_due(self.k)
            if not self.supervise_departures():
                self.supervise_run(time.monotonic())
            return
        verdict = self.start_up.judge(time.monotonic(), self.x[:3])
        if verdict.failure:
            self.fail(verdict.failure, verdict.code, announce=verdict.announce)
        elif verdict.ready:
            self.started = True
            self.t_run_start_ns = time.monotonic_ns()
            self.t_run_start = self.t_last_progress = self.t_run_start_ns * 1e-9
            self.get_logger().info("all participants connected; starting at t = 0")
            self.publish_state()

    def supervise_departures(self) -> bool:
        """End the run when a joint's controller has left the graph (its publisher gone, as a
        crashed controller's is); whether it did."""
        verdict = self.admission.departure(self.k, self.h)
        if verdict:
            self.fail(*verdict)
        return verdict is not None

    def supervise_run(self, now: float) -> None:
        """During the run: progress, then the step source's own supervision."""
        if (
            self.p["progress_period_s"] > 0
            and now - self.t_last_progress >= self.p["progress_period_s"]
        ):
            self.t_last_progress = now
            sim_t = self.k * self.h
            rtf = sim_t / max(now - self.t_run_start, 1e-9)
            self.get_logger().info(f"progress: t = {sim_t:.3f} s, real-time factor {rtf:.2f}")
        self.source.supervise(now)

    # ----------------------------------------------------------------- the end of the run
    def fail(
        self, message: str, code: int = 1, reason: str = "failed", announce: bool = True
    ) -> None:
        if self.finished:
            return
        self.get_logger().error(message)
        self.finish(code, reason, message, announce)

    def finish(
        self, code: int, reason: str = "completed", verdict: str = "", announce: bool = True
    ) -> None:
        publishers = (self.pub_state, self.pub_clock, *self.aux.publishers)
        if not self.finished:
            self.aux.flush()  # a realtime run's last auxiliaries, before the announcement
            self.exit_code = self.ending.finish(
                code, reason, verdict, self.k, self.h, publishers, announce
            )
            self.context.try_shutdown()

    def report_timing(self) -> dict | None:
        """The realtime loop statistics, logged and written once; None in lockstep."""
        return self.realtime_report.report(self.t_run_start) if self.realtime else None

    def destroy_node(self) -> None:
        self.report_timing()  # a run stopped by SIGINT still reports
        if not self.finished and self.context.ok():  # stopped from outside (SIGINT, SIGTERM)
            self.ending.interrupted(self.exit_code, self.k, self.h, stop_reason())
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
        self.pub_clock.publish(self.clock_bytes)  # the step's time, before anything of it
        handed_ns = time.monotonic_ns()  # the state handed to DDS: command ages count from here
        self.pub_state.publish(self.state_bytes)
        t1 = time.perf_counter()
        if tracepoints.ON:
            tracepoints.record(
                "state", self.k, handed_ns, time.monotonic_ns(), threading.get_native_id()
            )
        self.t_step_published = time.monotonic()
        if not resend:  # waits for the answers count from the state's hand-over, as ages do
            self.t_step_first = handed_ns * 1e-9
            if self.realtime and self.clock_started:
                self.watchdog.state_published(self.k, handed_ns)
        if self.realtime and self.clock_started:  # after the answers (RealtimeSource)
            self.aux.hold(self.k, self.k * self.h, self.measured, stamp_ns, resend)
        else:
            self.aux.publish(self.k, self.k * self.h, self.measured, stamp_ns, resend)
        self.t_wait_from = time.perf_counter()
        self.split["publish_state"] += t1 - t0
        self.split["publish_aux"] += self.t_wait_from - t1

    def supervise_admission(self) -> bool:
        """Stop the run on an intruder; once every publisher is identified, take the commands
        held back meanwhile (delta_sim.ros.effort_admission). Whether the run goes on."""
        verdict = self.admission.intrusion()
        if verdict:
            self.fail(*verdict)
        if self.finished:
            return False
        for joint, data in self.admission.release():
            self.on_effort(joint, data)
        return not self.finished

    def on_effort(self, joint: str, data: bytes) -> None:
        if not self.admission.admits(joint, data, self.supervise_admission):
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
        self.source.command(joint, msg.effort[0], msg.stamp_ns)

    def advance(self, tau: np.ndarray) -> None:
        """Integrate step k under ``tau`` and make its end the plant's state (k + 1)."""
        self.commit(self.integrate(tau))

    def integrate(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(the torque applied over step k, the state at its end) under ``tau``; the plant's
        state is left as it is (``commit`` makes it the plant's)."""
        return self.plant.saturate(tau), self.plant.step(self.k * self.h, self.x, tau)

    def commit(self, step: tuple[np.ndarray, np.ndarray]) -> None:
        """Step k integrated (``integrate``): its end becomes the plant's state, k + 1."""
        self.applied, self.x = step
        self.k += 1

    def after_step(self) -> None:
        if not all(map(math.isfinite, self.x.tolist())):
            self.publish_state()
            self.fail(f"plant state became non-finite at t = {self.k * self.h:.4f} s")
            return
        self.publish_state()
        if self.last_steps is not None and self.k >= self.last_steps:
            wall = time.monotonic() - self.t_run_start
            self.get_logger().info(finished_line(self.k, self.h, wall, self.split))
            self.finish(0)


def main(args: list[str] | None = None) -> int:
    return run_node(
        PlantNode,
        args,
        config_errors=(ValueError, DeltaSimError),
        parameters=PLANT_PARAMETERS + NODE_PARAMETERS,
    )


if __name__ == "__main__":
    raise SystemExit(main())
