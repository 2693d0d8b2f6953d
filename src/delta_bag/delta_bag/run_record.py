"""A run that describes itself: where its files go (``RunLayout``) and who ran it (``RunRecord``).

Layout of a run directory (one rule, used by the bring-up, the launch file and the analysis)::

    RUN_DIR/
      params/NODE.yaml     one ros__parameters file per node (/joint1/controller ->
                           joint1_controller.yaml), what the node was started with
      logs/NAME.log        each process's output (the launch file: logs/NAME/, ROS_LOG_DIR)
      network/             the emulated link's files, when the scenario has one
      SCENARIO-LABEL/      the bag (rosbag2 directory: metadata.yaml + SCENARIO-LABEL_0.mcap)

The run record travels inside the bag, so that a bag copied anywhere still says what it is. It
is a JSON object in rosbag2's ``custom_data`` map (metadata.yaml version 9, ``custom_data:``
key :data:`RECORD_KEY`; the same map is in the MCAP file's ``rosbag2`` metadata record,
``serialized_metadata``, so a bag without its metadata.yaml still carries it)::

    {"record_version": 1,
     "controller_interface_version": 1,
     "scenario": "figure8_triangle", "mode": "lockstep", "duration_s": 2.0,
     "controllers": {"joint1": {"label": "pd_controller", "kind": "command",
                                "command": ["python3", "examples/pd_controller.py", ...],
                                "package": "", "executable": "",
                                "node": "/joint1/controller"}, ...},
     "parameters": {"/plant": {...}, "/trajectory": {...}, "/jointN/controller": {...}},
     "options": {...},        # the execution options (executor, pinning, ...), as given
     "source": "given"}       # who wrote it: SOURCE_GIVEN, SOURCE_ANNOUNCED, ...

A record is given to the recorder (the bring-up), or built by :func:`record_from_announcements`
from the parameters every node of ours announces on /run/parameters (delta_ros.params): by the
recorder at close when none was given, or by the analysis from a bag that holds the messages
but no record. ``controller_interface_version`` is also written on its own
(:data:`VERSION_KEY`), by the recorder, whoever started it. docs/recording.md says which path is
taken when. No rclpy here: the analysis reads it too.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from delta_bag.errors import BagFormatError

RECORD_KEY = "delta.run_record"
"""``custom_data`` key of the run record (a JSON object)."""
VERSION_KEY = "delta.controller_interface_version"
"""``custom_data`` key of the controller interface version the run's plant speaks."""
RECORD_VERSION = 1
"""Version of the record's own layout (this module)."""

SOURCE_GIVEN = "given"
"""``RunRecord.source`` of a record handed to the recorder (the bring-up's ``run_record``)."""
SOURCE_ANNOUNCED = "announced"
"""... of a record the recorder built at close from the announcements it heard."""
SOURCE_BAG_ANNOUNCEMENTS = "bag_announcements"
"""... of a record the analysis built from the announcements in a bag without a record."""
ANNOUNCED_SCENARIO = "by_hand"
"""``RunRecord.scenario`` of a record built from announcements (no scenario is announced)."""
CONTROLLER_LAW_PARAMETER = "controller_type"
"""The controller node's parameter naming its law (delta_ladrc's table): a joint's label."""


@dataclass(frozen=True)
class RunLayout:
    """Where one run's files go, from its directory (module docstring)."""

    run_dir: Path

    def __post_init__(self) -> None:
        object.__setattr__(self, "run_dir", Path(self.run_dir))

    @property
    def params_dir(self) -> Path:
        return self.run_dir / "params"

    @property
    def logs_dir(self) -> Path:
        return self.run_dir / "logs"

    @property
    def network_dir(self) -> Path:
        return self.run_dir / "network"

    def params_file(self, node_fqn: str) -> Path:
        """params/NODE.yaml of a fully qualified node name ('/joint1/controller')."""
        return self.params_dir / (node_fqn.strip("/").replace("/", "_") + ".yaml")

    def bag_dir(self, scenario: str, label: str) -> Path:
        """The bag directory: SCENARIO-LABEL (a label's characters outside [A-Za-z0-9_.+-]
        become '_')."""
        return self.run_dir / f"{scenario}-{safe_label(label)}"

    @staticmethod
    def timestamped(output_dir: str | Path, scenario: str, label: str, stamp: str) -> RunLayout:
        """OUTPUT_DIR/SCENARIO-LABEL-STAMP, the default run directory."""
        return RunLayout(Path(output_dir) / f"{scenario}-{safe_label(label)}-{stamp}")


