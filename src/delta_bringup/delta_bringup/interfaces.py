"""docs/interfaces.md, generated: one interface table per node of the graph.

Each node's parameters come from its ParamSpec table (the one the node declares, the one
``--help`` prints), so the page cannot drift from the code; the topics each node publishes and
subscribes to are listed in ``NODES`` below (the node modules create them). Every node also
serves the standard parameter services (``~/list_parameters``, ``~/get_parameters``,
``~/set_parameters``, ``~/set_parameters_atomically``, ``~/describe_parameters``,
``~/get_parameter_types``) and ``~/get_type_description``.

    python -m delta_bringup.interfaces            # print the page
    python -m delta_bringup.interfaces --write    # write docs/interfaces.md (scripts/figures does)

``tests/unit/test_interfaces_doc.py`` fails when docs/interfaces.md differs from the print.

Each table shows both defaults: the table's (``ParamSpec.default``, what a node declares when it
has no block in config/node_defaults.yaml, as under another namespace, and what ``--help``
prints) and the one a node started by hand uses (its block of config/node_defaults.yaml, the
default scenario's parameters; delta_ros.node_defaults), where the two differ. What a
parameter needs beyond its one-line description (``ros2 param describe`` prints that line) is
a note in ``PARAMETER_NOTES``, listed under its node's table.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from delta_protocol.names import (
    APPLIED_TOPIC,
    CLOCK_TOPIC,
    CONTROLLER_FQN_PATTERN,
    DIAGNOSTICS_TOPIC,
    DISTURBANCE_TOPIC,
    EFFORT_TOPIC_PATTERN,
    ESO_TOPIC_PATTERN,
    JOINTS,
    LIVE_VIEW,
    PARAMETER_EVENTS_TOPIC,
    PLANT,
    PLATFORM_POSE_TOPIC,
    PLATFORM_REFERENCE_TOPIC,
    RECORDER,
    REFERENCE_TOPIC,
    ROBOT_DESCRIPTION_TOPIC,
    ROBOT_MARKERS_TOPIC,
    RUN_END_TOPIC,
    START_POSE_TOPIC,
    STATE_TOPIC,
    TF_STATIC_TOPIC,
    TF_TOPIC,
    TRAJECTORY,
    controller_fqn,
)
from delta_ros.param_spec import ParamSpec

__all__ = [
    "NODES",
    "NodeInterface",
    "PARAMETER_NOTES",
    "by_hand_defaults",
    "format_page",
    "graph_table",
    "main",
    "node_parameters",
]


@dataclass(frozen=True)
class NodeInterface:
    """One node of the graph: its name, how it is started, what it publishes and reads."""

    name: str  # fully qualified node name
    package: str
    executable: str
    summary: str
    publishes: tuple[str, ...]
    subscribes: tuple[str, ...]

    @property
    def anchor(self) -> str:
        """The heading's anchor on docs/interfaces.md: the heading is the executable's name."""
        return self.executable


NODES = (
    NodeInterface(
        PLANT,
        "delta_sim",
        "plant",
        "The robot: integrates the truth model one control period per step (lockstep) or on "
        f"the wall clock (realtime), owns {CLOCK_TOPIC}.",
        (
            CLOCK_TOPIC,
            STATE_TOPIC,
            f"{PLATFORM_POSE_TOPIC} (every 10th step)",
            f"{DISTURBANCE_TOPIC} (every 10th step)",
            ROBOT_MARKERS_TOPIC,
            f"{ROBOT_DESCRIPTION_TOPIC} (latched)",
            f"{TF_STATIC_TOPIC} (latched)",
            f"{TF_TOPIC} (every tf_rate_hz of simulated time)",
            DIAGNOSTICS_TOPIC,
            APPLIED_TOPIC,
            f"{RUN_END_TOPIC} (latched, once, when the run ends)",
        ),
        (f"{EFFORT_TOPIC_PATTERN} (N = 1, 2, 3)", START_POSE_TOPIC),
    ),
    NodeInterface(
        TRAJECTORY,
        "delta_trajectory",
        "trajectory",
        "The reference: joint positions, velocities and accelerations in windows of points "
        f"ahead of {CLOCK_TOPIC}.",
        (
            REFERENCE_TOPIC,
            f"{PLATFORM_REFERENCE_TOPIC} (every 10th step)",
            f"{START_POSE_TOPIC} (latched)",
        ),
        (CLOCK_TOPIC, RUN_END_TOPIC),
    ),
    NodeInterface(
        CONTROLLER_FQN_PATTERN,
        "delta_ladrc",
        "controller",
        "One joint's LADRC or PID (namespace /jointN: `--ros-args -r __ns:=/joint1`); "
        "`controllers joint1 joint2 joint3` runs the three in one process.",
        (
            EFFORT_TOPIC_PATTERN,
            f"{ESO_TOPIC_PATTERN} (LADRC, every 10th step)",
            APPLIED_TOPIC,
        ),
        (STATE_TOPIC, REFERENCE_TOPIC, RUN_END_TOPIC),
    ),
    NodeInterface(
        RECORDER,
        "delta_bag",
        "record",
        "Every topic of the graph (or those given) to a rosbag2 MCAP bag.",
        (),
        (
            f"every topic of the graph (docs/model.md section 9, with {PARAMETER_EVENTS_TOPIC}, "
            f"{APPLIED_TOPIC}, {DIAGNOSTICS_TOPIC}, {RUN_END_TOPIC})",
        ),
    ),
    NodeInterface(
        LIVE_VIEW,
        "delta_description",
        "live_view",
        "The running graph served over the Foxglove WebSocket protocol (`scripts/bringup "
        "--live`; docs/visualization.md).",
        (),
        (
            ROBOT_DESCRIPTION_TOPIC,
            TF_STATIC_TOPIC,
            TF_TOPIC,
            STATE_TOPIC,
            REFERENCE_TOPIC,
            ESO_TOPIC_PATTERN,
            DISTURBANCE_TOPIC,
            PLATFORM_POSE_TOPIC,
            PLATFORM_REFERENCE_TOPIC,
        ),
    ),
)


_SCHEDULE_NOTE = (
    'A JSON list `[{"step": k, "parameter": NAME, "value": V}, ...]` of changes to this '
    "node's own tunable parameters. The bring-up writes it from the scenario's "
    "`parameter_changes`. The node checks the whole schedule at start (a refused entry stops "
    "it there) and applies each entry itself at the boundary of step k, as it applies an "
    "accepted `ros2 param set`, announcing it on /parameter_applied."
)

PARAMETER_NOTES: dict[tuple[str, str], str] = {
    (RECORDER, "max_chunk_span_s"): (
        "A chunk is closed before a message that comes this much log time (simulated time "
        "under `use_sim_time`) after the first one in it, so a crash loses less than this much "
        "of the run; 0 leaves only the 768 KiB byte budget of a chunk."
    ),
    (RECORDER, "take_period_s"): (
        "One wake of the recorder takes every message that has arrived; the next wait starts "
        "this long after it, so a wake takes a few steps' messages instead of one arrival each "
        "(a wake's fixed cost is rcl's wait). The messages wait in the middleware meanwhile "
        "(`queue_depth` per topic); the log times do not depend on it (docs/recording.md)."
    ),
    (RECORDER, "run_record"): (
        "The bring-up gives the run's record (JSON, `delta_bag.run_record`), written whole into "
        "the bag's custom_data. Empty (a recorder started by hand): at close the recorder "
        "builds a record from the parameters the nodes announced on /run/parameters. The "
        "controller interface version is written in either case."
    ),
    (RECORDER, "run_end_grace_s"): (
        "Once the plant has announced the end on /plant/run_end, the recorder goes on "
        "recording until no other node publishes on the recorded topics (the controllers' last "
        "answers), or for this much wall time at most after the announcement and after the "
        "newest state it recorded (a recorder that fell behind still receives the run's last "
        "steps), then closes the bag and exits."
    ),
    (PLANT, "start_pose_tolerance_rad"): (
        "Before step 0 the plant compares `initial_positions_rad` with the start pose the "
        f"trajectory node latches on {START_POSE_TOPIC} (with `wait_for_reference`); a larger "
        "difference on any joint refuses the start and names both poses, since a plant that "
        "starts away from its reference would show as a tracking error at t = 0."
    ),
    (PLANT, "command_timeout_periods"): (
        "Realtime only. The per-joint watchdog (`delta_protocol.watchdog`) measures from "
        "its publication how long a state has gone unanswered by the joint's newest command; "
        "past this many periods that command is stale, and `stale_command_action` says what "
        "follows (stop the run with exit code 5, hold the command, or apply 0 N m)."
    ),
    (PLANT, "parameter_schedule"): _SCHEDULE_NOTE,
    (TRAJECTORY, "windows_ahead"): (
        "The first three windows go out before the node follows /clock; on each tick at least "
        "two windows lie beyond the one holding the plant's step, and one more goes out, up to "
        "this many beyond it. Once the run's last window is out (and step 0 is complete) the "
        "node drops its /clock subscription: at the defaults a 5 s run has its whole reference "
        "out after 48 looks at /clock (about 0.5 s of wall time), and the plant's /clock one "
        "reader fewer for the rest of it (docs/performance.md, \"The trajectory node off "
        "/clock\"). Refused at start when (`windows_ahead` + 1) x `reference_window_steps` "
        "exceeds 200,000 points, what the project's controllers buffer ahead."
    ),
    (TRAJECTORY, "clock_poll_s"): (
        "With `reference_window_steps` above 1 the node does not wake on every /clock tick: "
        "its /clock subscription keeps only the latest tick and stays out of the lean loop's "
        "wait set, and a timer on the steady clock reads it this often. With one-step windows "
        "the node follows every tick and this is not used."
    ),
    (TRAJECTORY, "duration_s"): (
        "The bring-up gives it the plant's `duration_s`, so that the reference ends with the "
        "run and every topic carries exactly one message per step; no point of any window "
        "lies after it."
    ),
    (CONTROLLER_FQN_PATTERN, "parameter_schedule"): _SCHEDULE_NOTE,
    (CONTROLLER_FQN_PATTERN, "nominal_plant_gain"): (
        "A change made while the controller runs is accepted only if the sampled loop on the "
        "nominal plant k0/s^2 stays stable (`delta_ladrc.factory.checked_change`). The "
        "bring-up sets each joint's own k0, the nominal model's 1/M_ii at the start pose "
        "before the scenario's `b0_scale`; 0 checks against the `b0` the controller started "
        "with."
    ),
}
"""(node name as in ``NODES``, parameter name) -> the details of that parameter beyond its
one-line description, listed under the node's table on docs/interfaces.md."""


