"""A run: the time series of one closed-loop run on the control grid, from a bag or offline.

Grid. Step k of a run is the time t_k = k h at which the plant sampled the state. A bag is put
on that grid by header stamp: the grid is the sorted set of distinct /joint_states stamps, and
every other stamped message goes to the row whose stamp equals its own exactly (in lockstep
every topic carries one message per step with the step's stamp; docs/model.md "Time and the
control loop"). A step with no message on a topic leaves NaN in that topic's columns; repeated
stamps keep the first message and are counted.

Columns of a :class:`Run` (all (n, 3) unless noted; SI units, torques in N m):

    t            (n,) step times t_k [s]
    q, qd        joint angle [rad] and rate [rad/s]: from a bag /joint_states position (the
                 MEASURED angle) and velocity (true); offline the true state
    q_ref, qd_ref, qdd_ref   /joint_reference points, each at its header stamp +
                 time_from_start (one point per message, or a window of points ahead)
    command      u_k: the torque the controller computed at t_k (/jointN/effort_command)
    applied      the torque the plant applied over [t_{k-1}, t_k) (/joint_states effort;
                 offline sat(u_{k-1}), 0 at k = 0): the input the observer saw before step k
    disturbance  injected d(t_k) (/plant/disturbance, every aux_decimation steps; the steps
                 between computed from the plant's parameters, :func:`injected_on_grid`)
    estimate     z3_k / b0: the observer's total-disturbance estimate as a torque
                 (/jointN/eso_state effort, every aux_decimation steps); NaN for PID

and ``parameter_changes``: the runtime changes, each at the step it took effect at (a bag's
/parameter_applied; offline the loop's schedule), with who asked for it; for a bag,
``publish_times``: every /joint_states and effort message's stamp and publish time (the DDS
source timestamp; :class:`delta_analysis.answer_times.PublishTimes`), from which the report
computes the controllers' answer times of a realtime run.

:class:`RunInfo` carries what the numbers need besides the series (robot, torque limit, b0,
entry time, control period), each with a phrase saying where it came from: for a bag, the
parameters :func:`bag_description` finds in the bag alone (its run record, else its
/run/parameters announcements, else defaults marked as assumed; docs/recording.md), or
explicit overrides. :class:`LoopTiming` is what a bag shows of the loop timing
(:func:`loop_timing`). A bag is read only once verified (:func:`delta_bag.open_bag`);
``load_bag_run(..., salvage=True)`` reads a damaged one's intact chunks instead and marks the
run incomplete (``Run.integrity``: what was skipped, what metadata.yaml promised).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from delta_analysis.answer_times import PublishTimes
from delta_analysis.errors import AnalysisError
from delta_analysis.verdicts import (
    describe_missing,
    describe_non_finite,
    describe_parameter_clients,
    describe_run_end,
    missing_efforts,
    missing_states,
    non_finite_efforts,
    parameter_clients,
)
from delta_bag.run_record import (
    SOURCE_ANNOUNCED,
    SOURCE_BAG_ANNOUNCEMENTS,
    AnnouncedGraph,
    RunRecord,
    announced_parameters,
    parameter_value,
    record_from_announcements,
    record_from_custom_data,
)
from delta_protocol.names import (  # noqa: F401 - the graph's names, importable from here too
    APPLIED_TOPIC,
    CONTROLLER_INTERFACE_PARAMETER,
    CONTROLLER_INTERFACE_VERSION,
    DIAGNOSTICS_TOPIC,
    DISTURBANCE_TOPIC,
    PARAMETER_EVENTS_TOPIC,
    PARAMETERS_TOPIC,
    PLANT,
    PLATFORM_REFERENCE_TOPIC,
    REFERENCE_TOPIC,
    RUN_END_TOPIC,
    STATE_TOPIC,
    TRAJECTORY,
    controller_fqn,
)
from delta_sim.closed_loop import ClosedLoopResult
from delta_sim.errors import DeltaSimError
from delta_sim.kinematics import DeltaKinematics
from delta_sim.params import DEFAULT_ROBOT_YAML, RobotParams, load_robot_params
from delta_sim.plant_setup import JOINTS, build_plant, plant_change

__all__ = [
    "AnalysisError",
    "RunInfo",
    "Run",
    "ParameterChange",
    "SCHEDULED",
    "UNNAMED_CLIENT",
    "parameter_changes_from_messages",
    "LoopTiming",
    "JointTiming",
    "DEFAULT_TORQUE_LIMIT_NM",
    "DEFAULT_SETTLE_S",
    "PLANT",
    "TRAJECTORY",
    "controller_fqn",
    "load_params_dir",
    "bag_description",
    "resolve_info",
    "entry_time_from_parameters",
    "run_from_closed_loop",
    "load_bag_run",
    "loop_timing",
    "run_end_timing",
]

DEFAULT_TORQUE_LIMIT_NM = 300.0
"""Torque limit [N m] assumed when neither parameters nor an override give one."""
DEFAULT_SETTLE_S = 1.0
"""Settling window [s] when the trajectory's entry time cannot be recovered."""

PLANT_COMMAND_CHECK = "plant: effort commands"
"""The name of the plant's DiagnosticStatus about the commands it received."""


def effort_topic(joint: str) -> str:
    """The joint's effort-command topic, e.g. ``/joint1/effort_command``."""
    return f"/{joint}/effort_command"


def eso_topic(joint: str) -> str:
    """The joint's observer-state topic, e.g. ``/joint1/eso_state``."""
    return f"/{joint}/eso_state"


# --------------------------------------------------------------------------------------
# What the numbers need besides the series
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RunInfo:
    """Context of a run; every ``*_source`` is a short phrase for the report."""

    label: str
    source: str  # "bag PATH" or "offline"
    controller: str  # ladrc | pid | unknown
    mode: str  # lockstep | realtime | offline | unknown
    control_period_s: float  # h [s], > 0
    robot: RobotParams  # the true robot (payload included)
    robot_source: str
    torque_limit_nm: float  # limit for the saturation time [N m], > 0
    torque_limit_source: str
    plant_torque_limit_nm: float  # the plant's clip [N m] (applied = clip(u))
    b0: np.ndarray | None  # (3,) observer input gain [rad/s^2 per N m], or None
    b0_source: str
    entry_time_s: float | None  # trajectory entry (blend) time [s], or None
    entry_source: str
    q_is_measured: bool  # q is the sensor reading (bag) rather than the truth
    parameters: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.control_period_s) and self.control_period_s > 0.0):
            raise AnalysisError(f"control_period_s must be > 0 s, got {self.control_period_s}")
        for name in ("torque_limit_nm", "plant_torque_limit_nm"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise AnalysisError(f"{name} must be a finite torque > 0 N m, got {value}")
        if self.b0 is not None:
            b0 = np.asarray(self.b0, dtype=float)
            if b0.shape != (3,) or not np.all(np.isfinite(b0) & (b0 > 0.0)):
                raise AnalysisError(
                    f"b0 must be 3 finite values > 0 rad/s^2 per N m, got {self.b0!r}"
                )
            object.__setattr__(self, "b0", b0)
        if self.entry_time_s is not None and not (
            math.isfinite(self.entry_time_s) and self.entry_time_s >= 0.0
        ):
            raise AnalysisError(f"entry_time_s must be >= 0 s, got {self.entry_time_s}")

    @property
    def kinematics(self) -> DeltaKinematics:
        return DeltaKinematics(self.robot)


def load_params_dir(directory: str | Path) -> dict[str, dict[str, Any]]:
    """Node parameters by fully qualified name from every ``*.yaml`` (ros__parameters form)."""
    out: dict[str, dict[str, Any]] = {}
    for path in sorted(Path(directory).glob("*.yaml")):
        try:
            document = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
        except (OSError, yaml.YAMLError) as error:
            raise AnalysisError(f"cannot read parameter file {path}: {error}") from error
        if not isinstance(document, dict):
            raise AnalysisError(f"{path}: expected '<node>: ros__parameters: ...'")
        for node, block in document.items():
            if isinstance(block, dict) and isinstance(block.get("ros__parameters"), dict):
                name = node if str(node).startswith("/") else f"/{node}"
                out[name] = dict(block["ros__parameters"])
    return out


def _default_trajectories_yaml() -> Path:
    """config/trajectories.yaml: beside robot.yaml (source tree), else delta_trajectory's share."""
    beside = Path(DEFAULT_ROBOT_YAML).parent / "trajectories.yaml"
    if beside.is_file():
        return beside
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        candidate = Path(prefix) / "share" / "delta_trajectory" / "config" / "trajectories.yaml"
        if prefix and candidate.is_file():
            return candidate
    return beside


def entry_time_from_parameters(
    parameters: Mapping[str, Mapping[str, Any]],
) -> tuple[float | None, str]:
    """(entry time [s] or None, where it came from) from the trajectory node's parameters.

    ``entry_time_s >= 0`` in the node's parameters wins; otherwise the entry of the named
    trajectory in its ``trajectories_config`` (default: config/trajectories.yaml beside
    robot.yaml, else the installed share/delta_trajectory/config). Read as plain YAML: delta_sim
    does not depend on delta_trajectory.
    """
    values = parameters.get(TRAJECTORY)
    if not values:
        return None, "no trajectory parameters"
    name = str(values.get("trajectory", "figure8"))
    override = float(values.get("entry_time_s", -1.0))
    if override >= 0.0:
        return override, f"entry time of trajectory '{name}' ({override:g} s, node parameter)"
    path = Path(values.get("trajectories_config") or _default_trajectories_yaml())
    try:
        document = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
        entry = float(document["trajectories"][name]["entry_time_s"])
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError):
        return None, f"entry time of '{name}' not found in {path}"
    return entry, f"entry time of trajectory '{name}' ({entry:g} s, {path.name})"


