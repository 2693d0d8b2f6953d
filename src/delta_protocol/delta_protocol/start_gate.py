"""The start gate: who must be connected before the plant publishes step 0.

Step 0 goes out only when it cannot be missed. The plant's adapter looks at the graph
(``GraphView``: matched and discovered endpoint counts, the trajectory's start pose) and asks
the gate what is missing; step 0 goes out once nothing is, ``settle_s`` later and no earlier
than ``discovery_s`` after the plant's start. Wanted, with ``listeners`` the run's listeners
(``delta_protocol.participants``):

- every /jointN/effort_command has a matched publisher, identified by admission;
- /joint_states has matched the three controllers plus ``listeners`` and every volatile
  reader already discovered (a recorder started by hand, which nothing counts);
- every effort topic has ``listeners`` subscribers besides the plant (a recorder must hear
  each controller's first answer);
- /platform_pose, /plant/disturbance, /tf (when on) have matched ``listeners``, /clock that
  plus the trajectory node, whose /clock subscription is reliable (rclpy's time source
  subscribes best effort and must not count as a listener);
- with ``wait_for_reference``, the trajectory node on /clock and its start pose received.

Pure: no rclpy.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from delta_protocol.names import CLOCK_TOPIC
from delta_protocol.participants import Participants


@dataclass(frozen=True)
class GraphView:
    """What the plant sees of the graph at one moment (counts of endpoints)."""

    effort_publishers: Mapping[str, int]  # joint -> matched publishers of its effort topic
    unsettled: Sequence[str]  # effort topics whose publishers admission has not identified
    state_matched: int  # /joint_states subscriptions matched
    state_discovered: int  # volatile /joint_states readers discovered
    effort_listeners: Mapping[str, int]  # effort topic -> subscribers besides the plant
    aux_matched: Mapping[str, int]  # /platform_pose, /plant/disturbance, /clock, /tf -> matched
    clock_reliable: int  # reliable /clock subscriptions discovered
    trajectory_on_clock: bool  # the trajectory node's /clock subscription is matched
    start_pose: Sequence[float] | None  # /trajectory/start_pose, once received


@dataclass(frozen=True)
class StartGate:
    """Who must be connected before step 0 (module docstring)."""

    joints: Sequence[str]
    effort_topics: Mapping[str, str]  # joint -> topic
    participants: Participants = Participants()  # trajectory_on_clock: wait for the reference
    trajectory_node: str = "trajectory"

    @property
    def wait_for_reference(self) -> bool:
        """Whether the trajectory node (on /clock, its start pose) is waited for."""
        return self.participants.trajectory_on_clock

    def missing(self, view: GraphView) -> list[str]:
        """Who is not connected yet, one phrase each ([] once step 0 may go out)."""
        missing = [
            f"{joint} (no matched publisher on {self.effort_topics[joint]})"
            for joint in self.joints
            if view.effort_publishers[joint] < 1
        ]
        missing += [f"{topic} (publishers not yet identified)" for topic in view.unsettled]
        who = self.participants
        wanted = who.state_readers()
        if view.state_matched < wanted:
            missing.append(f"/joint_states subscribers ({view.state_matched} of {wanted} matched)")
        if view.state_matched < view.state_discovered:
            missing.append(
                f"/joint_states subscribers ({view.state_matched} of {view.state_discovered} "
                "discovered matched)"
            )
        besides = who.effort_readers() - 1  # the plant is one of them
        for topic in self.effort_topics.values():
            have = view.effort_listeners[topic]
            if have < besides:
                missing.append(
                    f"{topic} subscribers besides the plant ({have} of {besides} discovered)"
                )
        for topic, have in view.aux_matched.items():
            wanted = who.clock_readers() if topic == CLOCK_TOPIC else who.aux_readers()
            if have < wanted:
                missing.append(f"{topic} subscribers ({have} of {wanted} matched)")
        wanted = who.clock_readers()
        if view.clock_reliable < wanted:
            missing.append(
                f"/clock reliable subscribers ({view.clock_reliable} of {wanted} discovered)"
            )
        if self.wait_for_reference and not view.trajectory_on_clock:
            missing.append(f"{self.trajectory_node} (no matched /clock subscription yet)")
        if self.wait_for_reference and view.start_pose is None:
            missing.append("the trajectory's start pose (/trajectory/start_pose)")
        return missing


def start_pose_mismatch(
    joints: Sequence[str],
    initial: Sequence[float],
    reference: Sequence[float] | None,
    tolerance_rad: float,
    trajectory_node: str = "trajectory",
) -> str | None:
    """Why the plant's ``initial_positions_rad`` contradicts the trajectory's start pose
    ``reference`` (rad, per joint) by more than ``tolerance_rad``, or None."""
    if reference is None:
        return None
    off = [abs(a - b) for a, b in zip(initial, reference)]
    worst = max(range(len(off)), key=off.__getitem__)
    if off[worst] <= tolerance_rad:
        return None
    wanted = ", ".join(repr(v) for v in reference)
    return (
        f"parameter 'initial_positions_rad' = {[float(v) for v in initial]} does not match "
        f"the start pose of {trajectory_node}'s reference (/trajectory/start_pose: "
        f"[{wanted}]): {joints[worst]} is {off[worst]:.6g} rad off (tolerance "
        f"start_pose_tolerance_rad = {tolerance_rad:g} rad); start "
        f"the plant with -p initial_positions_rad:='[{wanted}]', or the trajectory node "
        "with the trajectory this start pose belongs to"
    )
