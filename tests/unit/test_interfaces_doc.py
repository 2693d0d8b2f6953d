"""docs/interfaces.md and the README's node table are what the nodes' parameter tables say.

docs/interfaces.md must equal ``delta_bringup.interfaces.format_page()`` (regenerate it with
``python -m delta_bringup.interfaces --write``), and README.md must hold
``graph_table()`` verbatim, each row linking to its node's table. A parameter added to,
removed from or changed in a node's ParamSpec table makes this fail until the pages follow.
The tables themselves are checked against what each node declares: the names its ``--help``
prints (tests/unit/test_help.py) and what it declares at start are the same tables.
"""

from __future__ import annotations

import re
from pathlib import Path

from delta_bringup import interfaces

REPO = Path(__file__).resolve().parents[2]


def test_interfaces_page_is_generated_from_the_tables() -> None:
    page = (REPO / "docs" / "interfaces.md").read_text()
    assert page == interfaces.format_page(), (
        "docs/interfaces.md is out of step with the nodes' parameter tables: "
        "python -m delta_bringup.interfaces --write"
    )


def test_every_parameter_of_every_node_is_on_the_page() -> None:
    page = (REPO / "docs" / "interfaces.md").read_text()
    tables = interfaces.node_parameters()
    for node in interfaces.NODES:
        section = page.split(f"\n## {node.executable}\n", 1)[1].split("\n## ", 1)[0]
        for spec in tables[node.name]:
            assert f"| `{spec.name}` |" in section, f"{node.name}: {spec.name} missing"
        assert section.count("\n| `") == len(tables[node.name])


def test_readme_holds_the_generated_node_table() -> None:
    readme = (REPO / "README.md").read_text()
    assert interfaces.graph_table() in readme, (
        "README.md's node table is out of step: python -m delta_bringup.interfaces --readme-table"
    )


def test_the_node_tables_are_the_ones_the_nodes_declare() -> None:
    """The table a node declares in its constructor (read from its source) is the one here."""
    declared = {
        "/plant": ("delta_sim/delta_sim/plant_node.py", "PLANT_PARAMETERS + NODE_PARAMETERS"),
        "/trajectory": (
            "delta_trajectory/delta_trajectory/trajectory_node.py",
            "TRAJECTORY_PARAMETERS + NODE_PARAMETERS",
        ),
        "/jointN/controller": (
            "delta_ladrc/delta_ladrc/controller_node.py",
            "CONTROLLER_PARAMETERS + NODE_PARAMETERS",
        ),
        "/recorder": ("delta_bag/delta_bag/recorder_node.py", "RECORDER_PARAMETERS"),
        "/live_view": ("delta_description/delta_description/live_node.py", "LIVE_PARAMETERS"),
    }
    assert set(declared) == set(interfaces.node_parameters())
    for name, (path, expression) in declared.items():
        source = (REPO / "src" / path).read_text()
        # declare_parameters(self, TABLE) or (self, TABLE, installed defaults), on any lines
        call = r"declare_parameters\(\s*self,\s*" + re.escape(expression) + r"\s*[,)]"
        assert re.search(call, source), f"{name}: {path} does not declare {expression}"
