"""delta_analysis.runs: the context of a run (parameters, overrides, defaults and their
sources), the offline adapter, and the loop timing a bag shows (stale, missing, repeated)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import test_analysis_synthetic as syn

from delta_analysis.errors import AnalysisError
from delta_analysis.runs import (
    DEFAULT_TORQUE_LIMIT_NM,
    Run,
    bag_description,
    entry_time_from_parameters,
    load_bag_run,
    load_params_dir,
    loop_timing,
    resolve_info,
    run_from_closed_loop,
)
from delta_sim.closed_loop import ClosedLoopResult


def _result(n=50, h=1e-3, command_scale=1.0, observer=True):
    rng = np.random.default_rng(0)
    t = np.arange(n) * h
    q = 0.3 + rng.normal(0, 1e-3, (n, 3))
    obs = np.full((n, 3, 3), np.nan)
    if observer:
        obs[:, :, 2] = rng.uniform(-20, 20, (n, 3))
    command = rng.uniform(-400, 400, (n, 3)) * command_scale
    return ClosedLoopResult(
        t=t,
        q=q,
        qd=q * 0,
        measured=q,
        q_ref=q + 1e-3,
        qd_ref=q * 0,
        qdd_ref=q * 0,
        command=command,
        disturbance=np.ones((n, 3)),
        observer=obs,
        faults=["t=0.0100 s joint1: non-finite"],
    )


def test_resolve_info_from_parameters():
    info = resolve_info("x", "test", syn.PARAMETERS)
    assert info.torque_limit_nm == syn.LIMIT_NM  # min(plant 300, controllers 80)
    assert info.plant_torque_limit_nm == 300.0
    assert "min of plant and controller" in info.torque_limit_source
    np.testing.assert_array_equal(info.b0, syn.B0)
    assert info.b0_source == "controller parameters"
    assert info.entry_time_s == syn.SETTLE and "node parameter" in info.entry_source
    assert info.robot.payload_mass_kg == syn.PAYLOAD_KG
    assert info.controller == "ladrc" and info.mode == "lockstep"
    assert info.control_period_s == syn.H


def test_resolve_info_overrides_win_and_defaults_are_named():
    info = resolve_info(
        "x",
        "test",
        syn.PARAMETERS,
        torque_limit_nm=55.0,
        b0=[1.0],
        entry_time_s=0.25,
        payload_kg=0.0,
    )
    assert info.torque_limit_nm == 55.0 and info.torque_limit_source == "given"
    np.testing.assert_array_equal(info.b0, [1.0, 1.0, 1.0])
    assert info.entry_time_s == 0.25 and info.robot.payload_mass_kg == 0.0
    bare = resolve_info("y", "test", None)
    assert bare.torque_limit_nm == DEFAULT_TORQUE_LIMIT_NM
    assert bare.torque_limit_source.startswith("default")
    assert bare.b0 is None and "unknown" in bare.b0_source
    assert bare.entry_time_s is None and bare.controller == "unknown"
    assert "no plant parameters" in bare.robot_source


@pytest.mark.parametrize(
    "field,value",
    [
        ("b0", [0.5, -1.0, 0.5]),
        ("b0", [1.0, 2.0]),
        ("torque_limit_nm", 0.0),
        ("torque_limit_nm", math.inf),
        ("entry_time_s", -1.0),
        ("control_period_s", 0.0),
    ],
)
def test_bad_context_refused_naming_the_field(field, value):
    with pytest.raises(AnalysisError, match=field):
        resolve_info("x", "test", syn.PARAMETERS, **{field: value})


def test_entry_time_from_the_trajectories_file(tmp_path):
    cfg = tmp_path / "traj.yaml"
    cfg.write_text("trajectories:\n  loop: {kind: circle, entry_time_s: 0.75}\n")
    entry, source = entry_time_from_parameters(
        {
            "/trajectory": {
                "trajectory": "loop",
                "trajectories_config": str(cfg),
                "entry_time_s": -1.0,
            }
        }
    )
    assert entry == 0.75 and "traj.yaml" in source
    entry, source = entry_time_from_parameters(
        {"/trajectory": {"trajectory": "nope", "trajectories_config": str(cfg)}}
    )
    assert entry is None and "not found" in source
    # the project's own file: figure8 enters in 1 s (config/trajectories.yaml)
    entry, _ = entry_time_from_parameters({"/trajectory": {"trajectory": "figure8"}})
    assert entry == 1.0
    assert entry_time_from_parameters({}) == (None, "no trajectory parameters")


def test_parameter_files_are_read_when_given_and_never_looked_for(tmp_path):
    """A bag with neither record nor announcements gets the defaults, marked as assumed, even
    with the bring-up's parameter files beside it; ``params_dir`` given reads them."""
    params = syn.write_params(tmp_path / "run" / "params")
    loaded = load_params_dir(params)
    assert loaded["/joint2/controller"]["b0"] == syn.B0[1]
    assert set(loaded) == set(syn.PARAMETERS)
    bag = syn.write_bag(tmp_path / "run" / "scenario-ladrc", syn.cached_series())
    run = load_bag_run(bag)
    assert run.record is None and run.info.b0 is None and run.info.mode == "unknown"
    assert run.info.torque_limit_nm == DEFAULT_TORQUE_LIMIT_NM
    assert any(n.startswith("no run record and no /run/parameters") for n in run.notes)
    assert any("ASSUMED" in n for n in run.notes), run.notes
    given = load_bag_run(bag, params_dir=params)
    np.testing.assert_array_equal(given.info.b0, syn.B0)
    assert given.info.torque_limit_nm == syn.LIMIT_NM and given.info.mode == "lockstep"
    assert any(f"parameters from {params} (given)" in n for n in given.notes), given.notes


