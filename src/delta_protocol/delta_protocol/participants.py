"""Who takes part in a run, as far as a node must know: the graph's own nodes, plus ``listeners``.

The graph's own nodes are fixed (the plant, the trajectory node, one controller per joint), so
each publisher knows whom to wait for among them. What it cannot know is how many further
nodes must hear every message from step 0: recorders, a test's probe. That is the run's one
handshake value, ``listeners``, the same on every node. Before its first message of the run, a
publisher waits until its topic has matched as many subscriptions as :class:`Participants` says:

==============================================  ===========================================
topic                                           matched readers wanted
==============================================  ===========================================
/joint_states, /joint_reference                 the controllers + ``listeners``
/jointN/effort_command                          the plant + ``listeners``
/jointN/eso_state, /platform_reference,         ``listeners``
/platform_pose, /plant/disturbance, /tf
/clock                                          ``listeners`` + the trajectory node
==============================================  ===========================================

A listener therefore subscribes to every topic of the graph, as a recorder does. Readers
nobody counted (a recorder started by hand) are waited for once discovered; the plant's
``discovery_s`` gives them time to be. Pure: no rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass

from delta_protocol.names import JOINTS


@dataclass(frozen=True)
class Participants:
    """The run's participants: the graph's own nodes for ``joints``, and ``listeners`` more.

    Parameters
    ----------
    joints
        The joints, one controller each.
    listeners
        Nodes besides the graph's own that must hear every message from step 0 (>= 0).
    trajectory_on_clock
        Whether the trajectory node ticks on /clock (the plant's ``wait_for_reference``).
    """

    joints: tuple[str, ...] = JOINTS
    listeners: int = 0
    trajectory_on_clock: bool = True

    def __post_init__(self) -> None:
        if self.listeners < 0:
            raise ValueError(f"participants: listeners = {self.listeners} must be >= 0")

    @property
    def controllers(self) -> int:
        """The graph's controllers: one per joint."""
        return len(self.joints)

    def state_readers(self) -> int:
        """Readers /joint_states (and /joint_reference) wait for: the controllers + listeners."""
        return self.controllers + self.listeners

    def effort_readers(self) -> int:
        """Readers a joint's effort topic waits for: the plant + listeners."""
        return 1 + self.listeners

    def clock_readers(self) -> int:
        """Readers /clock waits for: listeners, + the trajectory node when it ticks on it."""
        return self.listeners + int(self.trajectory_on_clock)

    def aux_readers(self) -> int:
        """Readers an auxiliary topic (eso_state, /platform_reference, /platform_pose,
        /plant/disturbance, /tf) waits for: the listeners."""
        return self.listeners


def shortfall(topic: str, matched: int, wanted: int, discovered: int = 0) -> str:
    """What ``topic``'s publisher still waits for, ``''`` once ``matched`` reaches both the
    ``wanted`` readers and the ``discovered`` ones nobody counted."""
    wanted = max(wanted, discovered)
    return "" if matched >= wanted else f"{topic} subscribers ({matched} of {wanted} matched)"