def _per_joint(value: float | Sequence[float] | None, what: str) -> np.ndarray | None:
    if value is None:
        return None
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.shape == (1,):
        arr = np.repeat(arr, 3)
    if arr.shape != (3,):
        raise AnalysisError(f"{what}: give one value or three, got {value!r}")
    return arr


def resolve_info(
    label: str,
    source: str,
    parameters: Mapping[str, Mapping[str, Any]] | None,
    *,
    mode: str | None = None,
    controller: str | None = None,
    control_period_s: float | None = None,
    robot: RobotParams | None = None,
    robot_config: str | Path | None = None,
    payload_kg: float | None = None,
    torque_limit_nm: float | None = None,
    b0: float | Sequence[float] | None = None,
    entry_time_s: float | None = None,
    q_is_measured: bool = False,
    has_observer: bool | None = None,
) -> RunInfo:
    """A :class:`RunInfo` from node parameters (may be None or partial) and overrides.

    Precedence for each item: the explicit argument, then the parameters (/plant: robot file,
    payload, mode, period; /jointN/controller: b0, torque limit, controller type; /trajectory:
    entry time), then a default (robot.yaml with its own payload, 300 N m, no b0, no entry
    time). The torque limit is the smaller of the plant's and the controllers', as
    scripts/simulate takes it.
    """
    parameters = dict(parameters or {})
    plant_values = parameters.get(PLANT)
    controllers = [parameters.get(controller_fqn(j)) for j in JOINTS]
    robot, robot_source = _resolve_robot(plant_values, robot, robot_config, payload_kg)
    plant_limit = float(robot.torque_limit_nm)
    limit, limit_source = _resolve_torque_limit(
        torque_limit_nm, plant_values, controllers, robot_config, plant_limit
    )
    b0_arr, b0_source = _resolve_b0(b0, controllers)
    if entry_time_s is not None:
        entry, entry_source = float(entry_time_s), "given"
    else:
        entry, entry_source = entry_time_from_parameters(parameters)
    if control_period_s is None:
        periods = [
            float(values["control_period_s"])
            for values in (plant_values, *controllers, parameters.get(TRAJECTORY))
            if values and "control_period_s" in values
        ]
        control_period_s = periods[0] if periods else 1e-3
    if mode is None:
        mode = str(plant_values.get("mode", "lockstep")) if plant_values else "unknown"
    return RunInfo(
        label=label,
        source=source,
        controller=_resolve_controller(controller, controllers, has_observer),
        mode=mode,
        control_period_s=float(control_period_s),
        robot=robot,
        robot_source=robot_source,
        torque_limit_nm=limit,
        torque_limit_source=limit_source,
        plant_torque_limit_nm=plant_limit,
        b0=b0_arr,
        b0_source=b0_source,
        entry_time_s=entry,
        entry_source=entry_source,
        q_is_measured=q_is_measured,
        parameters=parameters,
    )


def _resolve_robot(
    plant_values: Mapping[str, Any] | None,
    robot: RobotParams | None,
    robot_config: str | Path | None,
    payload_kg: float | None,
) -> tuple[RobotParams, str]:
    """(true robot, where it came from): given, a robot file, or the plant's parameters."""
    if robot is not None:
        return robot, "given"
    if robot_config is not None or plant_values is None:
        robot = load_robot_params(robot_config)
        if payload_kg is not None and payload_kg >= 0.0:
            robot = robot.with_payload(payload_kg)
        unknown = plant_values is None and robot_config is None
        return robot, (
            f"{robot_config or DEFAULT_ROBOT_YAML}, payload {robot.payload_mass_kg:g} kg"
            + (" (no plant parameters)" if unknown else "")
        )
    values = dict(plant_values)
    if payload_kg is not None:
        values["payload_kg"] = payload_kg
    robot = build_plant(values).robot
    return robot, (
        f"plant parameters ({Path(values.get('robot_config') or DEFAULT_ROBOT_YAML).name}"
        f", payload {robot.payload_mass_kg:g} kg)"
    )


def _resolve_torque_limit(
    given: float | None,
    plant_values: Mapping[str, Any] | None,
    controllers: Sequence[Mapping[str, Any] | None],
    robot_config: str | Path | None,
    plant_limit: float,
) -> tuple[float, str]:
    """(torque limit for the saturation time [N m], where it came from)."""
    if given is not None:
        return float(given), "given"
    if plant_values is not None or all(c is not None for c in controllers):
        limits = [plant_limit] if plant_values is not None else []
        limits += [float(c["torque_limit_nm"]) for c in controllers if c and "torque_limit_nm" in c]
        return (min(limits) if limits else plant_limit), (
            "min of plant and controller limits (parameters)"
        )
    if robot_config is not None:
        return plant_limit, "robot file"
    return DEFAULT_TORQUE_LIMIT_NM, f"default {DEFAULT_TORQUE_LIMIT_NM:g} N m"


def _resolve_b0(
    given: float | Sequence[float] | None, controllers: Sequence[Mapping[str, Any] | None]
) -> tuple[np.ndarray | None, str]:
    """(observer b0 per joint or None, where it came from): given, or every controller's own
    ``b0`` when all three are > 0 (0 is "from the nominal model", never a controller's gain)."""
    b0 = _per_joint(given, "b0")
    if b0 is not None:
        return b0, "given"
    if all(c is not None and "b0" in c for c in controllers):
        values = np.array([float(c["b0"]) for c in controllers])  # type: ignore[index]
        if np.all(values > 0.0):
            return values, "controller parameters"
        return None, "unknown (b0 0 in the controller parameters; pass b0)"
    return None, "unknown (no controller parameters; pass b0)"


