"""Where a package's configuration file is found: one rule for every package.

In order: the environment variable naming the file; the repository's ``config/`` (the source
tree, which a --symlink-install build runs from); ``share/PACKAGE/config/`` under each prefix of
AMENT_PREFIX_PATH (an installed package); ``./config``. If none exists, the source-tree path is
returned, so that the error about the missing file names where it was expected.

Reading one is guarded against hostile content: at most ``MAX_CONFIG_BYTES`` are read (a
device or a runaway file given as a path is refused, not swallowed), the text must be UTF-8,
and anything the YAML parser or its constructors raise (syntax, nesting deeper than libyaml's
limit, a 5000-digit integer, an invalid date) becomes the caller's one-line error naming the
file. Aliases are shared by the parser, not expanded, so an alias bomb costs nothing here; the
messages about values use ``delta_ros.param_spec.brief_repr`` so that it costs nothing there.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from delta_ros import environment
from delta_ros.param_spec import brief_repr

#: Larger configuration files are refused before parsing (the shipped ones are a few kB) [bytes].
MAX_CONFIG_BYTES = 1_000_000
# libyaml's parser when PyYAML has it (the wheels and Debian's python3-yaml do): ten times
# faster, and it refuses nesting deeper than 1000 levels instead of recursing.
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def find_config_file(package: str, filename: str, env_var: str, module_file: str) -> Path:
    """The path of ``filename`` for ``package`` (see the module docstring for the order).

    ``module_file`` is the ``__file__`` of a module at src/PACKAGE/PACKAGE/MODULE.py, from which
    the repository root is found.
    """
    env = environment.config_file(env_var)
    if env:
        return Path(env)
    here = Path(module_file).resolve()
    repo = here.parents[3] / "config" / filename if len(here.parents) > 3 else None
    if repo is not None and repo.is_file():
        return repo
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            candidate = Path(prefix) / "share" / package / "config" / filename
            if candidate.is_file():
                return candidate
    cwd = Path.cwd() / "config" / filename
    if cwd.is_file():
        return cwd
    return repo if repo is not None else cwd


def yaml_problem(exc: yaml.YAMLError) -> str:
    """The parser's complaint and where, on one line (also for ``delta_ros.ros_args``)."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None) or str(exc)
    context = getattr(exc, "context", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    return " ".join(f"{context + ': ' if context else ''}{problem}{where}".split())


def load_yaml_file(path: Path, error: type[Exception], what: str) -> Any:
    """The one YAML document of the file ``path`` (safe types only).

    Raises ``error`` with a one-line message naming the file if it cannot be read, is larger
    than ``MAX_CONFIG_BYTES``, is not UTF-8 or not YAML. ``what`` names the file's kind.
    """
    # a path with a line break or a NUL byte in it is shown escaped: the message stays one line
    where = f"'{path}'" if str(path).isprintable() else brief_repr(str(path))
    try:
        with Path(path).open("rb") as stream:
            raw = stream.read(MAX_CONFIG_BYTES + 1)
    except OSError as exc:
        raise error(f"cannot read {what} {where}: {exc.strerror or exc}") from None
    except ValueError as exc:  # a NUL byte in the path
        raise error(f"cannot read {what} {where}: {exc}") from None
    if len(raw) > MAX_CONFIG_BYTES:
        raise error(f"{what} {where} is larger than {MAX_CONFIG_BYTES} bytes")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{what} {where} is not UTF-8 text (byte {exc.start})") from None
    try:
        return yaml.load(text, Loader=_LOADER)  # a safe loader: SafeConstructor either way
    except yaml.YAMLError as exc:
        raise error(f"{what} {where} is not valid YAML: {yaml_problem(exc)}") from None
    except (ValueError, TypeError, OverflowError, RecursionError) as exc:
        # raised by the constructors of a well-formed node: int('9' * 5000), a 13th month,
        # or (pure-Python parser only) nesting deeper than the interpreter's stack
        problem = " ".join(str(exc).split()) or type(exc).__name__
        raise error(f"{what} {where} has a value YAML cannot hold: {problem[:200]}") from None


def load_keyed_yaml(path: Path, key: str, error: type[Exception], what: str) -> Any:
    """The value under the one top-level ``key`` of the YAML file ``path``.

    Raises ``error`` (naming the file) if it cannot be read, is not YAML (see
    :func:`load_yaml_file`), lacks ``key`` or has any other top-level key. ``what`` names the
    file's kind in the messages.
    """
    doc = load_yaml_file(path, error, what)
    if not isinstance(doc, Mapping) or key not in doc:
        raise error(f"{what} '{path}': missing top-level key '{key}'")
    extra = [k for k in doc if k != key]
    if extra:
        raise error(f"{what} '{path}': unknown top-level key {brief_repr(extra[0])}")
    return doc[key]