def node_parameters() -> dict[str, Sequence[ParamSpec]]:
    """Node name -> the ParamSpec table the node declares (imported here, not at module load:
    the node modules import rclpy)."""
    from delta_bag.recorder_node import RECORDER_PARAMETERS
    from delta_description.live_node import LIVE_PARAMETERS
    from delta_ladrc import controller_node
    from delta_ladrc.factory import CONTROLLER_PARAMETERS
    from delta_sim import plant_node
    from delta_sim.plant_setup import PLANT_PARAMETERS
    from delta_trajectory import trajectory_node
    from delta_trajectory.reference_setup import TRAJECTORY_PARAMETERS

    return {
        PLANT: PLANT_PARAMETERS + plant_node.NODE_PARAMETERS,
        TRAJECTORY: TRAJECTORY_PARAMETERS + trajectory_node.NODE_PARAMETERS,
        CONTROLLER_FQN_PATTERN: CONTROLLER_PARAMETERS + controller_node.NODE_PARAMETERS,
        RECORDER: RECORDER_PARAMETERS,
        LIVE_VIEW: LIVE_PARAMETERS,
    }


BY_HAND_BLOCK = {CONTROLLER_FQN_PATTERN: controller_fqn(JOINTS[0])}
"""The block of config/node_defaults.yaml shown for a node of several instances."""


