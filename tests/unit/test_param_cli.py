"""``ros2 param get`` of the stand-in (delta_ros.param_cli) prints what Jazzy's ros2param
prints: ``Parameter not set`` (stderr, exit code 1) for a parameter the node does not declare,
``Parameter not set.`` for one declared without a value, and ``Double values are: [...]`` style
labels. The node is a fake session answering as rclpy's parameter service does."""

from __future__ import annotations

import io

import pytest
from rcl_interfaces.msg import ParameterType, ParameterValue

from delta_ros import param_cli


class FakeSession:
    """Answers get_parameters as rclpy's ParameterService does: no values at all when a name
    is not declared."""

    declared = {
        "mode": ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="lockstep"),
        "gains": ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[1.0, 2.5]
        ),
        "unset": ParameterValue(type=ParameterType.PARAMETER_NOT_SET),
    }

    def __init__(self, node: str, timeout_s: float) -> None:
        self.target = node

    def values(self, names):
        if any(n not in self.declared for n in names):
            return {}
        return {n: self.declared[n] for n in names}

    def close(self) -> None:
        pass


def _get(*argv: str) -> str:
    args = param_cli.build_parser().parse_args(["get", "/plant", *argv])
    out = io.StringIO()
    assert param_cli.run(args, out, session_class=FakeSession) == 0
    return out.getvalue()


def test_get_of_an_undeclared_parameter_is_parameter_not_set():
    args = param_cli.build_parser().parse_args(["get", "/plant", "nosuch_param"])
    with pytest.raises(param_cli.Failed) as error:
        param_cli.run(args, io.StringIO(), session_class=FakeSession)
    assert str(error.value) == "Parameter not set"


def test_main_prints_parameter_not_set_and_exits_1(monkeypatch, capsys):
    monkeypatch.setattr(param_cli, "Session", FakeSession)
    monkeypatch.setattr(param_cli.rclpy, "init", lambda **_: None)
    monkeypatch.setattr(param_cli.run, "__defaults__", (param_cli.sys.stdout, FakeSession))
    assert param_cli.main(["get", "/plant", "nosuch_param"]) == 1
    captured = capsys.readouterr()
    assert captured.err == "Parameter not set\n" and "Traceback" not in captured.err


def test_get_labels_are_ros2params():
    assert _get("mode") == "String value is: lockstep\n"
    assert _get("gains") == "Double values are: [1.0, 2.5]\n"
    assert _get("unset") == "Parameter not set.\n"
    assert _get("gains", "--hide-type") == "[1.0, 2.5]\n"
