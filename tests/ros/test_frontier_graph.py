"""A point of an error vs noise-torque frontier (delta_studies.frontier) re-run through the node
graph equals its offline numbers: the tracking run, the noise-only run and its perfect-sensor
twin, each a lockstep bring-up recorded to a bag and analysed by delta_analysis."""

from __future__ import annotations

import pytest

from delta_studies import frontier as fr

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_graph_rerun_of_a_frontier_point_equals_its_offline_metrics(tmp_path):
    # Plain PID with a non-default derivative filter: the overrides that make the point (Tf,
    # both feedforwards off) must reach the controller nodes, or the numbers differ.
    config = fr.quick_config(
        controller_bandwidths_rad_s=(28.0,),
        filter_pole_ratios=(2.0,),
        families=("pid_plain",),
        duration_s=2.0,
        noise_duration_s=2.0,
    )
    rows = fr.evaluate(config.tunings(), config, processes=1)
    front = fr.frontier_rows(rows, "pid_plain")
    assert len(front) == 2, "w_c 28 (less noise) and the shipped w_c 40 (less error)"
    point = fr.graph_points(front, 1)[0]
    assert (point["w_c_rad_s"], point["ratio"]) == (28.0, 2.0)

    # the three bring-ups at once on a local cluster of the engine, each on a ROS_DOMAIN_ID
    # leased on this host (a test under a minute)
    check = fr.graph_check(point, config, tmp_path, workers=3)

    for name, arrays in check["arrays"].items():
        assert arrays["samples"] == 2001, name
        assert arrays["max_q_diff_rad"] <= 1e-9, (name, arrays)
        assert arrays["max_u_diff_nm"] <= 1e-9, (name, arrays)
    for key, offline in check["offline"].items():
        assert check["graph"][key] == pytest.approx(offline, rel=1e-9, abs=1e-12), key
    assert check["offline"]["noise_torque_nm"] > 0.05, "the sensor reached the command"
    assert check["offline"]["error_measured_mm"] > 1.0, "plain PID lags the figure-8"
