"""Scheduled parameter changes: the parameter_schedule text, step rounding, value typing."""

import pytest

from delta_ros.param_spec import ParameterError, ParamSpec
from delta_ros.schedule import coerce_value, format_schedule, parse_schedule, step_at

SPECS = (
    ParamSpec("joint", "joint1", "read-only name"),
    ParamSpec("w_o", 200.0, "bandwidth [rad/s]", 1e-3, 1e6, tunable=True),
    ParamSpec("ff", True, "switch", tunable=True),
    ParamSpec("gains", "discrete", "form", choices=("discrete", "quasi"), tunable=True),
    ParamSpec("amplitude", [0.0, 0.0, 0.0], "per joint [N m]", tunable=True),
    ParamSpec("count", 3, "an integer", 0, 10, tunable=True),
)


@pytest.mark.parametrize(
    "time_s, period_s, step",
    [
        (0.0, 1e-3, 0),
        (2.5, 1e-3, 2500),
        (0.0005, 1e-3, 1),
        (2.9999999999, 1e-3, 3000),
        (0.3, 0.1, 3),
        (0.30001, 0.1, 4),
        (1.0, 3e-4, 3334),
    ],
)
def test_a_change_takes_effect_at_the_first_step_at_or_after_its_time(time_s, period_s, step):
    assert step_at(time_s, period_s) == step


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf"), True, "1"])
def test_step_at_refuses_bad_times(bad):
    with pytest.raises(ParameterError, match="time_s"):
        step_at(bad, 1e-3)


def test_schedule_round_trip_and_value_types():
    schedule = {
        2500: {"w_o": 400.0, "gains": "quasi"},
        10: {"ff": False, "amplitude": [1.0, 2.0, 3.0], "count": 4},
    }
    text = format_schedule(schedule)
    assert parse_schedule(text, SPECS) == dict(sorted(schedule.items()))
    assert list(parse_schedule(text, SPECS)) == [10, 2500], "in step order"
    assert parse_schedule("", SPECS) == {} and format_schedule({}) == ""
    # an integer where a double is declared is the double (YAML and JSON write 400 for 400.0)
    parsed = parse_schedule('[{"step": 1, "parameter": "w_o", "value": 400}]', SPECS)
    assert parsed == {1: {"w_o": 400.0}} and isinstance(parsed[1]["w_o"], float)


@pytest.mark.parametrize(
    "text, words",
    [
        ("{", "not JSON"),
        ('{"step": 1}', "JSON list"),
        ('[{"step": 1, "parameter": "w_o"}]', "expected {step, parameter, value}"),
        ('[{"step": -1, "parameter": "w_o", "value": 1.0}]', "step must be an integer >= 0"),
        ('[{"step": 1.5, "parameter": "w_o", "value": 1.0}]', "step must be an integer >= 0"),
        ('[{"step": 1, "parameter": "joint", "value": "joint2"}]', "not a tunable parameter"),
        ('[{"step": 1, "parameter": "nope", "value": 1.0}]', "not a tunable parameter"),
        ('[{"step": 1, "parameter": "w_o", "value": "fast"}]', "must be a number"),
        ('[{"step": 1, "parameter": "w_o", "value": -3.0}]', "out of range"),
        ('[{"step": 1, "parameter": "ff", "value": 1}]', "true or false"),
        ('[{"step": 1, "parameter": "gains", "value": "slow"}]', "must be one of"),
        ('[{"step": 1, "parameter": "amplitude", "value": [1, 2]}]', "list of 3 numbers"),
        ('[{"step": 1, "parameter": "count", "value": 2.5}]', "an integer"),
    ],
)
def test_bad_schedules_are_refused_naming_the_entry(text, words):
    with pytest.raises(ParameterError) as caught:
        parse_schedule(text, SPECS)
    assert words in str(caught.value)


def test_coerce_value_names_where():
    with pytest.raises(ParameterError, match=r"parameter_changes\[2\]: parameter 'w_o'"):
        coerce_value(SPECS[1], "x", "parameter_changes[2]")
