"""Cartesian samplers: analytic derivatives against finite differences, geometry, timing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from delta_trajectory.cartesian import (
    AdeptCycle,
    AdeptCycleParams,
    Circle,
    CircleParams,
    Figure8Helix,
    Figure8HelixParams,
    Hold,
    HoldParams,
    PointToPoint,
    PointToPointParams,
    quintic_profile,
    septic_profile,
)
from delta_trajectory.errors import TrajectoryConfigError

SAMPLERS = {
    "figure8": lambda: Figure8Helix(),
    "circle": lambda: Circle(
        CircleParams(radius_m=0.12, period_s=0.9, phase_rad=0.3, clockwise=True)
    ),
    "adept_septic": lambda: AdeptCycle(AdeptCycleParams(direction_deg=30.0, dwell_s=0.05)),
    "adept_quintic": lambda: AdeptCycle(AdeptCycleParams(profile="quintic", cycle_time_s=0.6)),
    "p2p_septic": lambda: PointToPoint(
        PointToPointParams(
            start_m=(0.05, -0.1, -0.95), goal_m=(-0.1, 0.1, -1.1), duration_s=0.4, start_time_s=0.1
        )
    ),
    "p2p_quintic": lambda: PointToPoint(PointToPointParams(profile="quintic")),
    "hold": lambda: Hold(HoldParams(point_m=(0.1, 0.0, -1.05))),
}


def _fd_check(sampler, times, h=1e-6):
    """Max |analytic - central finite difference| for pd and pdd, and the scales."""
    err_v = err_a = 0.0
    scale_v = scale_a = 1e-12
    for t in times:
        p_m, v_m, _ = sampler.sample(t - h)
        p_p, v_p, _ = sampler.sample(t + h)
        _, v, a = sampler.sample(t)
        err_v = max(err_v, float(np.max(np.abs((p_p - p_m) / (2 * h) - v))))
        err_a = max(err_a, float(np.max(np.abs((v_p - v_m) / (2 * h) - a))))
        scale_v = max(scale_v, float(np.max(np.abs(v))))
        scale_a = max(scale_a, float(np.max(np.abs(a))))
    return err_v, err_a, scale_v, scale_a


@pytest.mark.parametrize("name", sorted(SAMPLERS))
def test_derivatives_match_finite_differences(name):
    sampler = SAMPLERS[name]()
    # Irrational step so samples land everywhere inside the segments, plus negative times.
    times = np.arange(-0.3, 2.2, 0.0137)
    if name == "adept_quintic":
        # Quintic legs are only C2: the jerk jumps at the corners (t = -0.3 is one), where a
        # central difference of the velocity is off by ~h * jump / 4. Sample off the corners.
        times = times + 1.1e-4
    err_v, err_a, scale_v, scale_a = _fd_check(sampler, times)
    if name == "hold":
        assert err_v == 0.0 and err_a == 0.0
        return
    # Central differences with h = 1e-6 are good to ~1e-8 relative on these smooth curves.
    assert err_v < 1e-6 * max(scale_v, 1.0), (err_v, scale_v)
    assert err_a < 1e-5 * max(scale_a, 1.0), (err_a, scale_a)


@pytest.mark.parametrize("profile", [quintic_profile, septic_profile])
def test_profiles_rest_to_rest_and_derivatives(profile):
    assert profile(0.0) == (0.0, 0.0, 0.0)
    assert profile(1.0) == (1.0, 0.0, 0.0)
    assert profile(-0.5) == (0.0, 0.0, 0.0) and profile(1.5) == (1.0, 0.0, 0.0)
    assert profile(0.5)[0] == pytest.approx(0.5, abs=1e-15)
    h = 1e-6
    for tau in np.linspace(0.01, 0.99, 37):
        s_m, d_m, _ = profile(tau - h)
        s_p, d_p, _ = profile(tau + h)
        _, d, dd = profile(tau)
        assert (s_p - s_m) / (2 * h) == pytest.approx(d, abs=1e-8)
        assert (d_p - d_m) / (2 * h) == pytest.approx(dd, abs=1e-7)


def test_profile_peaks_known_values():
    taus = np.linspace(0, 1, 200001)
    q = np.array([quintic_profile(t) for t in taus])
    s = np.array([septic_profile(t) for t in taus])
    assert q[:, 1].max() == pytest.approx(15 / 8, rel=1e-9)
    assert q[:, 2].max() == pytest.approx(10 / math.sqrt(3), rel=1e-6)  # 5.7735
    assert s[:, 1].max() == pytest.approx(35 / 16, rel=1e-9)
    assert s[:, 2].max() == pytest.approx(7.5132, rel=1e-4)


def test_figure8_formula_and_paper_peaks():
    f8 = Figure8Helix()
    t = 0.37
    p, _, _ = f8.sample(t)
    w = 2 * math.pi
    assert p == pytest.approx(
        [0.2 * math.sin(w * t), 0.1 * math.sin(2 * w * t), -1.0 + 0.05 * math.sin(w * t / 2)],
        abs=1e-15,
    )
    assert f8.period_s == pytest.approx(2.0)
    ts = np.arange(0, 2.0, 1e-3)
    v = np.array([np.linalg.norm(f8.sample(t)[1]) for t in ts])
    a = np.array([np.linalg.norm(f8.sample(t)[2]) for t in ts])
    # docs/model.md: peaks ~1.8 m/s and ~17 m/s^2.
    assert 1.7 < v.max() < 1.9
    assert 16.0 < a.max() < 18.0
    # Periodic with period 4 pi / w.
    for t in (0.1, 0.77):
        assert np.allclose(
            np.concatenate(f8.sample(t)), np.concatenate(f8.sample(t + 2.0)), atol=1e-12
        )


def test_circle_geometry():
    c = Circle(CircleParams(centre_m=(0.05, -0.02, -1.1), radius_m=0.15, period_s=0.8))
    for t in np.linspace(0, 0.8, 17):
        p, v, a = c.sample(t)
        assert p[2] == -1.1 and v[2] == 0.0 and a[2] == 0.0
        assert math.hypot(p[0] - 0.05, p[1] + 0.02) == pytest.approx(0.15, rel=1e-13)
        assert np.linalg.norm(v) == pytest.approx(2 * math.pi * 0.15 / 0.8, rel=1e-13)
        assert np.linalg.norm(a) == pytest.approx(0.15 * (2 * math.pi / 0.8) ** 2, rel=1e-13)
    p0 = c.point(0.0)
    assert p0 == pytest.approx([0.2, -0.02, -1.1])
    # Counter-clockwise seen from above: at phi = 0 the velocity points +y.
    assert c.sample(0.0)[1][1] > 0
    cw = Circle(CircleParams(clockwise=True))
    assert cw.sample(0.0)[1][1] < 0


def test_adept_geometry_and_timing():
    prm = AdeptCycleParams(centre_m=(0.0, 0.0, -1.0), cycle_time_s=0.8, dwell_s=0.0)
    ad = AdeptCycle(prm)
    assert ad.period_s == 0.8
    assert ad.cycles_per_minute == pytest.approx(75.0)
    ts = np.arange(0.0, 0.8 + 1e-12, 1e-4)
    P = np.array([ad.point(t) for t in ts])
    V = np.array([ad.sample(t)[1] for t in ts])
    A_ = ad.pick_point_m
    B_ = ad.place_point_m
    assert np.linalg.norm(B_ - A_) == pytest.approx(0.305, abs=1e-15)
    assert P[0] == pytest.approx(A_, abs=1e-15)
    # 25 mm up at most, never below the pick/place height.
    assert P[:, 2].max() - (-1.0) == pytest.approx(0.025, abs=1e-12)
    assert P[:, 2].min() >= -1.0 - 1e-15
    # The x span is exactly 305 mm; y stays put (direction 0).
    assert P[:, 0].max() - P[:, 0].min() == pytest.approx(0.305, abs=1e-12)
    assert np.all(P[:, 1] == 0.0)
    # Segment structure of the first half (0.4 s), vertical leg 0.18 * 0.4 = 0.072 s.
    tv, th = 0.072, 0.4 - 2 * 0.072
    # Up: pure vertical leg, ends 25 mm above A at rest.
    up_end = ad.sample(tv)
    assert up_end[0] == pytest.approx(A_ + [0, 0, 0.025], abs=1e-15)
    assert np.all(np.abs(up_end[1]) < 1e-15)
    mid_up = ad.sample(tv / 2)
    assert mid_up[1][0] == 0.0 and mid_up[1][2] > 0
    # Across at the top: z constant, then B + 25 mm at rest.
    mid_across = ad.sample(tv + th / 2)
    assert (
        mid_across[0][2] == pytest.approx(-0.975)
        and mid_across[1][2] == 0.0
        and mid_across[1][0] > 0
    )
    across_end = ad.sample(tv + th)
    assert across_end[0] == pytest.approx(B_ + [0, 0, 0.025], abs=1e-15)
    # Down to B at rest at the half cycle, then the same legs back to A.
    assert ad.point(0.4) == pytest.approx(B_, abs=1e-15)
    assert ad.sample(0.4 + tv + th / 2)[1][0] < 0
    assert ad.point(0.8) == pytest.approx(A_, abs=1e-15)
    # Rest at every corner (6 corners per cycle).
    for tc in (0.0, tv, tv + th, 0.4, 0.4 + tv, 0.4 + tv + th):
        _, v, a = ad.sample(tc)
        assert np.all(np.abs(v) < 1e-12) and np.all(np.abs(a) < 1e-9), tc
    # Path length per cycle: 2 * (25 + 305 + 25) mm.
    length = float(np.sum(np.linalg.norm(np.diff(P, axis=0), axis=1)))
    assert length == pytest.approx(0.710, rel=1e-6)
    # Repeats: period 0.8 s; 100 cycles take 80 s.
    for t in (0.05, 0.3, 0.61):
        assert np.allclose(
            np.concatenate(ad.sample(t)), np.concatenate(ad.sample(t + 80.0)), atol=1e-9
        )
    assert np.max(np.linalg.norm(V, axis=1)) > 0


def test_adept_dwell_and_direction():
    ad = AdeptCycle(
        AdeptCycleParams(
            cycle_time_s=1.0, dwell_s=0.1, direction_deg=90.0, centre_m=(0.1, 0.0, -1.05)
        )
    )
    assert ad.cycles_per_minute == pytest.approx(60.0)
    # Motion time per half 0.4 s; at rest at B over [0.4, 0.5] and at A over [0.9, 1.0].
    B_ = ad.place_point_m
    assert pytest.approx([0.1, 0.1525, -1.05], abs=1e-12) == B_
    for t in (0.4, 0.45, 0.4999):
        p, v, a = ad.sample(t)
        assert p == pytest.approx(B_, abs=1e-12) and np.all(v == 0) and np.all(a == 0)
    for t in (0.9, 0.95):
        assert ad.point(t) == pytest.approx(ad.pick_point_m, abs=1e-12)


def test_point_to_point_rest_to_rest():
    prm = PointToPointParams(
        start_m=(0.0, 0.0, -1.0), goal_m=(0.1, -0.2, -1.05), duration_s=0.5, start_time_s=0.2
    )
    pp = PointToPoint(prm)
    for t in (-1.0, 0.0, 0.2):
        p, v, a = pp.sample(t)
        assert p == pytest.approx([0, 0, -1.0]) and not v.any() and not a.any()
    for t in (0.7, 5.0):
        p, v, a = pp.sample(t)
        assert p == pytest.approx([0.1, -0.2, -1.05], abs=1e-15)
        # (0.7 - 0.2) / 0.5 rounds to just below 1: the profile's tail is ~1e-30.
        assert np.all(np.abs(v) < 1e-20) and np.all(np.abs(a) < 1e-20)
    p, v, _ = pp.sample(0.45)
    assert p == pytest.approx([0.05, -0.1, -1.025], abs=1e-15)
    dist = math.sqrt(0.1**2 + 0.2**2 + 0.05**2)
    assert np.linalg.norm(v) == pytest.approx(35 / 16 * dist / 0.5, rel=1e-12)


@pytest.mark.parametrize(
    "make, field",
    [
        (lambda: Figure8HelixParams(amplitude_x_m=-0.1), "amplitude_x_m"),
        (lambda: Figure8HelixParams(angular_frequency_rad_s=0.0), "angular_frequency_rad_s"),
        (lambda: Figure8HelixParams(centre_m=(0.0, 0.0, 0.5)), "centre_m[2]"),
        (lambda: Figure8HelixParams(centre_m=(0.0, 0.0)), "centre_m"),
        (lambda: CircleParams(radius_m=0.0), "radius_m"),
        (lambda: CircleParams(period_s=float("nan")), "period_s"),
        (lambda: CircleParams(clockwise="yes"), "clockwise"),
        (lambda: AdeptCycleParams(cycle_time_s=0.01), "cycle_time_s"),
        (lambda: AdeptCycleParams(dwell_s=0.4, cycle_time_s=0.8), "dwell_s"),
        (lambda: AdeptCycleParams(vertical_time_fraction=0.5), "vertical_time_fraction"),
        (lambda: AdeptCycleParams(profile="cubic"), "profile"),
        (lambda: AdeptCycleParams(stroke_m=True), "stroke_m"),
        (lambda: PointToPointParams(duration_s=0.0), "duration_s"),
        (lambda: HoldParams(point_m="origin"), "point_m"),
    ],
)
def test_bad_parameters_refused_naming_the_field(make, field):
    with pytest.raises(TrajectoryConfigError) as exc:
        make()
    assert field in str(exc.value)
    assert isinstance(exc.value, ValueError)


def test_params_are_frozen():
    p = Figure8HelixParams()
    with pytest.raises(AttributeError):
        p.amplitude_x_m = 0.3  # type: ignore[misc]
