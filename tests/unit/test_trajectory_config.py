"""config/trajectories.yaml: the shipped file loads and is feasible; bad files are refused."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from delta_sim.dynamics import TruthDynamics
from delta_sim.kinematics import DeltaKinematics
from delta_sim.params import default_robot_params
from delta_trajectory.cartesian import AdeptCycle, Figure8Helix, Figure8HelixParams
from delta_trajectory.config import (
    DEFAULT_TRAJECTORIES_YAML,
    KINDS,
    load_trajectories,
    load_trajectory,
    trajectory_from_dict,
)
from delta_trajectory.errors import TrajectoryConfigError
from delta_trajectory.feasibility import check_feasibility


def test_shipped_file_has_every_kind():
    assert DEFAULT_TRAJECTORIES_YAML.is_file()
    specs = load_trajectories()
    assert set(specs) >= {"figure8", "circle", "adept", "p2p", "hold"}
    assert {s.kind for s in specs.values()} == set(KINDS)
    f8 = load_trajectory("figure8")
    assert f8.params == Figure8HelixParams()  # the file states the brief's defaults
    assert isinstance(f8.sampler(), Figure8Helix)
    ad = load_trajectory("adept")
    sampler = ad.sampler()
    assert isinstance(sampler, AdeptCycle)
    assert ad.params.stroke_m == 0.305 and ad.params.lift_m == 0.025
    assert sampler.cycles_per_minute == pytest.approx(60.0 / ad.params.cycle_time_s)


def test_shipped_trajectories_feasible_for_rl5_1450():
    params = default_robot_params()
    kin, dyn = DeltaKinematics(params), TruthDynamics(params)
    for name, spec in load_trajectories().items():
        ref = spec.joint_reference(kin)
        period = spec.sampler().period_s or 1.0
        rep = check_feasibility(ref, kin, dyn, duration_s=spec.entry_time_s + period, dt_s=2e-3)
        assert rep.feasible, name
        # Leave at least a third of the torque for feedback and disturbance rejection.
        assert rep.torque_utilisation < 2 / 3, (name, rep.peak_torque_nm)


def _write(tmp_path: Path, doc) -> Path:
    p = tmp_path / "trajectories.yaml"
    p.write_text(doc if isinstance(doc, str) else yaml.safe_dump(doc), encoding="utf-8")
    return p


def _good_doc() -> dict:
    return yaml.safe_load(DEFAULT_TRAJECTORIES_YAML.read_text(encoding="utf-8"))


@pytest.mark.parametrize(
    "mutate, expected",
    [
        (
            lambda d: d["trajectories"]["figure8"].update(amplitude_q_m=0.1),
            "trajectories.figure8: unknown key 'amplitude_q_m'",
        ),
        (
            lambda d: d["trajectories"]["circle"].pop("radius_m"),
            "trajectories.circle: missing key 'radius_m'",
        ),
        (lambda d: d["trajectories"]["adept"].pop("entry_time_s"), "missing key 'entry_time_s'"),
        (
            lambda d: d["trajectories"]["adept"].update(cycle_time_s=0.0),
            "trajectories.adept.cycle_time_s = 0.0 is outside [0.05, 100]",
        ),
        (
            lambda d: d["trajectories"]["figure8"].update(entry_time_s=-1),
            "trajectories.figure8.entry_time_s = -1 is outside",
        ),
        (
            lambda d: d["trajectories"]["figure8"].update(angular_frequency_rad_s="fast"),
            "trajectories.figure8.angular_frequency_rad_s must be a real number",
        ),
        (
            lambda d: d["trajectories"]["hold"].update(point_m=[0.0, 0.0, 1.0]),
            "trajectories.hold.point_m[2] = 1.0 is outside",
        ),
        (
            lambda d: d["trajectories"]["p2p"].update(profile="cubic"),
            "trajectories.p2p.profile = 'cubic' is not one of quintic, septic",
        ),
        (
            lambda d: d["trajectories"]["circle"].update(kind="ellipse"),
            "trajectories.circle.kind = 'ellipse' is not one of",
        ),
        (
            lambda d: d["trajectories"]["circle"].pop("kind"),
            "trajectories.circle: missing key 'kind'",
        ),
        (lambda d: d.update(extra=1), "unknown top-level key 'extra'"),
        (lambda d: d.update(trajectories={}), "'trajectories' must be a non-empty mapping"),
        (lambda d: d["trajectories"].update(bad=[1, 2]), "trajectories.bad must be a mapping"),
    ],
)
def test_bad_config_refused_naming_the_key(tmp_path, mutate, expected):
    doc = _good_doc()
    mutate(doc)
    path = _write(tmp_path, doc)
    with pytest.raises(TrajectoryConfigError) as exc:
        load_trajectory("hold", path)
    assert expected in str(exc.value)
    assert str(path) in str(exc.value)


def test_bad_files_refused(tmp_path):
    with pytest.raises(TrajectoryConfigError, match="cannot read"):
        load_trajectory("figure8", tmp_path / "missing.yaml")
    with pytest.raises(TrajectoryConfigError, match="not valid YAML"):
        load_trajectory("figure8", _write(tmp_path, "trajectories: [unclosed"))
    with pytest.raises(TrajectoryConfigError, match="missing top-level key 'trajectories'"):
        load_trajectory("figure8", _write(tmp_path, "robot: {}\n"))
    with pytest.raises(
        TrajectoryConfigError, match=r"unknown trajectory 'spiral' \(defined: figure8, circle"
    ):
        load_trajectory("spiral")


def test_from_dict_round_trip_and_override():
    d = dict(_good_doc()["trajectories"]["circle"])
    d["radius_m"] = 0.1
    spec = trajectory_from_dict("mine", d)
    assert spec.params.radius_m == 0.1 and spec.name == "mine"
    p, _, _ = spec.sampler().sample(0.0)
    assert math.hypot(p[0], p[1]) == pytest.approx(0.1)
