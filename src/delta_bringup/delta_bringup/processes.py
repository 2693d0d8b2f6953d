"""Starting and stopping node processes the way ``ros2 run`` starts them.

``find_executable(package, name)`` resolves PREFIX/lib/PACKAGE/NAME through the ament index on
AMENT_PREFIX_PATH (``ament_index_python.get_package_prefix``), exactly what ``ros2 run`` does.
``NodeProcesses`` starts each node in its own session (process group), sends its output to a log
file, and stops them all: SIGINT first (the ROS way), then SIGTERM, then SIGKILL after timeouts,
so no child outlives the group, even when the caller fails; one node at a time (see
``NodeProcesses.stop_all``). A node of ours that ignores SIGTERM is sent
``STACK_DUMP_SIGNAL`` before SIGKILL: our nodes answer it by writing every thread's Python stack
to their log (``delta_ros.run.enable_stack_dumps``), so a hang says where it hung; a user's
command is not (it may have no handler for it). ``NodeProcess.stop_note`` says what it took.

``lease_domain_id()`` hands out a ROS_DOMAIN_ID no other run on this machine holds (an
exclusive lock file per id), so concurrent bring-ups, experiments and tests never share DDS
traffic.

No rclpy here: this is used by the bring-up script and by the tests.
"""

from __future__ import annotations

import fcntl
import os
import signal
import subprocess
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from delta_bringup.errors import ConfigError
from delta_ros import environment

DOMAIN_LOCK_DIR = Path("/tmp/delta_ladrc_domain_ids")
STACK_DUMP_SIGNAL = signal.SIGUSR1
# Open lock files of the leases this process holds, by domain id: node processes started on a
# leased domain inherit the handle, so the lease lasts until the last of them has exited, even
# when the process that leased it dies first (a flock belongs to the open file, not the process).
_HELD: dict[int, Any] = {}


@contextmanager
def lease_domain_id(first: int = 20, last: int = 99) -> Iterator[int]:
    """Hold a ROS_DOMAIN_ID in [first, last] that no other lease on this machine holds."""
    for domain in range(first, last + 1):
        handle = _try_lock(domain)
        if handle is None:
            continue
        with _holding(domain, handle):
            yield domain
        return
    raise ConfigError(f"no free ROS_DOMAIN_ID in {first}..{last} (locks in {DOMAIN_LOCK_DIR})")


@contextmanager
def claim_domain_id(domain: int) -> Iterator[int]:
    """Hold the lease of a ROS_DOMAIN_ID the caller chose (a pinned one), as
    ``lease_domain_id`` holds the ones it hands out; already held by this process: nothing
    to do.

    Raises
    ------
    ConfigError
        Another run on this machine (or a node it left running) holds ``domain``.
    """
    if domain in _HELD:
        yield domain
        return
    handle = _try_lock(domain)
    if handle is None:
        path = DOMAIN_LOCK_DIR / f"{domain}.lock"
        if _holder(path) in _ancestors():
            yield domain  # the lease of the process that started this one (a test, a study)
            return
        raise ConfigError(
            f"ROS_DOMAIN_ID={domain} is in use by another run on this machine (lock {path}); "
            "stop it, choose another ROS_DOMAIN_ID, or unset ROS_DOMAIN_ID to get a free one"
        )
    with _holding(domain, handle):
        yield domain


def _try_lock(domain: int) -> Any | None:
    """The lock file of ``domain``, locked by this process, or None (another holds it)."""
    DOMAIN_LOCK_DIR.mkdir(exist_ok=True)
    # "a+": opening must not erase the holder's id before the lock is ours; the flock lives as
    # long as the handle, which stays open while the lease is held
    handle = open(DOMAIN_LOCK_DIR / f"{domain}.lock", "a+")  # noqa: SIM115 - held across yield
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.close()
        return None
    return handle


@contextmanager
def _holding(domain: int, handle: Any) -> Iterator[None]:
    """Hold ``domain``'s lease through its locked ``handle`` (recorded in ``_HELD``)."""
    _mark_holder(handle)
    _HELD[domain] = handle
    try:
        yield
    finally:
        _HELD.pop(domain, None)
        handle.close()


def _mark_holder(handle) -> None:
    """Write this process's id into a lock file it has just locked."""
    handle.seek(0)
    handle.truncate()
    handle.write(f"{os.getpid()}\n")
    handle.flush()


