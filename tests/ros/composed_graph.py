"""The bring-up's graph started node by node by a test: its parameters composed as the bring-up
composes them (delta_bringup.graph.run_parameters), each node a process of the test's
``nodes`` fixture, so that a test can leave one out, start it later or replace it."""

from __future__ import annotations

from pathlib import Path


def start_graph(
    nodes,
    tmp_path: Path,
    scenario,
    controller: str = "ladrc",
    plant_extra: dict | None = None,
    skip_joint: str | None = None,
) -> dict:
    """Plant, trajectory and the three controllers; the controller of ``skip_joint`` is left
    for the test to start. Returns the started nodes by name (joint1..3, trajectory, plant)."""
    from delta_bringup.compose import PLANT, TRAJECTORY, controller_fqn
    from delta_bringup.graph import run_parameters
    from delta_bringup.processes import write_params_file

    # the bring-up's own composition (the trajectory's end included: a node started without it
    # runs the installed default scenario's duration)
    params = run_parameters(scenario, controller)
    params[PLANT].update(plant_extra or {})
    files = {
        name: write_params_file(
            tmp_path / "params" / f"{name.strip('/').replace('/', '_')}.yaml", name, values
        )
        for name, values in params.items()
    }
    started = {}
    for joint in ("joint1", "joint2", "joint3"):
        if joint == skip_joint:
            continue
        started[joint] = nodes.start(
            f"{joint}_controller",
            "delta_ladrc",
            "controller",
            ros_args=["-r", f"__ns:=/{joint}", "--params-file", str(files[controller_fqn(joint)])],
        )
    started["trajectory"] = nodes.start(
        "trajectory",
        "delta_trajectory",
        "trajectory",
        ros_args=["--params-file", str(files[TRAJECTORY])],
    )
    started["plant"] = nodes.start(
        "plant", "delta_sim", "plant", ros_args=["--params-file", str(files[PLANT])]
    )
    return started
