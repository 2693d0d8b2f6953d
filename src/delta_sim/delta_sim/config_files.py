"""Where a package's configuration file is found: one rule for every package.

In order: the environment variable naming the file; the repository's ``config/`` (the source
tree, which a --symlink-install build runs from); ``share/PACKAGE/config/`` under each prefix of
AMENT_PREFIX_PATH (an installed package); ``./config``. If none exists, the source-tree path is
returned, so that the error about the missing file names where it was expected.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml


def find_config_file(package: str, filename: str, env_var: str, module_file: str) -> Path:
    """The path of ``filename`` for ``package`` (see the module docstring for the order).

    ``module_file`` is the ``__file__`` of a module at src/PACKAGE/PACKAGE/MODULE.py, from which
    the repository root is found.
    """
    env = os.environ.get(env_var)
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


def load_keyed_yaml(path: Path, key: str, error: type[Exception], what: str) -> Any:
    """The value under the one top-level ``key`` of the YAML file ``path``.

    Raises ``error`` (naming the file) if it cannot be read, is not YAML, lacks ``key`` or has
    any other top-level key. ``what`` names the file's kind in the messages.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise error(f"cannot read {what} '{path}': {exc.strerror}") from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise error(f"{what} '{path}' is not valid YAML: {exc}") from None
    if not isinstance(doc, Mapping) or key not in doc:
        raise error(f"{what} '{path}': missing top-level key '{key}'")
    extra = [k for k in doc if k != key]
    if extra:
        raise error(f"{what} '{path}': unknown top-level key '{extra[0]}'")
    return doc[key]
