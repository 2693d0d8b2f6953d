"""Who controls the joints: ours, a user's command, or nodes the user starts by hand.

A runner takes the controller as one string, parsed by :meth:`ControllerSpec.parse`:

    ladrc | pid        ours: ``ros2 run delta_ladrc controller`` per joint (label: the name)
    external           none started: the runner admits the /jointN/controller nodes the user
                       starts and says whom it still waits for (label "external")
    NAME=CMD           the user's command, label NAME (``mine='python3 ctl.py --joint {joint}'``)
    CMD                the same, labelled by its program (``pd_controller`` for
                       ``python3 examples/pd_controller.py --joint {joint}``)

A command holding ``{joint}`` is started once per joint (joint1, joint2, joint3); one holding
``{joints}`` once for all (``joint1,joint2,joint3``). The runner appends what the contract
gives a controller, as ``ros2 run`` appends node arguments::

    --ros-args -r __ns:=/jointN --params-file RUN_DIR/params/jointN_controller.yaml   ({joint})
    --ros-args --params-file F1 --params-file F2 --params-file F3                    ({joints})

unless the command holds ``{ros_args}``, which is then replaced by them. Every file holds the
contract's parameters of its node (:data:`GIVEN_PARAMETERS`). The command is split as a POSIX
shell would split it (``shlex``), without a shell: no pipes, no variables.
"""

from __future__ import annotations

import difflib
import re
import shlex
import string
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from delta_bringup.errors import ConfigError

OURS = ("ladrc", "pid")
EXTERNAL = "external"
FIELDS = {"joint", "joints", "ros_args"}
GIVEN_PARAMETERS = ("joint", "control_period_s", "torque_limit_nm", "b0")
"""What an outside controller's parameter file holds (of our controllers' composed values):
its joint, the sample time h [s], the command magnitude limit [N m] and the nominal model's
input gain b0 [rad/s^2 per N m] (with the scenario's model error applied)."""
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_.+-]*$")
_INTERPRETERS = {"python", "python3", "env", "exec", "uv", "poetry", "pixi"}


@dataclass(frozen=True)
class ControllerSpec:
    """One controller choice (module docstring)."""

    label: str
    kind: str  # "ours" | "command" | "external"
    command: str = ""  # kind "command": the template

    @staticmethod
    def parse(text: str, label: str | None = None) -> ControllerSpec:
        """The spec of ``text``; ``label`` overrides a command's label. Raises ConfigError."""
        text = (text or "").strip()
        if not text:
            raise ConfigError("controller: empty; give ladrc, pid, external, NAME=CMD or CMD")
        if text == EXTERNAL and label is not None and label != EXTERNAL:
            # controllers a user starts by hand: the label names them in bags and tables
            if not _NAME.match(label) or label in OURS:
                raise ConfigError(
                    f"controller label {label!r}: letters, digits and _.+- only, starting with "
                    "a letter, and not ladrc or pid"
                )
            return ControllerSpec(label, "external")
        if text in OURS or text == EXTERNAL:
            if label is not None and label != text:
                raise ConfigError(f"controller {text!r} takes no label (got {label!r})")
            return ControllerSpec(text, "ours" if text in OURS else "external")
        if not any(mark in text for mark in "= \t{"):  # a bare word: a name, not a command
            raise ConfigError(unknown_controller(text))
        name, sep, rest = text.partition("=")
        if sep and _NAME.match(name.strip()) and " " not in name.strip():
            name, command = name.strip(), rest.strip()
        else:
            name, command = "", text
        if not command:
            raise ConfigError(f"controller {text!r}: no command after '{name}='")
        check_template(command)
        name = label or name or program_label(command)
        if not _NAME.match(name):
            raise ConfigError(
                f"controller label {name!r}: letters, digits and _.+- only, starting with a letter"
            )
        if name in OURS or name == EXTERNAL:
            raise ConfigError(f"controller label {name!r} is taken: name your command otherwise")
        return ControllerSpec(name, "command", command)

    @property
    def per_joint(self) -> bool:
        """A command started once per joint ({joint}), not once for all ({joints})."""
        return "{joint}" in self.command

    def text(self) -> str:
        """The string that parses back to this spec (an external controller's label is not
        part of it: give it again as ``label``)."""
        if self.kind == "external":
            return EXTERNAL
        return self.label if self.kind != "command" else f"{self.label}={self.command}"

    def argv(self, joints: Sequence[str], params_files: Sequence[Path]) -> list[str]:
        """The command line for ``joints`` (one joint, or all with {joints}) and their files."""
        if len(joints) == 1 and self.per_joint:
            ros_args = ["--ros-args", "-r", f"__ns:=/{joints[0]}", "--params-file"]
            ros_args.append(str(params_files[0]))
        else:
            ros_args = ["--ros-args"]
            for path in params_files:
                ros_args += ["--params-file", str(path)]
        out: list[str] = []
        tokens = shlex.split(self.command)
        for i, token in enumerate(tokens):
            if token == "{ros_args}":
                # the user's own flags after it are not ROS arguments: close them ("--")
                out += ros_args + (["--"] if i < len(tokens) - 1 else [])
                continue
            out.append(token.format(joint=joints[0], joints=",".join(joints), ros_args=""))
        if "{ros_args}" not in self.command:
            out += ros_args
        return out


