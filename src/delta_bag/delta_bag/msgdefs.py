"""Full message definitions and type hashes of installed ROS 2 message types.

A rosbag2 MCAP schema (encoding ``ros2msg``) holds a type's complete definition: the type's own
.msg text first, then every dependency, each preceded by a line of 80 ``=`` and a line
``MSG: <name>``. rosbag2 (rosbag2_cpp LocalMessageDefinitionSource) builds it like this, and so
does this module:

- dependencies of a .msg text are the field types matched by
  ``(?:^|\\n)\\s*([a-zA-Z0-9_/]+)(?:\\[[^\\]]*\\])?\\s+`` that are not primitives; a name without
  ``/`` belongs to the same package (``Marker`` in visualization_msgs ->
  ``visualization_msgs/Marker``);
- they are taken in sorted order, depth first, each type once per definition;
- the ``MSG:`` line names the dependency as the field wrote it (``std_msgs/Header``), and the
  text of ``pkg/Type`` is read from ``share/pkg/msg/Type.msg``;
- full text = text(root) + for each new dependency: "\\n" + "=" * 80 + "\\n" + "MSG: dep\\n"
  + full text of dep (recursively).

Definitions are looked up under each prefix of the ament index
(``ament_index_python.get_search_paths``: AMENT_PREFIX_PATH's existing directories) and then
under this interpreter's prefix (a virtual environment holding the ROS 2 wheels). The type hash
(``RIHS01_<64 hex>``, REP 2011) is read from ``share/pkg/msg/Type.json`` (``type_hashes``), the
file rosidl generates next to the .msg.
"""

from __future__ import annotations

import json
import re
import sys
from functools import lru_cache
from pathlib import Path

from delta_bag.errors import DefinitionNotFoundError

__all__ = [
    "SEPARATOR",
    "PRIMITIVE_TYPES",
    "search_prefixes",
    "split_type_name",
    "find_interface_file",
    "parse_dependencies",
    "message_definition",
    "type_hash",
    "split_definition",
]

SEPARATOR = "=" * 80
PRIMITIVE_TYPES = frozenset(
    {
        "bool",
        "byte",
        "char",
        "float32",
        "float64",
        "int8",
        "uint8",
        "int16",
        "uint16",
        "int32",
        "uint32",
        "int64",
        "uint64",
        "string",
        "wstring",
    }
)
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_NAME = r"[a-zA-Z][a-zA-Z0-9_]*"
_TYPE_NAME = re.compile(rf"^({_NAME})/(?:({_NAME})/)?({_NAME})$")
_HASH = re.compile(r"^RIHS01_[0-9a-f]{64}$")
_MAX_DEPTH = 50


def search_prefixes() -> list[Path]:
    """Install prefixes searched for ``share/PKG``: the ament index's, then ``sys.prefix``."""
    try:
        from ament_index_python.search_paths import get_search_paths

        prefixes = [Path(p) for p in get_search_paths()]
    except (ImportError, OSError):  # no ROS environment; AMENT_PREFIX_PATH unset
        prefixes = []
    for extra in (Path(sys.prefix),):
        if extra not in prefixes:
            prefixes.append(extra)
    return prefixes


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """(package, namespace, name) of ``pkg/msg/Type`` or ``pkg/Type`` (namespace ``msg``)."""
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise DefinitionNotFoundError(
            f"type name '{type_name}' is not of the form pkg/msg/Type or pkg/Type"
        )
    package, namespace, name = match.groups()
    return package, namespace or "msg", name


def find_interface_file(
    type_name: str, extension: str = ".msg", prefixes: list[Path] | None = None
) -> Path:
    """Path of ``share/pkg/<ns>/Type<extension>`` in the first prefix that has it."""
    package, namespace, name = split_type_name(type_name)
    searched = search_prefixes() if prefixes is None else prefixes
    for prefix in searched:
        path = prefix / "share" / package / namespace / f"{name}{extension}"
        if path.is_file():
            return path
    raise DefinitionNotFoundError(
        f"no {package}/{namespace}/{name}{extension} under any prefix "
        f"{[str(p) for p in searched]} (is the package installed and its prefix on "
        "AMENT_PREFIX_PATH?)"
    )


def parse_dependencies(text: str, package: str) -> list[str]:
    """Sorted, de-duplicated non-primitive field types of a .msg ``text`` of ``package``."""
    found = set()
    for match in _FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in PRIMITIVE_TYPES:
            continue
        found.add(field_type if "/" in field_type else f"{package}/{field_type}")
    return sorted(found)


@lru_cache(maxsize=256)
def _read_text(type_name: str, prefixes: tuple[Path, ...] | None) -> str:
    path = find_interface_file(type_name, ".msg", None if prefixes is None else list(prefixes))
    return path.read_text(encoding="utf-8")


def message_definition(type_name: str, prefixes: list[Path] | None = None) -> str:
    """The complete ``ros2msg`` definition of ``type_name`` (rosbag2's concatenation).

    Parameters
    ----------
    type_name : str
        ``pkg/msg/Type`` (or ``pkg/Type``).
    prefixes : list of Path, optional
        Install prefixes to search instead of :func:`search_prefixes`.

    Returns
    -------
    str
        The root .msg text, then each dependency after its two-line separator.

    Raises
    ------
    DefinitionNotFoundError
        The type or one of its dependencies has no installed .msg file.
    """
    key = None if prefixes is None else tuple(prefixes)
    seen: set[str] = set()

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            raise DefinitionNotFoundError(
                f"recursion limit resolving the definition of {type_name}"
            )
        text = _read_text(name, key)
        package = split_type_name(name)[0]
        result = text
        for dependency in parse_dependencies(text, package):
            if dependency in seen:
                continue
            seen.add(dependency)
            result += "\n" + SEPARATOR + "\n" + f"MSG: {dependency}\n"
            result += append(dependency, depth - 1)
        return result

    return append(type_name, _MAX_DEPTH)


def type_hash(type_name: str, prefixes: list[Path] | None = None) -> str:
    """The REP-2011 type hash ``RIHS01_<hex>`` of ``pkg/msg/Type`` from its installed .json."""
    package, namespace, name = split_type_name(type_name)
    full = f"{package}/{namespace}/{name}"
    path = find_interface_file(full, ".json", prefixes)
    try:
        entries = json.loads(path.read_text(encoding="utf-8"))["type_hashes"]
    except (OSError, ValueError, KeyError) as error:
        raise DefinitionNotFoundError(f"{path} has no readable 'type_hashes' ({error})") from None
    for entry in entries:
        if entry.get("type_name") == full:
            value = entry.get("hash_string", "")
            if not _HASH.match(value):
                raise DefinitionNotFoundError(
                    f"{path}: hash of {full} is not RIHS01_<64 hex>: {value!r}"
                )
            return value
    raise DefinitionNotFoundError(f"{path}: no type hash for {full}")


def split_definition(full_text: str, type_name: str) -> dict[str, str]:
    """Sections of a full ``ros2msg`` definition by type name (root under ``type_name``)."""
    sections: dict[str, str] = {}
    current = type_name
    lines: list[str] = []
    for line in full_text.split("\n"):
        if line == SEPARATOR:
            continue
        if line.startswith("MSG: "):
            sections[current] = "\n".join(lines)
            current, lines = line[5:].strip(), []
            continue
        lines.append(line)
    sections[current] = "\n".join(lines)
    return sections
