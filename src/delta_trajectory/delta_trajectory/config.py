"""Loading config/trajectories.yaml into validated trajectory specifications and samplers.

File format (plain YAML, not ros__parameters)::

    trajectories:
      <name>:
        kind: figure8_helix | circle | adept_cycle | point_to_point | hold
        description: optional free text
        entry_time_s: <T_e [s], [0, 60]>      # blend from the start pose, see joint.py
        <every field of the kind's parameter dataclass>

The parameter fields are those of :class:`~delta_trajectory.cartesian.Figure8HelixParams`,
:class:`~delta_trajectory.cartesian.CircleParams`,
:class:`~delta_trajectory.cartesian.AdeptCycleParams`,
:class:`~delta_trajectory.cartesian.PointToPointParams` and
:class:`~delta_trajectory.cartesian.HoldParams`. In the file every field is required (the
file states every number a run uses); an unknown key, a missing key, a wrong type or an
out-of-range value raises :class:`~delta_trajectory.errors.TrajectoryConfigError` naming
``trajectories.<name>.<key>`` and the accepted range. The whole file is validated on load.
"""

from __future__ import annotations

import dataclasses
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from delta_ros import environment
from delta_ros.param_spec import brief_repr
from delta_sim.config_files import find_config_file, load_keyed_yaml
from delta_sim.kinematics import DeltaKinematics
from delta_trajectory.cartesian import (
    AdeptCycle,
    AdeptCycleParams,
    CartesianSampler,
    Circle,
    CircleParams,
    Figure8Helix,
    Figure8HelixParams,
    Hold,
    HoldParams,
    PointToPoint,
    PointToPointParams,
)
from delta_trajectory.errors import TrajectoryConfigError
from delta_trajectory.joint import MAX_ENTRY_TIME_S, JointReference

__all__ = [
    "KINDS",
    "TrajectorySpec",
    "trajectory_from_dict",
    "load_trajectories",
    "load_trajectory",
    "find_trajectories_yaml",
    "DEFAULT_TRAJECTORIES_YAML",
]

#: kind -> (parameter dataclass, sampler class)
KINDS: dict[str, tuple[type, type[CartesianSampler]]] = {
    "figure8_helix": (Figure8HelixParams, Figure8Helix),
    "circle": (CircleParams, Circle),
    "adept_cycle": (AdeptCycleParams, AdeptCycle),
    "point_to_point": (PointToPointParams, PointToPoint),
    "hold": (HoldParams, Hold),
}

_COMMON_KEYS = ("kind", "entry_time_s")
_OPTIONAL_KEYS = ("description",)
_NAME = re.compile(r"[A-Za-z0-9_.-]+")  # what a trajectory's name may be made of


@dataclass(frozen=True)
class TrajectorySpec:
    """One validated entry of trajectories.yaml."""

    name: str  # key under trajectories:
    kind: str  # one of KINDS
    params: Any  # the kind's frozen parameter dataclass
    entry_time_s: float  # blend time from the start pose [s], [0, 60]
    description: str = ""

    def sampler(self) -> CartesianSampler:
        """A new Cartesian sampler for these parameters."""
        return KINDS[self.kind][1](self.params)

    def joint_reference(
        self,
        kinematics: DeltaKinematics,
        start_joint_rad: Sequence[float] | None = None,
        start_point_m: Sequence[float] | None = None,
        entry_time_s: float | None = None,
    ) -> JointReference:
        """The joint reference of this trajectory with its entry (see :class:`JointReference`).

        ``entry_time_s`` overrides the file's value when given.
        """
        return JointReference(
            self.sampler(),
            kinematics,
            entry_time_s=self.entry_time_s if entry_time_s is None else entry_time_s,
            start_joint_rad=start_joint_rad,
            start_point_m=start_point_m,
        )


