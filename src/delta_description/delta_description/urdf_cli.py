"""``ros2 run delta_description urdf [--robot FILE] [--output FILE]``: print (or write) the URDF
of a robot parameter file (default config/robot.yaml), as delta_sim.description generates it and
the plant publishes it on /robot_description. For a Jazzy installation's robot_state_publisher
or a URDF viewer; src/delta_description/urdf/delta.urdf is this command's output for the default
file (a unit test keeps them equal)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from delta_sim.description import DeltaDescription
from delta_sim.errors import DeltaSimError
from delta_sim.params import load_robot_params


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ros2 run delta_description urdf", description=__doc__)
    parser.add_argument(
        "--robot", type=Path, help="robot parameter file (default config/robot.yaml)"
    )
    parser.add_argument("--output", type=Path, help="write here instead of standard output")
    args = parser.parse_args(argv)
    try:
        text = DeltaDescription(load_robot_params(args.robot)).urdf()
    except DeltaSimError as error:
        print(f"[urdf] refused: {error}", file=sys.stderr)
        return 2
    if args.output:
        args.output.write_text(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
