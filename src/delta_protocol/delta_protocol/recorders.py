"""What the recorders tell the plant, and when a recorder closes its bag. Pure: no rclpy.

Each of the project's recorders tells the plant, on /recorder/status, how many messages it has
received per recorded topic (``delta_ros.recording`` carries it as a DiagnosticStatus);
:class:`RecorderStatus` counts them and says when a status must go out. Before step 0 is
complete the plant waits for a status from every recorder on the graph, then until each has
received a message on every topic of ``STEP_ZERO_TOPICS`` that it records and that has a
publisher (:func:`recorders_waiting`); meanwhile state 0 and its answers are re-sent.
docs/stepping.md says why (a volatile reader gets a reliable writer's messages only once the
writer has matched it).

:class:`RecordingEnd` is the recorder's side of /plant/run_end: after the announcement it
records until no other node publishes on its topics, or a grace period at most (after the
announcement and after the newest state recorded); a stop that
comes before the announcement, while the plant is still on the graph, waits for it as long.
``PROJECT_TOPICS`` is what a recorder records by default. ``delta_bag.recorder_node`` is the
adapter; docs/recording.md gives the rules.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping

from delta_protocol.names import (
    APPLIED_TOPIC,
    CLOCK_TOPIC,
    DIAGNOSTICS_TOPIC,
    DISTURBANCE_TOPIC,
    JOINTS,
    PARAMETER_EVENTS_TOPIC,
    PARAMETERS_TOPIC,
    PLATFORM_POSE_TOPIC,
    PLATFORM_REFERENCE_TOPIC,
    RECORDER_STATUS_TOPIC,
    REFERENCE_TOPIC,
    ROBOT_DESCRIPTION_TOPIC,
    ROBOT_MARKERS_TOPIC,
    RUN_END_TOPIC,
    STATE_TOPIC,
    TF_STATIC_TOPIC,
    TF_TOPIC,
    effort_topic,
    eso_topic,
)
from delta_protocol.run_end import RUN_END_TYPE, RunEnd

STEP_ZERO_TOPICS = (
    CLOCK_TOPIC,
    STATE_TOPIC,
    DISTURBANCE_TOPIC,
    PLATFORM_POSE_TOPIC,
    REFERENCE_TOPIC,
    PLATFORM_REFERENCE_TOPIC,
    *(effort_topic(j) for j in JOINTS),
    *(eso_topic(j) for j in JOINTS),
)
"""The topics that carry a message of step 0 (and of every step, or every ``aux_decimation``-th
one), and that are published again when state 0 is."""


_JOINT_STATE = "sensor_msgs/msg/JointState"
_POINT = "geometry_msgs/msg/PointStamped"
_PARAMETER_EVENT = "rcl_interfaces/msg/ParameterEvent"

PROJECT_TOPICS: dict[str, str] = {
    CLOCK_TOPIC: "rosgraph_msgs/msg/Clock",
    STATE_TOPIC: _JOINT_STATE,
    REFERENCE_TOPIC: "trajectory_msgs/msg/JointTrajectory",
    PLATFORM_REFERENCE_TOPIC: _POINT,
    **{effort_topic(j): _JOINT_STATE for j in JOINTS},
    **{eso_topic(j): _JOINT_STATE for j in JOINTS},
    DISTURBANCE_TOPIC: _JOINT_STATE,
    PLATFORM_POSE_TOPIC: _POINT,
    ROBOT_MARKERS_TOPIC: "visualization_msgs/msg/MarkerArray",
    ROBOT_DESCRIPTION_TOPIC: "std_msgs/msg/String",
    TF_STATIC_TOPIC: "tf2_msgs/msg/TFMessage",
    TF_TOPIC: "tf2_msgs/msg/TFMessage",
    DIAGNOSTICS_TOPIC: "diagnostic_msgs/msg/DiagnosticArray",
    PARAMETER_EVENTS_TOPIC: _PARAMETER_EVENT,
    APPLIED_TOPIC: _PARAMETER_EVENT,
    RUN_END_TOPIC: RUN_END_TYPE,
    PARAMETERS_TOPIC: _PARAMETER_EVENT,
}
"""Every topic of docs/model.md's topic table and its type (what the recorder records by
default), with the plant's verdict on the commands (/diagnostics) and the parameter changes:
accepted (/parameter_events) and applied, stamped with the step they took effect at
(/parameter_applied, delta_ros.live_params), the plant's end-of-run announcement
(/plant/run_end, delta_ros.run_end) and the nodes' parameters (/run/parameters,
delta_ros.params)."""

LATCHED_TOPICS = frozenset(
    {RUN_END_TOPIC, PARAMETERS_TOPIC, ROBOT_DESCRIPTION_TOPIC, TF_STATIC_TOPIC}
)
"""Project topics published with delta_ros.qos.LATCHED_QOS (transient local): a recorder's
subscriptions to them start transient local."""


def recorders_waiting(
    recorders: list[str],
    statuses: Mapping[str, Mapping[str, int]],
    has_publisher: Callable[[str], bool],
) -> list[str]:
    """What the ``recorders`` on the graph have not heard yet, one string per recorder.

    ``statuses``: the latest status of each recorder that sent one; ``has_publisher(topic)``:
    whether the topic has a publisher on the graph. A recorder waits for a status, then for a
    first message on each topic of ``STEP_ZERO_TOPICS`` it records that has a publisher.
    """
    waiting = []
    for name in recorders:
        status = statuses.get(name)
        if status is None:
            waiting.append(f"recorder {name} (no status on {RECORDER_STATUS_TOPIC} yet)")
            continue
        silent = [
            topic
            for topic in STEP_ZERO_TOPICS
            if status.get(topic, 1) == 0 and has_publisher(topic)
        ]
        if silent:
            waiting.append(f"recorder {name} (nothing received yet on {', '.join(silent)})")
    return waiting


class RecorderStatus:
    """The messages one recorder has received per recorded topic, and when it must say so.

    A status goes out at start, and after each batch of messages (one wake of the recorder's
    loop) in which a topic received its first message: the moments the plant's
    :func:`recorders_waiting` can change its answer. Later messages need no status.

    Parameters
    ----------
    topics
        The recorded topics, in the order the status lists them.
    """

    def __init__(self, topics: Iterable[str]) -> None:
        self.received: dict[str, int] = dict.fromkeys(topics, 0)
        self._due = True  # the status at start

    def count(self, topic: str, messages: int = 1) -> None:
        """``messages`` more were received on the recorded ``topic``."""
        before = self.received[topic]
        self.received[topic] = before + messages
        if before == 0 and messages > 0:
            self._due = True

    def heard(self, topic: str) -> bool:
        """Whether a message was received on ``topic`` (False for a topic not recorded)."""
        return self.received.get(topic, 0) > 0

    def to_publish(self) -> dict[str, int] | None:
        """The status to publish now (topic -> messages received), or None: nothing new to
        tell since the last one. Once returned, a status is not due again until a topic
        receives its first message."""
        if not self._due:
            return None
        self._due = False
        return dict(self.received)


class RecordingEnd:
    """When a recorder that follows /plant/run_end closes its bag.

    Parameters
    ----------
    grace_s
        How long, at most, the recorder records on after the announcement, or after the newest
        state that came in since (a recorder that lagged still receives the run's last steps),
        or waits for the announcement after a stop [s].
    stay_after_run
        Record on after the announcement until stopped.

    started_ns
        When the recorder started, on the clock of the DDS source timestamps (wall time) [ns].

    Times are a monotonic clock's [s], given by the caller. Only the run's own plant's
    announcement is followed: the plant announces once, after it published the state of its
    last step, so an announcement published before the recorder started (a second graph's,
    latched) or before the first state recorded, or one that ends before the last state
    recorded, is another plant's (:meth:`foreign`): recorded, not followed.
    """

    def __init__(self, grace_s: float, stay_after_run: bool, started_ns: int = 0) -> None:
        self.grace_s = grace_s
        self.stay_after_run = stay_after_run
        self.started_ns = started_ns
        self.run_end: RunEnd | None = None  # the announcement, once received
        self.arrived_s = 0.0  # when it arrived
        self.first_state_published_ns: int | None = None  # source timestamp of the first state
        self.last_state_ns: int | None = None  # stamp of the newest state recorded
        self.last_state_s = 0.0  # when it was recorded

    def state(self, stamp_ns: int | None, published_ns: int, now_s: float) -> None:
        """A /joint_states message stamped ``stamp_ns``, published at ``published_ns`` (its
        source timestamp), was recorded at ``now_s``."""
        if self.first_state_published_ns is None:
            self.first_state_published_ns = published_ns
        if stamp_ns is not None and (self.last_state_ns is None or stamp_ns > self.last_state_ns):
            self.last_state_ns = stamp_ns
            self.last_state_s = now_s

    def foreign(self, end: RunEnd, published_ns: int) -> str:
        """Why the announcement ``end`` published at ``published_ns`` is another plant's, or
        ``''`` when it can be this run's."""
        if published_ns and published_ns < self.started_ns:
            return "published before this recorder started"
        first = self.first_state_published_ns
        if published_ns and first is not None and published_ns < first:
            return "published before the first state recorded"
        last = self.last_state_ns
        if last is not None and end.sim_time_s < last * 1e-9 - 1e-6:
            return f"ends at t = {end.sim_time_s:.3f} s, before the last state recorded"
        return ""

    @property
    def ended(self) -> bool:
        """Whether the announcement arrived."""
        return self.run_end is not None

    def announced(self, end: RunEnd, now_s: float, published_ns: int = 0) -> str:
        """The announcement ``end``, published at ``published_ns`` (0: unknown), arrived at
        ``now_s``: keep it and start the grace period, unless it is another plant's (only the
        first is kept: a repeat changes nothing). Returns the line to log."""
        if why := self.foreign(end, published_ns):
            return (
                f"another plant's /plant/run_end ({why}): recorded, not followed: {end.summary()}"
            )
        if self.run_end is None:
            self.run_end = end
            self.arrived_s = now_s
        then = (
            "recording on (stay_after_run is true)"
            if self.stay_after_run
            else "closing the bag once the other nodes have left"
        )
        return f"the run ended: {end.summary()}; {then}"

    def over(self, now_s: float, others_publish: Callable[[], bool]) -> bool:
        """Whether to close the bag at ``now_s``: after the announcement (never with
        ``stay_after_run``), once ``grace_s`` passed since it and since the newest state
        recorded, or else once ``others_publish()`` (a node besides the recorder publishes on a
        recorded topic) is False. ``others_publish`` is asked only within the grace period.

        The plant publishes its last state before it announces, so a recorder that keeps up has
        its newest state before the announcement and closes ``grace_s`` after it at most. One
        that fell behind (starved of CPU by a realtime run) is still receiving the run's last
        steps from the publishers' histories: each newer state keeps the bag open for another
        ``grace_s``, as long as the publishers are there."""
        if self.run_end is None or self.stay_after_run:
            return False
        if now_s - max(self.arrived_s, self.last_state_s) >= self.grace_s:
            return True
        return not others_publish()

    def waits_after_stop(self, plant_on_graph: Callable[[], bool]) -> bool:
        """A stop came (SIGINT, SIGTERM): whether to record on until the announcement, which
        has not arrived while ``plant_on_graph()`` (asked only then) says the plant is still
        there. A terminal's Ctrl-C reaches every process of ``ros2 launch`` at once; the bag
        should still say how the run ended."""
        return self.run_end is None and plant_on_graph()

    def stop_wait_over(
        self, now_s: float, stopped_s: float, plant_on_graph: Callable[[], bool]
    ) -> bool:
        """After a stop at ``stopped_s`` that :meth:`waits_after_stop`: whether the wait is over
        at ``now_s``: the announcement arrived, ``grace_s`` passed, or the plant left."""
        return self.run_end is not None or now_s > stopped_s + self.grace_s or not plant_on_graph()
