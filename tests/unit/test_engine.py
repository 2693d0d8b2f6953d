"""The engine's pieces that need no cluster: sizing, attempt directories, what crosses the wire."""

from __future__ import annotations

import pickle
from pathlib import Path

import pytest

from delta_bringup.errors import BringupError
from delta_bringup.scenario import load_scenario
from delta_sim.errors import ConfigError as SimConfigError
from delta_sim.params import load_robot_params
from delta_studies.engine import (
    RunFailed,
    RunResult,
    RunTask,
    _attempt_dir,
    default_batch_size,
    local_workers,
    materialise,
    write_robot_file,
)


@pytest.mark.parametrize(
    "cores,workers", [(1, 1), (2, 2), (3, 2), (4, 2), (5, 2), (6, 3), (8, 4), (64, 32)]
)
def test_local_cluster_has_one_worker_per_two_cores_and_two_from_two_cores(
    cores: int, workers: int
) -> None:
    assert local_workers(cores) == workers


@pytest.mark.parametrize("cores,workers", [(1, 1), (2, 2), (3, 3), (8, 8)])
def test_an_offline_local_cluster_has_one_worker_per_core(cores: int, workers: int) -> None:
    assert local_workers(cores, cores_per_task=1) == workers


@pytest.mark.parametrize(
    "items,threads,size", [(1, 2, 1), (8, 2, 1), (9, 2, 2), (80, 2, 10), (80, 0, 20), (252, 4, 16)]
)
def test_a_batch_is_about_a_quarter_of_a_thread_s_share(items, threads, size) -> None:
    assert default_batch_size(items, threads) == size
    tasks = -(-items // size)
    assert tasks <= 4 * max(1, threads) and tasks * size >= items


def test_each_attempt_gets_a_directory_of_its_own(tmp_path) -> None:
    first, n1 = _attempt_dir(tmp_path / "cell")
    second, n2 = _attempt_dir(tmp_path / "cell")
    assert (n1, n2) == (1, 2)
    assert first.name == "attempt-1" and second.name == "attempt-2"
    assert first.is_dir() and second.is_dir()


def test_a_failure_and_a_result_survive_pickling() -> None:
    # Dask sends both between processes: a RunFailed that lost its log tail on the way would
    # report a failed run without its nodes' words.
    error = pickle.loads(pickle.dumps(RunFailed("plant exited with code 1", "tail", "/run/a-1")))
    assert (error.failure, error.logs, error.run_dir) == (
        "plant exited with code 1",
        "tail",
        "/run/a-1",
    )
    assert str(error) == "plant exited with code 1"
    result = RunResult(key=("circle", "none"), ok=True, metrics={"cartesian_rms_mm": 0.2})
    assert pickle.loads(pickle.dumps(result)) == result


def _task(tmp_path) -> RunTask:
    return RunTask(
        key=("cell",),
        scenario=load_scenario("figure8"),
        controller="ladrc",
        run_dir=str(tmp_path / "client" / "cell"),
        fetch=True,
    )


def test_fetched_files_land_under_the_client_s_attempt_directory(tmp_path) -> None:
    task = _task(tmp_path)
    result = RunResult(
        key=task.key,
        ok=True,
        bag="/scratch/attempt-2/bag",
        run_dir="/scratch/attempt-2",
        attempt=2,
        files={
            "bag/bag_0.mcap": b"\x89MCAP /scratch/attempt-2/",
            "bag/metadata.yaml": b"x: 1\n",
            "logs/a.log": b"",
            "params/plant.yaml": b"robot_config: /scratch/attempt-2/robot.yaml\n",
        },
        fetched_from="host:/scratch/attempt-2",
    )
    assert "files" not in result.as_json()
    materialise(result, task)
    target = tmp_path / "client" / "cell" / "attempt-2"
    assert result.run_dir == str(target) and result.bag == str(target / "bag")
    assert (target / "bag" / "bag_0.mcap").read_bytes() == b"\x89MCAP /scratch/attempt-2/"
    # parameter files name the run's own files by their path here, the bag is as recorded
    assert (target / "params" / "plant.yaml").read_text() == (
        f"robot_config: {target}/robot.yaml\n"
    )
    assert (target / "logs" / "a.log").is_file() and result.files is None
    # the same attempt number again (an earlier matrix into the same --out): a new directory
    again = RunResult(key=task.key, ok=True, run_dir="/s/attempt-2", attempt=2, files={"f": b"1"})
    materialise(again, task)
    assert again.run_dir != str(target) and (Path(again.run_dir) / "f").read_bytes() == b"1"


def test_a_fetched_file_outside_its_run_is_refused(tmp_path) -> None:
    task = _task(tmp_path)
    result = RunResult(key=task.key, ok=True, run_dir="/s/attempt-1", files={"../../x": b"1"})
    with pytest.raises(BringupError, match="outside the run"):
        materialise(result, task)
    assert not (tmp_path / "client" / "x").exists()


def test_the_robot_file_carries_the_overrides_exactly(tmp_path) -> None:
    scenario = load_scenario("figure8")
    base = load_robot_params(scenario.config_path("robot_config"))
    viscous = base.viscous_friction_nms_per_rad * 0.7368105065960997
    path = write_robot_file(
        scenario, {"viscous_friction_nms_per_rad": viscous}, tmp_path / "a" / "robot.yaml"
    )
    robot = load_robot_params(path)
    assert robot.viscous_friction_nms_per_rad == viscous  # bit for bit, through YAML
    assert robot.replace(viscous_friction_nms_per_rad=base.viscous_friction_nms_per_rad) == base
    with pytest.raises(SimConfigError, match="unknown robot parameter"):
        write_robot_file(scenario, {"friction": 1.0}, tmp_path / "b.yaml")
    with pytest.raises(SimConfigError, match="coulomb_friction_nm"):
        write_robot_file(scenario, {"coulomb_friction_nm": -1.0}, tmp_path / "c.yaml")


def test_a_clean_exit_whose_bag_lost_efforts_is_a_failed_attempt(tmp_path, monkeypatch) -> None:
    # the graph is replaced by a synthetic bag of a lockstep run whose recording lost two of
    # joint1's efforts (the graph's own runs are in tests/ros): its numbers would be partial, so
    # the attempt fails (Dask retries it) instead of coming back ok
    import test_analysis_synthetic as syn

    from delta_bringup.graph import GraphRun
    from delta_studies import engine

    def graph_with_a_lossy_recording(scenario, controller, run_dir, **_):
        bag = syn.write_bag(
            Path(run_dir) / "bag",
            syn.cached_series(),
            drop=frozenset({(10, 0), (11, 0)}),
            parameters=syn.PARAMETERS,
        )
        return GraphRun(returncode=0, run_dir=Path(run_dir), bag_dir=bag)

    monkeypatch.setattr(engine, "run_graph", graph_with_a_lossy_recording)
    task = RunTask(
        key=("cell",),
        scenario=load_scenario("figure8"),
        controller="ladrc",
        run_dir=str(tmp_path / "cell"),
    )
    with pytest.raises(RunFailed, match=r"recording incomplete: .*joint1 2 of 2001 steps"):
        engine.execute_run(task)
