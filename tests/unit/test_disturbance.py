"""Disturbance models against closed forms, and disturbance_from_config's error messages."""

from __future__ import annotations

import math

import numpy as np
import pytest

from delta_sim.disturbance import (
    NoDisturbance,
    StepDisturbance,
    TriangleWave,
    disturbance_from_config,
)
from delta_sim.errors import ConfigError


def test_triangle_wave_equals_the_arcsine_closed_form() -> None:
    amp, f, phase = np.array([20.0, -10.0, 5.0]), 1.5, np.array([0.0, 1.0, -2.5])
    wave = TriangleWave(amp, f, phase)
    t = np.linspace(-1.0, 3.0, 4001)
    expected = amp * (2 / math.pi) * np.arcsin(np.sin(2 * math.pi * f * t[:, None] + phase))
    assert wave.torque_many(t) == pytest.approx(expected, abs=1e-9)
    assert wave.torque(0.123) == pytest.approx(wave.torque_many([0.123])[0], abs=0.0)


def test_triangle_wave_shape() -> None:
    wave = TriangleWave(10.0, 2.0)
    assert wave.torque(0.0) == pytest.approx([0.0] * 3, abs=1e-12)
    assert wave.torque(0.125) == pytest.approx([10.0] * 3)  # peak at a quarter period
    assert wave.torque(0.375) == pytest.approx([-10.0] * 3)
    t = np.arange(0, 0.5, 1e-4)  # one period
    d = wave.torque_many(t)[:, 0]
    assert abs(d.mean()) < 1e-9
    slope = np.diff(d) / 1e-4
    # piecewise linear with slope +-4 A f
    assert np.all(np.isclose(np.abs(slope[(np.abs(slope) > 1)]), 4 * 10.0 * 2.0, rtol=1e-9))


def test_step_disturbance() -> None:
    step = StepDisturbance([1.0, -2.0, 3.0], start_s=0.5)
    assert step.torque(0.4999) == pytest.approx([0.0, 0.0, 0.0])
    assert step.torque(0.5) == pytest.approx([1.0, -2.0, 3.0])
    assert step.torque_many([0.0, 0.5, 1.0]) == pytest.approx(
        np.array([[0, 0, 0], [1, -2, 3], [1, -2, 3]], dtype=float)
    )


def test_no_disturbance() -> None:
    assert np.array_equal(NoDisturbance().torque(1.0), np.zeros(3))
    assert NoDisturbance().torque_many([0.0, 1.0]).shape == (2, 3)


def test_from_config_builds_each_type_and_ignores_keys_of_other_types() -> None:
    common = {
        "amplitude_nm": [3.0, 2.0, 1.0],
        "frequency_hz": 1.0,
        "phase_rad": [0, 0, 0],
        "start_s": 0.2,
    }
    assert isinstance(disturbance_from_config({**common, "type": "none"}), NoDisturbance)
    assert disturbance_from_config(None) == NoDisturbance()
    tri = disturbance_from_config({**common, "type": "triangle"})
    assert tri == TriangleWave([3.0, 2.0, 1.0], 1.0, 0.0)
    step = disturbance_from_config({**common, "type": "step"})
    assert step.torque(0.3) == pytest.approx([3.0, 2.0, 1.0])


@pytest.mark.parametrize(
    ("config", "words"),
    [
        (
            {"type": "triangle", "amplitude_nm": 1.0, "frequency_hz": 1.0, "freq": 2.0},
            "unknown disturbance key 'freq'",
        ),
        ({"type": "sine"}, "'type' must be one of"),
        ({"type": "triangle", "frequency_hz": 1.0}, "needs key 'amplitude_nm'"),
        ({"type": "triangle", "amplitude_nm": 1.0, "frequency_hz": -1.0}, "'frequency_hz'"),
        ({"type": "step", "amplitude_nm": [1.0, 2.0]}, "'amplitude_nm'"),
        ({"type": "step", "amplitude_nm": 1.0, "start_s": math.nan}, "'start_s'"),
    ],
)
def test_bad_disturbance_config_names_the_problem(config: dict, words: str) -> None:
    with pytest.raises(ConfigError, match=words):
        disturbance_from_config(config)
