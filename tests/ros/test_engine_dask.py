"""The experiment on a real Dask cluster on localhost: a ``dask scheduler`` and two ``dask worker``
processes, as on a cluster of hosts, every address 127.0.0.1, no dashboard.

- The first four cells of the matrix (0.3 s each) through ``--scheduler`` give metrics equal to
  a serial run of the same tasks in one process, and both workers take runs.
- ``--montecarlo 2 --fetch-bags``: the bags come back from the workers into --out, and the
  analysis of them here gives the workers' numbers; each run carries its draw.
- A worker killed (SIGKILL, nanny and all) while a graph run is on it: that run is retried on the
  other worker, the matrix completes with the same numbers, and the killed run's orphaned nodes
  stop by themselves (delta_ros.run.watch_parent).

Every process started here, and every descendant it had, is killed at teardown, pass or fail.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
import yaml

from delta_analysis.report import analyse_run
from delta_analysis.runs import load_bag_run
from delta_bringup.scenario import load_scenario
from delta_sim.params import load_robot_params
from delta_studies.engine import METRIC_KEYS
from delta_studies.montecarlo import GraphMonteCarlo, draw

pytestmark = [pytest.mark.ros, pytest.mark.slow]

DURATION_S = "0.3"
LIMIT = "4"


def dask_cli() -> str:
    path = shutil.which("dask") or str(Path(sys.executable).with_name("dask"))
    assert os.access(path, os.X_OK), "the dask command line (distributed) is not installed"
    return path


def descendants(pids: list[int]) -> list[psutil.Process]:
    found = []
    for pid in pids:
        with contextlib.suppress(psutil.NoSuchProcess):
            found += psutil.Process(pid).children(recursive=True)
    return found


def kill_all(processes: list[psutil.Process]) -> None:
    for process in processes:
        with contextlib.suppress(psutil.NoSuchProcess):
            process.kill()
    psutil.wait_procs(processes, timeout=10)


class LocalDaskCluster:
    """A scheduler and workers as separate command-line processes, each in its own session."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.popens: dict[str, subprocess.Popen] = {}
        self.seen: dict[int, psutil.Process] = {}  # every descendant ever seen, for teardown
        self.address = ""

    def start(self, name: str, argv: list[str]) -> subprocess.Popen:
        log = (self.root / f"{name}.log").open("wb")
        popen = subprocess.Popen(
            argv, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            start_new_session=True,
        )  # fmt: skip
        log.close()
        self.popens[name] = popen
        return popen

    def remember(self) -> list[psutil.Process]:
        now = descendants([p.pid for p in self.popens.values()])
        self.seen.update({p.pid: p for p in now})
        return now

    def log(self, name: str) -> str:
        return (self.root / f"{name}.log").read_text(errors="replace")[-3000:]

    def stop(self) -> None:
        self.remember()
        for popen in self.popens.values():
            with contextlib.suppress(ProcessLookupError):
                os.killpg(popen.pid, signal.SIGTERM)
        for popen in self.popens.values():
            with contextlib.suppress(subprocess.TimeoutExpired):
                popen.wait(10)
            with contextlib.suppress(ProcessLookupError):
                os.killpg(popen.pid, signal.SIGKILL)
            popen.wait(5)
        kill_all(list(self.seen.values()))


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    root = tmp_path_factory.mktemp("dask")
    dask = dask_cli()
    cluster = LocalDaskCluster(root)
    scheduler_file = root / "scheduler.json"
    try:
        cluster.start(
            "scheduler",
            [dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
             "--scheduler-file", str(scheduler_file)],
        )  # fmt: skip
        deadline = time.monotonic() + 60
        while not scheduler_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert scheduler_file.exists(), cluster.log("scheduler")
        time.sleep(0.2)  # the file is written whole, but give the writer its moment
        cluster.address = json.loads(scheduler_file.read_text())["address"]
        assert cluster.address.startswith("tcp://127.0.0.1:")
        for i in (1, 2):
            cluster.start(
                f"worker{i}",
                [dask, "worker", cluster.address, "--host", "127.0.0.1", "--nthreads", "1",
                 "--nworkers", "1", "--no-dashboard", "--name", f"worker{i}"],
            )  # fmt: skip
        from distributed import Client

        with Client(cluster.address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=90)
            workers = client.scheduler_info()["workers"]
        assert all(address.startswith("tcp://127.0.0.1:") for address in workers)
        yield cluster
    finally:
        cluster.stop()


def experiment(*args: str) -> list[str]:
    return [sys.executable, "-m", "delta_studies.experiment", "--duration", DURATION_S,
            "--limit", LIMIT, *args]  # fmt: skip


def finish(popen: subprocess.Popen, timeout_s: float) -> str:
    try:
        out, _ = popen.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(popen.pid, signal.SIGKILL)
        out, _ = popen.communicate()
        pytest.fail("the experiment did not finish:\n" + out[-4000:])
    return out


def runs(out_dir: Path) -> dict[str, dict]:
    return json.loads((out_dir / "metrics.json").read_text())["runs"]


@pytest.fixture(scope="module")
def serial(tmp_path_factory) -> dict[str, dict]:
    out_dir = tmp_path_factory.mktemp("serial")
    popen = subprocess.Popen(
        experiment("--serial", "--out", str(out_dir)), stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True, start_new_session=True,
    )  # fmt: skip
    out = finish(popen, 150)
    assert popen.returncode == 0 and out.rstrip().endswith("runs_ok=4/4"), out[-3000:]
    return runs(out_dir)


