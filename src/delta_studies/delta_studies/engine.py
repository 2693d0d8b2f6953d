"""Many graph runs at once on Dask distributed: a local cluster by default, or an existing one.

A run is a task: ``RunTask`` (a scenario, a controller, node parameter overrides and the
directory to write to) -> ``RunResult`` (the metrics of its bag, where the bag is, how long it
took, on which host, at which attempt).

- ``execute_run``: what a worker executes; on a ROS_DOMAIN_ID leased on the worker's host
  (``delta_bringup.processes.lease_domain_id``), DDS on localhost, the graph run
  (``delta_bringup.graph.run_graph``) and its bag analysed where it was written, into
  RUN_DIR/attempt-N; with ``RunTask.fetch`` in a scratch directory, the files returned as bytes.
- ``run_tasks``: at most as many tasks in flight as the cluster has worker threads, each
  retried once (``RunFailed``: the failure and the nodes' log tails); results to ``on_result``
  in completion order, a progress line at most every ``progress_period_s``; a task that fails
  twice, or whose workers kept dying, comes back as a failed ``RunResult``; no waiting on a
  cluster without workers beyond ``no_worker_timeout_s``; Ctrl-C sets a ``distributed.Event``
  every running task watches, cancels what is in flight and re-raises.
- ``make_client``: the given scheduler, else a local cluster of ``local_workers()``
  single-threaded workers on 127.0.0.1 (``cores // CORES_PER_RUN``, at least two where there are
  two cores: two graph runs overlap their idle phases), one allowed failure per task.
- ``run_serial``: the same tasks one after another in this process.
- ``map_batches`` / ``BatchMap``: offline work as batches of many items per task, in order, each
  retried once (a local cluster with ``cores_per_task=1``: one worker per core).

Protocol, cluster sizing and measurements: docs/many_runs.md.
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import socket
import tempfile
import threading
import time
import uuid
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager, suppress
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from delta_analysis.report import analyse_run
from delta_analysis.runs import DEFAULT_SETTLE_S, load_bag_run
from delta_bringup.graph import run_graph
from delta_bringup.processes import lease_domain_id
from delta_bringup.scenario import Scenario
from delta_ros import environment
from delta_ros.execution import ExecutionOptions
from delta_sim.params import load_robot_params
from delta_studies.errors import StudiesError

CORES_PER_RUN = 2  # cores one lockstep graph run keeps busy (plant, controllers, recorder)
METRIC_KEYS = (
    "cartesian_rms_mm",
    "cartesian_max_mm",
    "joint_rms_mrad",
    "torque_rms_nm",
    "torque_peak_nm",
    "saturation_time_s",
)


class RunFailed(StudiesError):
    """A graph run that did not finish cleanly: ``args`` = (failure, log tail, attempt dir)."""

    def __init__(self, failure: str, logs: str = "", run_dir: str = "") -> None:
        super().__init__(failure, logs, run_dir)
        self.failure, self.logs, self.run_dir = failure, logs, run_dir

    def __str__(self) -> str:
        return self.failure


@dataclass(frozen=True)
class RunTask:
    """One graph run: ``scenario`` with ``controller``, written under ``run_dir``."""

    key: tuple[str, ...]  # what the run is in its study (trajectory, disturbance, model, ...)
    scenario: Scenario
    controller: str
    run_dir: str  # absolute path on the host that runs it (shared storage: the same everywhere)
    plant_overrides: dict = field(default_factory=dict)  # plant parameters after composition
    node_overrides: dict = field(default_factory=dict)  # by node name
    timeout_s: float | None = None  # wall-time limit of the run (None: run_graph's default)
    # fields of the true robot (delta_sim.params.RobotParams, e.g. friction) for the plant
    # alone: written into the attempt's robot.yaml, which the plant then loads
    robot_overrides: dict = field(default_factory=dict)
    fetch: bool = False  # run in the worker's scratch space, send the files back (module doc)
    # how the run's processes run (default: the scenario's execution block); CPU pinning only
    # where the worker runs alone (execute_run's ``alone``)
    options: ExecutionOptions | None = None

    @property
    def label(self) -> str:
        return "-".join(self.key)

    @property
    def dask_key(self) -> str:
        return "run-" + self.label.replace("%", "pct") + "-" + uuid.uuid4().hex[:8]


@dataclass
class RunResult:
    """What comes back from one run (the last attempt)."""

    key: tuple[str, ...]
    ok: bool
    metrics: dict[str, float] | None = None  # METRIC_KEYS, from the bag
    failure: str = ""
    logs: str = ""  # log tails of the failed nodes (failures only)
    bag: str = ""
    settle_s: float | None = None  # metrics window t >= settle_s [s]
    run_dir: str = ""  # the attempt's directory
    wall_s: float = 0.0  # of the graph run
    host: str = ""
    worker: str = ""  # the Dask worker's address ('' in a serial run)
    domain_id: int | None = None
    attempt: int = 1  # 2: the first attempt failed or its worker was lost
    # fetch: the attempt's files by path relative to its directory (None once written out)
    files: dict[str, bytes] | None = None
    fetched_from: str = ""  # fetch: HOST:DIR the files came from (removed there)

    def as_json(self) -> dict[str, Any]:
        data = asdict(self)
        data["key"] = list(self.key)
        data.pop("files")
        return data


def local_workers(cores: int | None = None, cores_per_task: int = CORES_PER_RUN) -> int:
    """Worker processes of the default local cluster: one per ``cores_per_task`` cores (a graph
    run: CORES_PER_RUN; an offline simulation: 1), at least 1, and at least 2 where there are
    two cores (module docstring: two graph runs overlap their idle phases)."""
    cores = cores if cores is not None else len(os.sched_getaffinity(0))
    return max(min(cores, 2), cores // cores_per_task)


def _attempt_dir(run_dir: Path) -> tuple[Path, int]:
    """RUN_DIR/attempt-N for the first N not taken (mkdir is the claim, so concurrent attempts
    on one file system never share one)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    for attempt in range(1, 100):
        path = run_dir / f"attempt-{attempt}"
        try:
            path.mkdir()
        except FileExistsError:
            continue
        return path, attempt
    raise StudiesError(f"{run_dir}: 99 attempts already")


