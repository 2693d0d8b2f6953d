"""The graph Monte Carlo's draws and runs (delta_studies.montecarlo), without starting a node."""

from __future__ import annotations

import math

import numpy as np
import pytest

from delta_bringup.compose import TRAJECTORY
from delta_bringup.errors import ConfigError
from delta_bringup.scenario import load_scenario
from delta_sim.params import load_robot_params
from delta_studies.montecarlo import GraphMonteCarlo, draw, draw_tasks, statistics, summarise


def test_a_draw_depends_on_the_seed_and_its_index_only():
    few, many = GraphMonteCarlo(draws=3, seed=11), GraphMonteCarlo(draws=50, seed=11)
    assert [draw(few, i) for i in range(3)] == [draw(many, i) for i in range(3)]
    assert draw(many, 2) == draw(GraphMonteCarlo(draws=1, seed=11, controllers=("pid",)), 2)
    assert draw(few, 0) != draw(few, 1)
    assert draw(few, 0) != draw(GraphMonteCarlo(draws=3, seed=12), 0)
    assert draw(few, 1)["index"] == 1


def test_draws_cover_their_ranges():
    config = GraphMonteCarlo(draws=400, seed=3)
    d = [draw(config, i) for i in range(config.draws)]
    payload = np.array([x["payload_kg"] for x in d])
    b0 = np.log([x["b0_scale"] for x in d])
    phase = np.array([x["phase_offset_rad"] for x in d])
    noise = np.array([x["noise_std_rad"] for x in d])
    assert payload.min() >= 0.0 and payload.max() <= 4.0
    assert payload.mean() == pytest.approx(2.0, abs=0.2)
    assert math.log(0.5) <= b0.min() and b0.max() <= math.log(2.0)
    assert np.median(b0) == pytest.approx(0.0, abs=0.1)  # log-uniform about 1
    assert phase.min() >= 0.0 and phase.max() < 2 * math.pi and np.std(phase) > 1.5
    assert noise.min() >= 0.0 and noise.max() <= 40e-6
    assert len({x["sensor_seed"] for x in d}) == len(d)
    for key in ("viscous_scale", "coulomb_scale"):
        v = np.array([x[key] for x in d])
        assert v.min() >= 0.5 and v.max() <= 1.5 and v.std() > 0.2


def test_each_draw_is_run_once_per_controller_with_its_plant_design_disturbance_and_sensor(
    tmp_path,
):
    config = GraphMonteCarlo(draws=2, seed=5, duration_s=0.5)
    tasks = draw_tasks(config, tmp_path)
    assert [t.key for t in tasks] == [
        ("draw0000", "ladrc"),
        ("draw0000", "pid"),
        ("draw0001", "ladrc"),
        ("draw0001", "pid"),
    ]
    base = load_scenario("figure8_triangle")
    robot = load_robot_params(base.config_path("robot_config"))
    for task in tasks:
        d = draw(config, int(task.key[0][4:]))
        s = task.scenario
        assert task.controller == s.controller == task.key[1] and s.duration_s == 0.5
        assert task.plant_overrides == {"payload_kg": d["payload_kg"]}
        assert task.node_overrides == {TRAJECTORY: {"payload_kg": d["payload_kg"]}}
        assert task.robot_overrides == {
            "viscous_friction_nms_per_rad": robot.viscous_friction_nms_per_rad * d["viscous_scale"],
            "coulomb_friction_nm": robot.coulomb_friction_nm * d["coulomb_scale"],
        }
        assert s.model_error.b0_scale == d["b0_scale"] and s.model_error.payload_scale == 1.0
        assert (s.sensor.noise_std_rad, s.sensor.seed) == (d["noise_std_rad"], d["sensor_seed"])
        shifted = [
            math.fmod(p + d["phase_offset_rad"], 2 * math.pi) for p in base.disturbance["phase_rad"]
        ]
        assert s.disturbance["phase_rad"] == shifted
        assert s.disturbance["amplitude_nm"] == base.disturbance["amplitude_nm"]
        assert task.run_dir == str(tmp_path.resolve() / "-".join(task.key))
    # both controllers of a draw see the same plant, disturbance and noise
    assert tasks[0].scenario.sensor == tasks[1].scenario.sensor
    assert tasks[0].robot_overrides == tasks[1].robot_overrides


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"draws": 0}, "draws"),
        ({"seed": -1}, "seed"),
        ({"seed": 2**31}, "seed"),
        ({"controllers": ("lqr",)}, "controllers"),
        ({"b0_scale": (0.0, 2.0)}, "b0_scale"),
        ({"payload_kg": (3.0, 1.0)}, "payload_kg"),
        ({"duration_s": 0.0}, "duration"),
    ],
)
def test_bad_settings_are_refused_by_name(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        GraphMonteCarlo(**{"draws": 2, "seed": 1, **kwargs})


def test_the_summary_gives_moments_percentiles_and_the_paired_ratio():
    config = GraphMonteCarlo(draws=3, seed=1)
    metrics = {
        ("draw0000", "pid"): 2.0,
        ("draw0001", "pid"): 4.0,
        ("draw0002", "pid"): 6.0,
        ("draw0000", "ladrc"): 1.0,
        ("draw0001", "ladrc"): 5.0,
    }
    runs = {
        k: {"ok": True, "failure": "", "metrics": dict.fromkeys(
            ("cartesian_rms_mm", "cartesian_max_mm", "joint_rms_mrad", "torque_rms_nm"), v
        )}
        for k, v in metrics.items()
    }  # fmt: skip
    runs[("draw0002", "ladrc")] = {"ok": False, "failure": "plant exited", "metrics": None}
    numbers, table = summarise(config, runs)
    pid = numbers["per_controller"]["pid"]["cartesian_rms_mm"]
    assert pid["n"] == 3 and pid["mean"] == 4.0 and pid["std"] == 2.0
    assert pid["p50"] == 4.0 and pid["p5"] == pytest.approx(2.2) and pid["p95"] == 5.8
    ladrc = numbers["per_controller"]["ladrc"]["cartesian_rms_mm"]
    assert ladrc["n"] == 2 and ladrc["mean"] == 3.0
    ratio = numbers["paired_ratio_ladrc_over_pid"]
    assert ratio["n"] == 2 and ratio["p50"] == pytest.approx((0.5 + 1.25) / 2)
    assert ratio["ladrc_better"] == 1
    assert "failed runs: draw0002 ladrc: plant exited" in table
    assert statistics([])["n"] == 0 and math.isnan(statistics([1.0])["std"])