def _resolve_controller(
    given: str | None, controllers: Sequence[Mapping[str, Any] | None], has_observer: bool | None
) -> str:
    """The controller type: given, the controllers' common ``controller_type``, else ladrc
    when an observer state was recorded, else unknown."""
    if given is not None:
        return given
    types = {str(c.get("controller_type")) for c in controllers if c is not None}
    if len(types) == 1:
        return types.pop()
    return "ladrc" if has_observer else "unknown"


# --------------------------------------------------------------------------------------
# Loop timing as a bag shows it
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class JointTiming:
    """One joint's effort stream against the state grid (:func:`loop_timing`)."""

    messages: int  # /jointN/effort_command messages in the bag
    steps_without: int  # grid steps with no effort stamped t_k
    repeated: int  # messages beyond the first with the same stamp
    unknown_stamps: int  # efforts whose stamp is no state stamp
    receive_delay_median_s: float  # median of log time - stamp [s] (NaN: clocks not comparable)
    receive_delay_max_s: float
    fresh: int  # steps whose applied torque is sat(u_k) (age 0)
    stale: int  # ... an earlier command sat(u_j), j < k (age k - j >= 1)
    unmatched: int  # ... no command of the last max_age_steps steps
    stale_age_mean_steps: float  # mean k - j over the stale steps (NaN if none)
    stale_age_max_steps: int
    on_time: int = 0  # steps whose applied command is no older than the normal age
    late: int = 0  # ... older than the normal age
    late_age_mean_steps: float = math.nan  # mean k - j over the late steps (NaN if none)
    late_age_max_steps: int = 0

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass(frozen=True)
class LoopTiming:
    """What the bag shows of the loop timing (the wall-clock command age is not recorded)."""

    state_messages: int  # /joint_states messages
    steps: int  # distinct state stamps (grid rows)
    repeated_states: int  # state messages beyond the first per stamp
    stamp_gaps: int  # consecutive state stamps more than 1.5 h apart
    max_stamp_gap_s: float  # largest interval between consecutive state stamps [s]
    effort_messages_per_step: float  # all joints' efforts / (3 steps); 1 in a clean lockstep run
    joints: Mapping[str, JointTiming]
    normal_age_steps: int = 0  # the contract's command age: 0 lockstep, 1 realtime [periods]

    @property
    def fresh_fraction(self) -> float:
        checked = sum(j.fresh + j.stale + j.unmatched for j in self.joints.values())
        return sum(j.fresh for j in self.joints.values()) / checked if checked else math.nan

    @property
    def on_time_fraction(self) -> float:
        """Of the judged steps, those whose applied command was no older than the normal age."""
        checked = sum(j.fresh + j.stale + j.unmatched for j in self.joints.values())
        return sum(j.on_time for j in self.joints.values()) / checked if checked else math.nan

    def to_dict(self) -> dict[str, Any]:
        out = {k: v for k, v in self.__dict__.items() if k != "joints"}
        out["fresh_fraction"] = self.fresh_fraction
        out["on_time_fraction"] = self.on_time_fraction
        out["on_time_steps"] = sum(j.on_time for j in self.joints.values())
        out["late_steps"] = sum(j.late for j in self.joints.values())
        late = [j for j in self.joints.values() if j.late]
        out["late_age_mean_steps"] = (
            sum(j.late_age_mean_steps * j.late for j in late) / sum(j.late for j in late)
            if late
            else math.nan
        )
        out["late_age_max_steps"] = max(j.late_age_max_steps for j in late) if late else math.nan
        out["stale_steps"] = sum(j.stale for j in self.joints.values())
        out["unmatched_steps"] = sum(j.unmatched for j in self.joints.values())
        out["steps_without_effort"] = sum(j.steps_without for j in self.joints.values())
        stale = [j for j in self.joints.values() if j.stale]
        out["stale_age_mean_steps"] = (
            sum(j.stale_age_mean_steps * j.stale for j in stale) / sum(j.stale for j in stale)
            if stale
            else math.nan
        )
        out["stale_age_max_steps"] = (
            max(j.stale_age_max_steps for j in stale) if stale else math.nan
        )
        out["joints"] = {name: j.to_dict() for name, j in self.joints.items()}
        return out


def run_end_timing(run_end: Any) -> dict[str, Any] | None:
    """The realtime plant's own timing summary from a bag's /plant/run_end, or None.

    The plant announces the end of the run once (diagnostic_msgs/DiagnosticStatus); its
    ``timing`` value is the JSON summary of the loop (command age percentiles [us],
    deadline-miss rate; :class:`delta_protocol.timing.LoopTimingStats`).
    """
    if run_end is None or len(run_end) == 0:
        return None
    for status in reversed(run_end["messages"]):
        values = {kv.key: kv.value for kv in status.values}
        if "timing" not in values:
            continue
        try:
            found = json.loads(values["timing"])
        except json.JSONDecodeError:
            continue
        if isinstance(found, dict):
            return {"source": f"{RUN_END_TOPIC} in the bag", **found}
    return None


def _match_applied(
    applied: np.ndarray, command: np.ndarray, limit: float, max_age_steps: int
) -> tuple[int, int, int, list[int]]:
    """(fresh, stale, unmatched, ages) of one joint: applied[k+1] against sat(command[j<=k])."""
    sat = np.clip(command, -limit, limit)
    fresh = stale = unmatched = 0
    ages: list[int] = []
    for k in range(len(applied) - 1):
        a = applied[k + 1]
        if not (math.isfinite(a) and math.isfinite(sat[k])):
            continue  # no applied torque or no command u_k in the bag
        if sat[k] == a:
            fresh += 1
            continue
        lo = max(0, k - max_age_steps)
        hits = np.flatnonzero(sat[lo:k] == a)
        if hits.size:
            stale += 1
            ages.append(k - (lo + int(hits[-1])))
        else:
            unmatched += 1
    return fresh, stale, unmatched, ages


