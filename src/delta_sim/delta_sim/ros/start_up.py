"""The plant's start-up adapter: what it sees of the graph before step 0, judged by the start gate.

It owns the two start-up subscriptions (the trajectory's latched start pose, the recorders'
status, ``delta_ros.recording``), turns endpoint counts into a
:class:`~delta_protocol.start_gate.GraphView` for
:class:`~delta_protocol.start_gate.StartGate`, and keeps the start-up clocks (the
start-up timeout, ``settle_s``, ``discovery_s``). docs/stepping.md describes the protocol.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import ReliabilityPolicy
from rclpy.subscription import Subscription
from sensor_msgs.msg import JointState

from delta_protocol.exit_codes import EXIT_CONFIG
from delta_protocol.names import RECORDER_STATUS_TOPIC
from delta_protocol.participants import Participants
from delta_protocol.recorders import recorders_waiting
from delta_protocol.start_gate import GraphView, StartGate, start_pose_mismatch
from delta_ros.admission import PublisherGuard, fully_qualified
from delta_ros.qos import LATCHED_QOS, volatile_readers
from delta_ros.recording import RECORDER_STATUS_READER_QOS, parse_status
from delta_sim.plant_node_parameters import START_POSE_TOPIC

LOG_EVERY_S = 2.0
"""How often a wait is logged [s]."""
TWIN_LOOK_S = 1.0
"""How long a plant started by hand looks for another of its name before it publishes [s]."""


def twin_of(node: Node) -> str:
    """Why ``node`` must not run: another node of its name on the domain (a second graph), or
    ''. Said, never announced on /plant/run_end, which the other graph's nodes follow."""
    name, namespace = node.get_name(), node.get_namespace()
    same = [n for n, ns in node.get_node_names_and_namespaces() if (n, ns) == (name, namespace)]
    if len(same) < 2:
        return ""
    return (
        f"another node named {fully_qualified(namespace, name)} is on ROS_DOMAIN_ID "
        f"{os.environ.get('ROS_DOMAIN_ID', '0')} (a second graph): stop it, or start this graph "
        "on another domain"
    )


def wait_for_twin(node: Node, look_s: float) -> str:
    """``twin_of(node)`` once found within ``look_s`` of discovery, or '' (0: not looked for;
    the bring-up claims its domain instead)."""
    deadline = time.monotonic() + look_s
    while look_s > 0:
        twin = twin_of(node)
        if twin or time.monotonic() >= deadline:
            return twin
        time.sleep(0.05)
    return ""


@dataclass(frozen=True)
class StartVerdict:
    """Whether step 0 may go out now; a ``failure`` (with its exit ``code``) ends the run."""

    ready: bool = False
    failure: str = ""
    code: int = 1
    announce: bool = True  # False: the failure is not this graph's to announce on its topics


