"""``python -m delta_ros.command MODULE [ARGS ...]``: run the command line ``MODULE.main()``
through ``delta_ros.entry.start_command`` (a Ctrl-C during its imports is one line and exit 130,
not a traceback). The thin scripts (scripts/bringup, scripts/demo, scripts/experiment) start
their package code this way; ``sys.argv`` is then ``[MODULE, ARGS ...]``, as for ``python -m
MODULE ARGS ...``.

No imports beyond ``delta_ros.entry``: this runs before the command's handlers are in place.
"""

import sys

from delta_ros.entry import start_command

if __name__ == "__main__":
    if len(sys.argv) < 2:
        print("usage: python -m delta_ros.command MODULE [ARGS ...]", file=sys.stderr)
        sys.exit(2)
    sys.argv = sys.argv[1:]
    sys.exit(start_command(sys.argv[0]))