def loop_timing(
    grid_ns: np.ndarray,
    state_count: int,
    period_s: float,
    efforts: Mapping[str, tuple[np.ndarray, np.ndarray]],
    command: np.ndarray,
    applied: np.ndarray,
    plant_limit_nm: float,
    max_age_steps: int = 1000,
    normal_age_steps: int = 0,
) -> LoopTiming:
    """Loop timing from the stamps of a bag (the wall-clock command age is not in a bag).

    Per joint: the effort messages per step, steps without one, repeated stamps; the stamp gaps
    of /joint_states; and the applied-versus-commanded check. The plant applied over
    [t_k, t_{k+1}) the torque it reports in /joint_states at t_{k+1}: "fresh" when it equals
    sat(u_k) (the command answering state k, age 0), "stale" when it equals an earlier command
    sat(u_j), j < k (age k - j steps), "unmatched" when it equals no command of the last
    ``max_age_steps``; a step whose command u_k is not in the bag, or not finite, is not
    judged. An applied command no older than ``normal_age_steps`` is on time, an older one late.

    Parameters
    ----------
    grid_ns : (n,) int64
        Distinct /joint_states stamps [ns], sorted.
    state_count : int
        Number of /joint_states messages (repeats included).
    period_s : float
        Control period h [s].
    efforts : mapping joint -> (stamp_ns (m,), log_time_ns (m,))
        Every effort message's stamp and receive time.
    command, applied : (n, 3)
        Commands on the grid and the applied torques reported in /joint_states.
    plant_limit_nm : float
        The plant's clip [N m].
    max_age_steps : int
        Oldest command an applied torque is matched against [steps].
    normal_age_steps : int
        The age the contract makes normal (docs/controller_interface.md): 0 in lockstep (the
        answer to state k acts over [t_k, t_k+1)), 1 in realtime (it acts one period later);
        an applied command older than that is late.
    """
    steps = int(len(grid_ns))
    gaps = np.diff(grid_ns) * 1e-9 if steps > 1 else np.zeros(0)
    per_joint: dict[str, JointTiming] = {}
    total = 0
    for i, joint in enumerate(JOINTS):
        stamps, logs = efforts.get(joint, (np.zeros(0, np.int64), np.zeros(0, np.int64)))
        total += len(stamps)
        unique, first = np.unique(stamps, return_index=True)
        known = np.isin(unique, grid_ns)
        delay = (logs[first] - stamps[first]) * 1e-9 if len(stamps) else np.zeros(0)
        # a sim-time recording has log times on the stamps' clock; a wall-clock one does not
        comparable = delay.size and np.median(np.abs(delay)) < 1e3
        fresh, stale, unmatched, ages = _match_applied(
            applied[:, i], command[:, i], plant_limit_nm, max_age_steps
        )
        late_ages = [a for a in ages if a > normal_age_steps]
        per_joint[joint] = JointTiming(
            messages=int(len(stamps)),
            steps_without=int(steps - np.count_nonzero(known)),
            repeated=int(len(stamps) - len(unique)),
            unknown_stamps=int(np.count_nonzero(~known)),
            receive_delay_median_s=float(np.median(delay)) if comparable else math.nan,
            receive_delay_max_s=float(np.max(delay)) if comparable else math.nan,
            fresh=fresh,
            stale=stale,
            unmatched=unmatched,
            stale_age_mean_steps=float(np.mean(ages)) if ages else math.nan,
            stale_age_max_steps=int(max(ages)) if ages else 0,
            on_time=fresh + len(ages) - len(late_ages),
            late=len(late_ages),
            late_age_mean_steps=float(np.mean(late_ages)) if late_ages else math.nan,
            late_age_max_steps=int(max(late_ages)) if late_ages else 0,
        )
    return LoopTiming(
        state_messages=int(state_count),
        steps=steps,
        repeated_states=int(state_count - steps),
        stamp_gaps=int(np.count_nonzero(gaps > 1.5 * period_s)),
        max_stamp_gap_s=float(gaps.max()) if gaps.size else 0.0,
        effort_messages_per_step=total / (3 * steps) if steps else math.nan,
        joints=per_joint,
        normal_age_steps=int(normal_age_steps),
    )


# --------------------------------------------------------------------------------------
# The run
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ParameterChange:
    """Parameters ``node`` changed at step ``step`` (t_s = its time): in effect from that step."""

    t_s: float
    step: int
    node: str
    changes: Mapping[str, Any]
    by: str = ""  # who asked for it: "parameter_schedule", a parameter client's node, or ""

    def values_text(self) -> str:
        """E.g. ``observer_bandwidth_rad_s = 500``."""

        def text(value: Any) -> str:
            return f"{value:g}" if isinstance(value, float) else str(value)

        return ", ".join(f"{k} = {text(v)}" for k, v in self.changes.items())

    def describe(self) -> str:
        """E.g. ``/joint1/controller observer_bandwidth_rad_s = 500``."""
        return f"{self.node} {self.values_text()}"

    def source_text(self) -> str:
        """Who asked for the change, e.g. ``set by /delta_param_client`` ('' if unknown)."""
        if self.by == SCHEDULED:
            return "scheduled (the node's parameter_schedule)"
        if self.by == UNNAMED_CLIENT:
            return "set at runtime by a parameter client the bag does not name"
        return f"set by {self.by}" if self.by else ""

    def to_dict(self) -> dict[str, Any]:
        return {
            "t_s": self.t_s,
            "step": self.step,
            "node": self.node,
            "changes": dict(self.changes),
            "by": self.by,
        }


SCHEDULED = "parameter_schedule"
"""``ParameterChange.by`` of a change the node applied from its own ``parameter_schedule``."""
UNNAMED_CLIENT = "unnamed client"
"""``ParameterChange.by`` of a runtime change whose client left no /parameter_events in the bag."""


def parameter_changes_from_messages(messages: Sequence[Any], period_s: float) -> tuple:
    """:class:`ParameterChange` of decoded /parameter_applied messages (ParameterEvent, stamp =
    the step it took effect at), in time order."""
    out = []
    for m in messages:
        stamp_ns = int(m.stamp.sec) * 1_000_000_000 + int(m.stamp.nanosec)
        changes = {p.name: parameter_value(p.value) for p in m.changed_parameters}
        out.append(
            ParameterChange(
                stamp_ns * 1e-9, int(round(stamp_ns * 1e-9 / period_s)), m.node, changes
            )
        )
    return tuple(sorted(out, key=lambda c: (c.step, c.node)))


@dataclass(frozen=True)
class Run:
    """One run on its control grid (module docstring lists the columns and their sources)."""

    info: RunInfo
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_ref: np.ndarray
    qd_ref: np.ndarray
    qdd_ref: np.ndarray
    command: np.ndarray
    applied: np.ndarray
    disturbance: np.ndarray
    estimate: np.ndarray
    timing: LoopTiming | None = None
    notes: tuple[str, ...] = ()
    plant_timing: Mapping[str, Any] | None = None  # realtime plant's own timing (/plant/run_end)
    integrity: Mapping[str, Any] | None = None  # the bag's integrity account (BagIntegrity)
    invalid: str = ""  # the plant's verdict when it judged the run invalid (/diagnostics)
    parameter_changes: tuple[ParameterChange, ...] = ()  # runtime changes, in time order
    record: Mapping[str, Any] | None = None  # the run record in the bag (delta_bag.run_record)
    ended_early: str = ""  # the run ended before its planned duration: when, and who stopped it
    foreign: str = ""  # messages from publishers outside the graph, named with their counts
    missing: str = ""  # messages the graph published that the bag lacks (delta_analysis.verdicts)
    non_finite: str = ""  # recorded non-finite effort commands, per joint with the first step
    verdict: str = ""  # the plant's end-of-run announcement (/plant/run_end) as one line
    foreign_run_end: tuple[str, ...] = ()  # other plants' /plant/run_end in the bag, described
    publish_times: PublishTimes | None = None  # a bag's publish times of state and efforts

    def __post_init__(self) -> None:
        n = len(self.t)
        if n < 2:
            raise AnalysisError(f"run '{self.info.label}': needs at least 2 samples, has {n}")
        for name in (
            "q",
            "qd",
            "q_ref",
            "qd_ref",
            "qdd_ref",
            "command",
            "applied",
            "disturbance",
            "estimate",
        ):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (n, 3):
                raise AnalysisError(
                    f"run '{self.info.label}': {name} has shape {value.shape}, expected ({n}, 3)"
                )
            object.__setattr__(self, name, value)

    @property
    def label(self) -> str:
        return self.info.label

    @property
    def incomplete(self) -> bool:
        """Salvaged from a damaged or short bag, ended before its planned duration, or missing
        messages the graph published: some of the run is missing."""
        salvaged = bool(self.integrity and self.integrity.get("incomplete"))
        return salvaged or bool(self.ended_early) or bool(self.missing)

    @property
    def has_estimate(self) -> bool:
        return bool(np.any(np.isfinite(self.estimate)))

    @property
    def has_disturbance(self) -> bool:
        return bool(np.any(np.isfinite(self.disturbance)))

    def with_label(self, label: str) -> Run:
        return replace(self, info=replace(self.info, label=label))

    def platform(self) -> tuple[np.ndarray, np.ndarray]:
        """(p, p_ref): FK of q and of q_ref [m], (n, 3) each, NaN rows where FK fails."""
        from delta_analysis.metrics import forward_many

        kin = self.info.kinematics
        return forward_many(kin, self.q), forward_many(kin, self.q_ref)


