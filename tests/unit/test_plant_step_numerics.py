"""The plant step's float paths give the numpy definitions' bits: the disturbance tables of the
compiled kernels (``torque_table``, ``torque``) against ``torque_many``, ``Plant.saturate``
against clip-with-non-finite-to-zero, and ``Plant.step`` whatever form its inputs come in."""

from __future__ import annotations

import math

import numpy as np
import pytest

from delta_sim.disturbance import NoDisturbance, StepDisturbance, TriangleWave
from delta_sim.params import default_robot_params
from delta_sim.plant import Plant

P = default_robot_params()
RNG = np.random.default_rng(7)
TIMES = np.concatenate(
    [
        [0.0, -0.0, 1e-3, 0.5, 1.0 / 3.0, 2.0 / 3.0, 1e6 + 0.1234, -3.7],
        RNG.uniform(0.0, 100.0, 300),
        np.arange(0, 5000) * 1e-3,  # the steps of a 5 s run at 1 kHz
    ]
)
TRIANGLES = [
    TriangleWave([15.0, 15.0, 15.0], 1.5, [0.0, 2.0943951, 4.1887902]),
    TriangleWave([15.0, -8.0, 4.0], 1.5, [0.0, 1.0, 2.0]),
    TriangleWave(-2.5, 0.0, -0.0),
    TriangleWave([1e-3, 3.0, 7.0], 13.7, [-1.0, 100.0, 0.3]),
]
STEPS = [StepDisturbance([1.0, -2.0, 3.0], 0.5), StepDisturbance(4.0, -1.0)]


def _same_bits(a, b) -> bool:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and np.array_equal(a.view(np.int64), b.view(np.int64))


@pytest.mark.parametrize("dist", TRIANGLES + STEPS, ids=repr)
def test_torque_table_is_torque_many_of_the_stage_times_bit_for_bit(dist) -> None:
    for substeps in (1, 5):
        plant = Plant(P, substeps=substeps, disturbance=dist)
        offsets = plant._half_steps
        for t in TIMES:
            table = dist.torque_table(float(t), offsets)
            assert _same_bits(table, dist.torque_many(t + offsets)), t
            assert _same_bits(plant.disturbance_table(float(t)), table), t
    edge = dist.start_s if isinstance(dist, StepDisturbance) else 0.25
    for t in (edge, np.nextafter(edge, -1.0), np.nextafter(edge, 2.0)):
        assert _same_bits(dist.torque_table(t, np.zeros(1)), dist.torque_many(t))


@pytest.mark.parametrize("dist", TRIANGLES + STEPS, ids=repr)
def test_torque_is_the_first_row_of_torque_many_bit_for_bit(dist) -> None:
    for t in TIMES:
        assert _same_bits(dist.torque(float(t)), dist.torque_many(float(t))[0]), t


def test_no_disturbance_tables_are_zero() -> None:
    plant = Plant(P, disturbance=NoDisturbance())
    assert _same_bits(plant.disturbance_table(0.3), np.zeros((11, 3)))
    assert _same_bits(NoDisturbance().torque_table(0.3, np.zeros(4)), np.zeros((4, 3)))


def test_a_disturbance_with_only_torque_many_or_torque_is_still_read() -> None:
    wave = TRIANGLES[1]

    class Many:
        def torque(self, t):
            return wave.torque(t)

        def torque_many(self, ts):
            return wave.torque_many(ts)

    class Single:
        def torque(self, t):
            return wave.torque_many(t)[0]

    reference = Plant(P, disturbance=wave).disturbance_table(0.731)
    for other in (Many(), Single()):
        assert _same_bits(Plant(P, disturbance=other).disturbance_table(0.731), reference)


def _saturate_numpy(tau, limit):
    t = np.asarray(tau, dtype=float).reshape(3)
    t = np.where(np.isfinite(t), t, 0.0)
    return np.clip(t, -limit, limit)


def test_saturate_equals_clip_with_non_finite_to_zero_bit_for_bit() -> None:
    plant = Plant(P)
    lim = plant.torque_limit_nm
    specials = [
        0.0,
        -0.0,
        lim,
        -lim,
        np.nextafter(lim, 0.0),
        np.nextafter(lim, math.inf),
        -np.nextafter(lim, math.inf),
        1e300,
        -1e-300,
        math.nan,
        math.inf,
        -math.inf,
    ]
    values = np.concatenate([specials, RNG.uniform(-3 * lim, 3 * lim, 600)])
    for tau in values.reshape(-1, 3):
        got = plant.saturate(tau)
        assert got.dtype == np.float64 and got.shape == (3,)
        assert _same_bits(got, _saturate_numpy(tau, lim)), tau
    assert _same_bits(plant.saturate([1.0, 2, -1e9]), _saturate_numpy([1.0, 2, -1e9], lim))
    assert _same_bits(plant.saturate(np.float32([1, 2, 3])), [1.0, 2.0, 3.0])
    with pytest.raises(ValueError):
        plant.saturate([1.0, 2.0])


def test_step_gives_the_same_bits_for_any_form_of_its_inputs() -> None:
    plant = Plant(P, disturbance=TRIANGLES[0])
    x = np.concatenate([plant.dynamics.kin.inverse([0.05, -0.02, -0.9]), [0.3, -0.2, 0.1]])
    tau = np.array([10.0, -400.0, 3.0])
    kept = x.copy(), tau.copy()
    want = plant.step(0.25, x, tau)
    wide = np.empty((6, 2))
    wide[:, 0] = x
    forms = [
        (x.tolist(), tau.tolist()),
        (wide[:, 0], np.array([tau, tau]).T[:, 0]),  # strided views
        (x.reshape(1, 6), tau.astype(np.float32).astype(float)),
        (tuple(x), tuple(tau)),
    ]
    for xs, taus in forms:
        assert _same_bits(plant.step(0.25, xs, taus), want)
    assert _same_bits(x, kept[0]) and _same_bits(tau, kept[1])  # the inputs are not written
    assert plant.step(0.25, x, tau) is not x