CHOICES = "ladrc, pid, external, NAME=CMD, or a command holding {joint} or {joints}"
"""What a runner's --controller takes, as the refusal of an unknown one lists it."""


def unknown_controller(text: str) -> str:
    """The refusal of a bare word that names no controller (``ladcr``), with the choices and
    the closest of ours."""
    close = difflib.get_close_matches(text, [*OURS, EXTERNAL], n=1, cutoff=0.6)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return f"unknown controller {text!r}{hint}; choose one of: {CHOICES}"


def check_template(command: str) -> None:
    """Refuse a command that is not a usable template (module docstring). Raises ConfigError."""
    try:
        tokens = shlex.split(command)
        fields = {f for _, f, _, _ in string.Formatter().parse(command) if f is not None}
    except ValueError as error:
        raise ConfigError(f"controller command {command!r}: {error}") from None
    unknown = fields - FIELDS
    if unknown:
        raise ConfigError(
            f"controller command {command!r}: unknown field(s) {sorted(unknown)}; "
            "use {joint}, {joints} or {ros_args} ({{ and }} for literal braces)"
        )
    if ("joint" in fields) == ("joints" in fields):
        raise ConfigError(
            f"controller command {command!r}: name {{joint}} (started once per joint) or "
            "{joints} (once for all), exactly one of them"
        )
    if "ros_args" in fields and "{ros_args}" not in tokens:
        raise ConfigError(f"controller command {command!r}: {{ros_args}} must stand alone")


def program_label(command: str) -> str:
    """The label of a command: its program's name without suffix (``ros2 run PKG EXE``: EXE)."""
    tokens = shlex.split(command)
    if len(tokens) >= 4 and Path(tokens[0]).name == "ros2" and tokens[1] == "run":
        return tokens[3]
    for token in tokens:
        if token.startswith("-") or "=" in token or Path(token).name in _INTERPRETERS:
            continue
        stem = Path(token.split("{")[0] or token).stem
        return re.sub(r"[^A-Za-z0-9_.+-]", "_", stem).lstrip("_.+-") or "command"
    return "command"


def parse_controller_list(text: str) -> list[ControllerSpec]:
    """Specs of a comma-separated list (``pid,ladrc,mine=python3 c.py --joint {joint}``): a
    comma starts a new item before ``ladrc``, ``pid``, ``external`` or ``NAME=``, and after
    ``ladrc``, ``pid`` or ``external``; other commas belong to the command before them. Labels
    must differ."""
    items: list[str] = []
    for piece in text.split(","):
        head = piece.strip()
        starts = head in OURS or head == EXTERNAL or bool(re.match(r"^[A-Za-z][\w.+-]*=", head))
        # after one of ours no command goes on: the piece is an item of its own (a typo such as
        # 'pid,ladcr' is then refused by name)
        starts = starts or bool(items and items[-1].strip() in (*OURS, EXTERNAL))
        if items and not starts:
            items[-1] += "," + piece
        elif head:
            items.append(piece)
    specs = [ControllerSpec.parse(item) for item in items]
    labels = [s.label for s in specs]
    if not specs:
        raise ConfigError("controllers: none given")
    if len(set(labels)) != len(labels):
        raise ConfigError(f"controllers: labels must differ, got {labels}")
    return specs


def given_parameters(composed: Mapping[str, Any]) -> dict[str, Any]:
    """An outside controller's parameters (:data:`GIVEN_PARAMETERS`) of a composed block."""
    return {key: composed[key] for key in GIVEN_PARAMETERS}
