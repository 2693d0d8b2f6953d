"""Offline closed-loop runs shared by the tests of this tier (no ROS).

One offline run of a 4-5 s scenario costs 1-3 s on the 2-core machine, so every (scenario,
controller, variant, changes) run is made once per session and handed to every test that asks.

PID variants are pinned here rather than taken from config/controllers.yaml, so the bounds do
not move when the configured baseline changes:

- "plain": derivative on the measurement, no reference feedforward (the paper's PID);
- "feedforward": derivative on (rdot - ydot) and J_n rddot added, the same reference terms the
  LADRC law uses, so the two differ only in the feedback / disturbance-estimation structure.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from delta_bringup.compose import controller_fqn, node_parameters
from delta_bringup.scenario import Scenario, load_scenario
from delta_bringup.simulate import ControllerRun, run_controller
from delta_sim.plant_setup import JOINTS

SCENARIOS = Path(__file__).resolve().parents[2] / "config" / "scenarios"

PID_VARIANTS = {
    "plain": {"pid_velocity_feedforward": False, "pid_acceleration_feedforward": False},
    "feedforward": {"pid_velocity_feedforward": True, "pid_acceleration_feedforward": True},
}


def scenario(name: str, **changes: Any) -> Scenario:
    """config/scenarios/NAME.yaml with fields replaced (e.g. model_error=ModelError(...))."""
    base = load_scenario(SCENARIOS / f"{name}.yaml")
    return dataclasses.replace(base, **changes) if changes else base


def pid_parameters(sc: Scenario, variant: str) -> dict[str, dict[str, Any]]:
    """The scenario's node parameters with the PID variant's switches set on every joint.

    A switch the controller factory does not know yet: skipped if it asks for the default
    behaviour of PidParams (off), else the test is skipped.
    """
    parameters = node_parameters(sc, "pid")
    for joint in JOINTS:
        block = parameters[controller_fqn(joint)]
        for key, value in PID_VARIANTS[variant].items():
            if key in block:
                block[key] = value
            elif value:
                pytest.skip(f"delta_ladrc.factory has no parameter {key!r}")
    return parameters


@pytest.fixture(scope="session")
def offline_run() -> Callable[..., ControllerRun]:
    """``offline_run(name, controller, **changes)``: the run, metrics after the entry time.

    ``controller`` is 'ladrc', 'pid' (plain) or 'pid:VARIANT' (see PID_VARIANTS).
    """
    cache: dict[tuple, ControllerRun] = {}

    def get(name: str, controller: str, **changes: Any) -> ControllerRun:
        if controller == "pid":
            controller = "pid:plain"
        key = (name, controller, tuple(sorted(changes.items())))
        if key not in cache:
            sc = scenario(name, **changes)
            if controller.startswith("pid:"):
                cache[key] = run_controller(sc, "pid", pid_parameters(sc, controller[4:]))
            else:
                cache[key] = run_controller(sc, controller)
        return cache[key]

    return get
