"""The SCHED_FIFO priorities a realtime bring-up gives its nodes (delta_bringup.plan): the plant
first, the controllers, then the recorder above the trajectory node (whose look-ahead at the
start starved a recorder under normal scheduling); none in lockstep or without realtime
scheduling."""

from __future__ import annotations

import pytest

from delta_bringup.plan import (
    CONTROLLER_PRIORITY,
    PLANT_PRIORITY,
    RECORDER_PRIORITY,
    TRAJECTORY_PRIORITY,
    plan_graph,
)
from delta_bringup.scenario import load_scenario
from delta_protocol.names import PLANT, RECORDER, TRAJECTORY, controller_fqn
from delta_ros.execution import ExecutionOptions


def _recorder_parameters(plan) -> dict:
    (values,) = [v[RECORDER] for v in plan.files.values() if RECORDER in v]
    return values


def test_a_realtime_run_orders_the_priorities_and_locks_every_nodes_memory(tmp_path):
    plan = plan_graph(load_scenario("figure8", duration_s=1.0, mode="realtime"), "ladrc", tmp_path)
    p = plan.record.parameters
    got = {
        "plant": p[PLANT]["realtime_priority"],
        "controller": p[controller_fqn("joint1")]["realtime_priority"],
        "recorder": _recorder_parameters(plan)["realtime_priority"],
        "trajectory": p[TRAJECTORY]["realtime_priority"],
    }
    assert list(got.values()) == [
        PLANT_PRIORITY,
        CONTROLLER_PRIORITY,
        RECORDER_PRIORITY,
        TRAJECTORY_PRIORITY,
    ]
    assert PLANT_PRIORITY > CONTROLLER_PRIORITY > RECORDER_PRIORITY > TRAJECTORY_PRIORITY > 0
    assert _recorder_parameters(plan)["lock_memory"] is True
    assert p[PLANT]["lock_memory"] is True


@pytest.mark.parametrize(
    ("mode", "options"),
    [("lockstep", None), ("realtime", ExecutionOptions(realtime_scheduling=False))],
)
def test_no_realtime_scheduling_no_priorities(tmp_path, mode, options):
    scenario = load_scenario("figure8", duration_s=1.0, mode=mode)
    plan = plan_graph(scenario, "ladrc", tmp_path, options=options)
    assert "realtime_priority" not in _recorder_parameters(plan)
    assert "realtime_priority" not in plan.record.parameters[PLANT]