def by_hand_defaults() -> dict[str, dict[str, object]]:
    """Node name (as in ``NODES``) -> its block of config/node_defaults.yaml (the defaults of a
    node started by hand); {} for a node without one."""
    import yaml

    from delta_bringup.scenario import config_dir
    from delta_ros.node_defaults import FILENAME, defaults_block

    path = config_dir() / FILENAME
    document = yaml.safe_load(path.read_text()) if path.is_file() else None
    return {
        node.name: defaults_block(document, BY_HAND_BLOCK.get(node.name, node.name), str(path))
        for node in NODES
    }


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _accepted(spec: ParamSpec) -> str:
    if spec.choices:
        return ", ".join(f"`{c}`" for c in spec.choices)
    if spec.low is not None:
        integer = isinstance(spec.default, int) and not isinstance(spec.default, bool)

        def number(x: float) -> str:
            return str(int(x)) if integer else f"{x:g}"

        low = number(spec.low)
        return f"[{low}, {number(spec.high)}]" if spec.high is not None else f">= {low}"
    return ""


def _topics(topics: Sequence[str]) -> str:
    """``/a`` (note), ``/b``: the name in code, its note after it."""
    out = []
    for topic in topics:
        name, _, note = topic.partition(" (")
        out.append(f"`{name}`" + (f" ({note}" if note else "") if name.startswith("/") else topic)
    return ", ".join(out) or "nothing"


def _default(value: object) -> str:
    text = repr(value)
    return f"`{text}`" if len(text) <= 40 else f"`{text[:37]}...`"


