"""The plant's check of the commands it applies: non-finite efforts counted per joint, logged
with their step, and reported on /diagnostics (diagnostic_msgs/DiagnosticArray), a recorded
verdict: a run that received one is invalid."""

from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from delta_protocol.names import DIAGNOSTICS_TOPIC
from delta_ros.qos import CONTROL_QOS
from delta_ros.stamps import stamp_from_ns


class CommandDiagnostics:
    """Counts non-finite commands of ``joints`` and publishes /diagnostics."""

    def __init__(self, node: Node, joints: tuple[str, ...], period_ns: int) -> None:
        self.logger = node.get_logger()
        self.period_ns = period_ns
        self.non_finite = {j: 0 for j in joints}
        self.first_step: int | None = None
        self.t_published = 0.0
        self.publisher = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, CONTROL_QOS)

    @property
    def total(self) -> int:
        return sum(self.non_finite.values())

    def summary(self) -> str:
        counts = ", ".join(f"{j}: {n}" for j, n in self.non_finite.items())
        return f"{counts}; first at step {self.first_step}"

    def count(self, joint: str, effort: float, stamp_ns: int, step_now: int) -> None:
        """A non-finite command of ``joint`` stamped ``stamp_ns``: count, log, report."""
        self.non_finite[joint] += 1
        step = stamp_ns // self.period_ns
        if self.first_step is None:
            self.first_step = step
        if self.non_finite[joint] == 1:
            self.logger.error(
                f"{joint}: non-finite effort {effort} for step {step} "
                f"(t = {step * self.period_ns * 1e-9:.3f} s), applied as 0 N m; the run is invalid"
            )
            self.publish(step_now)
        else:
            self.logger.error(
                f"{joint}: {self.non_finite[joint]} non-finite efforts so far (step {step})",
                throttle_duration_sec=1.0,
            )

    def publish_due(self, step_now: int, period_s: float = 1.0) -> None:
        """Publish again if there is something to report and ``period_s`` has passed."""
        if self.total and time.monotonic() - self.t_published >= period_s:
            self.publish(step_now)

    def publish(self, step_now: int) -> None:
        """/diagnostics: the command check, OK or ERROR with the counts."""
        self.t_published = time.monotonic()
        bad = self.total
        status = DiagnosticStatus(
            level=DiagnosticStatus.ERROR if bad else DiagnosticStatus.OK,
            name="plant: effort commands",
            hardware_id="delta_sim",
            message=(f"{bad} non-finite effort command(s): run invalid" if bad else "all finite"),
            values=[
                KeyValue(key=f"{j} non-finite", value=str(n)) for j, n in self.non_finite.items()
            ]
            + [
                KeyValue(key="first non-finite step", value=str(self.first_step)),
                KeyValue(key="run valid", value="false" if bad else "true"),
            ],
        )
        array = DiagnosticArray(status=[status])
        array.header.stamp = stamp_from_ns(step_now * self.period_ns)
        self.publisher.publish(array)
