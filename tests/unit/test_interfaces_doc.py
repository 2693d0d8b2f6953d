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


def test_the_page_shows_the_by_hand_defaults_beside_the_table_defaults() -> None:
    """A node started by hand takes its block of config/node_defaults.yaml (the plant: 5 s,
    the triangle disturbance; each controller: its b0), not the table's default: the page says
    both, in each node's row, where they differ."""
    import yaml

    page = (REPO / "docs" / "interfaces.md").read_text()
    document = yaml.safe_load((REPO / "config" / "node_defaults.yaml").read_text())
    tables = interfaces.node_parameters()
    blocks = {
        "/plant": "/plant",
        "/trajectory": "/trajectory",
        "/jointN/controller": "/joint1/controller",
    }
    differing = 0
    for name, block_name in blocks.items():
        node = next(n for n in interfaces.NODES if n.name == name)
        section = page.split(f"\n## {node.executable}\n", 1)[1].split("\n## ", 1)[0]
        assert "| table default | by hand |" in section
        rows = {
            line.split("|")[1].strip().strip("`"): [c.strip() for c in line.split("|")[1:-1]]
            for line in section.splitlines()
            if line.startswith("| `")
        }
        for spec in tables[name]:
            value = document[block_name]["ros__parameters"].get(spec.name, spec.default)
            cells = rows[spec.name]
            assert cells[2] == f"`{spec.default!r}`"[:42] or cells[2].endswith("...`")
            if value != spec.default:
                differing += 1
                text = repr(value)
                assert cells[3].startswith(f"`{text[:37]}"), f"{name} {spec.name}: {cells}"
            else:
                assert cells[3] == "", f"{name} {spec.name}: {cells}"
    assert differing >= 3  # duration_s, disturbance_type, b0 at least
    plant = page.split("\n## plant\n", 1)[1].split("\n## ", 1)[0]
    assert "| `duration_s` | float | `0.0` | `5.0` |" in plant
    assert "| `disturbance_type` | str | `'none'` | `'triangle'` |" in plant
    controller = page.split("\n## controller\n", 1)[1].split("\n## ", 1)[0]
    assert "| `b0` | float | `0.0` | `0.39068" in controller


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
