"""Scheduled parameter changes offline (scenario parameter_changes, compose.run_offline): checked
as the nodes check them, applied at exactly their step, and doing what the gains say."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from delta_bringup.compose import node_parameters, parameter_schedules, run_offline
from delta_bringup.errors import ConfigError
from delta_bringup.scenario import load_scenario
from delta_sim.disturbance import TriangleWave

SCENARIOS = Path(__file__).resolve().parents[2] / "config" / "scenarios"
FIGURE8 = SCENARIOS / "figure8_triangle.yaml"


def change(time_s, node, parameter, value):
    return {"time_s": time_s, "node": node, "parameter": parameter, "value": value}


def test_changes_take_effect_at_their_step_and_not_before():
    k = 700
    changes = [
        change(0.7, "/joint2/controller", "controller_bandwidth_rad_s", 55.0),
        change(0.7, "/plant", "disturbance_amplitude_nm", [30.0, 0.0, 15.0]),
    ]
    scheduled = run_offline(load_scenario(FIGURE8, duration_s=1.2, parameter_changes=changes))
    plain = run_offline(load_scenario(FIGURE8, duration_s=1.2))
    assert [(c["step"], c["node"], c["changes"]) for c in scheduled.parameter_changes] == [
        (k, "/joint2/controller", {"controller_bandwidth_rad_s": 55.0}),
        (k, "/plant", {"disturbance_amplitude_nm": [30.0, 0.0, 15.0]}),
    ]
    assert [c["t_s"] for c in scheduled.parameter_changes] == [k * 1e-3] * 2
    np.testing.assert_array_equal(scheduled.command[:k], plain.command[:k])
    np.testing.assert_array_equal(scheduled.q[: k + 1], plain.q[: k + 1])
    assert scheduled.command[k, 1] != plain.command[k, 1], "joint2's law changed at step k"
    assert scheduled.command[k, 0] == plain.command[k, 0], "joint1 untouched at step k"
    # the plant holds the new disturbance over [t_k, t_k+1) and records it from t_k on
    new = TriangleWave([30.0, 0.0, 15.0], 1.5, [0.0, 2.0943951, 4.1887902])
    np.testing.assert_array_equal(scheduled.disturbance[:k], plain.disturbance[:k])
    np.testing.assert_allclose(scheduled.disturbance[k], new.torque(0.7), rtol=0, atol=1e-12)
    assert not np.array_equal(scheduled.q[k + 1], plain.q[k + 1])


def test_raising_the_observer_bandwidth_mid_run_cuts_the_tracking_error():
    """figure8_wo_raise: w_o 200 -> 500 rad/s at t = 3 s on every joint. The disturbance's
    share of the error scales about as 3 w_c / w_o (README), so the error after the raise is
    well below the unchanged run's over the same window."""
    scenario = load_scenario(SCENARIOS / "figure8_wo_raise.yaml")
    raised = run_offline(scenario)
    plain = run_offline(load_scenario(SCENARIOS / "figure8_wo_raise.yaml", parameter_changes=[]))
    after = raised.t >= 3.0

    def rms(result, window):
        return float(np.sqrt(np.mean(result.joint_error[window] ** 2)))

    assert rms(raised, after) < 0.5 * rms(plain, after)
    before = (raised.t >= 1.0) & (raised.t < 3.0)
    assert rms(raised, before) == rms(plain, before)


@pytest.mark.parametrize(
    "bad, words",
    [
        (change(0.5, "/joint4/controller", "b0", 0.4), "not a node of the graph"),
        (change(0.5, "/trajectory", "trajectory", "circle"), "not a tunable parameter"),
        (change(0.5, "/joint1/controller", "joint", "joint2"), "not a tunable parameter"),
        (change(0.5, "/plant", "mode", "realtime"), "not a tunable parameter"),
        (change(0.5, "/joint1/controller", "observer_bandwidth_rad_s", "fast"), "a number"),
        (change(0.5, "/joint1/controller", "observer_bandwidth_rad_s", -4.0), "out of range"),
        (change(0.5, "/joint1/controller", "b0", 0.02), "predicted unstable"),
        (change(0.5, "/plant", "disturbance_type", "sine"), "must be one of"),
    ],
)
def test_bad_scheduled_changes_are_refused_at_load_naming_them(bad, words):
    scenario = load_scenario(FIGURE8, duration_s=1.0, parameter_changes=[bad])
    with pytest.raises(ConfigError) as caught:
        parameter_schedules(scenario, node_parameters(scenario))
    assert words in str(caught.value)


def test_a_change_after_the_end_of_the_run_is_refused():
    with pytest.raises(ConfigError, match="after the end of the run"):
        load_scenario(
            FIGURE8, duration_s=1.0, parameter_changes=[change(1.5, "/plant", "payload_kg", 3.0)]
        )
    with pytest.raises(ConfigError, match="exactly the keys"):
        load_scenario(FIGURE8, parameter_changes=[{"time_s": 1.0, "node": "/plant"}])


@pytest.mark.parametrize("controller", ["ladrc", "pid"])
def test_the_offline_loop_of_a_run_record_is_the_scenario_s(controller, tmp_path):
    """The bring-up's plan (its record, with every node's final parameters and schedules) run
    offline equals the scenario run offline, bit for bit: the record alone says what ran."""
    from delta_bringup.compose import run_offline_record
    from delta_bringup.plan import plan_graph

    changes = [
        change(0.3, "/joint1/controller", "observer_bandwidth_rad_s", 350.0),
        change(0.5, "/plant", "disturbance_amplitude_nm", [20.0, 0.0, 5.0]),
    ]
    if controller == "pid":
        changes = changes[1:]
    scenario = load_scenario(
        FIGURE8, duration_s=0.8, controller=controller, parameter_changes=changes
    )
    record = plan_graph(scenario, controller, tmp_path / "run").record
    from_record = run_offline_record(record)
    from_scenario = run_offline(scenario, controller)
    np.testing.assert_array_equal(from_record.measured, from_scenario.measured)
    np.testing.assert_array_equal(from_record.command, from_scenario.command)
    assert from_record.parameter_changes == from_scenario.parameter_changes
    assert len(from_record.parameter_changes) == len(changes)
    assert not (tmp_path / "run").exists()