def trajectory_from_dict(name: str, d: Mapping[str, Any]) -> TrajectorySpec:
    """Validate one trajectory mapping (the value under ``trajectories.<name>``).

    Parameters
    ----------
    name : str
        The trajectory's name, used in messages.
    d : Mapping[str, Any]
        ``kind``, ``entry_time_s``, optional ``description``, and every field of the kind.

    Raises
    ------
    TrajectoryConfigError
        Naming ``trajectories.<name>.<key>``: missing, unknown, wrong type or out of range.
    """
    where = f"trajectories.{name}"
    if not isinstance(d, Mapping):
        raise TrajectoryConfigError(f"{where} must be a mapping, got {type(d).__name__}")
    kind = d.get("kind")
    if kind is None:
        raise TrajectoryConfigError(f"{where}: missing key 'kind' (accepted: {', '.join(KINDS)})")
    if not isinstance(kind, str) or kind not in KINDS:
        raise TrajectoryConfigError(
            f"{where}.kind = {brief_repr(kind)} is not one of {', '.join(KINDS)}"
        )
    params_cls, _ = KINDS[kind]
    fields = tuple(f.name for f in dataclasses.fields(params_cls))
    accepted = _COMMON_KEYS + _OPTIONAL_KEYS + fields
    for key in d:
        if key not in accepted:
            raise TrajectoryConfigError(
                f"{where}: unknown key {brief_repr(key)} for kind {kind} "
                f"(accepted: {', '.join(accepted)})"
            )
    for key in _COMMON_KEYS + fields:
        if key not in d:
            raise TrajectoryConfigError(f"{where}: missing key {key!r} for kind {kind}")
    entry = d["entry_time_s"]
    if (
        isinstance(entry, bool)
        or not isinstance(entry, (int, float))
        or not 0.0 <= entry <= MAX_ENTRY_TIME_S  # NaN fails it too; no float() of a huge int
    ):
        raise TrajectoryConfigError(
            f"{where}.entry_time_s = {brief_repr(entry)} is outside [0, {MAX_ENTRY_TIME_S:g}] s"
        )
    description = d.get("description", "")
    if not isinstance(description, str):
        raise TrajectoryConfigError(
            f"{where}.description must be text, got {brief_repr(description)}"
        )
    try:
        params = params_cls(**{k: d[k] for k in fields})
    except TrajectoryConfigError as exc:
        # "Figure8HelixParams.amplitude_x_m = ..." -> "trajectories.figure8.amplitude_x_m = ..."
        msg = str(exc).replace(params_cls.__name__ + ".", where + ".", 1)
        raise TrajectoryConfigError(msg) from None
    return TrajectorySpec(
        name=name, kind=kind, params=params, entry_time_s=float(entry), description=description
    )


def find_trajectories_yaml() -> Path:
    """Locate config/trajectories.yaml: $DELTA_TRAJECTORIES_YAML, the source tree, the ament
    share of delta_trajectory (delta_ros.config_files.find_config_file)."""
    return find_config_file(
        "delta_trajectory", "trajectories.yaml", environment.TRAJECTORIES_YAML, __file__
    )


DEFAULT_TRAJECTORIES_YAML: Path = find_trajectories_yaml()


def load_trajectories(path: str | os.PathLike[str] | None = None) -> dict[str, TrajectorySpec]:
    """Load and validate every entry of a trajectories file.

    Parameters
    ----------
    path : path-like, optional
        Default :data:`DEFAULT_TRAJECTORIES_YAML`.

    Returns
    -------
    dict[str, TrajectorySpec]
        In file order.

    Raises
    ------
    TrajectoryConfigError
        Unreadable file, invalid YAML, top level not exactly ``trajectories:``, or any bad
        entry (the message names the file and the key).
    """
    p = Path(path) if path is not None else DEFAULT_TRAJECTORIES_YAML
    entries = load_keyed_yaml(p, "trajectories", TrajectoryConfigError, "trajectory file")
    if not isinstance(entries, Mapping) or not entries:
        raise TrajectoryConfigError(f"{p}: 'trajectories' must be a non-empty mapping")
    out: dict[str, TrajectorySpec] = {}
    for name, d in entries.items():
        # a name is a ROS parameter value and part of every message: plain text only
        if not isinstance(name, str) or not _NAME.fullmatch(name):
            raise TrajectoryConfigError(
                f"{p}: trajectory name {brief_repr(name)} must be letters, digits, '_', '-', '.'"
            )
        try:
            out[name] = trajectory_from_dict(name, d)
        except TrajectoryConfigError as exc:
            raise TrajectoryConfigError(f"{p}: {exc}") from None
    return out


def load_trajectory(name: str, path: str | os.PathLike[str] | None = None) -> TrajectorySpec:
    """The entry ``name`` of a trajectories file (the whole file is validated).

    Raises
    ------
    TrajectoryConfigError
        If the file is bad (see :func:`load_trajectories`) or has no entry ``name`` (the
        message lists the names it has).
    """
    specs = load_trajectories(path)
    if not isinstance(name, str) or name not in specs:
        raise TrajectoryConfigError(
            f"unknown trajectory {brief_repr(name)} (defined: {', '.join(specs)})"
        )
    return specs[name]
