"""What the recorders must have heard before the run goes past step 0.

Each of the project's recorders tells the plant, on /recorder/status, how many messages it has
received per recorded topic (``delta_ros.recording`` carries it as a DiagnosticStatus). Before
step 0 is complete the plant waits for a status from every recorder on the graph, then until
each has received a message on every topic of ``STEP_ZERO_TOPICS`` that it records and that
has a publisher; meanwhile state 0 and its answers are re-sent. docs/stepping.md says why (a
volatile reader gets a reliable writer's messages only once the writer has matched it). Pure:
no rclpy.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

from delta_protocol.names import (
    CLOCK_TOPIC,
    DISTURBANCE_TOPIC,
    JOINTS,
    PLATFORM_POSE_TOPIC,
    PLATFORM_REFERENCE_TOPIC,
    RECORDER_STATUS_TOPIC,
    REFERENCE_TOPIC,
    STATE_TOPIC,
    effort_topic,
    eso_topic,
)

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
