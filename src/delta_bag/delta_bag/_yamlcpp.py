"""A small YAML emitter that writes, byte for byte, what yaml-cpp's default emitter writes for
the nodes rosbag2 builds (``YAML::Dump(node)`` and ``ofstream << node``).

The rules, as read in yaml-cpp 0.8.0 (Jazzy's yaml_cpp_vendor 9.x; 0.6.3 and 0.7.0 emit the same
for these nodes): ``src/emitter.cpp`` (``EmitEndSeq``, ``EmitEndMap``,
``BlockMapPrepareSimpleKeyValue``, ``BlockSeqPrepareNode``), ``src/emitterstate.cpp``
(``StartedGroup``: a group's children sit ``indent`` = 2 columns deeper than its parent's),
``src/emitterutils.cpp`` (``IsValidPlainScalar``, ``WriteDoubleQuotedString``) and
``src/exp.h`` (the character classes):

- block style throughout. A map's keys start at its column; ``key: scalar`` on one line; a
  non-empty map or sequence under a key starts on the next line, two columns deeper; sequence
  items are ``- item`` at the sequence's column, a map item starting on the dash line;
- an EMPTY sequence or map is forced to flow style when it ends, and is written at the column
  its block form would have had: under a key that is the next line, two columns deeper
  (``key:\\n  []``, ``key:\\n  {}``); as a sequence item, an empty sequence also goes to the next
  line (``-\\n  []``) and an empty map stays on the dash line (``- {}``); at the top, ``[]`` or
  ``{}``;
- a null node is ``~``; ``true``/``false`` and integers are plain (yaml-cpp stores every scalar
  as its text: rosbag2's numbers and bools are strings by the time they are emitted);
- a string is plain when ``IsValidPlainScalar`` accepts it, else double-quoted. Plain: not
  empty and not ``~``/``null``/``Null``/``NULL``; its first character is not a blank, a break
  or one of ``,[]{}#&*!|>'"%@``; a leading ``-``, ``?`` or ``:`` must be followed by a
  non-blank; no trailing space; nowhere ``: ``/a final ``:``, `` #``, ``&``, a tab, a break,
  a UTF-8 byte-order mark or a non-printable character (C0 controls but LF/CR/TAB, DEL, C1
  controls but NEL). yaml-cpp does NOT quote strings that look like numbers or booleans
  (``"123"`` is written ``123``);
- double-quoted: ``\\"`` ``\\\\`` ``\\n`` ``\\t`` ``\\r`` ``\\b`` ``\\f``; other code points
  below 0x20 and 0x80-0xA0 as ``\\xhh``, U+FEFF as ``\\ufeff``; everything else as UTF-8 (a
  code point yaml-cpp's decoder rejects becomes U+FFFD); a plain string is written as it is;
- no trailing newline.

Only the shapes rosbag2 emits are supported: nested dicts (insertion order kept), lists, str,
int, bool and None. This is this project's own implementation of those rules.
"""

from __future__ import annotations

from typing import Any

__all__ = ["dump", "quote", "is_plain"]

_INDENT = 2
_NULL_STRINGS = {"", "~", "null", "Null", "NULL"}
_NEVER_FIRST = set(",[]{}#&*!|>'\"%@`")
_BLANK_OR_BREAK = {" ", "\t", "\n", "\r"}
# exp.h NotPrintable (as code points: yaml-cpp tests the UTF-8 bytes 0xC2 0x80-0x84, 0x86-0x9F)
_NOT_PRINTABLE = (
    {chr(c) for c in range(0x00, 0x09)}
    | {"\x0b", "\x0c", "\x7f"}
    | {chr(c) for c in range(0x0E, 0x20)}
    | {chr(c) for c in range(0x80, 0x85)}
    | {chr(c) for c in range(0x86, 0xA0)}
)
_SIMPLE_ESCAPES = {'"': '\\"', "\\": "\\\\", "\n": "\\n", "\t": "\\t", "\r": "\\r", "\b": "\\b"}
_SIMPLE_ESCAPES["\f"] = "\\f"


def is_plain(text: str) -> bool:
    """Whether yaml-cpp writes ``text`` as a plain scalar in block context."""
    if text in _NULL_STRINGS:
        return False
    first = text[0]
    if first in _BLANK_OR_BREAK or first in _NEVER_FIRST:
        return False
    if first in "-?:" and (len(text) == 1 or text[1] in _BLANK_OR_BREAK):
        return False
    if text.endswith(" "):
        return False
    for i, ch in enumerate(text):
        following = text[i + 1] if i + 1 < len(text) else ""
        if ch == ":" and (following == "" or following in _BLANK_OR_BREAK):
            return False
        if ch in _BLANK_OR_BREAK and following == "#":
            return False
        if ch in ("&", "\t", "\n", "\r", "\ufeff") or ch in _NOT_PRINTABLE:
            return False
    return True


def _code_point(ch: str) -> str:
    """What yaml-cpp's UTF-8 decoder makes of ``ch`` (invalid code points become U+FFFD)."""
    cp = ord(ch)
    if 0xD800 <= cp <= 0xDFFF or (cp & 0xFFFE) == 0xFFFE or 0xFDD0 <= cp <= 0xFDEF:
        return "\ufffd"
    return ch


def _double_quoted(text: str) -> str:
    out = ['"']
    for raw in text:
        ch = _code_point(raw)
        cp = ord(ch)
        if ch in _SIMPLE_ESCAPES:
            out.append(_SIMPLE_ESCAPES[ch])
        elif cp < 0x20 or 0x80 <= cp <= 0xA0:
            out.append(f"\\x{cp:02x}")
        elif cp == 0xFEFF:
            out.append("\\ufeff")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


def quote(text: str) -> str:
    """``text`` as yaml-cpp writes a string scalar: plain if it may be, else double-quoted."""
    return text if is_plain(text) else _double_quoted(text)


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


def _is_group(value: Any) -> bool:
    return isinstance(value, (dict, list))


def _empty_flow(value: Any) -> str:
    return "{}" if isinstance(value, dict) else "[]"


def _lines(value: Any, indent: int) -> list[str]:
    """Lines of a non-empty block group whose entries start at column ``indent``."""
    pad = " " * indent
    deeper = " " * (indent + _INDENT)
    out: list[str] = []
    if isinstance(value, dict):
        for key, child in value.items():
            head = f"{pad}{quote(str(key))}:"
            if not _is_group(child):
                out.append(f"{head} {_scalar(child)}")
            elif child:
                out.append(head)
                out.extend(_lines(child, indent + _INDENT))
            else:  # forced to flow at its block column: the next line, two deeper
                out += [head, f"{deeper}{_empty_flow(child)}"]
        return out
    for child in value:
        if not _is_group(child):
            out.append(f"{pad}- {_scalar(child)}")
        elif isinstance(child, dict) and child:
            inner = _lines(child, indent + _INDENT)
            out.append(f"{pad}- {inner[0][indent + _INDENT :]}")
            out.extend(inner[1:])
        elif isinstance(child, dict):  # an empty map stays on the dash line
            out.append(f"{pad}- {{}}")
        else:  # a sequence item that is a sequence starts on the next line
            out.append(f"{pad}-")
            out.extend(_lines(child, indent + _INDENT) if child else [f"{deeper}[]"])
    return out


def dump(value: Any) -> str:
    """``value`` as yaml-cpp's ``YAML::Dump`` would write it (no trailing newline)."""
    if _is_group(value):
        return "\n".join(_lines(value, 0)) if value else _empty_flow(value)
    return _scalar(value)
