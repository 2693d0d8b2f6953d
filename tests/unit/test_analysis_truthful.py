"""What analyze says is true: non-finite commands are recorded commands, a run that reached its
end is complete, a run that ended before the metrics window still gets its verdict and a
result, the project's parameter tool is no intruder, a healthy realtime run reads clean, the
figures say what they draw, and an --out that is a file is one line. On bags of real serialized
messages written with the project's own writer (test_analysis_synthetic)."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest
import test_analysis_synthetic as syn
from matplotlib.figure import Figure

from delta_analysis import figures as figs
from delta_analysis.cli import main
from delta_analysis.runs import load_bag_run, loop_timing


def _params(duration_s: float, mode: str = "lockstep") -> dict:
    parameters = copy.deepcopy(syn.PARAMETERS)
    parameters["/plant"]["duration_s"] = duration_s
    parameters["/plant"]["mode"] = mode
    return parameters


def _short(steps: int) -> dict:
    """The synthetic series cut to its first ``steps`` steps."""
    return {k: v[:steps].copy() for k, v in syn.cached_series().items()}


# ------------------------------------------------------------------ non-finite commands
def test_nan_commands_are_recorded_commands_and_the_run_reached_its_end(tmp_path, capsys):
    """joint3's controller publishes NaN from step 500 in lockstep; the plant applies 0 N m,
    completes the 2 s and announces ``invalid`` (exit 4)."""
    root = tmp_path / "run"
    s = syn.cached_series()
    s["command"][500:, 2] = np.nan
    s["applied"][501:, 2] = 0.0  # what the plant applies for a non-finite command
    bag = syn.write_bag(
        root / "nan",
        s,
        run_end=(
            "invalid",
            "run invalid: 1501 non-finite effort command(s) applied as 0 N m",
            2000,
        ),
        parameters=_params(2.0),
    )
    run = load_bag_run(bag)
    assert not run.missing, run.missing  # all 2001 commands are in the bag
    assert not run.ended_early, run.ended_early  # it reached t = 2.000 s
    assert not run.incomplete
    assert "joint3 1501 of 2001 steps, the first at step 500 (t = 0.500 s)" in run.non_finite
    assert "joint1" not in run.non_finite and "joint2" not in run.non_finite
    assert not any("without an effort command" in n for n in run.notes), run.notes
    out = tmp_path / "out"
    assert main([str(bag), "--out", str(out), "--no-figures"]) == 0
    printed = capsys.readouterr().out
    assert "INCOMPLETE" not in printed, printed
    assert "the plant's verdict: invalid" in printed
    assert "NON-FINITE commands: " in printed and "first at step 500" in printed
    metrics = json.loads((out / "metrics.json").read_text())["runs"]["nan"]["run"]
    assert not metrics["incomplete"] and "joint3 1501 of 2001" in metrics["non_finite"]
    assert "NON-FINITE commands: " in (out / "report.md").read_text()


def test_a_lost_command_is_still_missing_beside_non_finite_ones(tmp_path):
    root = tmp_path / "run"
    s = syn.cached_series()
    s["command"][500:, 2] = np.nan
    bag = syn.write_bag(root / "nan_lost", s, drop=frozenset({(700, 2)}), parameters=_params(2.0))
    run = load_bag_run(bag)
    assert "joint3 1 of 2001 steps" in run.missing, run.missing
    assert "joint3 1500 of 2001 steps, the first at step 500" in run.non_finite, run.non_finite


# ------------------------------------------------------------------ runs shorter than the window
def _bag_without_states(path: Path) -> Path:
    """What the recorder keeps of a run an intruder stopped before step 0: the topics, the
    plant's announcement, no state."""
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
    from rclpy.serialization import serialize_message

    from delta_bag import BagWriter, QosProfile

    topics = {
        "/joint_states": "sensor_msgs/msg/JointState",
        "/joint_reference": "trajectory_msgs/msg/JointTrajectory",
        "/plant/run_end": "diagnostic_msgs/msg/DiagnosticStatus",
    }
    status = DiagnosticStatus(
        level=DiagnosticStatus.ERROR,
        name="plant",
        message="foreign publisher(s) on the control topics: /joint2/effort_command: "
        "/joint9/controller; stopping the run",
    )
    status.values = [
        KeyValue(key=k, value=v)
        for k, v in (("exit_code", "3"), ("reason", "intruder"), ("steps", "0"))
        + (("sim_time_s", "0.0"),)
    ]
    with BagWriter(path) as bag:
        for name, type_name in topics.items():
            bag.add_topic(name, type_name, [QosProfile()])
        bag.write("/plant/run_end", serialize_message(status), 1)
    return path