def execute_run(task: RunTask, stop_event: str | None = None, alone: bool = False) -> RunResult:
    """Run ``task`` here (on a Dask worker, or in-process for a serial run) and analyse its bag.

    Leases a free ROS_DOMAIN_ID on this host for the run; DDS stays on localhost. Raises
    ``RunFailed`` when the graph did not finish cleanly (so that Dask retries it). With
    ``stop_event`` (the name of a ``distributed.Event``), the run stops early once it is set.
    With ``task.fetch`` the run goes into a scratch directory of this host (DELTA_SCRATCH_DIR,
    else the temporary directory) and its files come back in ``RunResult.files``; the scratch
    directory of a failed attempt is kept, for its logs. The task's options apply, but CPU
    pinning only when ``alone`` (this worker is the cluster's only one): two graphs on one host
    must not pin their plants to the same CPU.
    """
    options = task.options if task.options is not None else task.scenario.execution
    if not alone:
        options = replace(options, cpu_pinning=False)
    if task.fetch:
        attempt = _dask_attempt()
        scratch_root = environment.scratch_dir()
        scratch = Path(tempfile.mkdtemp(prefix="delta-run-", dir=scratch_root))
        run_dir = scratch / f"attempt-{attempt}"
        run_dir.mkdir()
    else:
        run_dir, attempt = _attempt_dir(Path(task.run_dir))
    plant_overrides = dict(task.plant_overrides)
    if task.robot_overrides:
        plant_overrides["robot_config"] = str(
            write_robot_file(task.scenario, task.robot_overrides, run_dir / "robot.yaml")
        )
    stop = threading.Event()
    watcher = _watch_stop_event(stop_event, stop) if stop_event else None
    try:
        with lease_domain_id() as domain:
            env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
            env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
            run = run_graph(
                task.scenario,
                task.controller,
                run_dir,
                record=True,
                env=env,
                say=lambda _: None,
                plant_overrides=plant_overrides or None,
                node_overrides=task.node_overrides or None,
                timeout_s=task.timeout_s,
                stop=stop,
                options=options,
            )
    finally:
        stop.set()  # ends the watcher
        if watcher is not None:
            watcher.join(timeout=5.0)
    host = socket.gethostname()
    if run.returncode != 0:
        raise RunFailed(
            f"{run.failure or f'exit {run.returncode}'} (attempt {attempt} on "
            f"{host}, ROS_DOMAIN_ID={domain})",
            run.logs,
            f"{host}:{run_dir}" if task.fetch else str(run_dir),
        )
    recorded = load_bag_run(run.bag_dir, label=task.label)
    if recorded.missing:  # the graph ran, but its bag cannot give every number: retry it
        raise RunFailed(
            f"recording incomplete: {recorded.missing} (attempt {attempt} on {host}, "
            f"ROS_DOMAIN_ID={domain})",
            "",
            f"{host}:{run_dir}" if task.fetch else str(run_dir),
        )
    # A run shorter than the entry into the path (a smoke test, --duration 0.3) is measured
    # over its second half instead of not at all; the window used is in the result.
    entry = recorded.info.entry_time_s
    entry = DEFAULT_SETTLE_S if entry is None else entry
    analysed = analyse_run(recorded, None if entry < recorded.t[-1] else 0.5 * recorded.t[-1])
    result = RunResult(
        key=task.key,
        ok=True,
        metrics={k: analysed.metrics.get(k) for k in METRIC_KEYS},
        bag=str(run.bag_dir),
        settle_s=analysed.settle_s,
        run_dir=str(run_dir),
        wall_s=run.wall_s,
        host=host,
        worker=_worker_address(),
        domain_id=domain,
        attempt=attempt,
    )
    if task.fetch:
        result.files = {
            str(path.relative_to(run_dir)): path.read_bytes()
            for path in sorted(run_dir.rglob("*"))
            if path.is_file()
        }
        result.fetched_from = f"{host}:{run_dir}"
        shutil.rmtree(scratch)
    return result


