"""Physical parameters of the Delta robot and their YAML loader.

One frozen dataclass, :class:`RobotParams`, holds geometry, masses, inertias, drive train,
friction and limits, all in SI units. Conventions (docs/model.md section 1): base plane z = 0,
z up, platform below; chain i at azimuth phi_i = 0, 120, 240 deg; theta_i = 0 is a horizontal
upper arm, theta_i > 0 points it down. Only ``a = R - r`` enters kinematics and dynamics.

Derived quantities used by the dynamics::

    I_a0   = N^2 J_motor + I_arm,cm + m_arm l_cm^2        (arm + reflected drive, about axis)
    m_p    = m_platform + m_payload                        (translating platform mass)
    F(qd)  = F_v qd + F_c tanh(qd / v_s)                   (per joint, smooth Coulomb)

The YAML file has one top-level key ``robot:`` whose mapping holds exactly the field names of
:class:`RobotParams`; a missing key, an unknown key, a non-numeric value or a value out of range
raises :class:`~delta_sim.errors.ConfigError` naming the key.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

from delta_ros import environment
from delta_ros.param_spec import brief_repr
from delta_sim.config_files import find_config_file, load_keyed_yaml
from delta_sim.errors import ConfigError

__all__ = [
    "RobotParams",
    "load_robot_params",
    "default_robot_params",
    "find_robot_yaml",
    "DEFAULT_ROBOT_YAML",
]

# (lower, upper, lower_inclusive) per field; upper is inclusive; None = unbounded.
_RANGES: dict[str, tuple[float | None, float | None, bool]] = {
    "base_radius_m": (0.0, None, False),
    "platform_radius_m": (0.0, None, True),
    "upper_arm_length_m": (0.0, None, False),
    "forearm_length_m": (0.0, None, False),
    "upper_arm_mass_kg": (0.0, None, True),
    "upper_arm_com_m": (0.0, None, True),
    "upper_arm_inertia_com_kgm2": (0.0, None, True),
    "forearm_mass_kg": (0.0, None, True),
    "elbow_mass_kg": (0.0, None, True),
    "platform_mass_kg": (0.0, None, False),
    "payload_mass_kg": (0.0, None, True),
    "gear_ratio": (0.0, None, False),
    "motor_side_inertia_kgm2": (0.0, None, True),
    "viscous_friction_nms_per_rad": (0.0, None, True),
    "coulomb_friction_nm": (0.0, None, True),
    "friction_smoothing_rad_s": (0.0, None, False),
    "torque_limit_nm": (0.0, None, False),
    "gravity_m_s2": (0.0, None, True),
    "joint_min_rad": (-math.pi, math.pi, True),
    "joint_max_rad": (-math.pi, math.pi, True),
}


def _range_text(name: str) -> str:
    lo, hi, lo_incl = _RANGES[name]
    left = "(-inf" if lo is None else ("[" if lo_incl else "(") + f"{lo:g}"
    right = "inf)" if hi is None else f"{hi:g}]"
    return f"{left}, {right}"


@dataclass(frozen=True)
class RobotParams:
    """Parameters of a 3-DOF Delta robot (SI units, validated on construction).

    Raises
    ------
    ConfigError
        If a field is not a finite real number, is outside its range (given in the comment
        next to each field), if ``joint_min_rad >= joint_max_rad``, or if the forearm is too
        short for the platform to hang below the base (``l <= |R - r|``).
    """

    # --- geometry -------------------------------------------------------------------------
    base_radius_m: float  # R, base joint axes at R u_i [m], (0, inf)
    platform_radius_m: float  # r, platform joints at p + r u_i [m], [0, inf)
    upper_arm_length_m: float  # L, axis to elbow [m], (0, inf)
    forearm_length_m: float  # l, parallelogram bar length [m], (0, inf), > |R - r|
    # --- masses and inertias --------------------------------------------------------------
    upper_arm_mass_kg: float  # m_arm, one upper arm [kg], [0, inf)
    upper_arm_com_m: float  # l_cm, axis to arm centre of mass, along the arm [m], [0, inf)
    upper_arm_inertia_com_kgm2: float  # I_arm,cm, about the arm's centre of mass [kg m^2], [0, inf)
    forearm_mass_kg: float  # m_f, both bars of one parallelogram together [kg], [0, inf)
    elbow_mass_kg: float  # m_elbow, point mass at each elbow (joints, springs) [kg], [0, inf)
    platform_mass_kg: float  # m_platform, moving platform without payload [kg], (0, inf)
    payload_mass_kg: float  # m_load, carried by the platform [kg], [0, inf)
    # --- drive train ----------------------------------------------------------------------
    gear_ratio: float  # N, motor turns per arm turn [-], (0, inf)
    motor_side_inertia_kgm2: float  # J_motor, rotor + gearbox on the motor side [kg m^2], [0, inf)
    # --- joint friction (arm side) --------------------------------------------------------
    viscous_friction_nms_per_rad: float  # F_v [N m s/rad], [0, inf)
    coulomb_friction_nm: float  # F_c [N m], [0, inf)
    friction_smoothing_rad_s: float  # v_s in tanh(qd / v_s) [rad/s], (0, inf)
    # --- limits and environment -----------------------------------------------------------
    torque_limit_nm: float  # |tau_i| <= this, arm side [N m], (0, inf)
    gravity_m_s2: float  # g, along -z [m/s^2], [0, inf)
    joint_min_rad: float  # lower joint limit [rad], [-pi, pi], < joint_max_rad
    joint_max_rad: float  # upper joint limit [rad], [-pi, pi]

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(
                    f"robot parameter '{f.name}' must be a real number in "
                    f"{_range_text(f.name)}, got {brief_repr(value)}"
                )
            try:
                number = float(value)
            except OverflowError:  # an integer beyond any float: outside every range
                number = math.nan
            object.__setattr__(self, f.name, number)
            lo, hi, lo_incl = _RANGES[f.name]
            bad = not math.isfinite(number)
            if lo is not None:
                bad = bad or (number < lo if lo_incl else number <= lo)
            if hi is not None:
                bad = bad or number > hi
            if bad:
                raise ConfigError(
                    f"robot parameter '{f.name}' = {brief_repr(value)} is outside "
                    f"{_range_text(f.name)}"
                )
        if self.joint_min_rad >= self.joint_max_rad:
            raise ConfigError(
                f"robot parameter 'joint_min_rad' = {self.joint_min_rad!r} must be below "
                f"'joint_max_rad' = {self.joint_max_rad!r}"
            )
        if self.forearm_length_m <= abs(self.base_radius_m - self.platform_radius_m):
            raise ConfigError(
                f"robot parameter 'forearm_length_m' = {self.forearm_length_m!r} must exceed "
                f"|base_radius_m - platform_radius_m| = "
                f"{abs(self.base_radius_m - self.platform_radius_m)!r}"
            )

    # --- derived quantities ---------------------------------------------------------------
    @property
    def radius_difference_m(self) -> float:
        """a = R - r [m], the only radius that enters kinematics and dynamics."""
        return self.base_radius_m - self.platform_radius_m

    @property
    def reflected_motor_inertia_kgm2(self) -> float:
        """N^2 J_motor [kg m^2], drive inertia seen at the arm."""
        return self.gear_ratio**2 * self.motor_side_inertia_kgm2

    @property
    def arm_inertia_axis_kgm2(self) -> float:
        """I_arm,cm + m_arm l_cm^2 [kg m^2], upper arm about its joint axis."""
        return self.upper_arm_inertia_com_kgm2 + self.upper_arm_mass_kg * self.upper_arm_com_m**2

    @property
    def actuator_inertia_kgm2(self) -> float:
        """I_a0 = N^2 J_motor + I_arm about the axis [kg m^2] (docs/model.md: ~0.92)."""
        return self.reflected_motor_inertia_kgm2 + self.arm_inertia_axis_kgm2

    @property
    def moving_mass_kg(self) -> float:
        """m_p = platform + payload [kg], the mass that only translates."""
        return self.platform_mass_kg + self.payload_mass_kg

    # --- construction ---------------------------------------------------------------------
    def with_payload(self, payload_kg: float) -> RobotParams:
        """Return a copy carrying ``payload_kg`` [kg] (validated, >= 0) instead."""
        return dataclasses.replace(self, payload_mass_kg=payload_kg)

    def replace(self, **changes: Any) -> RobotParams:
        """Return a validated copy with the given fields changed (model-error studies)."""
        unknown = sorted(set(changes) - set(_RANGES))
        if unknown:
            raise ConfigError(f"unknown robot parameter '{unknown[0]}'")
        return dataclasses.replace(self, **changes)

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """Names of every field, in declaration order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> RobotParams:
        """Build from a mapping holding exactly the field names.

        Parameters
        ----------
        d : Mapping[str, Any]
            Field name -> number (SI units, see the field comments).

        Raises
        ------
        ConfigError
            Naming the first missing key, the first unknown key, or the bad value.
        """
        if not isinstance(d, Mapping):
            raise ConfigError(f"robot parameters must be a mapping, got {type(d).__name__}")
        names = cls.field_names()
        unknown = [k for k in d if k not in names]
        if unknown:
            raise ConfigError(
                f"unknown robot parameter {brief_repr(unknown[0])} (accepted: {', '.join(names)})"
            )
        missing = [n for n in names if n not in d]
        if missing:
            raise ConfigError(f"missing robot parameter '{missing[0]}'")
        return cls(**{n: d[n] for n in names})

    def to_dict(self) -> dict[str, float]:
        """Field name -> value, the inverse of :meth:`from_dict`."""
        return dataclasses.asdict(self)