def test_a_bag_without_a_record_is_described_by_the_announcements_in_it(tmp_path):
    """Path 2 of bag_description: the /run/parameters messages of a bag without a record give
    the same context as the bring-up's record of the same parameters (path 1)."""
    s = syn.cached_series()
    recorded = load_bag_run(syn.write_bag(tmp_path / "record", s, parameters=syn.PARAMETERS))
    announced = load_bag_run(syn.write_bag(tmp_path / "announced", s, announcements=syn.PARAMETERS))
    assert recorded.record["source"] == "given"
    assert announced.record["source"] == "bag_announcements"
    assert announced.record["scenario"] == "by_hand"
    assert announced.record["parameters"] == syn.PARAMETERS
    assert {j: c["label"] for j, c in announced.record["controllers"].items()} == {
        j: "ladrc" for j in syn.JOINTS
    }
    for run in (recorded, announced):
        assert (run.info.controller, run.info.mode) == ("ladrc", "lockstep")
        np.testing.assert_array_equal(run.info.b0, syn.B0)
        assert run.info.b0_source == "controller parameters"
        assert run.info.torque_limit_nm == syn.LIMIT_NM
        assert run.info.entry_time_s == syn.SETTLE
        assert run.info.robot.payload_mass_kg == syn.PAYLOAD_KG
    (note,) = [n for n in announced.notes if "announcements in it" in n]
    assert note.startswith("controlled by ladrc (controller interface version 1); no run record")


def test_the_record_in_a_bag_wins_over_its_announcements(tmp_path):
    from rcl_interfaces.msg import ParameterEvent
    from rclpy.parameter import Parameter

    record = syn.bring_up_record(syn.PARAMETERS)
    pid = ParameterEvent(node="/joint1/controller")
    pid.new_parameters = [Parameter("controller_type", value="pid").to_parameter_msg()]
    kept, parameters, note = bag_description(tmp_path / "bag", record, [pid])
    assert kept == record and parameters == syn.PARAMETERS
    assert note.endswith("parameters from the run record in the bag"), note
    built, parameters, _ = bag_description(tmp_path / "bag", None, [pid])
    assert built.source == "bag_announcements" and parameters == {
        "/joint1/controller": {"controller_type": "pid"}
    }
    assert built.controller_label == "pid+unknown"  # joint2 and joint3 announced nothing
    assert bag_description(tmp_path / "bag", None, [])[:2] == (None, {})


def test_run_from_closed_loop():
    result = _result()
    run = run_from_closed_loop(result, "offline", syn.PARAMETERS)
    assert run.info.mode == "offline" and not run.info.q_is_measured
    # applied = sat(u_{k-1}) with the plant's 300 N m clip, 0 at k = 0
    np.testing.assert_array_equal(run.applied[0], 0.0)
    np.testing.assert_array_equal(run.applied[1:], np.clip(result.command[:-1], -300, 300))
    assert np.any(np.abs(result.command) > 300)
    np.testing.assert_allclose(run.estimate, result.observer[:, :, 2] / syn.B0, rtol=1e-15)
    assert any("fault" in note for note in run.notes)
    no_b0 = run_from_closed_loop(result, "x", None)
    assert not no_b0.has_estimate and any("b0 unknown" in n for n in no_b0.notes)
    pid = run_from_closed_loop(_result(observer=False), "pid", None)
    assert not pid.has_estimate and pid.info.controller == "unknown"