def safe_label(label: str) -> str:
    """``label`` with every character outside [A-Za-z0-9_.+-] replaced by '_' (a path part)."""
    return re.sub(r"[^A-Za-z0-9_.+-]", "_", label) or "_"


@dataclass(frozen=True)
class JointController:
    """Who controlled one joint: a label, how it was started, its node name."""

    label: str  # "ladrc", "pid", the user's name ("mine") or the command's program
    kind: str  # "ours" (a node of delta_ladrc), "command" (started by the runner), "external",
    # "announced" (a node that announced its law on /run/parameters, however it was started)
    node: str  # fully qualified node name, /jointN/controller
    command: tuple[str, ...] = ()  # the command line the runner started (kind "command")
    package: str = ""  # kind "ours": package and executable, as ros2 run names them
    executable: str = ""


@dataclass(frozen=True)
class RunRecord:
    """The run's own account of itself (module docstring)."""

    controller_interface_version: int
    scenario: str
    mode: str
    duration_s: float
    controllers: Mapping[str, JointController]
    parameters: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    options: Mapping[str, Any] = field(default_factory=dict)
    record_version: int = RECORD_VERSION
    run_dir: str = ""  # where the run was written: parameters may name files inside it
    source: str = SOURCE_GIVEN  # who wrote the record (SOURCE_* above)

    def parameters_at(self, run_dir: Path | str) -> dict[str, dict[str, Any]]:
        """The node parameters with the files they name inside the run's directory found under
        ``run_dir`` instead (a run moved, or fetched back from another host: a Monte Carlo
        draw's robot file)."""
        old = self.run_dir.rstrip("/")
        new = str(run_dir).rstrip("/")

        def rebase(value: Any) -> Any:
            if old and isinstance(value, str) and (value == old or value.startswith(old + "/")):
                return new + value[len(old) :]
            return value

        return {
            node: {name: rebase(value) for name, value in values.items()}
            for node, values in self.parameters.items()
        }

    @property
    def controller_label(self) -> str:
        """The controllers' label, or the joints' labels joined by '+' where they differ."""
        labels = list(dict.fromkeys(c.label for c in self.controllers.values()))
        return "+".join(labels) if labels else "unknown"

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["controllers"] = {
            joint: {**asdict(c), "command": list(c.command)}
            for joint, c in self.controllers.items()
        }
        out["parameters"] = {k: dict(v) for k, v in self.parameters.items()}
        out["options"] = dict(self.options)
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True, default=str)

    def custom_data(self) -> dict[str, str]:
        """The bag's ``custom_data`` entries of this record."""
        return {RECORD_KEY: self.to_json(), VERSION_KEY: str(self.controller_interface_version)}

    @staticmethod
    def from_dict(data: Mapping[str, Any]) -> RunRecord:
        try:
            controllers = {
                joint: JointController(
                    label=str(c["label"]),
                    kind=str(c["kind"]),
                    node=str(c["node"]),
                    command=tuple(str(a) for a in c.get("command", ())),
                    package=str(c.get("package", "")),
                    executable=str(c.get("executable", "")),
                )
                for joint, c in dict(data["controllers"]).items()
            }
            return RunRecord(
                controller_interface_version=int(data["controller_interface_version"]),
                scenario=str(data["scenario"]),
                mode=str(data["mode"]),
                duration_s=float(data["duration_s"]),
                controllers=controllers,
                parameters={str(k): dict(v) for k, v in dict(data.get("parameters", {})).items()},
                options=dict(data.get("options", {})),
                record_version=int(data.get("record_version", RECORD_VERSION)),
                run_dir=str(data.get("run_dir", "")),
                source=str(data.get("source", SOURCE_GIVEN)),
            )
        except (KeyError, TypeError, ValueError, AttributeError) as error:
            raise BagFormatError(f"run record: malformed ({error!r})") from None

    @staticmethod
    def from_json(text: str) -> RunRecord:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as error:
            raise BagFormatError(f"run record: not JSON ({error})") from None
        if not isinstance(data, dict):
            raise BagFormatError("run record: not a JSON object")
        return RunRecord.from_dict(data)


