"""Runtime parameter changes of a stepped node: checked when asked, applied at a step boundary,
recorded with the step.

Protocol (one instance per node, every call from the node's one spin thread):

1. A set request (``ros2 param set``, any parameter client) reaches rclpy, which refuses a
   read-only parameter, a wrong type and a value outside the descriptor's range itself (its
   reasons: "Trying to set a read-only parameter: ...", "Wrong parameter type, expected ...",
   "Parameter ... out of range ..."). Then ``on_set`` (an ``add_on_set_parameters_callback``)
   checks the node's parameters as they would be after the change with the node's ``check``
   (the same check as at start, plus what the node adds: for a controller, the stability of
   the nominal loop). A refusal returns ``SetParametersResult(successful=False, reason=...)``
   with a one-line reason and changes nothing; an accepted change is stored as *pending*: the
   parameter services report it at once, the loop does not use it yet. A request that sets
   every parameter to the value already in effect (or pending) is accepted as it is: nothing
   to check, stage, apply or log (``unchanged_sets`` counts them).
2. At the boundary of step k (before step k is computed: a controller before its update for
   the state stamped t_k, the lockstep plant before it publishes the state of t_k) the node
   calls ``at_step(k, t_k)``: the pending changes and then the schedule's entries for step k
   (delta_ros.schedule) are applied together through the node's ``apply``. A change accepted
   while step k-1 was being computed therefore takes effect at step k, and the step is
   recorded: a log line, and an ``rcl_interfaces/msg/ParameterEvent`` on ``/parameter_applied``
   stamped t_k (``node``: the node's name, ``changed_parameters``: what changed). The request
   itself is on ``/parameter_events`` as rclpy publishes it (stamped with the node's clock when
   it was accepted). Scheduled changes are also set on the node's parameters, so that
   ``ros2 param get`` shows them.

Lockstep stays deterministic: the offline closed loop reproduces a run by applying the same
changes at the steps ``/parameter_applied`` names (delta_bringup.compose.run_offline).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from rcl_interfaces.msg import ParameterEvent, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from delta_protocol.names import APPLIED_TOPIC
from delta_ros.param_spec import ParameterError, ParamSpec
from delta_ros.schedule import Schedule, coerce_value
from delta_ros.stamps import stamp_from_ns

__all__ = ["APPLIED_TOPIC", "APPLIED_QOS", "LiveParameters"]

APPLIED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    # a recorder that matched late still gets the changes applied before it
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _plain(value: Any) -> Any:
    """A parameter value as plain Python (rclpy hands arrays over as array.array)."""
    if isinstance(value, (list, tuple)) or type(value).__name__ == "array":
        return list(value)
    return value


class LiveParameters:
    """Checks, stages and applies one node's runtime parameter changes (module docstring).

    Parameters
    ----------
    node : Node
        The node; its parameters must already be declared.
    specs : sequence of ParamSpec
        The parameters ``check`` and ``apply`` work on (the node's table); only the tunable ones
        are handled here, any other name (``use_sim_time``) is left to rclpy.
    values : mapping
        Their values in effect now, by name.
    check : callable values -> staged
        Gets every value of ``specs`` as it would be after a change; returns what ``apply``
        needs (e.g. the core's new parameter object) or raises ValueError with a one-line
        reason.
    apply : callable (staged, changes) -> None
        Puts ``staged`` into effect; called at a step boundary only, never raises for a staged
        object that ``check`` returned.
    schedule : Schedule, optional
        Changes to apply at given steps (delta_ros.schedule.parse_schedule); checked here, in
        step order, as if applied.

    Raises
    ------
    ParameterError
        A scheduled change that ``check`` refuses (at construction, i.e. at the node's start).
    """

    def __init__(
        self,
        node: Node,
        specs: Sequence[ParamSpec],
        values: Mapping[str, Any],
        check: Callable[[dict[str, Any]], Any],
        apply: Callable[[Any, dict[str, Any]], None],
        schedule: Schedule | None = None,
    ) -> None:
        self.node = node
        self.specs = {spec.name: spec for spec in specs}
        self.values = {spec.name: values[spec.name] for spec in specs}
        self.check = check
        self.apply = apply
        self.schedule: Schedule = dict(sorted((schedule or {}).items()))
        self.pending: dict[str, Any] = {}
        self.staged: Any = None
        self.applied: list[tuple[int, dict[str, Any]]] = []  # (step, changes), in order
        self._steps = list(self.schedule)  # scheduled steps still to come, ascending
        self._internal = False
        self.unchanged_sets = 0  # accepted requests that set a parameter to its value
        self._check_schedule()
        self.name = node.get_fully_qualified_name()
        self.publisher = node.create_publisher(ParameterEvent, APPLIED_TOPIC, APPLIED_QOS)
        self.event = ParameterEvent(node=self.name)
        node.add_on_set_parameters_callback(self.on_set)

    def _check_schedule(self) -> None:
        values = dict(self.values)
        for step, changes in self.schedule.items():
            values.update(changes)
            try:
                self.check(dict(values))
            except (ValueError, TypeError, ArithmeticError) as error:
                raise ParameterError(
                    f"parameter_schedule: the change at step {step} ({_describe(changes)}) is "
                    f"refused: {_one_line(error)}"
                ) from None

    # -- requests ------------------------------------------------------------------------
    def on_set(self, parameters: list[Parameter]) -> SetParametersResult:
        """rclpy's on-set callback: check the change, stage it, or refuse it with a reason."""
        if self._internal:
            return SetParametersResult(successful=True)
        try:
            changes = {}
            for parameter in parameters:
                spec = self.specs.get(parameter.name)
                if spec is None:
                    continue  # not a parameter of the node's table (use_sim_time): rclpy's
                if not spec.tunable:
                    return SetParametersResult(
                        successful=False,
                        reason=f"Trying to set a read-only parameter: {parameter.name}.",
                    )
                changes[parameter.name] = coerce_value(spec, _plain(parameter.value))
            if not changes:
                return SetParametersResult(successful=True)
            effective = {**self.values, **self.pending}
            if all(_same(effective.get(name), value) for name, value in changes.items()):
                # a set to the value already in effect (or pending): nothing to check, stage or
                # log; cheap, so that a flood of them costs the loop little (delta_ros.lean_spin)
                self.unchanged_sets += 1
                return SetParametersResult(successful=True)
            staged = self.check({**self.values, **self.pending, **changes})
        except (ValueError, TypeError, ArithmeticError) as error:
            reason = _one_line(error)
            self.node.get_logger().warning(f"parameter change refused: {reason}")
            return SetParametersResult(successful=False, reason=reason)
        self.pending.update(changes)
        self.staged = staged
        self.node.get_logger().info(
            f"parameter change accepted: {_describe(changes)}; takes effect at the next step"
        )
        return SetParametersResult(successful=True)

    # -- the step boundary ---------------------------------------------------------------
    def at_step(self, step: int, stamp_ns: int) -> bool:
        """Apply what is due before step ``step`` (stamped ``stamp_ns``) is computed: the
        pending changes, then the schedule's entries up to this step. True if anything changed.
        """
        due = bool(self._steps) and self._steps[0] <= step
        if not self.pending and not due:
            return False
        changes = dict(self.pending)
        live = bool(changes)
        staged = self.staged
        self.pending.clear()
        self.staged = None
        scheduled: dict[str, Any] = {}
        while self._steps and self._steps[0] <= step:
            scheduled.update(self.schedule.pop(self._steps.pop(0)))
        if scheduled:
            try:
                staged = self.check({**self.values, **changes, **scheduled})
            except (ValueError, TypeError, ArithmeticError) as error:
                # only possible after a live change the schedule did not foresee
                self.node.get_logger().error(
                    f"scheduled change at step {step} ({_describe(scheduled)}) skipped: "
                    f"{_one_line(error)}"
                )
                scheduled = {}
            else:
                changes.update(scheduled)
                self._internal = True
                try:
                    self.node.set_parameters(
                        [Parameter(name, value=value) for name, value in scheduled.items()]
                    )
                finally:
                    self._internal = False
        if not changes:
            return False
        self.apply(staged, changes)
        self.values.update(changes)
        self.applied.append((step, dict(changes)))
        self.event.stamp = stamp_from_ns(stamp_ns)
        self.event.changed_parameters = [
            Parameter(name, value=value).to_parameter_msg() for name, value in changes.items()
        ]
        self.publisher.publish(self.event)
        kind = ("live and scheduled" if live else "scheduled") if scheduled else "live"
        self.node.get_logger().info(
            f"parameters applied at step {step} (t = {stamp_ns * 1e-9:.6f} s, {kind}): "
            f"{_describe(changes)}"
        )
        return True


def _same(current: Any, requested: Any) -> bool:
    """Whether ``requested`` is exactly the value in effect (same type, same value)."""
    return type(current) is type(requested) and current == requested


def _describe(changes: Mapping[str, Any]) -> str:
    def text(value: Any) -> str:
        if isinstance(value, float) and math.isfinite(value):
            return f"{value:g}"
        return repr(value)

    return ", ".join(f"{name} = {text(value)}" for name, value in changes.items())