def write_robot_file(scenario: Scenario, overrides: dict, path: Path) -> Path:
    """The scenario's robot file with ``overrides`` (RobotParams fields) applied, at ``path``.

    Raises ConfigError (delta_sim) naming an unknown field or a value out of range.
    """
    import yaml

    robot = load_robot_params(scenario.config_path("robot_config")).replace(**overrides)
    robot = type(robot).from_dict(robot.to_dict())  # validated
    path.parent.mkdir(parents=True, exist_ok=True)
    # safe_dump writes floats with repr(): the plant reads back exactly these numbers
    path.write_text(yaml.safe_dump({"robot": robot.to_dict()}, sort_keys=False))
    return path


def _dask_attempt() -> int:
    """Which attempt of the current Dask task this is (1 outside Dask), counted in the
    scheduler's metadata, so that it survives the loss of the worker of an earlier attempt."""
    try:
        from distributed import get_client, get_worker

        key = get_worker().get_current_task()
        client = get_client()
    except (ImportError, ValueError):
        return 1
    path = ["delta-attempts", str(key)]
    attempt = int(client.get_metadata(path, 0)) + 1
    client.set_metadata(path, attempt)
    return attempt


def materialise(result: RunResult, task: RunTask) -> RunResult:
    """Write the files a fetching run sent back under ``task.run_dir``/attempt-N (N its
    attempt) and point the result's paths there; a result without files is returned as is.

    The parameter files (params/*.yaml) name the run's own files (the robot file of a Monte
    Carlo draw) by the worker's path: those are rewritten to the client's, so that the analysis
    of the fetched bag here finds them."""
    if result.files is None:
        return result
    target = Path(task.run_dir) / f"attempt-{result.attempt}"
    try:
        target.mkdir(parents=True)
    except FileExistsError:  # a directory left by an earlier matrix into the same --out
        target, _ = _attempt_dir(Path(task.run_dir))
    root = target.resolve()
    for name, data in result.files.items():
        path = (target / name).resolve()
        if root not in path.parents:
            raise StudiesError(f"{result.fetched_from}: refused file outside the run: {name}")
        path.parent.mkdir(parents=True, exist_ok=True)
        if name.startswith("params/") and name.endswith(".yaml") and result.run_dir:
            data = data.replace(os.fsencode(result.run_dir), os.fsencode(target))
        path.write_bytes(data)
    if result.bag:
        result.bag = str(target / Path(result.bag).relative_to(result.run_dir))
    result.run_dir = str(target)
    result.files = None
    return result


