"""Declaring node parameters from a table of specs, with descriptors, ranges and refusals.

Every parameter a node reads is declared here with a description (unit included), a range
(``floating_point_range`` / ``integer_range``, enforced by rclpy) or a set of choices, and
``read_only`` unless the spec is ``tunable`` (changed at runtime through delta_ros.live_params).
Values outside the range, an unknown choice, or an override for a parameter the node does not
declare are refused at start with a message naming the parameter.

Each call also announces the node's parameters (every one declared so far, with its value) on
:data:`PARAMETERS_TOPIC`, once: the recorder builds a run's record from these announcements
when nobody handed it one (delta_bag.run_record, docs/recording.md). The announcement is a
plain publisher of its own, so it goes out whether or not the node serves parameter services
(``ExecutionOptions.parameter_services``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterEvent
from rclpy.exceptions import InvalidParameterValueException, ParameterException
from rclpy.node import Node
from rclpy.qos import QoSProfile

from delta_protocol.names import (
    CONTROLLER_INTERFACE_PARAMETER,
    CONTROLLER_INTERFACE_VERSION,
    PARAMETERS_TOPIC,
)
from delta_ros.param_spec import ParameterError, ParamSpec
from delta_ros.qos import LATCHED_QOS

PARAMETERS_TYPE = "rcl_interfaces/msg/ParameterEvent"
"""Its type: ``node`` the announcing node's fully qualified name, ``new_parameters`` its
parameters, ``stamp`` the node's clock at the announcement."""
PARAMETERS_QOS: QoSProfile = LATCHED_QOS
"""Reliable, transient local, keep last 1 per writer: a recorder started later still gets each
node's latest announcement, for as long as that node lives."""
_ANNOUNCER = "_delta_parameters_announcer"  # the node attribute holding its publisher


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The rclpy descriptor of ``spec``: description, range (enforced by rclpy), read-only
    unless tunable."""
    result = ParameterDescriptor(
        name=spec.name, description=spec.description, read_only=not spec.tunable
    )
    if spec.low is not None and spec.high is not None and not isinstance(spec.default, bool):
        if isinstance(spec.default, int):
            result.integer_range = [
                IntegerRange(from_value=int(spec.low), to_value=int(spec.high), step=0)
            ]
        elif isinstance(spec.default, float):
            result.floating_point_range = [
                FloatingPointRange(from_value=float(spec.low), to_value=float(spec.high), step=0.0)
            ]
        result.additional_constraints = f"in [{spec.low}, {spec.high}]"
    if spec.choices:
        result.additional_constraints = f"one of {list(spec.choices)}"
    return result


def declare_parameters(
    node: Node, specs: Sequence[ParamSpec], defaults: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """Declare ``specs`` on ``node`` and return their values by name.

    ``defaults`` (the node's installed defaults, delta_ros.node_defaults) replace the specs'
    own defaults by name; each is checked against its spec as a value would be.

    Raises
    ------
    ParameterError
        An override names an undeclared parameter, or a value is out of range, of the wrong
        type or not one of the choices. The message names the parameter and what is accepted.
    """
    declared = {spec.name for spec in specs}
    allowed_extra = {"use_sim_time", "start_type_description_service"}
    unknown = sorted(set(node._parameter_overrides) - declared - allowed_extra)
    if unknown:
        raise ParameterError(
            f"unknown parameter(s) for {node.get_fully_qualified_name()}: "
            f"{unknown}; declared: {sorted(declared)}"
        )
    defaults = dict(defaults or {})
    stray = sorted(set(defaults) - declared, key=str)
    if stray:
        raise ParameterError(
            f"installed defaults of {node.get_fully_qualified_name()} name undeclared "
            f"parameter(s) {stray}; declared: {sorted(declared)}"
        )
    values: dict[str, Any] = {}
    for spec in specs:
        default = spec.check(defaults[spec.name]) if spec.name in defaults else spec.default
        try:
            parameter = node.declare_parameter(spec.name, default, descriptor(spec))
        except InvalidParameterValueException as error:
            raise ParameterError(
                f"parameter '{spec.name}' out of range: accepted "
                f"[{spec.low}, {spec.high}] ({error})"
            ) from None
        except (ParameterException, TypeError) as error:
            raise ParameterError(f"parameter '{spec.name}': {error}") from None
        value = parameter.value
        if spec.choices and value not in spec.choices:
            raise ParameterError(
                f"parameter '{spec.name}' must be one of {list(spec.choices)}, got {value!r}"
            )
        values[spec.name] = value
    announce_parameters(node)
    return values


def declare_interface_version(node: Node) -> None:
    """Declare the read-only ``controller_interface_version`` the plant speaks
    (docs/controller_interface.md)."""
    node.declare_parameter(
        CONTROLLER_INTERFACE_PARAMETER,
        CONTROLLER_INTERFACE_VERSION,
        ParameterDescriptor(
            description="version of the controller interface (docs/controller_interface.md)",
            read_only=True,
        ),
    )


def announce_parameters(node: Node) -> None:
    """Publish every parameter ``node`` has declared so far, with its value, on
    :data:`PARAMETERS_TOPIC` (one message; the node's publisher is created at its first call).
    ``declare_parameters`` calls it; a node that declares more later may call it again."""
    publisher = getattr(node, _ANNOUNCER, None)
    if publisher is None:
        publisher = node.create_publisher(ParameterEvent, PARAMETERS_TOPIC, PARAMETERS_QOS)
        setattr(node, _ANNOUNCER, publisher)
    parameters = node.get_parameters_by_prefix("")
    publisher.publish(
        ParameterEvent(
            stamp=node.get_clock().now().to_msg(),
            node=node.get_fully_qualified_name(),
            new_parameters=[parameters[name].to_parameter_msg() for name in sorted(parameters)],
        )
    )
