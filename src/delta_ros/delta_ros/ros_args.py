"""A node's ROS arguments (``--ros-args ... --params-file FILE``) refused in one line, not as
rcl's traceback.

``rclpy.init`` parses the ROS arguments in C (rcl): a ``--params-file`` that does not exist, or
that rcl's YAML parser rejects, a malformed ``-p`` or ``-r`` rule or an unknown log level raise
``RCLError`` with the C source locations in its text, after rcl has logged ``Failed to parse
global arguments`` on stderr itself; an unknown flag raises ``UnknownROSArgsError``. For a
node that is a configuration error like any other: :func:`init` turns it into
:class:`RosArgumentsError`, whose message is one line naming the argument and what is wrong, and
``delta_ros.run.init_ros`` prints it as ``[refused] ...`` and exits with code 2 (EXIT_CONFIG).

- Before rcl sees them, each ``--params-file`` is checked to exist, to be a file and to be
  readable (``stat`` and ``access`` only: a FIFO given as the file is not opened here).
- What rcl then rejects is its verdict, put in one line (its words without the C locations);
  when the file is not YAML at all, PyYAML's account of where it breaks replaces rcl's (rcl
  calls a missing bracket "Sequences can only be values and not keys"). Nothing rcl accepts is
  refused here.
- rcl's own log line about the failure goes to a pipe while ``rclpy.init`` runs, so the
  refusal is the only line; whatever else was written there is passed on to stderr.
"""

from __future__ import annotations

import contextlib
import os
import re
import stat
import sys
from collections.abc import Callable, Iterator, Sequence

import yaml

from delta_ros.config_files import yaml_problem

ROS_ARGS = "--ros-args"
PARAMS_FILE = "--params-file"
# ROS arguments that take a value (rcl's arguments.c), and those that do not
_WITH_VALUE = {
    "-r",
    "--remap",
    "-p",
    "--param",
    PARAMS_FILE,
    "-e",
    "--enclave",
    "--log-level",
    "--log-file-name",
    "--log-config-file",
}
_C_LOCATION = re.compile(r",? at /\S+?\.c:\d+")
_PARAMS_FILE_ERROR = re.compile(r"Couldn't parse params file: '--params-file (?P<path>.*?)'\.")
_RCL_FAILED_LINE = "Failed to parse global arguments"


class RosArgumentsError(ValueError):
    """A ROS argument rcl cannot take (a missing or unparsable --params-file, a bad rule)."""


def params_files(argv: Sequence[str]) -> list[str]:
    """The ``--params-file`` paths of ``argv``, in order: inside ``--ros-args`` sections (which
    end at ``--``), skipping the values of the other arguments that take one."""
    found: list[str] = []
    inside = False
    args = iter(argv)
    for arg in args:
        if arg == ROS_ARGS:
            inside = True
        elif arg == "--":
            inside = False
        elif inside and arg in _WITH_VALUE:
            value = next(args, None)
            if arg == PARAMS_FILE and value is not None:
                found.append(value)
    return found


def _shown(path: str) -> str:
    return repr(path) if not path.isprintable() else f"'{path}'"


def check_params_file(path: str) -> None:
    """Raise RosArgumentsError unless ``path`` is a readable file (without opening it)."""
    what = f"{PARAMS_FILE} {_shown(path)}"
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise RosArgumentsError(f"{what}: no such file") from None
    except (OSError, ValueError) as error:
        reason = getattr(error, "strerror", None) or str(error)
        raise RosArgumentsError(f"{what}: cannot read it: {reason}") from None
    if stat.S_ISDIR(info.st_mode):
        raise RosArgumentsError(f"{what}: is a directory, not a parameter file")
    if not os.access(path, os.R_OK):
        raise RosArgumentsError(f"{what}: cannot read it: permission denied")


def _one_line(text: str) -> str:
    return " ".join(_C_LOCATION.sub("", text).split())


def explain_rcl_error(message: str) -> str:
    """One line from the text of rcl's argument error (``RCLError``)."""
    text = _one_line(message)
    for prefix in ("failed to initialize rcl: ", "Failed to parse ROS arguments: "):
        text = text.removeprefix(prefix)
    match = _PARAMS_FILE_ERROR.search(text)
    if match is None:
        return f"ROS arguments: {text}"
    path = match.group("path")
    problem = text[match.end() :].strip().removeprefix("Error: ").strip()
    try:  # rcl has just read it: a file, and not a large one in practice
        with open(path, "rb") as stream:
            yaml.load(stream.read(), Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    except yaml.YAMLError as error:
        problem = f"not valid YAML: {yaml_problem(error)}"
    except Exception:  # rcl's words stand when PyYAML's cannot be had
        pass
    return f"{PARAMS_FILE} {_shown(path)}: not a parameter file rcl accepts: {problem}"


@contextlib.contextmanager
def _stderr_to_pipe() -> Iterator[Callable[[], str]]:
    """File descriptor 2 into a pipe (non-blocking: a flood is cut short, never a hang); yields
    a function returning what was written, valid after the block."""
    sys.stderr.flush()
    read_end, write_end = os.pipe()
    os.set_blocking(write_end, False)
    os.set_blocking(read_end, False)
    saved = os.dup(2)
    chunks: list[bytes] = []
    try:
        os.dup2(write_end, 2)
        yield lambda: b"".join(chunks).decode(errors="replace")
    finally:
        with contextlib.suppress(Exception):  # C stdio's buffer of stderr, if any
            import ctypes

            ctypes.CDLL(None).fflush(None)
        os.dup2(saved, 2)
        os.close(saved)
        os.close(write_end)
        with contextlib.suppress(BlockingIOError):
            while chunk := os.read(read_end, 65536):
                chunks.append(chunk)
        os.close(read_end)


def check(argv: Sequence[str]) -> None:
    """Raise RosArgumentsError (one line) unless rcl can parse the ROS arguments of ``argv``:
    each ``--params-file`` a readable file rcl's parser takes, every rule well formed. Needs no
    ROS context: ``delta_ros.entry.start`` runs it before a node's ``main``, so that a node whose
    ``main`` reads its arguments through rcl before ``init_ros`` is covered too."""
    if ROS_ARGS not in argv:
        return
    for path in params_files(argv):
        check_params_file(path)
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    from rclpy.utilities import remove_ros_args

    try:
        remove_ros_args(list(argv))
    except _rclpy.UnknownROSArgsError as error:
        raise RosArgumentsError(f"unknown ROS argument(s): {_one_line(str(error))}") from None
    except _rclpy.RCLError as error:
        raise RosArgumentsError(explain_rcl_error(str(error))) from None


def init(argv: Sequence[str], rcl_init: Callable[[list[str]], None]) -> None:
    """``rcl_init(argv)`` (``rclpy.init`` with the caller's options) after :func:`check`, its
    argument errors raised as RosArgumentsError with one line (module docstring)."""
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    check(argv)
    refusal = None
    with _stderr_to_pipe() as written:
        try:
            rcl_init(list(argv))
        except _rclpy.UnknownROSArgsError as error:
            refusal = f"unknown ROS argument(s): {_one_line(str(error))}"
        except _rclpy.RCLError as error:
            if "Couldn't parse" not in str(error):
                raise
            refusal = explain_rcl_error(str(error))
    rest = [line for line in written().splitlines(keepends=True) if _RCL_FAILED_LINE not in line]
    if rest:
        sys.stderr.write("".join(rest))
        sys.stderr.flush()
    if refusal is not None:
        raise RosArgumentsError(refusal)
