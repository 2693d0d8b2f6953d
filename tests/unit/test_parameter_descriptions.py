"""Parameter descriptions are one line, module docstrings are API reference.

- Every ParamSpec of every node's table (``delta_bringup.interfaces.node_parameters()``) has a
  description of one line and at most ``MAX_DESCRIPTION`` characters: it is what
  ``ros2 param describe`` and ``--help`` print. What a parameter needs beyond that line is a
  note in ``delta_bringup.interfaces.PARAMETER_NOTES`` (docs/interfaces.md lists it under the
  node's table), and every note names a parameter of its node.
- Every module docstring under src/ is at most ``MAX_MODULE_DOCSTRING`` lines, but for the few
  modules in ``LONG_MODULE_DOCSTRINGS``: protocol, history and measurements belong in docs/.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from delta_bringup import interfaces

REPO = Path(__file__).resolve().parents[2]
MAX_DESCRIPTION = 120  # characters
MAX_MODULE_DOCSTRING = 40  # lines, as ast.get_docstring gives them
LONG_MODULE_DOCSTRINGS = {
    # at most three; each waits for its docstring to move into docs/
    "src/delta_studies/delta_studies/bench/bare_step.py",
}

_NODES = [node.name for node in interfaces.NODES]


def _long_descriptions(node: str) -> list[str]:
    return [
        f"{spec.name} ({len(spec.description)} characters): {spec.description!r}"
        for spec in interfaces.node_parameters()[node]
        if "\n" in spec.description
        or not spec.description.strip()
        or len(spec.description) > MAX_DESCRIPTION
    ]


@pytest.mark.parametrize(
    "node",
    _NODES,
)
def test_every_parameter_description_is_one_short_line(node: str) -> None:
    long = _long_descriptions(node)
    assert not long, (
        f"{node}: descriptions must be one line of at most {MAX_DESCRIPTION} characters; move "
        "the details into delta_bringup.interfaces.PARAMETER_NOTES:\n" + "\n".join(long)
    )


def test_every_note_names_a_parameter_of_its_node() -> None:
    tables = interfaces.node_parameters()
    stray = [
        f"{node}: {name}"
        for node, name in interfaces.PARAMETER_NOTES
        if node not in tables or name not in {spec.name for spec in tables[node]}
    ]
    assert not stray, "notes of parameters no node table has:\n" + "\n".join(stray)
    assert all("\n" not in text and text.strip() for text in interfaces.PARAMETER_NOTES.values())


def test_the_notes_are_listed_under_their_node_on_the_page() -> None:
    page = interfaces.format_page()
    for node in interfaces.NODES:
        section = page.split(f"\n## {node.executable}\n", 1)[1].split("\n## ", 1)[0]
        for (name_node, name), text in interfaces.PARAMETER_NOTES.items():
            if name_node == node.name:
                assert f"\n- `{name}`: {text}\n" in section, f"{node.name}: note of {name}"


def _module_docstring_lines() -> dict[str, int]:
    out = {}
    for path in sorted((REPO / "src").rglob("*.py")):
        docstring = ast.get_docstring(ast.parse(path.read_text(), filename=str(path)))
        out[path.relative_to(REPO).as_posix()] = len(docstring.splitlines()) if docstring else 0
    return out


def test_module_docstrings_are_at_most_40_lines_but_for_the_listed_few() -> None:
    assert len(LONG_MODULE_DOCSTRINGS) <= 3
    lines = _module_docstring_lines()
    assert set(lines) >= LONG_MODULE_DOCSTRINGS, "a listed module no longer exists"
    long = {
        name: n
        for name, n in lines.items()
        if n > MAX_MODULE_DOCSTRING and name not in LONG_MODULE_DOCSTRINGS
    }
    assert not long, (
        f"module docstrings over {MAX_MODULE_DOCSTRING} lines (keep the API reference, move "
        f"protocol, history and measurements into docs/): {long}"
    )