def run_from_closed_loop(
    result: ClosedLoopResult,
    label: str,
    parameters: Mapping[str, Mapping[str, Any]] | None = None,
    **overrides: Any,
) -> Run:
    """A :class:`Run` of an offline result (``delta_bringup.compose.run_offline``).

    Parameters
    ----------
    result : ClosedLoopResult
    label : str
        Name in tables and legends.
    parameters : mapping, optional
        The node parameters the run was built from (``delta_bringup.compose.node_parameters``): they
        give the robot, torque limit, b0 and entry time as for a bag.
    **overrides
        Keyword arguments of :func:`resolve_info` (robot, torque_limit_nm, b0, entry_time_s,
        controller, ...).

    Notes
    -----
    q is the true state; ``applied`` is sat(u_{k-1}) with the plant's limit (0 at k = 0);
    ``estimate`` is observer z3 / b0 when the controllers exposed their observer and b0 is
    known.
    """
    h = float(np.median(np.diff(result.t))) if len(result.t) > 1 else 1e-3
    has_observer = bool(np.any(np.isfinite(result.observer[:, :, 2])))
    overrides.setdefault("control_period_s", h)
    overrides.setdefault("mode", "offline")
    info = resolve_info(label, "offline", parameters, has_observer=has_observer, **overrides)
    command = np.asarray(result.command, dtype=float)
    applied = np.zeros_like(command)
    applied[1:] = np.clip(
        np.where(np.isfinite(command[:-1]), command[:-1], 0.0),
        -info.plant_torque_limit_nm,
        info.plant_torque_limit_nm,
    )
    notes = []
    if has_observer and info.b0 is not None:
        estimate = result.observer[:, :, 2] / info.b0
    else:
        estimate = np.full_like(command, np.nan)
        if has_observer:
            notes.append("observer state recorded but b0 unknown: no disturbance estimate")
    return Run(
        info=info,
        t=np.asarray(result.t, dtype=float),
        q=result.q,
        qd=result.qd,
        q_ref=result.q_ref,
        qd_ref=result.qd_ref,
        qdd_ref=result.qdd_ref,
        command=command,
        applied=applied,
        disturbance=result.disturbance,
        estimate=estimate,
        notes=tuple(notes + [f"fault: {f}" for f in result.faults[:3]]),
        parameter_changes=tuple(
            ParameterChange(
                float(c["t_s"]), int(c["step"]), c["node"], dict(c["changes"]), SCHEDULED
            )
            for c in getattr(result, "parameter_changes", ())
        ),
    )