def record_from_custom_data(custom_data: Mapping[str, str]) -> RunRecord | None:
    """The run record of a bag's ``custom_data``, or None when it has none."""
    text = custom_data.get(RECORD_KEY)
    return None if text is None else RunRecord.from_json(text)


# ---- records built from the nodes' announcements ---------------------------------------------
_VALUE_FIELDS = {
    1: "bool_value",
    2: "integer_value",
    3: "double_value",
    4: "string_value",
    5: "byte_array_value",
    6: "bool_array_value",
    7: "integer_array_value",
    8: "double_array_value",
    9: "string_array_value",
}
_ARRAY_ITEM = {
    "byte_array_value": lambda b: b if isinstance(b, int) else int.from_bytes(bytes(b), "little"),
    "bool_array_value": bool,
    "integer_array_value": int,
    "double_array_value": float,
    "string_array_value": str,
}


def parameter_value(value: Any) -> Any:
    """A decoded rcl_interfaces/ParameterValue (an rclpy message or a bag reader's decoded
    object) as a plain value: bool, int, float, str or a list of them; None if not set."""
    name = _VALUE_FIELDS.get(int(getattr(value, "type", 0)))
    if name is None:
        return None
    got = getattr(value, name)
    item = _ARRAY_ITEM.get(name)
    return [item(v) for v in got] if item is not None else got


def announced_parameters(messages: Iterable[Any]) -> dict[str, dict[str, Any]]:
    """Per announcing node (fully qualified), its parameters by name, from decoded
    rcl_interfaces/ParameterEvent announcements (``node``, ``new_parameters``), in the order
    received: a node's later announcement, which holds every parameter declared so far,
    replaces its earlier one. Parameters that are not set are left out."""
    out: dict[str, dict[str, Any]] = {}
    for message in messages:
        node = str(message.node)
        node = node if node.startswith("/") else f"/{node}"
        values = {str(p.name): parameter_value(p.value) for p in message.new_parameters}
        out[node] = {name: value for name, value in values.items() if value is not None}
    return out


@dataclass(frozen=True)
class AnnouncedGraph:
    """The names :func:`record_from_announcements` looks for: delta_protocol.names's, passed in
    (this module imports nothing of ours)."""

    plant: str  # the plant node, whose parameters give the mode and the duration
    controllers: Mapping[str, str]  # joint -> its controller node
    version_parameter: str  # the plant's parameter holding the controller interface version
    version: int  # the version to record when the plant announced none


def record_from_announcements(
    announced: Mapping[str, Mapping[str, Any]],
    graph: AnnouncedGraph,
    *,
    source: str = SOURCE_ANNOUNCED,
    scenario: str = ANNOUNCED_SCENARIO,
) -> RunRecord:
    """The run record of a graph whose nodes announced their parameters (``announced``: node ->
    parameters, :func:`announced_parameters`).

    Parameters are every announcing node's. Per joint of ``graph.controllers`` the controller is
    labelled with its node's :data:`CONTROLLER_LAW_PARAMETER` (kind ``announced``; package and
    executable empty: an announcement does not say how the node was started); a joint whose
    node announced no law gets label ``unknown``, kind ``external``. Mode and duration are the
    plant's ``mode`` and ``duration_s`` (``unknown`` and 0.0 when it announced none), the
    interface version its ``graph.version_parameter`` (else ``graph.version``).
    """
    parameters = {str(node): dict(values) for node, values in announced.items()}
    plant = parameters.get(graph.plant, {})
    controllers = {}
    for joint, node in graph.controllers.items():
        law = parameters.get(node, {}).get(CONTROLLER_LAW_PARAMETER)
        controllers[joint] = JointController(
            label=str(law) if law else "unknown", kind="announced" if law else "external", node=node
        )
    return RunRecord(
        controller_interface_version=int(plant.get(graph.version_parameter, graph.version)),
        scenario=scenario,
        mode=str(plant.get("mode", "unknown")),
        duration_s=float(plant.get("duration_s", 0.0)),
        controllers=controllers,
        parameters=parameters,
        source=source,
    )
