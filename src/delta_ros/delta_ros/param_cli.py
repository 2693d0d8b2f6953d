"""``ros2 run delta_ros param``: ``ros2 param`` for the embedded set-up (no ros2cli there).

    param list NODE
    param get NODE NAME
    param set NODE NAME VALUE        (VALUE read as YAML, as ``ros2 param set`` reads it)
    param describe NODE NAME
    param dump NODE                  (YAML in ros__parameters form, as ``ros2 param dump``)

Talks to the node's parameter services (rcl_interfaces) through rclpy's AsyncParameterClient,
on this shell's ROS_DOMAIN_ID. Prints what ``ros2 param`` prints (a refused ``set`` prints the
node's reason; ``get`` of a parameter the node does not declare: ``Parameter not set`` on stderr
and exit code 1; of one declared without a value: ``Parameter not set.`` and exit code 0, as
Jazzy's ros2param does); exit code 0, 1 when the node refused or answered nothing, 2 on bad
usage.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

import rclpy
import yaml
from rcl_interfaces.msg import ParameterType
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.utilities import remove_ros_args

TYPE_NAMES = {
    ParameterType.PARAMETER_BOOL: "boolean",
    ParameterType.PARAMETER_INTEGER: "integer",
    ParameterType.PARAMETER_DOUBLE: "double",
    ParameterType.PARAMETER_STRING: "string",
    ParameterType.PARAMETER_BYTE_ARRAY: "byte array",
    ParameterType.PARAMETER_BOOL_ARRAY: "boolean array",
    ParameterType.PARAMETER_INTEGER_ARRAY: "integer array",
    ParameterType.PARAMETER_DOUBLE_ARRAY: "double array",
    ParameterType.PARAMETER_STRING_ARRAY: "string array",
}


GET_LABELS = {
    ParameterType.PARAMETER_BOOL: "Boolean value is:",
    ParameterType.PARAMETER_INTEGER: "Integer value is:",
    ParameterType.PARAMETER_DOUBLE: "Double value is:",
    ParameterType.PARAMETER_STRING: "String value is:",
    ParameterType.PARAMETER_BYTE_ARRAY: "Byte values are:",
    ParameterType.PARAMETER_BOOL_ARRAY: "Boolean values are:",
    ParameterType.PARAMETER_INTEGER_ARRAY: "Integer values are:",
    ParameterType.PARAMETER_DOUBLE_ARRAY: "Double values are:",
    ParameterType.PARAMETER_STRING_ARRAY: "String values are:",
}
"""What ``ros2 param get`` prints before a value of each type (Jazzy's ros2param)."""


class Failed(Exception):
    """The node refused, or did not answer in time."""


def parse_value(text: str) -> Any:
    """A command-line value as ``ros2 param set`` reads it (YAML: 41 is an integer, 41.0 a
    double, true a boolean, [1.0, 2.0] a list of doubles, anything else a string)."""
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    if value is None or isinstance(value, dict):
        return text
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ros2 param", description="ros2 param for the embedded set-up (list, get, set, ...)"
    )
    parser.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for a node")
    sub = parser.add_subparsers(dest="verb", required=True)
    for verb in ("list", "dump"):
        sub.add_parser(verb).add_argument("node")
    for verb in ("get", "describe"):
        p = sub.add_parser(verb)
        p.add_argument("node")
        p.add_argument("name")
        if verb == "get":
            p.add_argument("--hide-type", action="store_true", help="print the value alone")
    p = sub.add_parser("set")
    p.add_argument("node")
    p.add_argument("name")
    p.add_argument("value")
    return parser


class Session:
    """One client node and a parameter client of the target node."""

    def __init__(self, target: str, timeout_s: float) -> None:
        self.node = Node("delta_param_client", start_parameter_services=False)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.timeout_s = timeout_s
        self.target = target if target.startswith("/") else f"/{target}"
        self.client = AsyncParameterClient(self.node, self.target)
        if not self.client.wait_for_services(timeout_s):
            raise Failed(f"no parameter services of node {self.target} (is it running?)")

    def call(self, future) -> Any:
        self.executor.spin_until_future_complete(future, timeout_sec=self.timeout_s)
        if not future.done():
            raise Failed(f"{self.target} did not answer within {self.timeout_s:g} s")
        return future.result()

    def names(self) -> list[str]:
        return sorted(self.call(self.client.list_parameters()).result.names)

    def values(self, names: Sequence[str]) -> dict[str, Any]:
        response = self.call(self.client.get_parameters(list(names)))
        return {n: v for n, v in zip(names, response.values)}

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()


def run(args: argparse.Namespace, out=sys.stdout, session_class=Session) -> int:
    """Carry out ``args`` (``build_parser``) with a ``session_class(node, timeout_s)``;
    raises Failed for what ``ros2 param`` reports as an error (exit code 1)."""
    session = session_class(args.node, args.timeout)
    try:
        if args.verb == "list":
            print(f"{session.target}:", file=out)
            for name in session.names():
                print(f"  {name}", file=out)
        elif args.verb == "get":
            values = session.values([args.name])
            if args.name not in values:  # not declared: the node answers no value at all
                raise Failed("Parameter not set")
            value = values[args.name]
            if value.type == ParameterType.PARAMETER_NOT_SET:  # declared, without a value
                print("Parameter not set." if not args.hide_type else "None", file=out)
            elif value.type not in GET_LABELS:
                raise Failed(f"Unknown parameter type '{value.type}'")
            elif args.hide_type:
                print(parameter_value_to_python(value), file=out)
            else:
                print(GET_LABELS[value.type], parameter_value_to_python(value), file=out)
        elif args.verb == "set":
            parameter = Parameter(args.name, value=parse_value(args.value))
            result = session.call(session.client.set_parameters([parameter])).results[0]
            if not result.successful:
                raise Failed(
                    "Setting parameter failed" + (f": {result.reason}" if result.reason else "")
                )
            print("Set parameter successful", file=out)
        elif args.verb == "describe":
            response = session.call(session.client.describe_parameters([args.name]))
            if not response.descriptors:
                raise Failed(f"Parameter not declared: {args.name}")
            d = response.descriptors[0]
            print(f"Parameter name: {d.name}", file=out)
            print(f"  Type: {TYPE_NAMES.get(d.type, d.type)}", file=out)
            print(f"  Description: {d.description}", file=out)
            print("  Constraints:", file=out)
            if d.read_only:
                print("    Read only: true", file=out)
            for r in d.floating_point_range:
                print(f"    Min value: {r.from_value}\n    Max value: {r.to_value}", file=out)
            for r in d.integer_range:
                print(f"    Min value: {r.from_value}\n    Max value: {r.to_value}", file=out)
            if d.additional_constraints:
                print(f"    {d.additional_constraints}", file=out)
        else:  # dump
            names = session.names()
            values = {n: parameter_value_to_python(v) for n, v in session.values(names).items()}
            document = {session.target: {"ros__parameters": values}}
            out.write(yaml.safe_dump(document, default_flow_style=False, sort_keys=True))
    finally:
        session.close()
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(remove_ros_args(["param", *argv])[1:])
    rclpy.init(args=["param", *argv])
    try:
        return run(args)
    except Failed as error:
        print(error, file=sys.stderr)
        return 1
    finally:
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
