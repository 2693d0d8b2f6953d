"""Offline closed-loop runs shared by the tests of this tier (no ROS).

One offline run of a 4-5 s scenario costs 1-3 s on the 2-core machine, so every (scenario,
controller, changes) run is made once per session and handed to every test that asks for it.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Callable

import pytest

from delta_simulate import ControllerRun, run_controller
from delta_sim.scenario import Scenario, load_scenario

SCENARIOS = Path(__file__).resolve().parents[2] / "config" / "scenarios"


def scenario(name: str, **changes: Any) -> Scenario:
    """config/scenarios/NAME.yaml with fields replaced (e.g. model_error=ModelError(...))."""
    base = load_scenario(SCENARIOS / f"{name}.yaml")
    return dataclasses.replace(base, **changes) if changes else base


@pytest.fixture(scope="session")
def offline_run() -> Callable[..., ControllerRun]:
    """``offline_run(name, controller, **changes)``: the run (metrics after the entry time)."""
    cache: dict[tuple, ControllerRun] = {}

    def get(name: str, controller: str, **changes: Any) -> ControllerRun:
        key = (name, controller, tuple(sorted(changes.items())))
        if key not in cache:
            cache[key] = run_controller(scenario(name, **changes), controller)
        return cache[key]

    return get
