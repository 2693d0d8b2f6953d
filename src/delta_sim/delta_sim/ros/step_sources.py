"""What advances the plant: the controllers' answers (lockstep) or the wall clock (realtime).

Both sources have one interface, fed by the plant node: ``command`` for each admitted, decoded
effort command, ``step_zero_heard`` once every joint has answered state 0 and every recorder
heard it, ``supervise`` from the plant's supervision timer. Lockstep integrates step k when
every joint has answered state k; realtime starts the wall clock at that moment and integrates
each period with the commands that had arrived by its start (``delta_protocol.realtime``).
Until step 0 is complete both supervise it alike: re-sends of state 0, the step timeout.
docs/stepping.md describes the protocol.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from delta_protocol.lockstep import RESEND
from delta_ros import tracepoints

PlantNode = Any
"""The plant node (``delta_sim.plant_node.PlantNode``) whose steps a source drives; not
imported, since that module imports this one."""


class StepSource:
    """The supervision both sources share until step 0 is complete (``PendingStep``)."""

    kind = ""  # how a timeout is named

    def __init__(self, plant: PlantNode) -> None:
        self.plant = plant
        self.pending = plant.pending

    def unexpected_stamp(self, joint: str, stamp_ns: int) -> None:
        """A command stamped other than the pending step: a repeat passes, a wrong stamp is
        named (the first in full, then counted)."""
        plant = self.plant
        kind, message = self.pending.answer(joint, math.nan, stamp_ns, plant.k)
        if kind != "wrong":
            return
        if self.pending.answers.by_joint[joint].wrong_total == 1:
            plant.get_logger().error(message)
        else:
            plant.get_logger().error(message, throttle_duration_sec=1.0)

    def supervise_pending(self, now: float) -> None:
        """The pending step: its timeout, and re-sends of state 0."""
        plant = self.plant
        if self.pending.held:
            plant.complete_step_zero()  # a recorder may have left the graph
            if not self.pending.held:
                return
        decision = self.pending.supervise(
            plant.k,
            now - plant.t_step_first,
            now - plant.t_step_published,
            plant.p["step_timeout_s"],
            plant.p["resend_after_s"],
            self.kind,
            plant.start_up.recorders_waiting,
        )
        if decision == RESEND:
            plant.publish_state(resend=True)
        elif decision:
            plant.fail(*decision)


class LockstepSource(StepSource):
    """Step k is integrated once every joint has answered state k."""

    kind = "lockstep timeout"

    def command(self, joint: str, effort: float, stamp_ns: int) -> None:
        """An admitted command of ``joint`` stamped ``stamp_ns``."""
        plant = self.plant
        if not plant.started:
            return
        if stamp_ns != plant.k * plant.period_ns:
            self.unexpected_stamp(joint, stamp_ns)
            return  # a repeat of an earlier step, or a wrong stamp
        if not math.isfinite(effort):
            plant.diagnostics.count(joint, effort, stamp_ns, plant.k)
        self.pending.answer(joint, effort, stamp_ns, plant.k)
        if self.pending.complete:
            if plant.k == 0:
                plant.complete_step_zero()
            else:
                self.complete()

    def step_zero_heard(self) -> None:
        self.complete()

    def complete(self) -> None:
        """Every joint has answered step k: integrate it and publish step k + 1."""
        plant = self.plant
        t0 = time.perf_counter()
        plant.split["wait"] += t0 - plant.t_wait_from
        plant.advance(np.array(self.pending.take()))
        plant.split["integrate"] += time.perf_counter() - t0
        plant.after_step()

    def supervise(self, now: float) -> None:
        self.supervise_pending(now)


class RealtimeSource(StepSource):
    """The wall clock advances the plant period by period, from the moment every joint has
    answered state 0; each period applies the newest admitted command answering a published
    state. In the lean loop it is the node's deadline (``due_ns``, ``on_due``); under the
    other executors a timer ticks it."""

    kind = "realtime start"

    def __init__(self, plant: PlantNode, spin_margin_ns: int) -> None:
        super().__init__(plant)
        self.spin_margin_ns = spin_margin_ns
        self.next = 1  # the next period boundary due: its state is integrated, held until then
        self.held: tuple[np.ndarray, np.ndarray] | None = None  # that state (``integrate``)
        self.timer = None

    def command(self, joint: str, effort: float, stamp_ns: int) -> None:
        plant = self.plant
        arrival_ns = time.monotonic_ns()
        if tracepoints.ON:
            tracepoints.record("taken", joint, stamp_ns, arrival_ns)
        rejected = plant.steps.arrive(joint, arrival_ns, effort, stamp_ns)
        if rejected:
            plant.get_logger().error(rejected)
        waiting = plant.aux.waiting and plant.steps.answered(plant.k)
        if waiting and (due_ns := self.due_ns()) is not None:
            # the period's answers are in: its auxiliaries, in the idle time left
            plant.split["publish_aux"] += plant.aux.flush(due_ns - self.spin_margin_ns)
        if not math.isfinite(effort):
            plant.diagnostics.count(joint, effort, stamp_ns, plant.k)
        if plant.started and not plant.clock_started:
            if stamp_ns != 0:
                self.unexpected_stamp(joint, stamp_ns)
            else:
                self.pending.answer(joint, effort, stamp_ns, 0)
                if self.pending.complete:
                    plant.complete_step_zero()

    def step_zero_heard(self) -> None:
        """Every joint has answered state 0: the wall clock starts now (t = 0)."""
        plant = self.plant
        plant.clock_started = True
        plant.t_run_start_ns = time.monotonic_ns()
        plant.t_run_start = plant.t_last_progress = plant.t_run_start_ns * 1e-9
        plant.watchdog.state_published(0, plant.t_run_start_ns)  # ages count from the start
        self.pending.clear()
        plant.get_logger().info(
            f"every joint answered state 0 "
            f"{(plant.t_run_start - plant.t_step_first) * 1e3:.1f} ms after its first "
            "publication; the realtime clock starts (t = 0)"
        )
        if plant.deadline is None:
            self.timer = plant.create_timer(plant.h, self.tick, clock=plant.wall_clock())
        self.integrate_ahead()  # period 0: the answers to state 0 are in

    def supervise(self, now: float) -> None:
        """Before the clock starts, as lockstep; then a joint silent for ``step_timeout_s``
        ends the run."""
        plant = self.plant
        if not plant.clock_started:
            self.supervise_pending(now)
            return
        timeout_s = plant.p["step_timeout_s"]
        silent = plant.steps.silent(now, plant.t_run_start, timeout_s)
        if silent:
            plant.fail(
                f"realtime: no effort for {timeout_s:g} s from: {', '.join(silent)}",
                reason="step_timeout",
            )

    def due_ns(self) -> int | None:
        """The start of the next period (monotonic ns), once running (lean loop deadline)."""
        plant = self.plant
        if not plant.clock_started or plant.finished:
            return None
        return plant.t_run_start_ns + self.next * plant.period_ns

    def on_due(self) -> None:
        self.tick()

    def tick(self) -> None:
        """Advance to the wall clock: at each period boundary that is due, the state integrated
        at the previous one becomes the plant's; the newest of them is published, then the
        period it starts is judged and integrated at once (its commands are those that had
        arrived by its start), and held until its end is due. States of boundaries the plant
        fell behind on are never seen, as samples a real bus drops."""
        plant = self.plant
        woke_ns = time.monotonic_ns()
        due = plant.steps.periods_due(woke_ns - plant.t_run_start_ns, plant.last_steps)
        if self.next > due or self.held is None:
            return  # not yet due, or the run ended at the last judgement
        while True:
            plant.commit(self.held)
            self.next += 1
            if self.next > due:
                break
            if not self.integrate_ahead(woke_ns):
                return
        plant.after_step()  # publishes the state, or ends the run at its last step
        if not plant.finished:
            self.integrate_ahead(woke_ns)

    def integrate_ahead(self, woke_ns: int | None = None) -> bool:
        """Judge period k, which starts at the boundary just reached, and integrate it: the
        state at its end is held until that boundary is due. ``woke_ns``: when the tick that
        reached it began (the period's lateness counts to it; None: now). False when the
        judgement ended the run (a stale command)."""
        plant = self.plant
        self.held = None
        k = plant.k
        start_ns = plant.t_run_start_ns + k * plant.period_ns
        outcome = plant.steps.period(k, start_ns, plant.h)
        if tracepoints.ON:
            tracepoints.record("period", k, start_ns, time.monotonic_ns())
        for error, line in outcome.events:
            (plant.get_logger().error if error else plant.get_logger().warn)(line)
        if outcome.stop:
            # a stale command of a controller that left the graph, or one held while a
            # stranger on its topic is identified: say so, not only that it went stale
            if not plant.supervise_departures():
                verdict = plant.admission.unidentified()
                plant.fail(*(verdict or (outcome.stop, outcome.exit_code, outcome.reason)))
            return False
        woke_ns = time.monotonic_ns() if woke_ns is None else woke_ns
        plant.timing.add_period(late_by_s=(woke_ns - start_ns) * 1e-9)
        plant.live.at_step(k, k * plant.period_ns)  # before period k
        self.held = plant.integrate(np.array(outcome.tau))
        return True
