"""A controller that does not leave when the run ends, for the tests of the runner's stop.

examples/pd_controller.py (loaded from its file), which answers every state as the example
does and returns from ``main()`` on /plant/run_end; then, with ``--after-run ignore-signals``,
it ignores SIGINT and SIGTERM and sleeps for ever (only SIGKILL ends it), or with
``--after-run wait-for-sigint`` it waits until SIGINT or SIGTERM and exits 0 (a controller that
leaves only when stopped).

    python3 stubborn_controller.py --after-run ignore-signals --joint joint1 --ros-args ...
"""

from __future__ import annotations

import argparse
import importlib.util
import signal
import sys
import time
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "pd_controller.py"


def main() -> int:
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--after-run", choices=("ignore-signals", "wait-for-sigint"))
    args, rest = parser.parse_known_args(sys.argv[1:])
    sys.argv = [sys.argv[0], *rest]
    spec = importlib.util.spec_from_file_location("pd_controller_example", EXAMPLE)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    example.main()
    if args.after_run == "ignore-signals":
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        while True:
            time.sleep(1.0)
    stopped = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stopped.append(True))
    while not stopped:
        time.sleep(0.05)
    return 0


if __name__ == "__main__":
    sys.exit(main())
