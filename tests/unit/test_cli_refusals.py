"""Wrong input to a node or a runner is one line and exit code 2, never a traceback:

- a missing or unparsable ``--params-file`` (or another ROS argument rcl cannot parse) given to
  any node of the project (``delta_ros.ros_args``, through ``delta_ros.entry.start`` and
  ``delta_ros.run.init_ros``);
- a disk too full (or a run directory too read-only) for the bring-up's parameter files;
- an unknown ``--controller`` (a typo of ``ladrc``) in every runner that takes one;
- ``scripts/simulate --json FILE`` into a directory that does not exist (refused, not
  created).
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

from delta_bringup import bringup, simulate
from delta_bringup.controllers import ControllerSpec, parse_controller_list
from delta_bringup.errors import ConfigError
from delta_bringup.plan import plan_graph, write_plan_files
from delta_bringup.scenario import load_scenario
from delta_ros import ros_args

REPO = Path(__file__).resolve().parents[2]
INSTALL = REPO / "install"
NODE_EXECUTABLES = [
    ("delta_sim", "plant"),
    ("delta_trajectory", "trajectory"),
    ("delta_ladrc", "controller"),
    ("delta_ladrc", "controllers"),
    ("delta_bag", "record"),
    ("delta_bag", "replay"),
    ("delta_description", "live_view"),
]


def _run(argv: list[str], cwd: Path, timeout: float = 180.0) -> subprocess.CompletedProcess:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID="231")
    return subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


def _one_line(proc: subprocess.CompletedProcess) -> str:
    lines = [ln for ln in (proc.stdout + proc.stderr).splitlines() if ln.strip()]
    assert proc.returncode == 2, f"exit {proc.returncode}: {proc.stderr[-2500:]}"
    assert len(lines) == 1, f"not one line: {lines}"
    return lines[0]


# --- --params-file --------------------------------------------------------------------------


@pytest.mark.parametrize(("package", "exe"), NODE_EXECUTABLES, ids=lambda v: str(v))
def test_every_node_refuses_a_missing_params_file_in_one_line(package, exe, tmp_path):
    argv = [str(INSTALL / package / "lib" / package / exe)]
    if exe == "replay":
        argv.append(str(tmp_path / "no-bag"))
    missing = tmp_path / "nope.yaml"
    line = _one_line(_run([*argv, "--ros-args", "--params-file", str(missing)], tmp_path))
    assert line == f"[refused] --params-file '{missing}': no such file"
    assert [p.name for p in tmp_path.iterdir()] == [], "nothing created"


# (file content, words of the one line)
BAD_FILES = [
    ("a: [1\n", "not valid YAML"),
    ("plant:\n  mode: realtime\n", "Cannot have a value before ros__parameters"),
    ("/plant:\n  ros__parameters:\n    x: [1, 'a']\n", "Sequence should be of same type"),
    ("[1, 2]\n", "Sequences cannot be key"),
]


@pytest.mark.parametrize(("text", "words"), BAD_FILES)
def test_a_params_file_rcl_rejects_is_one_line_naming_it(text, words, tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    plant = INSTALL / "delta_sim" / "lib" / "delta_sim" / "plant"
    line = _one_line(_run([str(plant), "--ros-args", "--params-file", str(path)], tmp_path))
    assert line.startswith(f"[refused] --params-file '{path}': not a parameter file"), line
    assert words in line and "/project/src" not in line, line


def test_params_file_checks_in_process(tmp_path, capfd):
    assert ros_args.params_files(
        ["exe", "-x", "--ros-args", "-p", "a:=1", "--params-file", "f1", "--", "--params-file"]
    ) == ["f1"]
    assert ros_args.params_files(["exe", "--params-file", "not-ros"]) == []
    with pytest.raises(ros_args.RosArgumentsError, match="is a directory"):
        ros_args.check(["exe", "--ros-args", "--params-file", str(tmp_path)])
    bad = tmp_path / "bad.yaml"
    bad.write_text("plant:\n  x: 1\n")
    with pytest.raises(ros_args.RosArgumentsError, match="before ros__parameters"):
        ros_args.check(["exe", "--ros-args", "--params-file", str(bad)])
    # through rclpy.init: rcl's own log line about it is not shown, the refusal alone is
    import rclpy

    with pytest.raises(ros_args.RosArgumentsError, match="override rule"):
        ros_args.init(["exe", "--ros-args", "-p", "x"], lambda argv: rclpy.init(args=argv))
    with pytest.raises(ros_args.RosArgumentsError, match="unknown ROS argument"):
        ros_args.init(["exe", "--ros-args", "--bogus"], lambda argv: rclpy.init(args=argv))
    assert "Failed to parse" not in capfd.readouterr().err
    good = tmp_path / "good.yaml"
    good.write_text("/**:\n  ros__parameters:\n    x: {a: 1}\n")  # rcl's nested names: fine
    ros_args.check(["exe", "--ros-args", "--params-file", str(good)])


# --- a full disk for the bring-up's parameter files ------------------------------------------


def _full_disk_run_dir(tmp_path: Path) -> Path:
    """A run directory whose params/plant.yaml is /dev/full: every write fails with ENOSPC."""
    if not Path("/dev/full").exists():
        pytest.skip("no /dev/full")
    run_dir = tmp_path / "run"
    (run_dir / "params").mkdir(parents=True)
    (run_dir / "params" / "plant.yaml").symlink_to("/dev/full")
    return run_dir


def test_a_full_disk_for_the_parameter_files_is_a_one_line_config_error(tmp_path):
    run_dir = _full_disk_run_dir(tmp_path)
    scenario = load_scenario(REPO / "config" / "scenarios" / "figure8_triangle.yaml")
    plan = plan_graph(scenario, "ladrc", run_dir)  # planning writes nothing
    with pytest.raises(ConfigError) as error:
        write_plan_files(plan)
    text = str(error.value)
    assert "\n" not in text
    assert text == (
        f"cannot write the parameter file {run_dir / 'params' / 'plant.yaml'}: "
        "No space left on device"
    )


def test_the_bringup_refuses_a_full_disk_in_one_line(tmp_path, capsys):
    run_dir = _full_disk_run_dir(tmp_path)
    argv = ["--scenario", "figure8_triangle", "--run-dir", str(run_dir), "--duration", "0.1"]
    assert bringup.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        f"[bringup] refused: cannot write the parameter file {run_dir}/params/plant.yaml: "
        "No space left on device"
    ]


# --- an unknown controller --------------------------------------------------------------------


def test_a_typo_of_a_controller_is_named_with_the_choices():
    with pytest.raises(ConfigError) as error:
        ControllerSpec.parse("ladcr")
    assert str(error.value).startswith(
        "unknown controller 'ladcr' (did you mean 'ladrc'?); choose one of: ladrc, pid, external"
    )
    for text in ("pid,ladcr", "ladcr,pid"):
        with pytest.raises(ConfigError, match="unknown controller 'ladcr'"):
            parse_controller_list(text)
    with pytest.raises(ConfigError, match="unknown controller 'mine'; choose one of"):
        ControllerSpec.parse("mine")
    # a command is still a command, and still told what it lacks
    with pytest.raises(ConfigError, match="exactly one of them"):
        ControllerSpec.parse("python3 c.py")
    assert [s.label for s in parse_controller_list("pid,python3 c.py --joint {joint}")] == [
        "pid",
        "c",
    ]


def test_every_runner_refuses_an_unknown_controller_in_one_line(tmp_path, capsys):
    assert bringup.main(["--scenario", "figure8_triangle", "--controller", "ladcr"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("[bringup] refused: unknown controller 'ladcr'")
    assert "choose one of: ladrc, pid, external" in err[0]
    with pytest.raises(SystemExit) as code:
        simulate.main(["--scenario", "figure8_triangle", "--controllers", "ladcr"])
    assert code.value.code == 2
    assert "unknown controller 'ladcr'; choose one of: ladrc, pid" in capsys.readouterr().err
    experiment = _run(
        [str(REPO / "scripts" / "experiment"), "--limit", "1", "--controllers", "pid,ladcr"],
        tmp_path,
    )
    assert experiment.returncode == 2, experiment.stderr[-2000:]
    assert "unknown controller 'ladcr'" in experiment.stderr
    assert list(tmp_path.iterdir()) == []


# --- simulate --json into a missing directory -------------------------------------------------


def test_simulate_refuses_a_json_file_in_a_missing_directory(tmp_path, capsys):
    target = tmp_path / "no" / "such" / "dir" / "x.json"
    code = simulate.main(["--scenario", "figure8_triangle", "--json", str(target)])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"[simulate] refused: --json {target}: no directory {target.parent}"]
    assert not (tmp_path / "no").exists(), "the directory tree was created"