def find_robot_yaml() -> Path:
    """Locate config/robot.yaml: $DELTA_ROBOT_YAML, the source tree, the ament share of delta_sim
    (delta_ros.config_files.find_config_file)."""
    return find_config_file("delta_sim", "robot.yaml", environment.ROBOT_YAML, __file__)


DEFAULT_ROBOT_YAML: Path = find_robot_yaml()


def load_robot_params(path: str | os.PathLike[str] | None = None) -> RobotParams:
    """Load :class:`RobotParams` from a YAML file with a single top-level key ``robot:``.

    Parameters
    ----------
    path : path-like, optional
        The YAML file; default :data:`DEFAULT_ROBOT_YAML`.

    Raises
    ------
    ConfigError
        If the file is missing or unreadable, the top level is not exactly ``robot:``, or a key
        is missing, unknown or out of range (the message names it).
    """
    p = Path(path) if path is not None else DEFAULT_ROBOT_YAML
    robot = load_keyed_yaml(p, "robot", ConfigError, "robot parameter file")
    try:
        return RobotParams.from_dict(robot)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None


@lru_cache(maxsize=1)
def default_robot_params() -> RobotParams:
    """The parameters in :data:`DEFAULT_ROBOT_YAML` (the Autonox RL5-1450 set), cached."""
    return load_robot_params(DEFAULT_ROBOT_YAML)