def test_run_shapes_are_checked():
    run = run_from_closed_loop(_result(), "x", syn.PARAMETERS)
    with pytest.raises(AnalysisError, match="q_ref"):
        Run(**{**run.__dict__, "q_ref": run.q_ref[:-1]})
    with pytest.raises(AnalysisError, match="at least 2"):
        Run(
            **{
                **run.__dict__,
                **{
                    k: getattr(run, k)[:1]
                    for k in (
                        "t",
                        "q",
                        "qd",
                        "q_ref",
                        "qd_ref",
                        "qdd_ref",
                        "command",
                        "applied",
                        "disturbance",
                        "estimate",
                    )
                },
            }
        )


def test_loop_timing_counts_stale_missing_and_repeated():
    n, h = 30, 1e-3
    grid = np.arange(n, dtype=np.int64) * 1_000_000
    command = np.arange(n * 3, dtype=float).reshape(n, 3) + 1.0
    command[5, 1] = 500.0  # above the plant's 300 N m: applied clipped
    applied = np.zeros((n, 3))
    applied[1:] = np.clip(command[:-1], -300, 300)  # fresh by default
    applied[11, 0] = command[8, 0]  # step 10 applied u_8: stale, age 2
    applied[21, 0] = command[20 - 5, 0]  # age 5
    applied[16, 2] = -7.5  # matches no command
    efforts = {}
    for i, j in enumerate(syn.JOINTS):
        stamps = list(grid)
        if i == 1:
            stamps.remove(grid[12])  # one step without an effort
            stamps += [grid[3], grid[3]]  # two repeats of step 3
        if i == 2:
            stamps.append(99_999_999_999)  # a stamp that is no state stamp
        stamps = np.array(stamps, dtype=np.int64)
        efforts[j] = (stamps, stamps + 2_000_000)  # received 2 ms after their stamp
    timing = loop_timing(grid, n + 2, h, efforts, command, applied, 300.0)
    j1, j2, j3 = (timing.joints[j] for j in syn.JOINTS)
    assert (j1.fresh, j1.stale, j1.unmatched) == (n - 3, 2, 0)
    assert j1.stale_age_mean_steps == 3.5 and j1.stale_age_max_steps == 5
    assert (j2.fresh, j2.stale, j2.unmatched) == (n - 1, 0, 0)  # the clipped 500 is fresh
    assert (j2.steps_without, j2.repeated, j2.messages) == (1, 2, n + 1)
    assert (j3.unmatched, j3.unknown_stamps) == (1, 1)
    assert j1.receive_delay_median_s == pytest.approx(2e-3)
    assert timing.steps == n and timing.repeated_states == 2 and timing.stamp_gaps == 0
    assert timing.effort_messages_per_step == pytest.approx((3 * n + 2) / (3 * n))
    d = timing.to_dict()
    assert d["stale_steps"] == 2 and d["unmatched_steps"] == 1 and d["steps_without_effort"] == 1
    assert d["stale_age_max_steps"] == 5 and d["stale_age_mean_steps"] == 3.5
    assert d["fresh_fraction"] == pytest.approx((3 * (n - 1) - 3) / (3 * (n - 1)))


def test_loop_timing_gaps_and_wall_clock_log_times():
    grid = np.array([0, 1, 2, 5, 6, 16], dtype=np.int64) * 1_000_000
    n = len(grid)
    command = np.ones((n, 3))
    wall = 1_700_000_000 * 10**9
    efforts = {j: (grid, grid + wall) for j in syn.JOINTS}
    timing = loop_timing(grid, n, 1e-3, efforts, command, np.ones((n, 3)), 300.0)
    assert timing.stamp_gaps == 2 and timing.max_stamp_gap_s == pytest.approx(0.010)
    assert math.isnan(timing.joints["joint1"].receive_delay_median_s)


def test_run_end_timing_from_the_announcement():
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

    from delta_analysis.runs import run_end_timing

    def status(**values):
        return DiagnosticStatus(
            name="plant", values=[KeyValue(key=k, value=v) for k, v in values.items()]
        )

    assert run_end_timing(None) is None
    assert run_end_timing({"messages": [status(reason="completed")]}) is None
    assert run_end_timing({"messages": [status(timing="{broken")]}) is None
    found = run_end_timing(
        {
            "messages": [
                status(
                    reason="completed",
                    timing='{"command_age_p50_us": 900.5, "deadline_miss_rate": 0.25}',
                )
            ]
        }
    )
    assert found["command_age_p50_us"] == 900.5 and found["deadline_miss_rate"] == 0.25
    assert found["source"] == "/plant/run_end in the bag"
