"""Every figure kind of delta_analysis.figures draws every series it shows: each drawn line has
finite points that join (at least one pair of consecutive finite points), including the topics
sampled every 10th step (eso_state, /plant/disturbance) that sit NaN-padded on the step grid;
and path.png tells the actual path from the reference.

The figures are captured as matplotlib draws them (``Figure.savefig`` recorded), so what is
checked is what the PNG shows, not the arrays handed in."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure

from delta_analysis import figures as figs
from delta_sim.kinematics import DeltaKinematics
from delta_sim.params import load_robot_params

DECIMATION = 10  # eso_state and /plant/disturbance: every 10th step, as the graph publishes them


def _sampled(values: np.ndarray) -> np.ndarray:
    """``values`` on the step grid with NaN between every 10th step, as runs.py lays them."""
    out = np.full_like(values, np.nan)
    out[::DECIMATION] = values[::DECIMATION]
    return out


def _run(label: str, error_scale: float, with_estimate: bool) -> figs.FigureRun:
    h = 1e-3
    t = np.arange(0.0, 3.0, h)
    w = 2.0 * np.pi
    q_ref = np.stack([0.3 + 0.2 * np.sin(w * t + k * 2.1) for k in range(3)], axis=1)
    q = q_ref - error_scale * 1e-3 * np.cos(w * t)[:, None]
    kin = DeltaKinematics(load_robot_params())
    p_ref = np.array([kin.forward(a) for a in q_ref[::5]]).repeat(5, axis=0)[: t.size]
    p = np.array([kin.forward(a) for a in q[::5]]).repeat(5, axis=0)[: t.size]
    d = 15.0 * np.abs(((t * 1.5) % 1.0) - 0.5)[:, None] * np.ones(3)
    total = d + 5.0 * np.sin(w * t)[:, None]
    estimate = _sampled(total + 0.5) if with_estimate else np.full_like(total, np.nan)
    run = figs.FigureRun(
        label,
        t,
        q,
        q_ref,
        p,
        p_ref,
        command=40.0 * np.sin(w * t)[:, None] * np.ones(3),
        disturbance=_sampled(d),
        estimate=estimate,
        total=total,
        settle_s=1.0,
        torque_limit_nm=300.0,
    )
    run.changes = [(2.0, "/joint1/controller", "observer_bandwidth_rad_s = 500")]
    run.segments = [
        {"from_s": 1.0, "to_s": 2.0, "joint_rms_mrad": 0.7},
        {"from_s": 2.0, "to_s": 3.0, "joint_rms_mrad": 0.3},
    ]
    return run


@pytest.fixture(scope="module")
def drawn(tmp_path_factory):
    """Every figure write_figures makes for LADRC (with an estimate) and PID (without), by
    file name, as the Figure objects savefig was called on."""
    captured: dict[str, Figure] = {}
    original = Figure.savefig

    def record(self, fname, *args, **kwargs):
        captured[str(fname).rsplit("/", 1)[-1].removesuffix(".png")] = self
        return original(self, fname, *args, **kwargs)

    mp = pytest.MonkeyPatch()
    mp.setattr(Figure, "savefig", record)
    try:
        runs = [_run("LADRC", 0.3, True), _run("PID", 0.6, False)]
        written = figs.write_figures(runs, tmp_path_factory.mktemp("figures"))
    finally:
        mp.undo()
    return written, captured


def _line_points(line) -> np.ndarray:
    """The drawn points of a 2-D or 3-D line, one row per point."""
    if hasattr(line, "get_data_3d"):
        return np.column_stack([np.asarray(v, dtype=float) for v in line.get_data_3d()])
    return np.asarray(line.get_xydata(), dtype=float)


def test_every_figure_kind_is_drawn(drawn):
    written, captured = drawn
    assert set(written) == set(figs.FIGURE_NAMES)
    assert set(captured) == set(figs.FIGURE_NAMES)


@pytest.mark.parametrize("name", figs.FIGURE_NAMES)
def test_every_drawn_series_has_joined_finite_points(drawn, name):
    _, captured = drawn
    lines = [line for ax in captured[name].axes for line in ax.get_lines()]
    assert lines, f"{name}: no line drawn"
    for line in lines:
        pts = _line_points(line)
        finite = np.all(np.isfinite(pts), axis=1)
        joined = int(np.count_nonzero(finite[1:] & finite[:-1]))
        assert joined >= 1, (
            f"{name}: series {line.get_label()!r} draws nothing ({finite.sum()} finite)"
        )
        if len(pts) > 2:  # a data series, not a marker line (axvline / axhline: two points)
            assert finite.sum() >= 10, f"{name}: {line.get_label()!r} has {finite.sum()} points"


def test_the_sampled_estimate_and_disturbance_are_drawn_as_their_samples(drawn):
    _, captured = drawn
    labels = {
        line.get_label(): _line_points(line)
        for ax in captured["disturbance"].axes
        for line in ax.get_lines()
    }
    for label in ("estimate z3/b0 (LADRC)", "injected d", "estimate error (LADRC)"):
        assert label in labels, f"no {label!r} in {sorted(labels)}"
        pts = labels[label]
        # the 3 s run at 1 ms sampled every 10th step: 300 samples, every one finite
        assert len(pts) == 300 and np.all(np.isfinite(pts))
    assert not any("(PID)" in lab and "estimate" in lab for lab in labels)  # PID has none


def test_path_tells_actual_from_reference(drawn):
    """The actual paths are drawn apart from the reference: their deviation magnified by the
    factor the legend names, faithfully (drawn = reference + k (actual - reference)), the
    largest by at least 2 % of the path's size in some view, in a colour and width of their
    own."""
    _, captured = drawn
    runs = {"LADRC": _run("LADRC", 0.3, True), "PID": _run("PID", 0.6, False)}
    views = {"x-y (top view)": (0, 1), "y-z": (1, 2), "x-z": (0, 2)}
    widest = 0.0
    for ax in captured["path"].axes:
        title = ax.get_title().removeprefix("projection ")
        if title not in views:
            continue
        a, b = views[title]
        lines = {line.get_label(): line for line in ax.get_lines()}
        ref = lines["reference"]
        extent = float(np.ptp(runs["LADRC"].p_ref * 1e3, axis=0).max())
        for label, run in runs.items():
            name = next(k for k in lines if k.startswith(f"actual ({label})"))
            gain = float(name.rsplit("deviation x", 1)[1])
            drawn_xy = lines[name].get_xydata()
            expected = (run.p_ref + gain * (run.p - run.p_ref))[:, [a, b]] * 1e3
            np.testing.assert_allclose(drawn_xy, expected, rtol=0, atol=1e-9)
            gap = np.linalg.norm(drawn_xy - ref.get_xydata(), axis=1)
            widest = max(widest, float(np.max(gap)) / extent)
            assert lines[name].get_color() != ref.get_color()
            assert lines[name].get_linewidth() < ref.get_linewidth()
    assert widest > 0.02


def test_every_figure_the_report_writes_draws_every_series(tmp_path):
    """Through ``analyze_runs`` (what analyze and the demo call), with the estimate and the
    injected disturbance decimated to every 10th step as the graph publishes them: every PNG
    it writes, whatever figure modules it uses, draws each of its lines with joined points."""
    import test_analysis_synthetic as syn

    from delta_analysis.report import analyze_runs

    runs = []
    for label, scale, estimate in (("LADRC", 1.0, True), ("PID", 2.0, False)):
        run = syn.synthetic_run(label, offset_scale=scale, with_estimate=estimate)
        run.estimate[:] = _sampled(run.estimate)
        run.disturbance[:] = _sampled(run.disturbance)
        runs.append(run)
    captured: dict[str, Figure] = {}
    original = Figure.savefig

    def record(self, fname, *args, **kwargs):
        captured[str(fname).rsplit("/", 1)[-1]] = self
        return original(self, fname, *args, **kwargs)

    mp = pytest.MonkeyPatch()
    mp.setattr(Figure, "savefig", record)
    try:
        result = analyze_runs(runs, tmp_path, baseline="PID")
    finally:
        mp.undo()
    assert set(result["figures"]) >= {"path", "joints", "disturbance"}
    assert len(captured) == len(result["figures"])
    for name, fig in captured.items():
        for line in [line for ax in fig.axes for line in ax.get_lines()]:
            pts = _line_points(line)
            finite = np.all(np.isfinite(pts), axis=1)
            assert np.count_nonzero(finite[1:] & finite[:-1]) >= 1, (
                f"{name}: {line.get_label()!r} draws nothing"
            )