def _holder(path: Path) -> int | None:
    """The process id written into a lock file by its holder, or None."""
    try:
        return int(path.read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return None


def _ancestors() -> set[int]:
    """This process's ancestors' ids (parent, grandparent, ...), from /proc."""
    found, pid = set(), os.getppid()
    while pid > 1 and pid not in found:
        found.add(pid)
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
            pid = int(stat.rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            break
    return found


def find_executable(package: str, executable: str) -> Path:
    """PREFIX/lib/PACKAGE/EXECUTABLE of an installed ament package (as ``ros2 run`` finds it)."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        prefix = Path(get_package_prefix(package))
    except PackageNotFoundError:
        raise ConfigError(
            f"package '{package}' not found on AMENT_PREFIX_PATH="
            f"{os.environ.get('AMENT_PREFIX_PATH', '')!r}; build the workspace "
            "(scripts/setup) and source install/setup.bash"
        ) from None
    path = prefix / "lib" / package / executable
    if not os.access(path, os.X_OK):
        raise ConfigError(f"executable '{executable}' not found in package '{package}' ({path})")
    return path


def write_params_file(path: Path, node_fqn: str, parameters: Mapping[str, Any]) -> Path:
    """Write ``parameters`` for node ``node_fqn`` (e.g. '/joint1/controller') in ros__parameters
    form."""
    return write_node_blocks(path, {node_fqn: parameters})


def write_node_blocks(path: Path, blocks: Mapping[str, Mapping[str, Any]]) -> Path:
    """Write one ros__parameters block per node (``{fqn: {name: value}}``) into one file: a
    process of several nodes given it applies each block to its own node."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w") as stream:
        yaml.safe_dump(
            {fqn: {"ros__parameters": dict(values)} for fqn, values in blocks.items()},
            stream,
            sort_keys=True,
        )
    return path


@dataclass
class NodeProcess:
    """One started node: its name, command line, log file and Popen handle."""

    name: str
    argv: list[str]
    log_path: Path
    popen: subprocess.Popen = field(repr=False)
    ours: bool = True  # a node executable of ours (it answers STACK_DUMP_SIGNAL), not a command
    stop_note: str = ""  # what stopping it took, when more than SIGINT

    @property
    def returncode(self) -> int | None:
        return self.popen.poll()

    def log_tail(self, lines: int = 20) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""


class NodeProcesses:
    """A set of node processes that are always stopped together (use as a context manager)."""

    def __init__(self, log_dir: Path, env: Mapping[str, str] | None = None) -> None:
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = dict(os.environ if env is None else env)
        self.env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        self.env.setdefault("PYTHONUNBUFFERED", "1")
        self.processes: list[NodeProcess] = []

    def __enter__(self) -> NodeProcesses:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.stop_all()

    def start(
        self,
        name: str,
        package: str,
        executable: str,
        args: Sequence[str] = (),
        ros_args: Sequence[str] = (),
        niceness: int = 0,
        cpus: set[int] | None = None,
        stdin: Any = subprocess.DEVNULL,
        prefix: Sequence[str] = (),
        extra_env: Mapping[str, str] | None = None,
        command: Sequence[str] = (),
        fifo_priority: int | None = None,
        hold_signals: bool = False,
    ) -> NodeProcess:
        """Start PACKAGE's EXECUTABLE with ``args`` and, after ``--ros-args``, ``ros_args``;
        ``niceness`` > 0 lowers its CPU priority, ``cpus`` pins it to those CPUs; standard input
        is ``stdin`` (none by default: a node in the background must not read the terminal).
        ``prefix`` goes before the command (``ip netns exec NS``: it must exec the command in
        place, keeping the pid); ``extra_env`` is added to this node's environment.
        ``command``: a user's command line, started instead of PACKAGE's EXECUTABLE (its
        arguments, ``--ros-args`` included, are already in it), supervised the same way.
        ``fifo_priority``: SCHED_FIFO at that priority, set from outside at once (threads the
        process starts later inherit it), for a process that cannot ask for it itself; where
        this process may not, the process keeps the normal policy.
        ``hold_signals``: start it with SIGINT and SIGTERM blocked, for our own node executables
        only (their entry point, ``delta_ros.entry.start``, unblocks them once its handlers are
        in place): a stop sent while its interpreter starts (before any code of ours) is held
        until then and ends the node cleanly, instead of a KeyboardInterrupt traceback. Never
        for a user's command: a program that does not unblock them would ignore the runner's
        SIGINT and SIGTERM."""
        if command:
            argv = [*prefix, *command]
        else:
            argv = [*prefix, str(find_executable(package, executable)), *args]
        if ros_args and not command:
            argv += ["--ros-args", *ros_args]
        log_path = self.log_dir / f"{name}.log"
        log = log_path.open("wb")
        # The node stops by itself if this process dies (delta_ros.run.watch_parent), and holds
        # this process's lease of its domain id while it lives (see _HELD).
        env = dict(self.env, **(extra_env or {}), **{environment.PARENT_PID: str(os.getpid())})
        domain = env.get("ROS_DOMAIN_ID", "")
        lease = _HELD.get(int(domain)) if domain.isdigit() else None
        # the child inherits the signal mask of the thread that starts it
        held = signal.pthread_sigmask(signal.SIG_BLOCK, HELD_SIGNALS) if hold_signals else None
        try:
            try:
                popen = subprocess.Popen(
                    argv,
                    stdin=stdin,
                    stdout=log,
                    stderr=subprocess.STDOUT,
                    env=env,
                    start_new_session=True,
                    pass_fds=(lease.fileno(),) if lease is not None else (),
                )
            except OSError as error:  # a user's command that is not there or not executable
                raise ConfigError(f"{name}: cannot start {argv[len(prefix)]!r}: {error}") from None
            finally:
                if held is not None:
                    signal.pthread_sigmask(signal.SIG_SETMASK, held)
            # Set from outside, at once (preexec_fn is unsafe in threaded parents); the node's
            # DDS threads, created later, inherit both.
            if niceness:
                os.setpriority(os.PRIO_PROCESS, popen.pid, niceness)
            if cpus:
                os.sched_setaffinity(popen.pid, cpus)
            if fifo_priority is not None:
                with suppress(PermissionError, OSError):
                    os.sched_setscheduler(popen.pid, os.SCHED_FIFO, os.sched_param(fifo_priority))
        finally:
            log.close()
        process = NodeProcess(name, argv, log_path, popen, ours=not command)
        self.processes.append(process)
        return process

    def failed(self) -> list[NodeProcess]:
        """Processes that have exited with a non-zero code."""
        return [p for p in self.processes if p.returncode not in (None, 0)]

    def wait_exit(self, timeout_s: float, only: Sequence[str] | None = None) -> list[NodeProcess]:
        """Wait up to ``timeout_s`` for every process, or those named in ``only``, to exit by
        itself, and return those still running (nothing is signalled)."""
        deadline = time.monotonic() + timeout_s
        for process in self.processes:
            if only is None or process.name in only:
                _wait(process, deadline - time.monotonic())
        return [
            p for p in self.processes if (only is None or p.name in only) and p.returncode is None
        ]

    def stop_all(
        self,
        sigint_timeout_s: float = 5.0,
        sigterm_timeout_s: float = 3.0,
        only: Sequence[str] | None = None,
    ) -> dict[str, int]:
        """Stop every process, or those named in ``only``, and return the exit codes of all
        processes by name (None: still running).

        SIGINT goes to one process at a time, the last started first, each given up to
        ``sigint_timeout_s`` to exit before the next is signalled. Fast DDS appears to deadlock,
        rarely, in a participant's teardown while other participants of the graph tear down at
        the same moment: twice here a node hung in rmw's node destruction (its stack dump said
        so once) with its peers signalled at once; eProsima/Fast-DDS#6193 reports the same
        pattern. What outlives SIGINT gets SIGTERM, then its stack dump is asked for and it gets
        SIGKILL.
        """
        chosen = [p for p in self.processes if only is None or p.name in only]
        # Only groups whose leader is still ours: a reaped leader's group id may be reused.
        live_groups = [p for p in chosen if p.popen.poll() is None]
        for process in reversed(chosen):
            if process.popen.poll() is None:
                _signal_group(process.popen, signal.SIGINT)
                _wait(process, sigint_timeout_s)
        for sig, timeout in ((signal.SIGTERM, sigterm_timeout_s), (signal.SIGKILL, 5.0)):
            alive = [p for p in chosen if p.popen.poll() is None]
            if not alive:
                break
            for process in alive:
                process.stop_note = (
                    f"ignored SIGINT for {sigint_timeout_s:g} s: sent SIGTERM"
                    if sig == signal.SIGTERM
                    else f"ignored SIGINT and SIGTERM: killed (SIGKILL) {sigterm_timeout_s:g} s "
                    "after SIGTERM"
                )
            if sig == signal.SIGKILL:
                # the leader only: its stack, into its log; a user's command may have no
                # handler for it (SIGUSR1 would kill it, saying nothing)
                dumping = [process for process in alive if process.ours]
                for process in dumping:
                    _signal_process(process.popen, STACK_DUMP_SIGNAL)
                    process.stop_note += "; its threads' stacks are in its log"
                if dumping:
                    time.sleep(0.5)
            for process in alive:
                _signal_group(process.popen, sig)
            deadline = time.monotonic() + timeout
            for process in alive:
                _wait(process, deadline - time.monotonic())
        for process in live_groups:  # children that outlived their leader
            _signal_group(process.popen, signal.SIGKILL)
        for process in chosen:
            if process.popen.stdin is not None and process.popen.poll() is not None:
                process.popen.stdin.close()
        return {p.name: p.popen.poll() for p in self.processes}


def _wait(process: NodeProcess, timeout_s: float) -> None:
    with suppress(subprocess.TimeoutExpired):
        process.popen.wait(max(0.0, timeout_s))


def _signal_process(popen: subprocess.Popen, sig: int) -> None:
    with suppress(ProcessLookupError, PermissionError):
        os.kill(popen.pid, sig)


HELD_SIGNALS = frozenset({signal.SIGINT, signal.SIGTERM})
"""What ``NodeProcesses.start(hold_signals=True)`` blocks in the node until its entry point."""


def _signal_group(popen: subprocess.Popen, sig: int) -> None:
    with suppress(ProcessLookupError, PermissionError):
        os.killpg(popen.pid, sig)
