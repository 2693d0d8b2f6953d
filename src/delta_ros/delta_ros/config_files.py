"""Where a package's configuration is found: one finder for every package, on the ament index.

A file ``filename`` of ``package`` is, in order: the one the environment variable names (an
override: nothing else is searched); the repository's ``config/`` when the code runs from a
source checkout (a ``--symlink-install`` build does: a file added there is seen without a
reinstall, under the repository's paths); ``share/PACKAGE/config/`` of the installed package
(``ament_index_python.get_package_share_directory``). :func:`find_config_file` returns the
first that exists; :func:`find_config_dir` a whole directory (the bring-up's, with ``scenarios/``)
and refuses, on one line naming what was searched, when there is none.

Reading one is guarded against hostile content: at most ``MAX_CONFIG_BYTES`` are read (a
device or a runaway file given as a path is refused, not swallowed), the text must be UTF-8,
and anything the YAML parser or its constructors raise (syntax, nesting deeper than libyaml's
limit, a 5000-digit integer, an invalid date) becomes the caller's one-line error naming the
file. Aliases are shared by the parser, not expanded, so an alias bomb costs nothing here; the
messages about values use ``delta_ros.param_spec.brief_repr`` so that it costs nothing there.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from delta_ros import environment
from delta_ros.param_spec import brief_repr

__all__ = [
    "MAX_CONFIG_BYTES",
    "ConfigNotFoundError",
    "config_candidates",
    "find_config_dir",
    "find_config_file",
    "load_keyed_yaml",
    "load_yaml_file",
    "package_share",
    "yaml_problem",
]

#: Larger configuration files are refused before parsing (the shipped ones are a few kB) [bytes].
MAX_CONFIG_BYTES = 1_000_000
# libyaml's parser when PyYAML has it (the wheels and Debian's python3-yaml do): ten times
# faster, and it refuses nesting deeper than 1000 levels instead of recursing.
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class ConfigNotFoundError(LookupError):
    """No configuration directory where it was searched (the message names the places)."""


def package_share(package: str) -> Path | None:
    """``share/PACKAGE`` of the installed ``package`` through the ament index, or None when it
    is not installed, no prefix is set or ament_index_python is missing (no ROS environment)."""
    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError:
        return None
    try:
        return Path(get_package_share_directory(package))
    except (LookupError, ValueError, OSError):  # PackageNotFoundError; AMENT_PREFIX_PATH unset
        return None


def _checkout_config(module_file: str | None) -> Path | None:
    """The repository's ``config/`` if ``module_file`` (default: this module), a module at
    src/PACKAGE/PACKAGE/MODULE.py, runs from a source checkout that has one."""
    here = Path(module_file or __file__).resolve()
    if len(here.parents) <= 3 or not (here.parents[1] / "package.xml").is_file():
        return None
    config = here.parents[3] / "config"
    return config if config.is_dir() else None


def config_candidates(
    package: str, filename: str = "", env_var: str | None = None, module_file: str | None = None
) -> list[Path]:
    """The places searched for ``filename`` of ``package`` (its config directory when
    ``filename`` is empty), in order (see the module docstring): the override alone when
    ``env_var`` names one, else the checkout's ``config/`` and the installed share's."""
    override = environment.config_file(env_var) if env_var else None
    if override:
        return [Path(override)]
    out = []
    checkout = _checkout_config(module_file)
    if checkout is not None:
        out.append(checkout / filename if filename else checkout)
    share = package_share(package)
    if share is not None:
        out.append(share / "config" / filename if filename else share / "config")
    return out


def find_config_file(
    package: str, filename: str, env_var: str | None = None, module_file: str | None = None
) -> Path:
    """The path of ``filename`` for ``package``: the first of :func:`config_candidates` that
    exists. If none does, the first searched (``config/FILENAME`` when nothing was), so that the
    reader's error names where the file was expected.

    ``env_var`` names the override variable (``delta_ros.environment``); ``module_file`` is the
    ``__file__`` of a module of the package, from which its checkout is found (default: this
    module's, in the same repository).
    """
    candidates = config_candidates(package, filename, env_var, module_file)
    for path in candidates:
        if path.is_file():
            return path
    return candidates[0] if candidates else Path("config") / filename


def find_config_dir(
    package: str, marker: str, env_var: str | None = None, module_file: str | None = None
) -> Path:
    """The configuration directory of ``package``: the first of :func:`config_candidates` that
    holds the file ``marker`` (the override as given).

    Raises
    ------
    ConfigNotFoundError
        None does; the one-line message names each place searched.
    """
    candidates = config_candidates(package, "", env_var, module_file)
    if env_var and environment.config_file(env_var):
        return candidates[0]
    for path in candidates:
        if (path / marker).is_file():
            return path
    searched = ", ".join(str(p) for p in candidates) or "no checkout, no installed share"
    hint = f"source the workspace, or set {env_var}" if env_var else "source the workspace"
    raise ConfigNotFoundError(
        f"no config directory of {package} with {marker} (searched: {searched}; {hint})"
    )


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