def test_a_run_stopped_at_step_0_says_its_verdict_in_one_line(tmp_path, capsys):
    bag = _bag_without_states(tmp_path / "intruded")
    assert main([str(bag), "--out", str(tmp_path / "out"), "--no-figures"]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in captured.err, captured.err
    line = lines[0]
    assert "intruder (plant exit code 3, 0 steps" in line, line
    assert "/joint9/controller" in line and "/joint_states holds no message" in line, line
    assert line.index("intruder") < line.index("/joint_states holds no message"), line


def test_a_run_shorter_than_the_metrics_window_is_analysed_over_what_there_is(tmp_path, capsys):
    """0.5 s of a trajectory entering at 1 s (scripts/bringup --duration 0.5): the metrics cover
    the whole run and say so."""
    root = tmp_path / "run"
    bag = syn.write_bag(
        root / "short",
        _short(501),
        run_end=("completed", "run completed", 500),
        parameters=_params(0.5),
    )
    out = tmp_path / "out"
    assert main([str(bag), "--out", str(out), "--no-figures"]) == 0
    printed = capsys.readouterr().out
    assert "metrics window shortened: the run ends at t = 0.500 s, before the metrics window" in (
        printed
    )
    run = json.loads((out / "metrics.json").read_text())["runs"]["short"]
    assert run["run"]["settle_s"] == 0.0 and run["run"]["window_shortened"]
    assert "shortened" in run["run"]["settle_source"]
    assert math.isfinite(run["joint_rms_mrad"]) and run["joint_rms_mrad"] > 0.0
    assert "INCOMPLETE" not in printed  # it ran as long as planned


def test_an_interrupted_run_prints_its_verdict_first_and_gets_a_result(tmp_path, capsys):
    root = tmp_path / "run"
    message = "interrupted (SIGINT or SIGTERM) at t = 0.582 s, step 582"
    bag = syn.write_bag(
        root / "stopped",
        _short(583),
        run_end=("interrupted", message, 582),
        parameters=_params(30.0),
    )
    assert main([str(bag), "--out", str(tmp_path / "out"), "--no-figures"]) == 0
    printed = capsys.readouterr().out
    verdict = printed.index("the plant's verdict: interrupted")
    assert verdict < printed.index("INCOMPLETE run: ended at t = 0.582 s of a planned 30.000 s")
    assert verdict < printed.index("metrics window shortened")
    assert verdict < printed.index("joint error RMS")


def test_a_window_given_beyond_the_run_is_one_line(tmp_path, capsys):
    root = tmp_path / "run"
    bag = syn.write_bag(root / "short", _short(501), parameters=_params(0.5))
    args = [str(bag), "--out", str(tmp_path / "out"), "--no-figures", "--settle", "3"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "the metrics window t >= 3 s is empty" in err, err


def test_the_bring_up_s_results_table_of_a_short_run(tmp_path):
    """scripts/bringup --duration 0.5 prints its table (it exited 1: 'analysis refused')."""
    from delta_bringup.bringup import results_table

    root = tmp_path / "run"
    bag = syn.write_bag(
        root / "short",
        _short(501),
        run_end=("completed", "run completed", 500),
        parameters=_params(0.5),
    )
    table = results_table(bag, tmp_path / "analysis")
    assert "metrics over t >= 0 s (shortened: the run ends at t = 0.500 s" in table, table
    assert "joint error RMS" in table


def test_the_demo_analyses_short_runs(tmp_path, capsys):
    """scripts/demo --duration 0.2 analyses both bags (it died with a traceback)."""
    from delta_bringup.demo import analyse_bags

    bags = {}
    for controller in ("ladrc", "pid"):
        root = tmp_path / controller
        bags[controller] = syn.write_bag(
            root / "bag",
            _short(201),
            run_end=("completed", "run completed", 200),
            parameters=_params(0.2),
        )
    analysis = analyse_bags(bags, tmp_path / "analysis", figures=False)
    printed = capsys.readouterr().out
    assert "[demo] LADRC: the plant's verdict: completed" in printed
    assert "[demo] PID: metrics window shortened: the run ends at t = 0.200 s" in printed
    assert analysis["runs"]["LADRC"]["run"]["settle_s"] == 0.0


# ------------------------------------------------------------------ --out naming a file
def test_analyze_out_naming_a_file_is_one_line(tmp_path, capsys):
    root = tmp_path / "run"
    bag = syn.write_bag(root / "full", syn.cached_series(), parameters=_params(2.0))
    taken = tmp_path / "taken"
    taken.write_text("not a directory\n")
    assert main([str(bag), "--out", str(taken), "--no-figures"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert f"--out {taken} is a file" in err, err
    assert taken.read_text() == "not a directory\n"


def test_demo_out_naming_a_file_is_one_line_before_any_run(tmp_path, capsys):
    from delta_bringup.demo import main as demo

    taken = tmp_path / "taken"
    taken.write_text("x")
    assert demo(["--out", str(taken), "--duration", "0.1"]) == 2
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and f"--out {taken} is a file" in captured.err
    assert "ladrc" not in captured.out  # no graph was started


# ------------------------------------------------------------------ parameter clients
def test_ros2_param_is_a_parameter_change_by_a_named_client_not_an_intruder(tmp_path, capsys):
    """``ros2 param set /joint1/controller observer_bandwidth_rad_s 500.0`` at t = 0.4 s: the
    client's own declarations and the controller's change on /parameter_events, the step it
    took effect at on /parameter_applied; and an unknown node's events, which stay foreign."""
    root = tmp_path / "run"
    change = {"observer_bandwidth_rad_s": 500.0}
    bag = syn.write_bag(
        root / "tuned",
        syn.cached_series(),
        parameter_events=(
            (0, "/plant", ["duration_s"], {}),
            (400, "/delta_param_client", ["use_sim_time", "start_type_description_service"], {}),
            (405, "/joint1/controller", [], change),
            (900, "/_ros2cli_1234", ["use_sim_time"], {}),
            (1200, "/stranger", ["use_sim_time"], {}),
        ),
        applied=((406, "/joint1/controller", change),),
        parameters=_params(2.0),
    )
    run = load_bag_run(bag)
    assert "delta_param_client" not in run.foreign and "_ros2cli" not in run.foreign, run.foreign
    assert "1 /parameter_events from /stranger" in run.foreign, run.foreign
    (tuned,) = run.parameter_changes
    assert (tuned.step, tuned.node, tuned.by) == (406, "/joint1/controller", "/delta_param_client")
    out = tmp_path / "out"
    assert main([str(bag), "--out", str(out), "--no-figures"]) == 0
    printed = capsys.readouterr().out
    assert (
        "parameter change at t = 0.406 s (in effect from step 406): /joint1/controller "
        "observer_bandwidth_rad_s = 500, set by /delta_param_client" in printed
    ), printed
    assert "/delta_param_client at t = 0.400 s" in printed and "/_ros2cli_1234" in printed
    changes = json.loads((out / "metrics.json").read_text())["runs"]["tuned"]
    assert changes["parameter_changes"][0]["by"] == "/delta_param_client"
    assert "set by /delta_param_client" in (out / "report.md").read_text()


def test_a_scheduled_change_is_named_as_scheduled(tmp_path):
    root = tmp_path / "run"
    parameters = _params(2.0)
    parameters["/joint1/controller"]["parameter_schedule"] = json.dumps(
        [{"step": 1500, "parameter": "observer_bandwidth_rad_s", "value": 500.0}]
    )
    change = {"observer_bandwidth_rad_s": 500.0}
    bag = syn.write_bag(
        root / "scheduled",
        syn.cached_series(),
        parameter_events=((100, "/delta_param_client", ["use_sim_time"], {}),),
        applied=((1500, "/joint1/controller", change),),
        parameters=parameters,
    )
    (scheduled,) = load_bag_run(bag).parameter_changes
    assert scheduled.by == "parameter_schedule", scheduled
    assert scheduled.source_text() == "scheduled (the node's parameter_schedule)"


# ------------------------------------------------------------------ command ages
def _realtime_applied(s: dict) -> np.ndarray:
    """Realtime's normal: the torque over [t_k, t_k+1) is the answer to state k-1."""
    applied = np.zeros_like(s["command"])
    applied[2:] = s["command"][:-2]
    applied[1] = s["command"][0]  # the clock starts once every joint answered state 0
    return applied


def test_a_healthy_realtime_run_reads_clean_and_a_late_command_stands_out(tmp_path, capsys):
    root = tmp_path / "run"
    s = syn.cached_series()
    s["applied"] = _realtime_applied(s)
    clean = syn.write_bag(root / "clean", s, parameters=_params(2.0, mode="realtime"))
    late = copy.deepcopy(s)
    late["applied"][1001, 0] = late["command"][997, 0]  # over [t_1000, t_1001): u_997, 3 old
    late_bag = syn.write_bag(root / "late", late, parameters=_params(2.0, mode="realtime"))
    out = tmp_path / "out"
    assert main([str(clean), str(late_bag), "--out", str(out), "--no-figures"]) == 0
    printed = capsys.readouterr().out
    runs = json.loads((out / "metrics.json").read_text())["runs"]
    timing = runs["clean"]["loop_timing"]
    assert timing["normal_age_steps"] == 1
    assert timing["on_time_fraction"] == 1.0 and timing["late_steps"] == 0
    timing = runs["late"]["loop_timing"]
    assert timing["late_steps"] == 1 and timing["late_age_max_steps"] == 3
    assert timing["joints"]["joint1"]["late"] == 1
    assert timing["on_time_fraction"] == pytest.approx(1.0 - 1.0 / timing["on_time_steps"], 1e-3)
    row = next(line for line in printed.splitlines() if line.startswith("late commands"))
    assert row.split()[-2:] == ["0", "1"], row
    row = next(line for line in printed.splitlines() if line.startswith("commands of normal age"))
    assert row.split()[-2] == "1", row
    assert "stale commands applied" not in printed and "fresh commands" not in printed
    assert "late commands" in (out / "report.md").read_text()


def test_a_command_one_period_old_is_late_in_lockstep():
    n = 20
    grid = np.arange(n, dtype=np.int64) * 1_000_000
    command = np.arange(n * 3, dtype=float).reshape(n, 3)
    applied = np.zeros((n, 3))
    applied[1:] = command[:-1]  # lockstep's normal: age 0
    applied[11, 1] = command[9, 1]  # age 1: one period old
    efforts = {j: (grid, grid) for j in syn.JOINTS}
    lockstep = loop_timing(grid, n, 1e-3, efforts, command, applied, 300.0).to_dict()
    assert (lockstep["late_steps"], lockstep["late_age_max_steps"]) == (1, 1)
    realtime = loop_timing(grid, n, 1e-3, efforts, command, applied, 300.0, normal_age_steps=1)
    assert realtime.to_dict()["late_steps"] == 0 and realtime.on_time_fraction == 1.0


# ------------------------------------------------------------------ figures
def _captured(write) -> dict[str, Figure]:
    captured: dict[str, Figure] = {}
    original = Figure.savefig

    def record(self, fname, *args, **kwargs):
        captured[Path(str(fname)).stem] = self
        return original(self, fname, *args, **kwargs)

    mp = pytest.MonkeyPatch()
    mp.setattr(Figure, "savefig", record)
    try:
        write()
    finally:
        mp.undo()
    return captured


def test_the_disturbance_figure_says_what_it_draws(tmp_path):
    import matplotlib
    from test_figures_drawn import _run

    runs = [_run("LADRC", 0.3, True), _run("PID", 0.6, False)]
    with matplotlib.rc_context(figs.STYLE):
        figure = _captured(lambda: figs.disturbance_figure(runs, tmp_path / "disturbance.png"))[
            "disturbance"
        ]
    title = figure._suptitle.get_text()
    assert "LADRC vs PID" not in title, title
    assert "LADRC" in title and "PID: no observer" in title, title
    labels = [t.get_text() for legend in figure.legends for t in legend.get_texts()]
    assert labels and not any("PID" in label for label in labels), labels


def test_the_robot_figure_s_panels_do_not_overlap(tmp_path):
    from delta_analysis.robot_figure import robot_figure
    from delta_sim.kinematics import DeltaKinematics
    from delta_sim.params import load_robot_params

    robot = load_robot_params()
    s = syn.cached_series()
    kin = DeltaKinematics(robot)
    p = np.array([kin.forward(q) for q in s["q"][::20]])
    p_ref = np.array([kin.forward(q) for q in s["q_ref"][::20]])
    figure = _captured(
        lambda: robot_figure(
            robot, s["t"][::20], s["q"][::20], [("ladrc", p)], p_ref, tmp_path / "robot.png"
        )
    )["robot"]
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    renderer = FigureCanvasAgg(figure).get_renderer()
    boxes = [ax.get_tightbbox(renderer) for ax in figure.axes]  # 3-D view, front view, above
    for left, right in zip(boxes, boxes[1:]):
        assert left.x1 <= right.x0, (left, right)  # labels included: nothing drawn over another
    width = figure.bbox.width
    assert boxes[0].x0 >= 0 and boxes[-1].x1 <= width, (boxes, width)
