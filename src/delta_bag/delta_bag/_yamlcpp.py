"""A tiny YAML emitter that writes what yaml-cpp's default emitter writes for rosbag2's nodes.

rosbag2 builds its metadata with yaml-cpp (``YAML::Dump`` / ``ofstream << node``). Its block
style is: a map's children two columns deeper than the key; a sequence under a key indented by
two columns with ``- `` items; a map inside a sequence item starting on the dash line; empty
sequences as ``[]``, empty maps as ``{}``, a null node as ``~``; strings plain when they are
valid plain scalars, otherwise double-quoted with escapes; no trailing newline.

Only the shapes rosbag2 emits are supported: nested dicts (insertion order is kept), lists,
str, int, bool and None.
"""

from __future__ import annotations

import re
from typing import Any

__all__ = ["dump", "quote"]

_PLAIN = re.compile(r"^[A-Za-z0-9_/.][A-Za-z0-9_/.\-+]*$")
_KEYWORDS = {
    "~",
    "null",
    "Null",
    "NULL",
    "true",
    "True",
    "TRUE",
    "false",
    "False",
    "FALSE",
    "yes",
    "Yes",
    "YES",
    "no",
    "No",
    "NO",
    "on",
    "On",
    "ON",
    "off",
    "Off",
    "OFF",
    "y",
    "Y",
    "n",
    "N",
}
_NUMBER = re.compile(
    r"^[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?$|^0x[0-9a-fA-F]+$|"
    r"^0o[0-7]+$|^[-+]?\.(inf|Inf|INF)$|^\.(nan|NaN|NAN)$"
)


def quote(text: str) -> str:
    """``text`` as a YAML scalar: plain if unambiguous, else double-quoted with escapes."""
    if text and _PLAIN.match(text) and text not in _KEYWORDS and not _NUMBER.match(text):
        return text
    escaped = (
        text.replace("\\", "\\\\")
        .replace('"', '\\"')
        .replace("\n", "\\n")
        .replace("\t", "\\t")
        .replace("\r", "\\r")
    )
    return f'"{escaped}"'


def _scalar(value: Any) -> str:
    if value is None:
        return "~"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return quote(value)
    raise TypeError(f"cannot emit {type(value).__name__} as a rosbag2 YAML scalar")


def _is_block(value: Any) -> bool:
    return isinstance(value, (dict, list)) and len(value) > 0


def _flow_empty(value: Any) -> str:
    return "{}" if isinstance(value, dict) else "[]"


def _lines(value: Any, indent: int) -> list[str]:
    """Lines of a non-empty block node whose first column is ``indent``."""
    pad = " " * indent
    out: list[str] = []
    if isinstance(value, dict):
        for key, child in value.items():
            if _is_block(child):
                out.append(f"{pad}{quote(str(key))}:")
                out.extend(_lines(child, indent + 2))
            elif isinstance(child, (dict, list)):
                out.append(f"{pad}{quote(str(key))}: {_flow_empty(child)}")
            else:
                out.append(f"{pad}{quote(str(key))}: {_scalar(child)}")
    else:
        for child in value:
            if _is_block(child):
                inner = _lines(child, indent + 2)
                out.append(f"{pad}- {inner[0][indent + 2 :]}")
                out.extend(inner[1:])
            elif isinstance(child, (dict, list)):
                out.append(f"{pad}- {_flow_empty(child)}")
            else:
                out.append(f"{pad}- {_scalar(child)}")
    return out


def dump(value: Any) -> str:
    """``value`` as yaml-cpp's ``YAML::Dump`` would write it (no trailing newline)."""
    if _is_block(value):
        return "\n".join(_lines(value, 0))
    if isinstance(value, (dict, list)):
        return _flow_empty(value)
    return _scalar(value)
