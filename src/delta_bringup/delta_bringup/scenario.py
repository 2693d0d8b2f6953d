"""Scenario files: one run's configuration, shared by the offline simulator and the bring-up.

A scenario (``config/scenarios/NAME.yaml``, top-level key ``scenario:``) says which controller
runs, on which trajectory, with which disturbance, model error, sensor, time mode and duration,
and where the bag goes. ``scripts/simulate`` runs it offline (both controllers side by side);
``scripts/bringup`` runs it through the node graph with the controller it names.

The robot carries ``payload_kg`` (the nominal payload, which the controllers' nominal model
assumes). Model error is expressed against that nominal model: ``model_error.payload_scale``
multiplies the payload of the *true* plant (2.0 = payload +100 %), and ``model_error.b0_scale``
multiplies the b0 the controllers are designed with (0.5 = b0 -50 %).

``parameter_changes`` schedules runtime changes of tunable node parameters, each
``{time_s, node, parameter, value}`` (e.g. ``{time_s: 2.5, node: /joint1/controller, parameter:
observer_bandwidth_rad_s, value: 400.0}``): they take effect at the first control step at or
after time_s, in the node graph and offline alike (delta_bringup.compose.parameter_schedules).

``network: {delay_ms, jitter_ms, loss_percent, seed, remote}`` puts the processes named in
``remote`` (default: the three controllers) on a second emulated host across a link with that
one-way delay, jitter and loss (delta_bringup.netns; needs root). Offline, it changes nothing.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from delta_bringup.errors import ConfigError
from delta_bringup.netns import NetworkConfig, network_from_dict
from delta_ros import environment
from delta_ros.config_files import ConfigNotFoundError, find_config_dir
from delta_ros.execution import ExecutionOptions, ExecutionOptionsError
from delta_ros.param_spec import brief_repr
from delta_sim.closed_loop import SensorModel
from delta_sim.config_files import load_yaml_file
from delta_sim.disturbance import disturbance_from_config
from delta_sim.errors import ConfigError as SimConfigError

CONTROLLERS = ("ladrc", "pid")
MODES = ("lockstep", "realtime")
_NAME = re.compile(r"[A-Za-z0-9_.-]+")  # a scenario's name is part of bag and run directories
SENSOR_SEED_MAX = 2**31 - 1  # the plant's sensor_seed range


def _real(
    key: str, value: Any, low: float, high: float = math.inf, low_open: bool = False
) -> float:
    """``value`` as a float if it is a finite real number in its range, else ConfigError."""
    rng = f"{'(' if low_open else '['}{low:g}, {high:g}{']' if math.isfinite(high) else ')'}"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{key} must be a real number in {rng}, got {brief_repr(value)}")
    try:
        number = float(value)
    except OverflowError:  # an integer beyond any float
        number = math.inf
    if not (
        math.isfinite(number) and (low < number if low_open else low <= number) and number <= high
    ):
        raise ConfigError(f"{key} must be finite and in {rng}, got {brief_repr(value)}")
    return number


def _text(key: str, value: Any, pattern: re.Pattern[str] | None = None) -> str:
    if not isinstance(value, str) or not value or not value.isprintable():
        raise ConfigError(f"{key} must be non-empty printable text, got {brief_repr(value)}")
    if pattern is not None and not pattern.fullmatch(value):
        raise ConfigError(
            f"{key} must be letters, digits, '_', '-' or '.', got {brief_repr(value)}"
        )
    return value


def config_dir() -> Path:
    """The configuration directory: robot, controllers, trajectories and ``scenarios/``.

    Found by ``delta_ros.config_files.find_config_dir``: ``$DELTA_CONFIG_DIR``; the repository's
    ``config/`` when running from a source checkout; ``share/delta_bringup/config`` of the
    installed package (the ament index). Relative paths in a scenario resolve here.

    Raises
    ------
    ConfigError
        None of them holds robot.yaml (the message names each place searched).
    """
    try:
        return find_config_dir("delta_bringup", "robot.yaml", environment.CONFIG_DIR, __file__)
    except ConfigNotFoundError as exc:
        raise ConfigError(str(exc)) from None


def scenario_path(name_or_path: str | Path) -> Path:
    """A scenario file from a path, or from a name of ``config/scenarios/``
    (``figure8_triangle``)."""
    path = Path(name_or_path)
    if path.is_file() or path.suffix in (".yaml", ".yml") or len(path.parts) > 1:
        return path
    return config_dir() / "scenarios" / f"{path}.yaml"


@dataclass(frozen=True)
class ModelError:
    """Deliberate mismatch between the true plant and what the controllers assume."""

    payload_scale: float = 1.0  # -, >= 0; true payload = scale * scenario payload_kg
    b0_scale: float = 1.0  # -, > 0; controllers' b0 = scale * b0 of the nominal model

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "payload_scale", _real("model_error.payload_scale", self.payload_scale, 0.0)
        )
        object.__setattr__(
            self, "b0_scale", _real("model_error.b0_scale", self.b0_scale, 0.0, low_open=True)
        )


@dataclass(frozen=True)
class ParameterChange:
    """One scheduled change: ``node`` sets ``parameter`` to ``value`` at ``time_s``."""

    time_s: float  # s, >= 0 and <= the run's duration; applied at the first step t_k >= time_s
    node: str  # fully qualified node name: /plant or /jointN/controller
    parameter: str  # a tunable parameter of that node
    value: Any  # a number, bool, string or list of numbers, as the parameter is declared

    def __post_init__(self) -> None:
        t = self.time_s
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not 0.0 <= t < float("inf"):
            raise ConfigError(
                f"parameter_changes: time_s must be a time >= 0 s, got {brief_repr(t)}"
            )
        object.__setattr__(self, "time_s", float(t))
        for name in ("node", "parameter"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise ConfigError(
                    f"parameter_changes: {name} must be a name, got "
                    f"{brief_repr(getattr(self, name))}"
                )
        if isinstance(self.value, list):
            object.__setattr__(self, "value", tuple(self.value))


@dataclass(frozen=True)
class Scenario:
    """One run. Paths are resolved against the repository's config directory."""

    name: str  # used for bag and report names
    trajectory: str  # key in config/trajectories.yaml
    controller: str = "ladrc"  # ladrc | pid (bring-up; simulate runs both)
    duration_s: float = 4.0  # s, > 0; simulated time after t = 0
    payload_kg: float = 2.0  # kg, >= 0; nominal payload carried
    mode: str = "lockstep"  # lockstep | realtime
    control_period_s: float = 0.001  # s, (0, 0.1]; controller sample time h
    physics_substeps: int = 5  # -, >= 1; RK4 substeps per control period
    disturbance: dict = field(default_factory=lambda: {"type": "none"})
    model_error: ModelError = field(default_factory=ModelError)
    sensor: SensorModel = field(default_factory=SensorModel)
    record: bool = True  # bring-up records a bag
    output_dir: str = "runs"  # bags go to OUTPUT_DIR/NAME-CONTROLLER-...
    robot_config: str = "robot.yaml"  # relative to config/
    controllers_config: str = "controllers.yaml"
    trajectories_config: str = "trajectories.yaml"
    step_timeout_s: float = 10.0  # s, > 0; lockstep: wall time to wait per step
    parameter_changes: tuple[ParameterChange, ...] = ()  # scheduled runtime changes, by time
    network: NetworkConfig | None = None  # controllers on a second emulated host (netns)
    # how the processes run, not what they compute (delta_ros.execution); block execution:
    execution: ExecutionOptions = field(default_factory=ExecutionOptions)

    def __post_init__(self) -> None:
        def put(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        _text("scenario.name", self.name, _NAME)
        _text("scenario.trajectory", self.trajectory)
        if not isinstance(self.controller, str) or self.controller not in CONTROLLERS:
            raise ConfigError(
                f"scenario.controller must be one of {CONTROLLERS}, "
                f"got {brief_repr(self.controller)}"
            )
        if not isinstance(self.mode, str) or self.mode not in MODES:
            raise ConfigError(f"scenario.mode must be one of {MODES}, got {brief_repr(self.mode)}")
        # YAML reads "duration_s: 4" as an int; node parameters declared as doubles refuse ints.
        put("duration_s", _real("scenario.duration_s [s]", self.duration_s, 0.0, low_open=True))
        put("payload_kg", _real("scenario.payload_kg [kg]", self.payload_kg, 0.0))
        put(
            "control_period_s",
            _real("scenario.control_period_s [s]", self.control_period_s, 0.0, 0.1, True),
        )
        substeps = self.physics_substeps
        if (
            isinstance(substeps, bool)
            or not isinstance(substeps, (int, float))
            or not (1 <= substeps < math.inf and int(substeps) == substeps)
        ):
            raise ConfigError(
                f"scenario.physics_substeps must be an integer >= 1, got {brief_repr(substeps)}"
            )
        put(
            "step_timeout_s",
            _real("scenario.step_timeout_s [s]", self.step_timeout_s, 0.0, low_open=True),
        )
        if not isinstance(self.disturbance, Mapping):
            raise ConfigError(
                f"scenario.disturbance must be a mapping, got {brief_repr(self.disturbance)}"
            )
        try:
            disturbance_from_config(self.disturbance)
        except SimConfigError as exc:
            raise ConfigError(f"scenario.disturbance: {exc}") from None
        if not isinstance(self.model_error, ModelError):
            raise ConfigError(f"scenario.model_error must be a mapping of {_names(ModelError)}")
        if not isinstance(self.sensor, SensorModel):
            raise ConfigError(f"scenario.sensor must be a mapping of {_names(SensorModel)}")
        if not isinstance(self.record, bool):
            raise ConfigError(
                f"scenario.record must be true or false, got {brief_repr(self.record)}"
            )
        for name in ("output_dir", "robot_config", "controllers_config", "trajectories_config"):
            _text(f"scenario.{name}", getattr(self, name))
        put("network", network_from_dict(self.network))
        if not isinstance(self.execution, ExecutionOptions):
            try:
                put("execution", ExecutionOptions.from_dict(self.execution))
            except ExecutionOptionsError as exc:
                raise ConfigError(f"scenario.{exc}") from None
        for i, change in enumerate(self.parameter_changes):
            if not isinstance(change, ParameterChange):
                raise ConfigError(f"scenario.parameter_changes[{i}] must be a ParameterChange")
            if change.time_s > self.duration_s:
                raise ConfigError(
                    f"scenario.parameter_changes[{i}]: time_s = {change.time_s:g} s is after "
                    f"the end of the run ({self.duration_s:g} s)"
                )

    def config_path(self, which: str) -> Path:
        """Absolute path of ``robot_config``, ``controllers_config`` or ``trajectories_config``."""
        value = Path(getattr(self, which))
        return value if value.is_absolute() else config_dir() / value

    @property
    def steps(self) -> int:
        """Number of control periods in the run."""
        return int(round(self.duration_s / self.control_period_s))


_NESTED = {"model_error": ModelError, "sensor": SensorModel}


def _names(cls: type) -> str:
    return ", ".join(f.name for f in fields(cls))


def _unknown(data: Mapping[Any, Any], known: set[str]) -> str:
    """The keys of ``data`` not in ``known``, for a message ('' if none)."""
    unknown = sorted((k for k in data if k not in known), key=repr)
    return "[" + ", ".join(brief_repr(k) for k in unknown[:5]) + "]" if unknown else ""


def _sensor(sub: Mapping[str, Any]) -> SensorModel:
    """SensorModel from a mapping, its types checked first (SensorModel checks only ranges)."""
    sub = dict(sub)
    for key in ("noise_std_rad", "quantization_rad"):
        if key in sub:  # as a float: an integer beyond int64 would reach numpy otherwise
            sub[key] = _real(f"sensor.{key} [rad]", sub[key], 0.0)
    seed = sub.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= SENSOR_SEED_MAX:
        raise ConfigError(
            f"sensor.seed must be an integer in [0, {SENSOR_SEED_MAX}], got {brief_repr(seed)}"
        )
    return SensorModel(**sub)


def scenario_from_dict(data: dict[str, Any], source: str = "scenario") -> Scenario:
    """Build a Scenario from the mapping under ``scenario:``, refusing unknown keys by name."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: expected a mapping under 'scenario:'")
    known = {f.name for f in fields(Scenario)}
    unknown = _unknown(data, known)
    if unknown:
        raise ConfigError(f"{source}: unknown key(s) {unknown}; known: {sorted(known)}")
    kwargs = dict(data)
    for key, cls in _NESTED.items():
        if key in kwargs:
            sub = kwargs[key] if kwargs[key] is not None else {}
            if not isinstance(sub, Mapping):
                raise ConfigError(
                    f"{source}: {key} must be a mapping of {_names(cls)}, got {brief_repr(sub)}"
                )
            sub_known = {f.name for f in fields(cls)}
            sub_unknown = _unknown(sub, sub_known)
            if sub_unknown:
                raise ConfigError(
                    f"{source}: unknown key(s) {sub_unknown} in {key}; known: {sorted(sub_known)}"
                )
            kwargs[key] = _sensor(sub) if cls is SensorModel else cls(**sub)
    if "parameter_changes" in kwargs:
        kwargs["parameter_changes"] = parameter_changes_from_list(
            kwargs["parameter_changes"], source
        )
    for required in ("name", "trajectory"):
        if required not in kwargs:
            raise ConfigError(f"{source}: missing key '{required}'")
    return Scenario(**kwargs)


def parameter_changes_from_list(entries: Any, source: str = "scenario") -> tuple:
    """``parameter_changes`` of a scenario file: a list of {time_s, node, parameter, value}."""
    if entries is None:
        return ()
    if not isinstance(entries, (list, tuple)):
        raise ConfigError(f"{source}: parameter_changes must be a list of changes")
    keys = {f.name for f in fields(ParameterChange)}
    changes = []
    for i, entry in enumerate(entries):
        if isinstance(entry, ParameterChange):
            changes.append(entry)
            continue
        if not isinstance(entry, dict) or set(entry) != keys:
            raise ConfigError(
                f"{source}: parameter_changes[{i}] must have exactly the keys "
                f"{sorted(keys)}, got {brief_repr(entry)}"
            )
        changes.append(ParameterChange(**entry))
    return tuple(changes)


def load_scenario(path: str | Path, **overrides: Any) -> Scenario:
    """Load a scenario by path or by name (``config/scenarios/NAME.yaml``); ``overrides`` replace
    top-level keys."""
    path = scenario_path(path)
    if not path.is_file():
        known = sorted(p.stem for p in (config_dir() / "scenarios").glob("*.yaml"))
        raise ConfigError(f"scenario file not found: {path} (scenarios by name: {known})")
    document = load_yaml_file(path, ConfigError, "scenario file")
    if not isinstance(document, Mapping) or set(document) != {"scenario"}:
        raise ConfigError(f"{path}: expected exactly one top-level key 'scenario'")
    data = document["scenario"]
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path}: expected a mapping under 'scenario:', got {brief_repr(data)}")
    data = dict(data)
    data.update({k: v for k, v in overrides.items() if v is not None})
    return scenario_from_dict(data, source=str(path))
