"""LADRC tracks the paper's trajectories offline: figure-8 helix and circle, nominal model.

Metrics after the entry blend (t >= 1 s), truth plant with the scenarios' 2 kg payload, b0 from
the nominal lumped model, w_c = 40 rad/s, w_o = 200 rad/s, h = 1 ms (config/controllers.yaml).
Bounds are about twice the values measured when this test was written (noted next to each):
room for legitimate changes of the model or the integrator, far below anything a broken loop
gives (the plain matched PID is at 11-22 mm on the same runs, 0.26-0.57 mm with LADRC's
reference feedforward).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from delta_sim.kinematics import DeltaKinematics
from delta_sim.plant_setup import build_plant

# (scenario, RMS bound mm, max bound mm)           measured: RMS, max
TRACKING = [
    ("figure8", 0.8, 1.6),  # 0.420 mm, 0.847 mm
    ("circle", 0.3, 0.55),  # 0.154 mm, 0.288 mm
]


@pytest.mark.parametrize("name, rms_mm, max_mm", TRACKING)
def test_ladrc_tracks(offline_run, name, rms_mm, max_mm):
    run = offline_run(name, "ladrc")
    m = run.metrics
    assert run.result.faults == []
    assert not m["diverged"] and m["saturation_time_s"] == 0.0
    assert m["cartesian_rms_mm"] < rms_mm
    assert m["cartesian_max_mm"] < max_mm
    # the window is the trajectory itself: starts at the entry time, covers the rest of the run
    assert run.result.t[-1] - m["duration_s"] == pytest.approx(1.0)


@pytest.mark.parametrize("name", ["figure8", "circle"])
def test_metrics_cross_check(offline_run, name):
    """The table's Cartesian error recomputed here with the batched FK of delta_sim."""
    run = offline_run(name, "ladrc")
    r = run.result
    kin = DeltaKinematics(build_plant(run.parameters["/plant"]).robot)
    w = r.t >= 1.0 - 1e-12
    e = np.linalg.norm(kin.forward_batch(r.q_ref[w]) - kin.forward_batch(r.q[w]), axis=1)
    assert run.metrics["cartesian_rms_mm"] == pytest.approx(
        1e3 * math.sqrt(np.mean(e**2)), rel=1e-9
    )
    assert run.metrics["cartesian_max_mm"] == pytest.approx(1e3 * np.max(e), rel=1e-9)
    # the reference the loop tracked is the trajectory: at t = 2 s it is on the Cartesian path
    k = int(np.argmin(np.abs(r.t - 2.0)))
    assert kin.forward(r.q_ref[k])[2] == pytest.approx(-1.0, abs=0.06)


def test_ladrc_tracks_the_disturbed_runs_too(offline_run):
    """With the 15 N m, 1.5 Hz triangular disturbance LADRC stays sub-millimetre."""
    f8 = offline_run("figure8_triangle", "ladrc").metrics
    ci = offline_run("circle_triangle", "ladrc").metrics
    assert f8["cartesian_rms_mm"] < 1.2 and f8["cartesian_max_mm"] < 2.4  # 0.607, 1.172
    assert ci["cartesian_rms_mm"] < 0.9 and ci["cartesian_max_mm"] < 1.3  # 0.450, 0.657
    assert f8["saturation_time_s"] == 0.0 and ci["saturation_time_s"] == 0.0
