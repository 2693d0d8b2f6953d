"""The frontier maths of delta_studies.frontier (no simulation):

- pareto_front returns exactly the non-dominated points of a cloud, checked against an
  independent O(n^2) dominance test on random clouds, coarse integer clouds full of ties and
  duplicates, and hand-made cases;
- compare_frontiers reads the ratios off two frontiers: exact on power laws (straight lines in
  log-log), only over the common range, NaN when the frontiers do not overlap;
- place_on_frontier: a point on the frontier, one above it by a known factor;
- the PID derivative filter of a tuning puts the fourth pole where it says.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from delta_studies import frontier as fr


def brute_force_front(x: np.ndarray, y: np.ndarray) -> set[int]:
    """Indices i of finite points that no finite point j dominates (x_j <= x_i, y_j <= y_i,
    one strictly), by comparing every pair."""
    finite = [i for i in range(len(x)) if math.isfinite(x[i]) and math.isfinite(y[i])]
    out = set()
    for i in finite:
        dominated = any(
            x[j] <= x[i] and y[j] <= y[i] and (x[j] < x[i] or y[j] < y[i]) for j in finite
        )
        if not dominated:
            out.add(i)
    return out


@pytest.mark.parametrize("seed", range(40))
def test_pareto_front_equals_brute_force_on_random_clouds(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 60))
    if seed % 2:  # continuous: ties have probability zero
        x, y = rng.lognormal(size=n), rng.lognormal(size=n)
    else:  # a coarse grid: many ties in x, in y, and exact duplicates
        x = rng.integers(0, 5, size=n).astype(float)
        y = rng.integers(0, 5, size=n).astype(float)
    front = fr.pareto_front(x, y)
    assert len(front) == len(set(front.tolist())), "each index once"
    assert set(front.tolist()) == brute_force_front(x, y)
    # sorted by x, and along the frontier y falls strictly between distinct points
    xs, ys = x[front], y[front]
    assert np.all(np.diff(xs) >= 0)
    distinct = sorted(set(zip(xs.tolist(), ys.tolist())))
    assert all(b[1] < a[1] for a, b in zip(distinct, distinct[1:]))


def test_pareto_front_ties_duplicates_and_non_finite_points():
    #            0    1    2    3    4    5    6       7       8
    x = np.array([1.0, 1.0, 1.0, 2.0, 2.0, 3.0, 0.5, math.nan, math.inf])
    y = np.array([5.0, 5.0, 6.0, 5.0, 3.0, 3.0, 9.0, 0.1, 0.1])
    # 0 and 1 are duplicates (both kept); 2 ties 0 in x with a larger y, 3 ties 0 in y with a
    # larger x, 5 ties 4 in y with a larger x (all dominated); 6 has the smallest x; the
    # non-finite points take no part although their y is the smallest.
    assert fr.pareto_front(x, y).tolist() == [6, 0, 1, 4]
    assert fr.pareto_front([2.0, 2.0, 2.0], [1.0, 1.0, 1.0]).tolist() == [0, 1, 2]
    assert fr.pareto_front([], []).tolist() == []
    assert fr.pareto_front([1.0, 2.0], [2.0, 1.0]).tolist() == [0, 1]
    with pytest.raises(fr.StudyError):
        fr.pareto_front([1.0, 2.0], [1.0])


def power_front(scale: float, slope: float, x: np.ndarray) -> list[tuple[float, float]]:
    return [(float(v), float(scale * v**slope)) for v in x]


def test_compare_frontiers_is_exact_on_power_laws_and_keeps_to_the_common_range():
    # a: e = 0.5 T^-1 on T in [0.1, 10]; b: e = T^-1 on [1, 100], sampled at other abscissae.
    a = power_front(0.5, -1.0, np.geomspace(0.1, 10.0, 7))
    b = power_front(1.0, -1.0, np.geomspace(1.0, 100.0, 5))
    c = fr.compare_frontiers(a, b, samples=50)
    n, e = c["equal_noise"], c["equal_error"]
    assert n["range"] == pytest.approx([1.0, 10.0])
    np.testing.assert_allclose(n["ratio"], 0.5, rtol=1e-12)
    assert n["median"] == pytest.approx(0.5, rel=1e-12)
    assert set(n["at"]) == {"1", "10"}  # the marks 0.01 and 0.1 N m lie outside [1, 10]
    assert n["at"]["10"] == pytest.approx(0.5, rel=1e-12)
    # at equal error e: T_a = 0.5 / e, T_b = 1 / e, ratio 0.5; common e in [0.05, 1] (a: [0.05,
    # 5], b: [0.01, 1])
    assert e["range"] == pytest.approx([0.05, 1.0])
    assert e["median"] == pytest.approx(0.5, rel=1e-12)
    assert e["min"] == pytest.approx(0.5, rel=1e-12) and e["max"] == pytest.approx(0.5, rel=1e-12)


def test_compare_frontiers_with_slopes_that_differ_gives_the_log_midpoint_median():
    # e_a / e_b = (T / 3)^1 grows across the common range [1, 9]: the median over log-spaced
    # T is the value at the geometric midpoint T = 3, i.e. 1.
    a = power_front(1.0, -1.0, np.geomspace(1.0, 9.0, 9))
    b = power_front(3.0, -2.0, np.geomspace(1.0, 9.0, 9))
    n = fr.compare_frontiers(a, b, samples=201)["equal_noise"]
    assert n["median"] == pytest.approx(1.0, rel=1e-9)
    assert n["min"] == pytest.approx(1.0 / 3.0, rel=1e-9)
    assert n["max"] == pytest.approx(3.0, rel=1e-9)


def test_compare_frontiers_without_overlap_is_nan():
    a = power_front(1.0, -1.0, np.array([0.1, 0.2]))
    b = power_front(1.0, -1.0, np.array([1.0, 2.0]))
    c = fr.compare_frontiers(a, b)
    assert c["equal_noise"]["range"] is None and math.isnan(c["equal_noise"]["median"])
    assert c["equal_error"]["range"] is None
    assert math.isnan(fr.compare_frontiers([], b)["equal_noise"]["median"])


def test_interpolate_refuses_a_dominated_curve():
    with pytest.raises(fr.StudyError):
        fr.interpolate([(1.0, 1.0), (2.0, 2.0)], np.array([1.5]))


def _row(family: str, wc: float, ratio: float, noise: float, error: float) -> dict:
    return {
        "family": family,
        "w_c_rad_s": wc,
        "ratio": ratio,
        "noise_torque_nm": noise,
        "error_mm": error,
        "stable": True,
    }


def test_place_on_frontier_on_it_and_above_it():
    front = [_row("ladrc", 20.0, 3.0, 0.1, 4.0), _row("ladrc", 40.0, 3.0, 1.0, 0.4)]
    on = fr.place_on_frontier(front[1], front)
    assert on["on_frontier"] and on["frontier_index"] == 1
    assert on["error_ratio"] == pytest.approx(1.0)
    # e = 0.4 T^-1 on the frontier: at T = 0.5 it gives 0.8 mm; a point with 1.6 mm is 2x above
    # it, and needs 2x the noise torque the frontier needs for 1.6 mm (0.25 N m)
    off = fr.place_on_frontier(_row("ladrc", 30.0, 5.0, 0.5, 1.6), front)
    assert not off["on_frontier"] and off["frontier_index"] is None
    assert off["error_ratio"] == pytest.approx(2.0)
    assert off["noise_ratio"] == pytest.approx(2.0)
    assert off["neighbours"] == ["ladrc w_c 20 w_o/w_c 3", "ladrc w_c 40 w_o/w_c 3"]


@pytest.mark.parametrize("family", ["pid", "pid_plain"])
def test_pid_filter_pole_ratio_places_the_fourth_pole(family):
    from delta_ladrc.pid import PidParams

    tuning = fr.Tuning(family, 40.0, 7.0)
    tf = tuning.derivative_filter_time_s
    assert tf == pytest.approx(1.0 / (10.0 * 40.0))  # the shipped Tf = 1/(10 w_c)
    b0 = 0.45
    p = PidParams.matched(40.0, b0, derivative_filter_time_s=tf)
    # closed loop J_n Tf s^4 + J_n s^3 + (kp Tf + kd) s^2 + (kp + ki Tf) s + ki on J_n = 1/b0
    j_n = 1.0 / b0
    poly = [
        j_n * tf,
        j_n,
        p.kp_nm_rad * tf + p.kd_nm_s_rad,
        p.kp_nm_rad + p.ki_nm_rad_s * tf,
        p.ki_nm_rad_s,
    ]
    roots = np.sort(np.roots(poly).real)
    assert roots[0] == pytest.approx(-7.0 * 40.0, rel=1e-6)  # the filter pole at -p
    np.testing.assert_allclose(roots[1:], -40.0, rtol=1e-3)  # the triple pole (ill-conditioned)
    feedforward = dict(tuning.overrides())["pid_velocity_feedforward"]
    assert feedforward == (family == "pid")


@pytest.mark.parametrize("ratio, expected", [(3.0, 1.76), (5.0, 1.62), (10.0, 1.47)])
def test_ladrc_peak_sensitivity_is_reference_md_s(ratio, expected):
    # docs/model.md 5, nominal double integrator: w_o/w_c = 3, 5, 10 give Ms 1.76, 1.62, 1.47
    assert fr.peak_sensitivity(fr.Tuning("ladrc", 40.0, ratio)) == pytest.approx(
        expected, abs=0.005
    )


@pytest.mark.parametrize("family, ratio", [("ladrc", 1.0), ("pid", 0.5), ("pid_plain", 7.0)])
def test_peak_sensitivity_depends_on_the_shape_not_on_w_c(family, ratio):
    # every gain scales with w_c, so L(j w) at w = x w_c is the same function of x
    ms = [fr.peak_sensitivity(fr.Tuning(family, wc, ratio)) for wc in (10.0, 40.0, 160.0)]
    np.testing.assert_allclose(ms, ms[1], rtol=1e-6)
    assert 1.0 < ms[0] < 2.5
