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
     "options": {...}}        # the execution options (executor, pinning, ...), as given

``controller_interface_version`` is also written on its own (:data:`VERSION_KEY`), by the
recorder, whoever started it. No rclpy here: the analysis reads it too.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping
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
    kind: str  # "ours" (a node of delta_ladrc), "command" (started by the runner), "external"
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
