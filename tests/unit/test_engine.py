"""The engine's pieces that need no cluster: sizing, attempt directories, what crosses the wire."""

from __future__ import annotations

import pickle

import pytest

from delta_bringup.engine import RunFailed, RunResult, _attempt_dir, local_workers


@pytest.mark.parametrize("cores,workers", [(1, 1), (2, 1), (3, 1), (4, 2), (8, 4), (64, 32)])
def test_local_cluster_has_one_worker_per_two_cores(cores: int, workers: int) -> None:
    assert local_workers(cores) == workers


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
