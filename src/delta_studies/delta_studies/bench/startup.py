"""How long a node executable leaves a Ctrl-C to Python's default handler (a traceback): the
time from exec to the node's own SIGINT and SIGTERM handlers (``delta_ros.entry.start``).

Each node executable is started as ``ros2 run`` starts it (nothing blocked), and the moment its
handlers are in place is read from the kernel: ``SigCgt`` in /proc/PID/status gains SIGTERM,
which Python itself never catches and ``start`` catches first thing. The process is then
stopped with SIGTERM (a clean exit 0 from there on). Two references, started the same way and
interleaved with the executables, N times each:

- ``floor``: the bare interpreter, ``python -c`` whose first statement installs the handlers,
  with the same environment (the site module, the venv's .pth hooks): what no script can avoid;
- ``wrapper``: the same after the work setuptools' console-script wrapper does before it calls
  any code of ours (import ``importlib.metadata``, scan the distribution's entry points).

Prints per launcher the median and maximum window [ms] and the median over the floor's.
Run inside the environment:  scripts/bench_startup [--count N]
The last line is machine-readable: startup_window_ms=MEDIAN_OF_THE_NODE_EXECUTABLES
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence

NODE_EXECUTABLES = (
    ("delta_sim", "plant"),
    ("delta_ladrc", "controller"),
    ("delta_ladrc", "controllers"),
    ("delta_trajectory", "trajectory"),
    ("delta_bag", "record"),
    ("delta_bag", "replay"),
    ("delta_description", "live_view"),
)

_HANDLERS = (
    "import signal\n"
    "for s in (signal.SIGINT, signal.SIGTERM):\n"
    "    signal.signal(s, lambda *_: exit(0))\n"
    "import time\n"
    "time.sleep(30)\n"
)
_WRAPPER_LOOKUP = (
    "from importlib.metadata import distribution\n"
    "[e for e in distribution('delta-bag').entry_points if e.group == 'console_scripts']\n"
)


def handlers_in_place(pid: int) -> bool:
    """Whether process ``pid`` catches SIGTERM (False while it starts, or once it is gone)."""
    try:
        with open(f"/proc/{pid}/status") as stream:
            for line in stream:
                if line.startswith("SigCgt:"):
                    return bool(int(line.split()[1], 16) & (1 << (signal.SIGTERM - 1)))
    except (OSError, ValueError):
        pass
    return False


def start_window_s(
    command: Sequence[str], env: dict[str, str] | None = None, timeout_s: float = 30.0
) -> float:
    """Seconds from exec of ``command`` to its own SIGTERM handler; the process is then
    stopped with SIGTERM and reaped. RuntimeError when it never installs one."""
    started = time.monotonic()
    process = subprocess.Popen(
        list(command), env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    try:
        while not handlers_in_place(process.pid):
            if process.poll() is not None or time.monotonic() - started > timeout_s:
                raise RuntimeError(f"{command[0]}: no SIGTERM handler (exit {process.poll()})")
            time.sleep(0.0002)
        window = time.monotonic() - started
        process.send_signal(signal.SIGTERM)
        process.wait(timeout=timeout_s)
        return window
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()


def launchers() -> dict[str, list[str]]:
    """Every launcher measured: the two references, then each node executable by its path."""
    from delta_bringup.processes import find_executable

    commands = {
        "floor": [sys.executable, "-c", _HANDLERS],
        "wrapper": [sys.executable, "-c", _WRAPPER_LOOKUP + _HANDLERS],
    }
    for package, executable in NODE_EXECUTABLES:
        commands[f"{package}/{executable}"] = [str(find_executable(package, executable))]
    return commands


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="scripts/bench_startup",
        description="The time from exec to a node executable's own SIGINT/SIGTERM handlers "
        "(before it, a Ctrl-C gives Python's traceback), against the bare interpreter's and a "
        "console-script wrapper's.",
    )
    parser.add_argument("--count", type=int, default=15, help="starts per launcher (15)")
    args = parser.parse_args(argv)
    if args.count < 1:
        parser.error("--count must be at least 1")
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    commands = launchers()
    windows: dict[str, list[float]] = {name: [] for name in commands}
    for round_ in range(args.count):
        for name, command in commands.items():  # interleaved: the load moves for all alike
            windows[name].append(start_window_s(command, env) * 1e3)
        print(f"[bench_startup] round {round_ + 1}/{args.count}", file=sys.stderr, flush=True)
    floor = statistics.median(windows["floor"])
    print(f"{'launcher':32s} {'median ms':>10s} {'max ms':>8s} {'/ floor':>8s}")
    for name, values in windows.items():
        median = statistics.median(values)
        print(f"{name:32s} {median:10.1f} {max(values):8.1f} {median / floor:8.2f}")
    nodes = [v for name, values in windows.items() if "/" in name for v in values]
    print(f"startup_window_ms={statistics.median(nodes):.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