def _worker_address() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return ""


def _watch_stop_event(name: str, stop: threading.Event) -> threading.Thread | None:
    """Set ``stop`` when the cluster-wide event ``name`` is set (polled each second)."""
    try:
        from distributed import Event, get_client

        event = Event(name, client=get_client())
    except (ImportError, ValueError):  # not on a worker: nothing to watch
        return None

    def watch() -> None:
        while not stop.is_set():
            with suppress(Exception):  # a scheduler that went away: the run ends on its own
                if event.wait(timeout=1.0):
                    stop.set()
                    return
            stop.wait(0.2)

    thread = threading.Thread(target=watch, name="stop-watch", daemon=True)
    thread.start()
    return thread


def add_cluster_arguments(
    parser: argparse.ArgumentParser, workers_default: str, aliases: tuple[str, ...] = ()
) -> None:
    """``--scheduler`` and ``--workers`` (plus ``aliases``), as every command on the engine
    takes them; ``workers_default`` says what ``local_workers`` gives that command."""
    parser.add_argument(
        "--scheduler",
        help="address of a running Dask scheduler (default: DASK_SCHEDULER_ADDRESS, else a "
        "local cluster)",
    )
    parser.add_argument(
        "--workers",
        *aliases,
        dest="workers",
        type=_at_least_one,
        help=f"worker processes of the local cluster (default: {workers_default})",
    )


def _at_least_one(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


@contextmanager
def make_client(
    scheduler: str | None = None,
    workers: int | None = None,
    say: Callable[[str], None] = print,
    cores_per_task: int = CORES_PER_RUN,
) -> Iterator[Any]:
    """A Dask client: on the scheduler at ``scheduler`` (or DASK_SCHEDULER_ADDRESS), else on a
    new local cluster of ``workers`` (default ``local_workers(cores_per_task=...)``)
    single-threaded worker processes on 127.0.0.1. The local cluster is closed on exit, with
    its workers."""
    import dask
    from distributed import Client, LocalCluster

    address = scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS")
    if address:
        client = Client(address, timeout="30s")
        try:
            info = client.scheduler_info()
            threads = sum(w.get("nthreads", 1) for w in info.get("workers", {}).values())
            say(
                f"[engine] scheduler {address}: {len(info.get('workers', {}))} workers, "
                f"{threads} threads"
            )
            yield client
        finally:
            client.close()
        return
    n = workers or local_workers(cores_per_task=cores_per_task)
    config = {
        # One loss of a worker per task, then it is reported (retries=1 covers failures).
        "distributed.scheduler.allowed-failures": 1,
        # No task queued on a busy worker: a worker with a free thread takes the next run.
        "distributed.scheduler.worker-saturation": 1.0,
        "distributed.worker.daemon": False,
    }
    with dask.config.set(config):
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            scheduler_port=0,
            dashboard_address=None,
            silence_logs=40,
        )
        try:
            client = Client(cluster)
            try:
                say(
                    f"[engine] local cluster {cluster.scheduler_address}: {n} workers x 1 thread "
                    f"({len(os.sched_getaffinity(0))} cores, {cores_per_task} per task)"
                )
                yield client
            finally:
                client.close()
        finally:
            cluster.close()


def _executing(dask_worker) -> int:  # runs on each worker (Client.run)
    return len(dask_worker.state.executing)


