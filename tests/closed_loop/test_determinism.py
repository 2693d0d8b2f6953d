"""Repeatability: the offline loop is a pure function of its configuration and sensor seed.

LADRC on the figure-8 (shortened to 1.5 s) with encoder-like measurement noise (0.1 mrad std)
and quantization (20 urad): two runs with the same seed give bit-identical arrays, a different
seed gives a different run (different noise, different trajectory) of the same quality.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from delta_bringup.scenario import load_scenario
from delta_bringup.simulate import run_controller
from delta_sim.closed_loop import SensorModel

SCENARIO = Path(__file__).resolve().parents[2] / "config" / "scenarios" / "figure8_triangle.yaml"

ARRAYS = (
    "t",
    "q",
    "qd",
    "measured",
    "q_ref",
    "qd_ref",
    "qdd_ref",
    "command",
    "disturbance",
    "observer",
)


def _noisy(seed: int) -> dict:
    return dict(
        duration_s=1.5, sensor=SensorModel(noise_std_rad=1e-4, quantization_rad=2e-5, seed=seed)
    )


@pytest.fixture(scope="module")
def runs(offline_run):
    return {
        tag: offline_run("figure8_triangle", "ladrc", **_noisy(seed)).result
        for tag, seed in (("a", 1), ("c", 2))
    }


def test_same_seed_identical(runs):
    # built again from the file (the session cache would hand back the same object)
    fresh = run_controller(
        dataclasses.replace(load_scenario(SCENARIO), **_noisy(1)), "ladrc"
    ).result
    for name in ARRAYS:
        assert np.array_equal(getattr(runs["a"], name), getattr(fresh, name), equal_nan=True), name
    assert runs["a"].faults == fresh.faults == []


def test_noise_is_on_and_seed_matters(runs):
    a, c = runs["a"], runs["c"]
    noise = a.measured - a.q
    # std 0.1 mrad (plus the quantizer's 20 urad / sqrt(12) = 6 urad): measured 0.1001 mrad
    assert 0.09e-3 < np.std(noise) < 0.11e-3
    assert np.allclose(a.measured / 2e-5, np.round(a.measured / 2e-5), atol=1e-6)
    assert not np.array_equal(a.measured - a.q, c.measured - c.q)
    assert not np.array_equal(a.q, c.q)
    assert np.array_equal(a.q[0], c.q[0]) and np.array_equal(a.q_ref, c.q_ref)
    # same quality of tracking: another seed moves the joints by at most 0.21 mrad (measured)
    assert np.max(np.abs(a.q - c.q)) < 0.5e-3
