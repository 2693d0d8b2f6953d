"""A controller that crashes on purpose, for the tests of scripts/evaluate.

examples/pd_controller.py (loaded from its file), which answers every state as the example
does until the state of step ``--crash-step`` (default 500: t = 0.5 s at 1 ms), where it raises
``RuntimeError``: the process ends with a traceback and exit code 1, in every run. With
``--crash-joint jointN`` only that joint's controller crashes.

    python3 tests/ros/crashing_controller.py --joint joint1 [--crash-step 500] --ros-args ...
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "pd_controller.py"


def load_example():
    spec = importlib.util.spec_from_file_location("pd_controller_example", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main() -> int:
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--crash-step", type=int, default=500)
    parser.add_argument("--crash-joint", default="", help="only this joint crashes (default all)")
    args, rest = parser.parse_known_args(sys.argv[1:])
    sys.argv = [sys.argv[0], *rest]
    example = load_example()

    class Crashing(example.PDController):
        def answer(self, stamp: int) -> None:
            period_ns = round(self.get_parameter("control_period_s").value * 1e9)
            both = stamp in self.states and stamp in self.references
            mine = not args.crash_joint or self.joint == args.crash_joint
            if mine and both and stamp >= args.crash_step * period_ns:
                raise RuntimeError(f"crashing on purpose at step {args.crash_step}")
            super().answer(stamp)

    example.PDController = Crashing
    return example.main()


if __name__ == "__main__":
    sys.exit(main())