def run_tasks(
    client: Any,
    tasks: Sequence[RunTask],
    on_result: Callable[[RunResult], None],
    retries: int = 1,
    say: Callable[[str], None] = print,
    progress_period_s: float = 5.0,
    no_worker_timeout_s: float = 120.0,
) -> list[RunResult]:
    """Run every task on the cluster, streaming the results to ``on_result`` as they finish (see
    the module docstring for retries, failures and Ctrl-C); returns them in completion order.

    At most as many tasks are in flight as the cluster has worker threads (read again as
    workers come and go): a scheduler left at its default ``worker-saturation`` of 1.1 would
    otherwise queue two runs on one single-threaded worker while another sits idle, and
    Ctrl-C has less to cancel.
    """
    from distributed import Event, as_completed

    stop_name = f"delta-stop-{uuid.uuid4().hex}"
    waiting = deque(tasks)
    in_flight: dict[str, RunTask] = {}
    futures: dict[str, Any] = {}  # not yet collected (a collected one is let go: its bag bytes)
    results: list[RunResult] = []
    started = time.monotonic()
    last_progress = 0.0
    no_workers_since: float | None = None
    finished = as_completed()

    def threads() -> int:
        workers = client.scheduler_info().get("workers", {})
        return sum(w.get("nthreads", 1) for w in workers.values())

    def submit(capacity: int) -> None:
        # pinning only for a worker alone in its cluster (and never against the task's
        # cpu_pinning=False: other load on the machine can make pinning a loss)
        alone = len(client.scheduler_info().get("workers", {})) == 1
        while waiting and len(in_flight) < max(1, capacity):
            task = waiting.popleft()
            future = client.submit(
                execute_run,
                task,
                stop_event=stop_name,
                alone=alone,
                key=task.dask_key,
                retries=retries,
                pure=False,
            )
            in_flight[future.key] = task
            futures[future.key] = future
            finished.add(future)

    def progress(force: bool = False) -> None:
        nonlocal last_progress
        now = time.monotonic()
        if not force and now - last_progress < progress_period_s:
            return
        last_progress = now
        try:
            running = sum(client.run(_executing, on_error="ignore").values())
        except Exception:  # a progress line must not end the study
            running = -1
        done = len(results)
        failed = sum(not r.ok for r in results)
        left = len(tasks) - done
        eta = (now - started) / done * left if done else float("nan")
        say(
            f"[engine] {done}/{len(tasks)} done, {failed} failed, "
            f"{running if running >= 0 else '?'} running, "
            f"ETA {'?' if eta != eta else f'{eta:.0f} s'}  [{now - started:.0f} s]"
        )

    try:
        submit(threads())
        while in_flight or waiting:
            batch = finished.next_batch(block=False) if not finished.is_empty() else []
            if not batch:
                time.sleep(0.5)
                capacity = threads()
                if capacity == 0:
                    no_workers_since = no_workers_since or time.monotonic()
                    if time.monotonic() - no_workers_since > no_worker_timeout_s:
                        raise StudiesError(
                            f"no Dask worker for {no_worker_timeout_s:.0f} s: "
                            f"{len(tasks) - len(results)} runs not done"
                        )
                else:
                    no_workers_since = None
                submit(capacity)
                progress()
                continue
            for future in batch:
                task = in_flight.pop(future.key)
                futures.pop(future.key, None)
                result = _collect(future, task)
                if result is None:
                    continue
                results.append(materialise(result, task))
                on_result(result)
            submit(threads())
            progress(force=True)
    except BaseException:
        with suppress(Exception):
            Event(stop_name, client=client).set()
        with suppress(Exception):
            client.cancel([f for f in futures.values() if not f.done()])
        raise
    return results


def _collect(future: Any, task: RunTask) -> RunResult | None:
    """The RunResult of a finished future; a failed one for an error; None if cancelled."""
    if future.status == "finished":
        return future.result()
    if future.status == "cancelled":
        return None
    error = future.exception()
    if isinstance(error, RunFailed):
        return RunResult(
            key=task.key,
            ok=False,
            failure=error.failure + " (retried once)",
            logs=error.logs,
            run_dir=error.run_dir,
        )
    # KilledWorker (its workers kept dying) or an error outside the graph run.
    return RunResult(key=task.key, ok=False, failure=f"{type(error).__name__}: {error}")


def run_serial(
    tasks: Sequence[RunTask], on_result: Callable[[RunResult], None], retries: int = 1
) -> list[RunResult]:
    """The same tasks one after another in this process, without Dask (for comparisons); a
    failed run is retried ``retries`` times, as on the cluster."""
    results = []
    for task in tasks:
        for attempt in range(retries + 1):
            try:
                result = execute_run(task)
                break
            except RunFailed as error:
                result = RunResult(
                    key=task.key,
                    ok=False,
                    failure=error.failure + (" (retried once)" if attempt else ""),
                    logs=error.logs,
                    run_dir=error.run_dir,
                )
        results.append(materialise(result, task))
        on_result(result)
    return results