def _first_by_stamp(stamp_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(distinct stamps sorted, index of the first message of each)."""
    order = np.argsort(stamp_ns, kind="stable")
    unique, first = np.unique(stamp_ns[order], return_index=True)
    return unique, order[first]


def _on_grid(grid_ns: np.ndarray, stamp_ns: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Rows of ``values`` placed on the grid by exact stamp (first message wins; NaN if none)."""
    values = np.asarray(values, dtype=float)
    out = np.full((len(grid_ns),) + values.shape[1:], np.nan)
    if len(stamp_ns) == 0:
        return out
    unique, first = _first_by_stamp(stamp_ns)
    pos = np.searchsorted(grid_ns, unique)
    ok = (pos < len(grid_ns)) & (grid_ns[np.minimum(pos, len(grid_ns) - 1)] == unique)
    out[pos[ok]] = values[first[ok]]
    return out


def _columns(names: Sequence[str], values: np.ndarray, wanted: Sequence[str]) -> np.ndarray:
    """(N, 3) columns of ``values`` in the order of ``wanted`` (by name when names match)."""
    values = np.asarray(values, dtype=float)
    if values.ndim != 2:
        return np.full((len(values), 3), np.nan)
    names = list(names)
    if all(w in names for w in wanted):
        idx = [names.index(w) for w in wanted]
    else:
        idx = list(range(3))
    out = np.full((values.shape[0], 3), np.nan)
    for c, j in enumerate(idx):
        if j < values.shape[1]:
            out[:, c] = values[:, j]
    return out


def plant_verdict(diagnostics: Any) -> str:
    """The plant's last word on the commands (/diagnostics), when it judged the run invalid.

    Returns its message and counts (``'10 non-finite effort command(s): run invalid (joint1
    non-finite: 10, ...)'``), or ``''`` for a valid run or a bag without the topic.
    """
    if diagnostics is None or len(diagnostics) == 0:
        return ""
    last = None
    for array in diagnostics["messages"]:
        for status in array.status:
            if status.name == PLANT_COMMAND_CHECK:
                last = status
    if last is None:
        return ""
    values = {kv.key: kv.value for kv in last.values}
    if values.get("run valid", "true") != "false":
        return ""
    counts = ", ".join(f"{k}: {v}" for k, v in values.items() if k.endswith("non-finite"))
    return f"{last.message} ({counts}; first at step {values.get('first non-finite step')})"


def injected_on_grid(
    t: np.ndarray,
    recorded: np.ndarray,
    plant_values: Mapping[str, Any] | None,
    changes: Sequence[ParameterChange],
) -> tuple[np.ndarray, str]:
    """The injected disturbance d(t_k) at every step, and a note saying how it was obtained.

    /plant/disturbance is recorded every ``aux_decimation`` steps; the steps between are
    computed with the plant's own disturbance model from its parameter file and its recorded
    changes (``plant_change`` at each change's step, as the plant applies them), after checking
    that the model reproduces every recorded sample (to 1e-9 N m). Where the check fails, or
    the parameters are missing, the recorded samples are returned as they are (NaN between).
    """
    recorded = np.asarray(recorded, dtype=float)
    have = np.isfinite(recorded).all(axis=1)
    if have.all() or not have.any():
        return recorded, ""
    if plant_values is None:
        return recorded, (
            f"injected disturbance recorded at {int(have.sum())} of {len(t)} steps; no plant "
            "parameters to compute the others"
        )
    values = dict(plant_values)
    plant_changes = sorted((c for c in changes if c.node == PLANT), key=lambda c: c.step)
    try:
        disturbance = build_plant(values).plant.disturbance
        computed = np.empty_like(recorded)
        pending = iter(plant_changes)
        change = next(pending, None)
        for k, tk in enumerate(t):
            while change is not None and change.step <= k:
                values.update(change.changes)
                disturbance = plant_change(values)[1]
                change = next(pending, None)
            computed[k] = disturbance.torque(float(tk))
    except (ValueError, DeltaSimError) as error:
        return recorded, f"injected disturbance between the recorded steps not computed: {error}"
    gap = float(np.max(np.abs(computed[have] - recorded[have])))
    if not gap <= 1e-9:
        return recorded, (
            "injected disturbance between the recorded steps not computed: the plant's "
            f"parameters reproduce the recorded samples only to {gap:.3g} N m"
        )
    out = recorded.copy()
    out[~have] = computed[~have]
    return out, (
        f"injected disturbance recorded at {int(have.sum())} of {len(t)} steps, the others "
        f"computed from the plant's parameters and changes (recorded ones reproduced to "
        f"{gap:.1e} N m)"
    )


@dataclass(frozen=True)
class _BagSeries:
    """A bag's series on its state grid (:func:`load_bag_run`), before the run's context."""

    grid: np.ndarray  # distinct /joint_states stamps [ns], sorted
    q: np.ndarray
    qd: np.ndarray
    applied: np.ndarray
    q_ref: np.ndarray
    qd_ref: np.ndarray
    qdd_ref: np.ndarray
    disturbance: np.ndarray  # as recorded (NaN between the recorded steps)
    command: np.ndarray
    present: np.ndarray  # (n, 3) bool: the bag holds an effort of that joint and step
    estimate: np.ndarray
    efforts: Mapping[str, tuple[np.ndarray, np.ndarray]]  # joint -> (stamps, log times) [ns]
    has_observer: bool
    publish: PublishTimes  # every state's and effort's stamp and publish time [ns]

    @property
    def t(self) -> np.ndarray:
        return self.grid * 1e-9


BAG_TOPICS = (
    STATE_TOPIC,
    REFERENCE_TOPIC,
    DISTURBANCE_TOPIC,
    *(effort_topic(j) for j in JOINTS),
    *(eso_topic(j) for j in JOINTS),
    DIAGNOSTICS_TOPIC,
    APPLIED_TOPIC,
    RUN_END_TOPIC,
    PARAMETER_EVENTS_TOPIC,
    PARAMETERS_TOPIC,
)
"""The topics :func:`load_bag_run` reads (those the bag has)."""


def _read_bag(path: Path, salvage: bool) -> tuple[Any, RunRecord | None, dict[str, Any]]:
    """(verified contents, run record or None, decoded topics of ``BAG_TOPICS``) of a bag."""
    from delta_bag import BagError, BagIntegrityError, open_bag, read_bag

    try:
        contents = open_bag(path, salvage=salvage)
    except BagIntegrityError as error:
        raise AnalysisError(str(error)) from error
    except (BagError, OSError) as error:
        raise AnalysisError(f"cannot open bag {path}: {error}") from error
    types = contents.topic_types()
    missing = [t for t in (STATE_TOPIC, REFERENCE_TOPIC) if t not in types]
    if missing:
        raise AnalysisError(f"bag {path} has no {', '.join(missing)} (topics: {sorted(types)})")
    try:
        record = record_from_custom_data(contents.metadata.custom_data)
    except BagError as error:
        raise AnalysisError(f"bag {path}: {error}") from error
    try:
        data = read_bag(contents, [t for t in BAG_TOPICS if t in types])
    except (BagError, OSError) as error:
        raise AnalysisError(f"cannot read bag {path}: {error}") from error
    return contents, record, data


def _bag_series(
    path: Path, data: Mapping[str, Any], verdict_line: str, foreign_ends: Sequence[str] = ()
) -> _BagSeries:
    """Every series of the bag on its state grid (module docstring); refused when the bag
    holds the state of fewer than two steps (naming the plant's verdict, if any, and another
    plant's announcements, ``foreign_ends``)."""
    state = data[STATE_TOPIC]
    if len(np.unique(state["stamp_ns"])) < 2:
        said = f"the plant's verdict: {verdict_line}; " if verdict_line else ""
        held = (
            "holds no message"
            if len(state) == 0
            else f"holds the state of one step only (t = {int(state['stamp_ns'][0]) * 1e-9:.3f} s)"
        )
        if verdict_line:
            unsaid = ""
        elif foreign_ends:
            unsaid = " (and no /plant/run_end of this run's plant in the bag; FOREIGN: " + (
                "; ".join(foreign_ends) + ")"
            )
        else:
            unsaid = " (and no /plant/run_end in the bag)"
        raise AnalysisError(f"bag {path}: {said}/joint_states {held}: no run to analyse{unsaid}")
    grid, first = _first_by_stamp(state["stamp_ns"])
    names = state["name"]
    ref = data[REFERENCE_TOPIC]
    ref_names = ref["joint_names"] if len(ref) else list(JOINTS)
    # every point of every message (one per step, or windows ahead), by its own stamp
    q_ref, qd_ref, qdd_ref = (
        _on_grid(grid, ref["point_stamp_ns"], _columns(ref_names, ref[f"point_{key}"], JOINTS))
        for key in ("positions", "velocities", "accelerations")
    )
    disturbance = np.full((len(grid), 3), np.nan)
    if DISTURBANCE_TOPIC in data and len(data[DISTURBANCE_TOPIC]):
        dist = data[DISTURBANCE_TOPIC]
        disturbance = _on_grid(
            grid, dist["stamp_ns"], _columns(dist["name"], dist["effort"], JOINTS)
        )
    command = np.full((len(grid), 3), np.nan)
    present = np.zeros((len(grid), 3), dtype=bool)
    estimate = np.full((len(grid), 3), np.nan)
    efforts: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    effort_publish: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    has_observer = False
    for i, joint in enumerate(JOINTS):
        msg = data.get(effort_topic(joint))
        if msg is not None and len(msg):
            command[:, i] = _on_grid(grid, msg["stamp_ns"], msg["effort"][:, :1])[:, 0]
            present[:, i] = np.isin(grid, msg["stamp_ns"])
            efforts[joint] = (msg["stamp_ns"], msg["log_time_ns"])
            effort_publish[joint] = (msg["stamp_ns"], msg["publish_time_ns"])
        msg = data.get(eso_topic(joint))
        if msg is not None and len(msg):
            estimate[:, i] = _on_grid(grid, msg["stamp_ns"], msg["effort"][:, :1])[:, 0]
            has_observer = True
    return _BagSeries(
        grid=grid,
        q=_columns(names, state["position"][first], JOINTS),
        qd=_columns(names, state["velocity"][first], JOINTS),
        applied=_columns(names, state["effort"][first], JOINTS),
        q_ref=q_ref,
        qd_ref=qd_ref,
        qdd_ref=qdd_ref,
        disturbance=disturbance,
        command=command,
        present=present,
        estimate=estimate,
        efforts=efforts,
        has_observer=has_observer,
        publish=PublishTimes(
            state_stamp_ns=state["stamp_ns"],
            state_publish_ns=state["publish_time_ns"],
            state_log_ns=state["log_time_ns"],
            efforts=effort_publish,
        ),
    )


BAG_GRAPH = AnnouncedGraph(
    plant=PLANT,
    controllers={joint: controller_fqn(joint) for joint in JOINTS},
    version_parameter=CONTROLLER_INTERFACE_PARAMETER,
    version=CONTROLLER_INTERFACE_VERSION,
)
"""The graph's names a record rebuilt from a bag's announcements looks for (the recorder's
``delta_bag.recorder_node.ANNOUNCED_GRAPH``: a bag module imports nothing of ours, and the
analysis must not import a node)."""


UNDESCRIBED = (
    "no run record and no /run/parameters in the bag: robot, torque limit and control period "
    "ASSUMED (the defaults, the period from the stamps); mode, b0 and entry time not known"
)
"""The note of a bag that describes nothing of its run (:func:`bag_description`, path 3)."""


def bag_description(
    path: Path,
    record: RunRecord | None,
    announcements: Sequence[Any],
    params_dir: str | Path | None = None,
) -> tuple[RunRecord | None, dict[str, dict[str, Any]], str]:
    """Who ran a bag's run and with which parameters, from the bag alone: (record, node
    parameters, a note for the report). Each bag takes one of three paths (docs/recording.md):

    1. The bag's run record (given to the recorder, or built by it at close from the nodes'
       announcements): its parameters, files inside the run's directory found where the bag is
       now (``RunRecord.parameters_at``).
    2. No record (a foreign recorder, ``ros2 bag record -a``; or ours killed before it closed
       the bag): the record :func:`delta_bag.run_record.record_from_announcements` builds from
       the bag's /run/parameters messages (``announcements``, decoded ParameterEvents), source
       ``bag_announcements``.
    3. Neither: no parameters; :func:`resolve_info`'s defaults, which the note marks as assumed.

    ``params_dir`` (``analyze --params``, given explicitly) replaces the parameters on any path;
    nothing beside the bag is looked at otherwise.
    """
    if record is None and announcements:
        record = record_from_announcements(
            announced_parameters(announcements), BAG_GRAPH, source=SOURCE_BAG_ANNOUNCEMENTS
        )
    if params_dir is not None:
        parameters = load_params_dir(params_dir)
        note = f"parameters from {params_dir} (given)"
    elif record is not None:
        parameters = record.parameters_at(Path(path).resolve().parent)
        note = {
            SOURCE_ANNOUNCED: "parameters from the run record the recorder built from the "
            "nodes' announcements (/run/parameters)",
            SOURCE_BAG_ANNOUNCEMENTS: "no run record in the bag: parameters from the nodes' "
            "announcements in it (/run/parameters)",
        }.get(record.source, "parameters from the run record in the bag")
    else:
        return None, {}, UNDESCRIBED
    if record is not None:
        note = (
            f"controlled by {record.controller_label} (controller interface version "
            f"{record.controller_interface_version}); {note}"
        )
    return record, parameters, note


def load_bag_run(
    path: str | Path,
    label: str | None = None,
    params_dir: str | Path | None = None,
    *,
    salvage: bool = False,
    **overrides: Any,
) -> Run:
    """Read a bag (directory or .mcap) into a :class:`Run` on its state grid.

    Parameters
    ----------
    path : str or Path
        The bag.
    label : str, optional
        Name in tables and legends; default: the bag directory's name.
    params_dir : str or Path, optional
        Directory of node parameter files to use instead of the parameters the bag describes
        (:func:`bag_description`, which says what is read when).
    salvage : bool
        Read a damaged or short bag's intact chunks instead of refusing it; the run is then
        marked incomplete (``Run.integrity``).
    **overrides
        Keyword arguments of :func:`resolve_info` (torque_limit_nm, b0, entry_time_s,
        robot_config, payload_kg, ...).

    Raises
    ------
    AnalysisError
        The bag is damaged or short (without ``salvage``; the message says what is wrong), or
        has no /joint_states or /joint_reference, or no message on them.
    """
    path = Path(path)
    label = label or (path.name if path.is_dir() else path.stem)
    contents, record, data = _read_bag(path, salvage)
    own_end, run_end, foreign_ends = own_run_end(data)
    verdict_line = describe_run_end(run_end)
    series = _bag_series(path, data, verdict_line, foreign_ends)
    announcements = data[PARAMETERS_TOPIC]["messages"] if PARAMETERS_TOPIC in data else []
    record, parameters, described = bag_description(path, record, announcements, params_dir)
    if record is not None and record.controller_label != "unknown":
        overrides.setdefault("controller", record.controller_label)
    if not parameters:
        overrides.setdefault("control_period_s", float(np.median(np.diff(series.grid))) * 1e-9)
    info = resolve_info(
        label,
        f"bag {path}",
        parameters,
        has_observer=series.has_observer,
        q_is_measured=True,
        **overrides,
    )
    parameter_changes = parameter_changes_from_messages(
        data[APPLIED_TOPIC]["messages"] if APPLIED_TOPIC in data else [], info.control_period_s
    )
    disturbance, injected_note = injected_on_grid(
        series.t, series.disturbance, parameters.get(PLANT), parameter_changes
    )
    clients = parameter_clients(_parameter_event_times(data))
    marks = _bag_marks(data, series, info, run_end, parameters, foreign_ends)
    integrity = contents.integrity.to_dict() if contents.integrity is not None else None
    notes = [injected_note] if injected_note else []
    notes += _bag_notes(series, info, marks, integrity, clients, described)
    return Run(
        info=info,
        t=series.t,
        q=series.q,
        qd=series.qd,
        q_ref=series.q_ref,
        qd_ref=series.qd_ref,
        qdd_ref=series.qdd_ref,
        command=series.command,
        applied=series.applied,
        disturbance=disturbance,
        estimate=series.estimate,
        timing=loop_timing(
            series.grid,
            len(data[STATE_TOPIC]),
            info.control_period_s,
            series.efforts,
            series.command,
            series.applied,
            info.plant_torque_limit_nm,
            normal_age_steps=1 if info.mode == "realtime" else 0,
        ),
        notes=tuple(notes),
        plant_timing=run_end_timing({"messages": [own_end]} if own_end is not None else None),
        record=record.to_dict() if record is not None else None,
        integrity=integrity,
        invalid=marks["invalid"],
        parameter_changes=_attributed(
            parameter_changes, clients, _applied_times(data, info.control_period_s), parameters
        ),
        ended_early=marks["ended_early"],
        foreign=marks["foreign"],
        missing=marks["missing"],
        non_finite=marks["non_finite"],
        verdict=verdict_line,
        foreign_run_end=tuple(foreign_ends),
        publish_times=series.publish,
    )


def _bag_marks(
    data: Mapping[str, Any],
    series: _BagSeries,
    info: RunInfo,
    run_end: Mapping[str, str] | None,
    parameters: Mapping[str, Mapping[str, Any]],
    foreign_ends: Sequence[str] = (),
) -> dict[str, str]:
    """The verdicts a bag carries (delta_analysis.verdicts), each one line or '': ``invalid``
    (the plant's /diagnostics), ``ended_early``, ``foreign``, ``missing``, ``non_finite``.
    ``run_end`` is the run's own announcement, ``foreign_ends`` another plant's, described."""
    state = data[STATE_TOPIC]
    announced = _announced_steps(run_end)
    lost_states = missing_states(
        int(state["stamp_ns"].max()), info.control_period_s, announced, info.mode
    )
    return {
        "invalid": plant_verdict(data.get(DIAGNOSTICS_TOPIC)),
        "ended_early": _ended_early(
            state, run_end, parameters, info.control_period_s, bool(foreign_ends)
        ),
        "foreign": _foreign(
            data,
            efforts_present=[effort_topic(j) for j in JOINTS],
            h=info.control_period_s,
            run_ends=foreign_ends,
        ),
        "missing": describe_missing(
            missing_efforts(series.command, info.mode, series.present),
            len(series.grid),
            info.mode,
            lost_states,
            announced or 0,
        ),
        "non_finite": describe_non_finite(
            non_finite_efforts(series.command, series.present, series.t), len(series.grid)
        ),
    }


def _bag_notes(
    series: _BagSeries,
    info: RunInfo,
    marks: Mapping[str, str],
    integrity: Mapping[str, Any] | None,
    clients: Mapping[str, Sequence[float]],
    described: str,
) -> list[str]:
    """The report's notes on a bag's run, in the order the report prints them."""
    notes = []
    if integrity is not None and integrity["incomplete"]:
        notes.append(f"INCOMPLETE (salvaged): {integrity['summary']}")
    if marks["invalid"]:
        notes.append(f"INVALID run: {marks['invalid']}")
    clients_text = describe_parameter_clients(clients)
    if clients_text:
        notes.append(clients_text)
    if marks["ended_early"]:
        notes.append(f"INCOMPLETE run: {marks['ended_early']}")
    if marks["foreign"]:
        notes.append(f"FOREIGN messages: {marks['foreign']}")
    if integrity is not None and integrity.get("warnings"):
        notes.append("integrity warnings (no message lost): " + "; ".join(integrity["warnings"]))
    notes.append(described)
    if series.has_observer and info.b0 is None:
        notes.append(
            "observer estimate recorded but b0 unknown: no comparison with the true "
            "total disturbance (give b0, e.g. analyze --b0)"
        )
    if marks["missing"]:
        notes.append(f"INCOMPLETE recording: {marks['missing']}")
    if marks["non_finite"]:
        notes.append(f"NON-FINITE commands: {marks['non_finite']}")
    t, last = series.t, len(series.grid) - 1
    for i, joint in enumerate(JOINTS):
        missing_u = np.flatnonzero(~series.present[:, i])
        if missing_u.size == 1 and missing_u[0] == last:
            notes.append(
                f"{joint}: the final step's effort (computed after the plant's last "
                "step, never applied) is not in the bag"
            )
        elif missing_u.size:
            notes.append(
                f"{joint}: {missing_u.size} step(s) without an effort command, first "
                f"at t = {t[missing_u[0]]:.4f} s"
            )
    if not np.all(np.isfinite(series.q_ref).all(axis=1)):
        missing_ref = int(np.count_nonzero(~np.isfinite(series.q_ref).all(axis=1)))
        notes.append(f"{missing_ref} step(s) without a reference")
    return notes


def _ended_early(
    state: Any,
    announced: Mapping[str, str] | None,
    parameters: Mapping[str, Any],
    period_s: float,
    foreign_ends: bool = False,
) -> str:
    """'ended at t = ... s of a planned ... s; stopped by ...' or '' (delta_analysis.verdicts):
    who stopped it is the plant's /plant/run_end in the bag, or unknown (``foreign_ends``: the
    bag holds another plant's announcement only)."""
    from delta_analysis.verdicts import ended_early

    planned = (parameters.get(PLANT) or {}).get("duration_s")
    last_ns = int(state["stamp_ns"].max())
    steps = _announced_steps(announced)
    if steps is not None:  # how far the run went, whatever the recording kept (Run.missing)
        last_ns = max(last_ns, int(round(steps * period_s * 1e9)))
    early = ended_early(last_ns, period_s, planned)
    if early is None:
        reached = bool(planned) and planned > 0  # the planned last step is there
        if (
            announced is None
            or reached
            or announced.get("reason", "completed") in ("completed", "invalid")
        ):
            return ""
        early_text = f"ended with verdict {announced.get('reason')}"
    else:
        early_text = f"ended at t = {early[0]:.3f} s of a planned {early[1]:.3f} s"
    if announced is not None:
        who = f"the plant: {announced.get('reason', '?')}: {announced['message']}"
    elif foreign_ends:
        who = "unknown (no /plant/run_end of this run's plant in the bag, only another plant's)"
    else:
        who = "unknown (no /plant/run_end in the bag)"
    return f"{early_text}; stopped by {who}"


def own_run_end(data: Mapping[str, Any]) -> tuple[Any, dict[str, str] | None, list[str]]:
    """The run's own announcement in a bag's ``data`` (``read_bag`` of at least /plant/run_end
    and /joint_states; delta_analysis.verdicts decides which one is its plant's): (the decoded
    message, its content, or None, None), and each other plant's announcement, described for
    the FOREIGN line."""
    from delta_analysis.verdicts import announcements, describe_foreign_run_end, judge_run_ends

    if RUN_END_TOPIC not in data or not len(data[RUN_END_TOPIC]):
        return None, None, []
    ends = data[RUN_END_TOPIC]
    found = announcements(ends["messages"], ends["log_time_ns"], ends["publish_time_ns"])
    state = data.get(STATE_TOPIC)
    first_publish = last_ns = None
    period_s = 0.0
    if state is not None and len(state):
        first_publish = int(state["publish_time_ns"].min())
        last_ns = int(state["stamp_ns"].max())
        stamps = np.unique(state["stamp_ns"])
        if len(stamps) > 1:  # only for an announcement without sim_time_s
            period_s = float(np.median(np.diff(stamps))) * 1e-9
    own, foreign = judge_run_ends(found, first_publish, last_ns, period_s)
    described = [describe_foreign_run_end(found[i], why) for i, why in sorted(foreign.items())]
    if own is None:
        return None, None, described
    return ends["messages"][own], dict(found[own].values), described


def _announced_steps(announced: Mapping[str, str] | None) -> int | None:
    """The last step the plant announced (``own_run_end``), or None (no announcement)."""
    try:
        return int(announced["steps"]) if announced and "steps" in announced else None
    except ValueError:
        return None


def _parameter_event_times(data: Mapping[str, Any]) -> list[tuple[str, float]]:
    """(node, receive time [s]) of every /parameter_events message of the bag."""
    if PARAMETER_EVENTS_TOPIC not in data or not len(data[PARAMETER_EVENTS_TOPIC]):
        return []
    events = data[PARAMETER_EVENTS_TOPIC]
    return [
        (str(m.node), int(log) * 1e-9)
        for m, log in zip(events["messages"], events["log_time_ns"], strict=True)
    ]


def _applied_times(data: Mapping[str, Any], period_s: float) -> dict[tuple[int, str], float]:
    """Receive time [s] of each /parameter_applied message, by (step, node)."""
    if APPLIED_TOPIC not in data or not len(data[APPLIED_TOPIC]):
        return {}
    applied = data[APPLIED_TOPIC]
    out: dict[tuple[int, str], float] = {}
    for m, log in zip(applied["messages"], applied["log_time_ns"], strict=True):
        stamp_ns = int(m.stamp.sec) * 1_000_000_000 + int(m.stamp.nanosec)
        out.setdefault((int(round(stamp_ns * 1e-9 / period_s)), str(m.node)), int(log) * 1e-9)
    return out


def _scheduled_steps(values: Mapping[str, Any] | None) -> dict[int, dict[str, Any]]:
    """A node's ``parameter_schedule`` (JSON text) as {step: {name: value}}; {} if none."""
    text = (values or {}).get("parameter_schedule") or ""
    try:
        entries = json.loads(text) if text else []
    except (TypeError, json.JSONDecodeError):
        return {}
    out: dict[int, dict[str, Any]] = {}
    for entry in entries if isinstance(entries, list) else []:
        if isinstance(entry, dict) and {"step", "parameter"} <= entry.keys():
            out.setdefault(int(entry["step"]), {})[str(entry["parameter"])] = entry.get("value")
    return out


def _attributed(
    changes: Sequence[ParameterChange],
    clients: Mapping[str, Sequence[float]],
    applied_at: Mapping[tuple[int, str], float],
    parameters: Mapping[str, Mapping[str, Any]],
) -> tuple[ParameterChange, ...]:
    """``changes`` with ``by`` set: the node's own schedule when it holds that step's change,
    else the parameter client seen last before the change was applied (by receive time), else
    ``UNNAMED_CLIENT``."""
    out = []
    for change in changes:
        scheduled = _scheduled_steps(parameters.get(change.node)).get(change.step, {})
        if scheduled and set(change.changes) <= set(scheduled):
            by = SCHEDULED
        else:
            at = applied_at.get((change.step, change.node), math.inf)
            seen = [(t, name) for name, times in clients.items() for t in times if t <= at]
            by = max(seen)[1] if seen else UNNAMED_CLIENT
        out.append(replace(change, by=by))
    return tuple(out)


def _foreign(
    data: Mapping[str, Any], efforts_present: Sequence[str], h: float, run_ends: Sequence[str] = ()
) -> str:
    """Foreign messages on the per-step topics and /parameter_events, and another plant's
    announcements (``run_ends``, described), one line or ''."""
    from delta_analysis.verdicts import describe_foreign, foreign_count, foreign_parameter_events

    period_ns = int(round(h * 1e9))
    counts: dict[str, int] = {}
    for topic in (STATE_TOPIC, *efforts_present):
        if topic in data and len(data[topic]):
            msg = data[topic]
            columns = [
                np.asarray(msg[key], dtype=float) for key in ("position", "velocity", "effort")
            ]
            rows = np.hstack([c.reshape(len(msg), -1) for c in columns if c.size])
            counts[topic] = foreign_count(msg["stamp_ns"], rows, period_ns)
    events = {}
    if PARAMETER_EVENTS_TOPIC in data and len(data[PARAMETER_EVENTS_TOPIC]):
        events = foreign_parameter_events(m.node for m in data[PARAMETER_EVENTS_TOPIC]["messages"])
    return describe_foreign(counts, events, run_ends)