class PlantStartUp:
    """The start gate fed from the graph, and what the recorders have heard of step 0.

    Parameters
    ----------
    node
        The plant node (endpoint queries, subscriptions, logger).
    joints, effort_topics, effort_subscriptions
        The joints, their effort topics and the plant's subscriptions of them.
    guard
        Admission of the effort topics' publishers.
    state, clock, aux
        The /joint_states and /clock publishers, and the ones the gate counts listeners on
        (the auxiliary topics and /clock).
    params
        The plant's parameters (``listeners``, ``wait_for_reference``, ``trajectory_node``,
        ``startup_timeout_s``, ``settle_s``, ``discovery_s``, ``start_pose_tolerance_rad``).
    on_recorder_status
        Called after each recorder status while step 0 waits for the recorders.
    """

    def __init__(
        self,
        node: Node,
        joints: Sequence[str],
        effort_topics: Mapping[str, str],
        effort_subscriptions: Mapping[str, Subscription],
        guard: PublisherGuard,
        state: Publisher,
        clock: Publisher,
        aux: Sequence[Publisher],
        params: Mapping[str, Any],
        on_recorder_status: Callable[[], None],
    ) -> None:
        self.node, self.p = node, params
        self.joints = list(joints)
        self.effort_topics, self.effort_subscriptions = effort_topics, effort_subscriptions
        self.guard, self.state, self.clock, self.aux = guard, state, clock, list(aux)
        self.gate = StartGate(
            joints,
            effort_topics,
            Participants(tuple(joints), params["listeners"], params["wait_for_reference"]),
            params["trajectory_node"],
        )
        self.reference_start: list[float] | None = None
        self.start_pose_subscription: Subscription | None = node.create_subscription(
            JointState, START_POSE_TOPIC, self._on_reference_start, LATCHED_QOS
        )  # checked before step 0, then destroyed (not in the loop's wait set during the run)
        self.recorder_statuses: dict[str, dict[str, int]] = {}
        self.on_recorder_status = on_recorder_status
        self.recorder_subscription: Subscription | None = node.create_subscription(
            DiagnosticStatus,
            RECORDER_STATUS_TOPIC,
            self._on_recorder_status,
            RECORDER_STATUS_READER_QOS,
        )
        self.t_wait_start = time.monotonic()  # reset by begin()
        self.t_all_seen: float | None = None
        self.t_logged = 0.0

    def begin(self) -> None:
        """The plant is ready: the start-up timeout and ``discovery_s`` count from now."""
        self.t_wait_start = time.monotonic()

    def graph_view(self) -> GraphView:
        """What the start gate judges: endpoint counts as the plant sees them now."""
        clock_readers = self.node.get_subscriptions_info_by_topic(self.clock.topic_name)
        return GraphView(
            effort_publishers={
                j: sub.get_publisher_count() for j, sub in self.effort_subscriptions.items()
            },
            unsettled=self.guard.unsettled(),
            state_matched=self.state.get_subscription_count(),
            state_discovered=volatile_readers(self.node, self.state.topic_name),
            effort_listeners={
                t: self.node.count_subscribers(t) - 1 for t in self.effort_topics.values()
            },
            aux_matched={pub.topic_name: pub.get_subscription_count() for pub in self.aux},
            clock_reliable=sum(
                1 for i in clock_readers if i.qos_profile.reliability == ReliabilityPolicy.RELIABLE
            ),
            trajectory_on_clock=self.clock.get_subscription_count() >= 1
            and any(i.node_name == self.p["trajectory_node"] for i in clock_readers),
            start_pose=self.reference_start,
        )

    def judge(self, now: float, initial: Sequence[float]) -> StartVerdict:
        """Whether step 0 may go out at ``now`` (monotonic s), the plant starting at
        ``initial`` (rad): everyone connected for ``settle_s``, ``discovery_s`` passed, the
        start pose agreed; or why the run cannot start."""
        twin = twin_of(self.node)
        if twin:
            return StartVerdict(failure=f"[refused] {twin}", code=EXIT_CONFIG, announce=False)
        missing = self.gate.missing(self.graph_view())
        if missing:
            self.t_all_seen = None
            if now - self.t_wait_start > self.p["startup_timeout_s"]:
                return StartVerdict(
                    failure=f"start-up timeout after {self.p['startup_timeout_s']:g} s; "
                    f"missing: {', '.join(missing)}"
                )
            if now - self.t_logged >= LOG_EVERY_S:
                self.t_logged = now
                self.node.get_logger().info(f"waiting for: {', '.join(missing)}")
            return StartVerdict()
        if self.t_all_seen is None:
            self.t_all_seen = now
        if now - self.t_all_seen < self.p["settle_s"]:
            return StartVerdict()
        if now - self.t_wait_start < self.p["discovery_s"]:
            return StartVerdict()  # an older participant (a recorder started by hand) is found
        mismatch = start_pose_mismatch(
            self.joints,
            initial,
            self.reference_start if self.p["wait_for_reference"] else None,
            self.p["start_pose_tolerance_rad"],
            self.p["trajectory_node"],
        )
        if mismatch:
            return StartVerdict(failure=f"[refused] {mismatch}", code=EXIT_CONFIG)
        self.node.destroy_subscription(self.start_pose_subscription)
        self.start_pose_subscription = None
        return StartVerdict(ready=True)

    def recorders_waiting(self) -> list[str]:
        """What the recorders on the graph have not heard of step 0 yet (delta_ros.recording)."""
        recorders = sorted(
            {
                fully_qualified(info.node_namespace, info.node_name)
                for info in self.node.get_publishers_info_by_topic(RECORDER_STATUS_TOPIC)
            }
        )
        return recorders_waiting(
            recorders, self.recorder_statuses, lambda topic: self.node.count_publishers(topic) > 0
        )

    def log_recorders_waiting(self, waiting: Sequence[str], first: bool, now: float) -> None:
        """Log (throttled) that every joint answered step 0 but ``waiting`` is not heard yet."""
        if first or now - self.t_logged >= LOG_EVERY_S:
            self.t_logged = now
            self.node.get_logger().info(
                f"step 0 answered by every joint; waiting for: {', '.join(waiting)}"
            )

    def close(self) -> None:
        """Step 0 is over: the recorder status subscription leaves the loop's wait set."""
        if self.recorder_subscription is not None:
            self.node.destroy_subscription(self.recorder_subscription)
            self.recorder_subscription = None

    def _on_reference_start(self, msg: JointState) -> None:
        by_name = dict(zip(msg.name, msg.position))
        if all(j in by_name for j in self.joints):
            self.reference_start = [float(by_name[j]) for j in self.joints]

    def _on_recorder_status(self, msg: DiagnosticStatus) -> None:
        name, received = parse_status(msg)
        self.recorder_statuses[name] = received
        self.on_recorder_status()