def run_in_order(
    tasks: Sequence[RunTask],
    scheduler: str | None = None,
    workers: int | None = None,
    serial: bool = False,
    say: Callable[[str], None] = print,
) -> list[RunResult]:
    """Every task through the engine, results in the order of ``tasks``: on the scheduler at
    ``scheduler``, else on a local cluster of ``workers`` (``make_client``), or one after
    another in this process with ``serial`` (``run_serial``); retries as there."""
    if not tasks:
        return []
    if len({task.key for task in tasks}) != len(tasks):
        raise StudiesError("run_in_order: two tasks share a key")
    if serial:
        results = run_serial(tasks, lambda _: None)
    else:
        with make_client(scheduler, workers, say=say) as client:
            results = run_tasks(client, tasks, lambda _: None, say=say)
    by_key = {result.key: result for result in results}
    return [by_key[task.key] for task in tasks]


# --------------------------------------------------------------------------- offline batches


def cluster_threads(client: Any) -> int:
    """Worker threads of the cluster behind ``client`` now."""
    workers = client.scheduler_info().get("workers", {})
    return sum(w.get("nthreads", 1) for w in workers.values())


def default_batch_size(items: int, threads: int, tasks_per_thread: int = 4) -> int:
    """Items per task: about ``tasks_per_thread`` tasks per worker thread, so that a slow batch
    near the end does not leave the other threads idle for long, and no more tasks than that:
    each task costs a scheduler round trip and pickling its function."""
    return max(1, math.ceil(items / (max(1, threads) * tasks_per_thread)))


def _run_batch(function: Callable[[Any], Any], items: Sequence[Any]) -> list[Any]:
    return [function(item) for item in items]


def map_batches(
    client: Any,
    function: Callable[[Any], Any],
    items: Sequence[Any],
    batch_size: int | None = None,
    say: Callable[[str], None] = print,
    name: str = "batch",
    retries: int = 1,
    progress_period_s: float = 5.0,
) -> list[Any]:
    """``[function(item) for item in items]`` on the cluster, ``batch_size`` items per task
    (default ``default_batch_size``), results in the order of ``items``.

    ``function`` must be importable on the workers (a module-level function of an installed
    package). A task that raises is retried ``retries`` times; if it still raises, the error
    is raised here and the other tasks are cancelled (so is everything on Ctrl-C).
    """
    from distributed import as_completed

    items = list(items)
    if not items:
        return []
    threads = cluster_threads(client)
    size = batch_size or default_batch_size(len(items), threads)
    if size < 1:
        raise StudiesError(f"batch size must be >= 1, got {size}")
    chunks = [items[i : i + size] for i in range(0, len(items), size)]
    tag = uuid.uuid4().hex[:8]
    say(
        f"[engine] {name}: {len(items)} items in {len(chunks)} tasks of <= {size} "
        f"on {threads} worker threads"
    )
    futures = {
        client.submit(
            _run_batch, function, chunk, key=f"{name}-{j}-{tag}", retries=retries, pure=False
        ): j
        for j, chunk in enumerate(chunks)
    }
    out: list[list[Any] | None] = [None] * len(chunks)
    started = last = time.monotonic()
    done = 0
    try:
        for future in as_completed(futures):
            out[futures[future]] = future.result()  # raises the item's error
            done += 1
            now = time.monotonic()
            if now - last >= progress_period_s or done == len(chunks):
                last = now
                say(f"[engine] {name}: {done}/{len(chunks)} tasks done  [{now - started:.0f} s]")
    except BaseException:
        with suppress(Exception):
            client.cancel(list(futures))
        raise
    return [result for chunk in out for result in chunk]


@dataclass
class BatchMap:
    """``map_batches`` on one client as a mapper ``(function, items) -> results`` that knows
    the cores it runs on (what the studies take)."""

    client: Any
    batch_size: int | None = None
    say: Callable[[str], None] = print

    def __call__(self, function: Callable[[Any], Any], items: Sequence[Any]) -> list[Any]:
        name = getattr(function, "__name__", "batch").replace("_", "-")
        return map_batches(self.client, function, items, self.batch_size, self.say, name)

    @property
    def cores(self) -> int:
        return cluster_threads(self.client)
