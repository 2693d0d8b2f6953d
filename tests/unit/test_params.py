"""RobotParams and config/robot.yaml: loading, validation, error messages naming the key."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest
import yaml

from delta_sim.errors import ConfigError, DeltaSimError
from delta_sim.params import (
    DEFAULT_ROBOT_YAML,
    RobotParams,
    default_robot_params,
    load_robot_params,
)

REPO = Path(__file__).resolve().parents[2]


def _default_dict() -> dict:
    return yaml.safe_load((REPO / "config" / "robot.yaml").read_text())["robot"]


def _write(tmp_path: Path, robot: dict, top: dict | None = None) -> Path:
    path = tmp_path / "robot.yaml"
    doc = {"robot": robot} if top is None else top
    path.write_text(yaml.safe_dump(doc))
    return path


def test_default_file_is_found_and_is_the_rl5_1450_set() -> None:
    assert DEFAULT_ROBOT_YAML.resolve() == (REPO / "config" / "robot.yaml").resolve()
    p = load_robot_params()
    assert (p.base_radius_m, p.platform_radius_m) == (0.330, 0.125)
    assert (p.upper_arm_length_m, p.forearm_length_m) == (0.420, 1.055)
    assert p.forearm_mass_kg == pytest.approx(2 * 0.525)
    assert p.gear_ratio == 55.0
    assert p.payload_mass_kg >= 0.0
    assert p == default_robot_params()


def test_actuator_inertia_matches_reference() -> None:
    p = default_robot_params()
    # I_a0 = N^2 J_motor + I_cm + m l_cm^2, computed by hand from docs/model.md section 3
    by_hand = 55.0**2 * 2.07e-4 + 0.0654 + 3.696 * 0.2463**2
    assert p.actuator_inertia_kgm2 == pytest.approx(by_hand, rel=1e-12)
    assert p.actuator_inertia_kgm2 == pytest.approx(0.92, abs=0.01)


def test_dict_round_trip_and_frozen() -> None:
    p = default_robot_params()
    assert RobotParams.from_dict(p.to_dict()) == p
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.base_radius_m = 1.0  # type: ignore[misc]


def test_with_payload_changes_only_the_payload() -> None:
    p = default_robot_params()
    q = p.with_payload(2.5)
    assert q.payload_mass_kg == 2.5
    assert q.moving_mass_kg == pytest.approx(p.platform_mass_kg + 2.5)
    assert dataclasses.replace(q, payload_mass_kg=p.payload_mass_kg) == p
    with pytest.raises(ConfigError, match="payload_mass_kg"):
        p.with_payload(-1.0)


def test_negative_length_in_yaml_names_the_key(tmp_path: Path) -> None:
    d = _default_dict()
    d["forearm_length_m"] = -1.055
    with pytest.raises(ConfigError, match="'forearm_length_m'.*outside"):
        load_robot_params(_write(tmp_path, d))


def test_missing_key_in_yaml_names_the_key(tmp_path: Path) -> None:
    d = _default_dict()
    del d["upper_arm_com_m"]
    with pytest.raises(ConfigError, match="missing robot parameter 'upper_arm_com_m'"):
        load_robot_params(_write(tmp_path, d))


def test_unknown_key_in_yaml_names_the_key(tmp_path: Path) -> None:
    d = _default_dict()
    d["forearm_lenght_m"] = 1.0
    with pytest.raises(ConfigError, match="unknown robot parameter 'forearm_lenght_m'"):
        load_robot_params(_write(tmp_path, d))


def test_bad_top_level_and_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="unknown top-level key 'extra'"):
        load_robot_params(_write(tmp_path, {}, top={"robot": _default_dict(), "extra": 1}))
    with pytest.raises(ConfigError, match="missing top-level key 'robot'"):
        load_robot_params(_write(tmp_path, {}, top={"robots": _default_dict()}))
    with pytest.raises(ConfigError, match="cannot read"):
        load_robot_params(tmp_path / "nope.yaml")


@pytest.mark.parametrize("name", RobotParams.field_names())
def test_every_field_rejects_an_out_of_range_value(name: str) -> None:
    d = default_robot_params().to_dict()
    d[name] = 4.0 if name.startswith("joint_") else -1.0
    with pytest.raises(ConfigError, match=f"'{name}'") as info:
        RobotParams.from_dict(d)
    assert isinstance(info.value, ValueError) and isinstance(info.value, DeltaSimError)


@pytest.mark.parametrize("value", ["0.3", None, True, math.nan, math.inf])
def test_non_numeric_or_non_finite_value_is_refused(value: object) -> None:
    d = default_robot_params().to_dict()
    d["base_radius_m"] = value
    with pytest.raises(ConfigError, match="'base_radius_m'"):
        RobotParams.from_dict(d)


def test_cross_field_checks() -> None:
    p = default_robot_params()
    with pytest.raises(ConfigError, match="joint_min_rad"):
        p.replace(joint_min_rad=1.0, joint_max_rad=0.5)
    with pytest.raises(ConfigError, match="forearm_length_m"):
        p.replace(forearm_length_m=0.2)  # shorter than R - r = 0.205
    with pytest.raises(ConfigError, match="unknown robot parameter 'mass'"):
        p.replace(mass=1.0)