def format_page(
    parameters: dict[str, Sequence[ParamSpec]] | None = None,
    by_hand: dict[str, dict[str, object]] | None = None,
    notes: dict[tuple[str, str], str] | None = None,
) -> str:
    """The whole of docs/interfaces.md.

    Parameters
    ----------
    parameters : dict, optional
        Node name -> its ParamSpec table; default ``node_parameters()``.
    by_hand : dict, optional
        Node name -> its block of config/node_defaults.yaml; default ``by_hand_defaults()``.
    notes : dict, optional
        (node name, parameter name) -> a longer note, listed under the node's table in the
        table's order; default ``PARAMETER_NOTES``.

    Returns
    -------
    str
        The page, Markdown.
    """
    tables = node_parameters() if parameters is None else parameters
    hand = by_hand_defaults() if by_hand is None else by_hand
    notes = PARAMETER_NOTES if notes is None else notes
    out = [
        "# Node interfaces",
        "",
        "Generated by `python -m delta_bringup.interfaces --write` from each node's parameter",
        "table (the one it declares and its `--help` prints) and `config/node_defaults.yaml`;",
        "do not edit by hand: `tests/unit/test_interfaces_doc.py` fails when this page and",
        "the tables differ.",
        "Every node also serves the standard parameter services (`ros2 param list|get|set|",
        "describe|dump`, see [tuning.md](tuning.md)) and `~/get_type_description`.",
        "Tunable: `ros2 param set` on the running node is accepted and applied at a step",
        "boundary; the others are read-only once the node runs.",
        "",
        "Two defaults: the *table default* is the node's own (what `--help` prints, and what a",
        "node uses that has no block in `config/node_defaults.yaml`, as under another name or",
        "namespace); *by hand* is what the node uses when started by hand with no parameters,",
        "from its block of `config/node_defaults.yaml` (the default scenario,",
        "`figure8_triangle`: see [by_hand.md](by_hand.md)), shown where it differs (empty: the",
        "table default). The controllers' column is joint1's block: `joint`, `b0` and",
        "`nominal_plant_gain` are each joint's own. The bring-up writes each run's values into",
        "its parameter files.",
        "A parameter with more to say than its one-line description (what `ros2 param",
        "describe` prints) has a note in the list under its node's table.",
        "",
    ]
    for node in NODES:
        block = hand.get(node.name, {})
        out += [
            f"## {node.executable}",
            "",
            f"`{node.name}`: `ros2 run {node.package} {node.executable}`. {node.summary}",
            "",
            "- publishes: " + _topics(node.publishes),
            "- subscribes: " + _topics(node.subscribes),
            "",
            "| parameter | type | table default | by hand | accepted | tunable | description |",
            "|---|---|---|---|---|---|---|",
        ]
        for spec in tables[node.name]:
            by_hand_cell = ""
            if spec.name in block and block[spec.name] != spec.default:
                by_hand_cell = _cell(_default(block[spec.name]))
            out.append(
                f"| `{spec.name}` | {type(spec.default).__name__} "
                f"| {_cell(_default(spec.default))} | {by_hand_cell} "
                f"| {_cell(_accepted(spec))} | {'yes' if spec.tunable else ''} "
                f"| {_cell(spec.description)} |"
            )
        out.append("")
        noted = [spec.name for spec in tables[node.name] if (node.name, spec.name) in notes]
        if noted:
            out += ["Notes:", ""]
            out += [f"- `{name}`: {notes[node.name, name]}" for name in noted]
            out.append("")
    return "\n".join(out)


def graph_table(parameters: dict[str, Sequence[ParamSpec]] | None = None) -> str:
    """The README's table of the graph's nodes, one row per node, each linking to its
    interface table on docs/interfaces.md (the README holds this text verbatim: a test)."""
    tables = node_parameters() if parameters is None else parameters
    rows = [
        "| node | started by | publishes | subscribes | parameters |",
        "|---|---|---|---|---|",
    ]
    for node in NODES:
        short = [t.split(" (")[0] for t in node.publishes]
        reads = [t.split(" (")[0] for t in node.subscribes]
        rows.append(
            f"| `{node.name}` | `ros2 run {node.package} {node.executable}` "
            f"| {', '.join(f'`{t}`' for t in short) or '-'} "
            f"| {', '.join(f'`{t}`' if t.startswith('/') else t for t in reads) or '-'} "
            f"| [{len(tables[node.name])}](docs/interfaces.md#{node.anchor}) |"
        )
    return "\n".join(rows)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m delta_bringup.interfaces", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument(
        "--write",
        type=Path,
        nargs="?",
        const=Path("docs/interfaces.md"),
        help="write the page (default path: docs/interfaces.md)",
    )
    parser.add_argument(
        "--readme-table", action="store_true", help="print the README's node table instead"
    )
    args = parser.parse_args(argv)
    if args.readme_table:
        print(graph_table())
        return 0
    page = format_page()
    if args.write is None:
        print(page, end="")
    else:
        args.write.write_text(page)
        print(f"[interfaces] wrote {args.write}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