def test_matrix_on_the_cluster_equals_the_serial_run(cluster, serial, tmp_path):
    popen = subprocess.Popen(
        experiment("--scheduler", cluster.address, "--out", str(tmp_path)),
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True,
    )  # fmt: skip
    out = finish(popen, 120)
    assert popen.returncode == 0 and out.rstrip().endswith("runs_ok=4/4"), out[-3000:]
    assert "done, 0 failed" in out, "the progress line"
    got = runs(tmp_path)
    assert set(got) == set(serial)
    for cell, run in got.items():
        assert run["metrics"] == serial[cell]["metrics"], cell
    assert len({run["worker"] for run in got.values()}) == 2, "both workers took runs"


def test_a_montecarlo_on_the_cluster_brings_its_bags_back(cluster, tmp_path):
    """``--montecarlo 2 --fetch-bags``: four graph runs on the workers' scratch space; the bags,
    logs and parameter files come back into --out, the scratch directories are gone, and the
    bags there give the workers' numbers and carry each run's draw. (Before the test that
    kills a worker: this one needs both.)"""
    out_dir = tmp_path / "mc"
    popen = subprocess.Popen(
        [sys.executable, "-m", "delta_studies.experiment", "--montecarlo", "2", "--seed", "7",
         "--duration", "0.5", "--fetch-bags", "--scheduler", cluster.address,
         "--out", str(out_dir)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True,
    )  # fmt: skip
    out = finish(popen, 150)
    assert popen.returncode == 0 and out.rstrip().endswith("runs_ok=4/4"), out[-3000:]
    assert "Monte Carlo through the node graph: 2 draws (seed 7)" in out
    for controller in ("pid", "ladrc"):
        assert f"{controller:10} cartesian_rms_mm     2 " in out, out[-3000:]
    got = runs(out_dir)
    assert sorted(got) == [f"draw000{i} {c}" for i in (0, 1) for c in ("ladrc", "pid")]
    config = GraphMonteCarlo(draws=2, seed=7, duration_s=0.5)
    nominal = load_robot_params(load_scenario(config.scenario).config_path("robot_config"))
    for cell, run in got.items():
        d = draw(config, int(cell.split()[0][4:]))
        assert run["draw"] == d, cell
        host, scratch = run["fetched_from"].split(":", 1)
        assert not Path(scratch).exists(), f"{cell}: the worker kept its scratch {scratch}"
        bag = Path(run["bag"])
        assert bag.parent.parent.parent == out_dir.resolve(), bag
        assert (bag / "metadata.yaml").is_file() and (bag.parent / "logs" / "plant.log").is_file()
        analysed = analyse_run(load_bag_run(bag), run["settle_s"])
        assert {k: analysed.metrics.get(k) for k in METRIC_KEYS} == run["metrics"], cell
        plant = yaml.safe_load((bag.parent / "params" / "plant.yaml").read_text())
        plant = plant["/plant"]["ros__parameters"]
        assert plant["payload_kg"] == d["payload_kg"]
        assert (plant["sensor_noise_std_rad"], plant["sensor_seed"]) == (
            d["noise_std_rad"],
            d["sensor_seed"],
        )
        robot = yaml.safe_load((bag.parent / "robot.yaml").read_text())["robot"]
        assert robot["coulomb_friction_nm"] == nominal.coulomb_friction_nm * d["coulomb_scale"]
        assert robot["viscous_friction_nms_per_rad"] == (
            nominal.viscous_friction_nms_per_rad * d["viscous_scale"]
        )
    assert len({run["worker"] for run in got.values()}) == 2, "both workers took runs"


def test_a_worker_killed_mid_run_is_retried_and_the_matrix_completes(cluster, serial, tmp_path):
    victim = cluster.popens["worker2"]
    popen = subprocess.Popen(
        experiment("--scheduler", cluster.address, "--out", str(tmp_path)),
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True,
    )  # fmt: skip
    try:
        orphans: list[psutil.Process] = []
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not orphans:
            cluster.remember()
            # Kill once its graph is running: the plant is the last node started.
            if any("delta_sim/plant" in " ".join(_cmdline(p)) for p in descendants([victim.pid])):
                time.sleep(1.0)
                orphans = [
                    p for p in descendants([victim.pid]) if "--ros-args" in " ".join(_cmdline(p))
                ]
                os.killpg(victim.pid, signal.SIGKILL)
                break
            time.sleep(0.1)
        assert orphans, "worker2 never started a graph run"
        out = finish(popen, 150)
    finally:
        if popen.poll() is None:
            os.killpg(popen.pid, signal.SIGKILL)
            popen.wait(5)
    assert popen.returncode == 0 and out.rstrip().endswith("runs_ok=4/4"), out[-3000:]
    got = runs(tmp_path)
    assert set(got) == set(serial)
    retried = [cell for cell, run in got.items() if run["attempt"] == 2]
    assert len(retried) == 1, {cell: run["attempt"] for cell, run in got.items()}
    for cell, run in got.items():
        assert run["metrics"] == serial[cell]["metrics"], cell
    # The killed run's nodes (re-parented when their worker died) stopped by themselves.
    gone, alive = psutil.wait_procs(orphans, timeout=20)
    assert not alive, f"orphaned nodes still running: {[p.pid for p in alive]}"


def _cmdline(process: psutil.Process) -> list[str]:
    with contextlib.suppress(psutil.NoSuchProcess, psutil.ZombieProcess):
        return process.cmdline()
    return []
