"""The analyze command on bags of real serialized messages (rclpy.serialization, BagWriter):
the bag path gives exactly the numbers of the same series analysed offline; table, JSON,
report and figures are written; loop-timing faults in the bag are counted; bad input exits 2."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import test_analysis_synthetic as syn

from delta_analysis.cli import main
from delta_analysis.disturbance import DISTURBANCE_KEYS
from delta_analysis.metrics import METRIC_KEYS
from delta_analysis.report import analyze_runs
from delta_analysis.runs import load_bag_run

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    """RUN/ladrc (full, the run record in the bag), a faulty bag (dropped and repeated
    efforts) and RUN/params, the parameter files for --params."""
    root = tmp_path_factory.mktemp("bags")
    syn.write_params(root / "run" / "params")
    s = syn.cached_series()
    good = syn.write_bag(root / "run" / "ladrc", s, parameters=syn.PARAMETERS)
    faulty_series = syn.cached_series()
    # the plant applied u_{k-3} over step k = 1500 on joint 1 (a stale command)
    faulty_series["applied"][1501, 0] = faulty_series["command"][1497, 0]
    faulty = syn.write_bag(
        root / "run" / "faulty",
        faulty_series,
        drop=frozenset({(100, 0), (101, 0), (syn.N - 1, 2)}),
        repeat=frozenset({(0, 1)}),
        parameters=syn.PARAMETERS,
    )
    return root, good, faulty


def _numbers(metrics):
    return {k: metrics[k] for k in METRIC_KEYS + DISTURBANCE_KEYS}


def test_cli_bag_equals_offline_analysis(bags, tmp_path, capsys):
    _, good, _ = bags
    code = main([str(good), "--out", str(tmp_path / "out"), "--json", str(tmp_path / "m.json")])
    assert code == 0
    printed = capsys.readouterr().out
    result = json.loads((tmp_path / "m.json").read_text())
    assert result == json.loads((tmp_path / "out" / "metrics.json").read_text())
    m = result["runs"]["ladrc"]
    offline = analyze_runs([syn.synthetic_run("ladrc")], tmp_path / "offline", figures=False)
    expected = _numbers(offline["runs"]["ladrc"])
    for key, value in _numbers(m).items():
        assert value == pytest.approx(expected[key], rel=1e-12, abs=1e-12), key
    assert m["joint_rms_mrad"] == pytest.approx(syn.JOINT_RMS_MRAD, rel=1e-12)
    assert m["saturation_time_s"] == pytest.approx(syn.SATURATION_S, rel=1e-9)
    assert m["disturbance_estimate_vs_total_rms_nm"] == pytest.approx(syn.BIAS_NM, rel=1e-9)
    run = m["run"]
    assert run["settle_s"] == syn.SETTLE and run["torque_limit_nm"] == syn.LIMIT_NM
    assert run["controller"] == "ladrc" and run["mode"] == "lockstep"
    assert run["q_source"].startswith("measured")
    timing = m["loop_timing"]
    assert timing["effort_messages_per_step"] == 1.0 and timing["fresh_fraction"] == 1.0
    assert timing["steps"] == syn.N and timing["stamp_gaps"] == 0
    # the table shows the numbers and where the context came from
    assert "metrics over t >= 1 s (entry time of trajectory 'figure8'" in printed
    row = next(line for line in printed.splitlines() if line.startswith("torque peak"))
    assert float(row.split()[-1]) == pytest.approx(80.0)
    assert "parameters from" in printed
    out = tmp_path / "out"
    assert (out / "report.md").stat().st_size > 1000
    for name in ("path", "joints", "cartesian_error", "torques", "disturbance"):
        assert (out / f"{name}.png").stat().st_size > 30_000


def test_bag_run_reads_the_stamped_series(bags):
    _, good, _ = bags
    run = load_bag_run(good)
    s = syn.cached_series()
    for key in (
        "q",
        "qd",
        "q_ref",
        "qd_ref",
        "qdd_ref",
        "command",
        "applied",
        "disturbance",
        "estimate",
    ):
        np.testing.assert_array_equal(getattr(run, key), s[key], err_msg=key)
    np.testing.assert_allclose(run.t, s["t"], rtol=0, atol=1e-12)


def test_faulty_bag_timing_and_comparison(bags, tmp_path, capsys):
    _, good, faulty = bags
    code = main(
        [
            str(good),
            str(faulty),
            "--labels",
            "clean",
            "faulty",
            "--no-figures",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 0
    printed = capsys.readouterr().out
    result = json.loads((tmp_path / "metrics.json").read_text())
    t = result["runs"]["faulty"]["loop_timing"]
    j1, j2, j3 = (t["joints"][j] for j in syn.JOINTS)
    assert j1["steps_without"] == 2 and j2["repeated"] == 1 and j3["steps_without"] == 1
    # joint1: of the 2000 judged steps, steps 100 and 101 have no command in the bag (not
    # judged) and step 1500 applied u_1497
    assert j1["stale"] == 1 and j1["stale_age_max_steps"] == 3
    assert j1["fresh"] == 1997 and j1["unmatched"] == 0
    assert t["effort_messages_per_step"] == pytest.approx((3 * syn.N - 3 + 1) / (3 * syn.N))
    notes = result["runs"]["faulty"]["run"]["notes"]
    assert any("joint3: the final step's effort" in n for n in notes)
    assert any("joint1: 2 step(s) without an effort command" in n for n in notes)
    # lockstep: the plant applied an effort at every step, so two lost ones make the recording
    # incomplete; joint3's final one (computed after the last step) does not
    faulty_run = result["runs"]["faulty"]["run"]
    assert faulty_run["incomplete"] and "joint1 2 of 2001 steps" in faulty_run["missing"]
    assert "joint3" not in faulty_run["missing"]
    assert "faulty: INCOMPLETE recording: messages the graph published are not in the bag" in (
        printed
    )
    assert not result["runs"]["clean"]["run"]["incomplete"]
    assert "late commands (older than normal)" in printed and not list(tmp_path.glob("*.png"))
    assert result["comparison"]["faulty"]["joint_rms_mrad"] == pytest.approx(1.0, rel=1e-12)


def test_overrides_and_missing_parameters(bags, tmp_path):
    root, good, _ = bags
    lone = tmp_path / "lone"  # the good bag's messages without its record (and no files)
    syn.write_bag(lone / "bag", syn.cached_series())
    run = load_bag_run(lone / "bag")
    assert run.info.torque_limit_nm == 300.0 and run.info.b0 is None
    assert any("no run record and no /run/parameters in the bag" in n for n in run.notes)
    assert (
        main(
            [
                str(lone / "bag"),
                "--no-figures",
                "--out",
                str(tmp_path / "o"),
                "--torque-limit",
                "80",
                "--b0",
                *map(str, syn.B0),
                "--payload-kg",
                "2",
                "--settle",
                "1",
            ]
        )
        == 0
    )
    m = json.loads((tmp_path / "o" / "metrics.json").read_text())["runs"]["bag"]
    assert m["saturation_time_s"] == pytest.approx(syn.SATURATION_S, rel=1e-9)
    assert m["disturbance_estimate_vs_total_rms_nm"] == pytest.approx(syn.BIAS_NM, rel=1e-9)
    assert m["run"]["settle_source"] == "given"
    # --params points at the parameter files from anywhere
    assert (
        main(
            [
                str(lone / "bag"),
                "--no-figures",
                "--out",
                str(tmp_path / "p"),
                "--params",
                str(root / "run" / "params"),
            ]
        )
        == 0
    )
    m = json.loads((tmp_path / "p" / "metrics.json").read_text())["runs"]["bag"]
    assert m["run"]["torque_limit_nm"] == syn.LIMIT_NM


def test_refusals(bags, tmp_path, capsys):
    root, good, _ = bags
    assert main([str(tmp_path / "nothing"), "--out", str(tmp_path / "o")]) == 2
    assert "[analyze] refused" in capsys.readouterr().err
    no_ref = syn.write_bag(tmp_path / "noref", syn.cached_series(), without_reference=True)
    assert main([str(no_ref), "--out", str(tmp_path / "o")]) == 2
    assert "/joint_reference" in capsys.readouterr().err
    assert main([str(good), "--out", str(tmp_path / "o"), "--settle", "9", "--no-figures"]) == 2
    assert "empty" in capsys.readouterr().err
    for argv in (
        [str(good), "--labels", "a", "b"],
        [str(good), "--b0", "1", "2"],
        [str(good), "--torque-limit", "-3"],
        [str(good), "--settle", "nan"],
    ):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2


def test_installed_entry_point(bags, tmp_path):
    _, good, _ = bags
    exe = REPO / "install" / "delta_analysis" / "lib" / "delta_analysis" / "analyze"
    if not exe.exists():
        pytest.skip("colcon install not built")
    proc = subprocess.run(
        [str(exe), str(good), "--no-figures", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    assert proc.returncode == 0, proc.stderr
    assert "Cartesian error RMS [mm]" in proc.stdout
    m = json.loads((tmp_path / "metrics.json").read_text())["runs"]["ladrc"]
    assert m["joint_max_mrad"] == pytest.approx(syn.JOINT_MAX_MRAD, rel=1e-12)
    assert not math.isnan(m["cartesian_rms_mm"])


# ------------------------------------------------------------------------------------------
# Damaged and short bags: refused with one line, or salvaged into an INCOMPLETE run
# ------------------------------------------------------------------------------------------
def _chunks(mcap_file: Path) -> list[dict]:
    """Per chunk, with mcap's own index and parser: offset, times, /joint_states count."""
    from mcap.data_stream import ReadDataStream
    from mcap.reader import make_reader
    from mcap.records import Chunk, Message
    from mcap.stream_reader import breakup_chunk

    out = []
    with open(mcap_file, "rb") as stream:
        summary = make_reader(stream).get_summary()
        states = {c.id for c in summary.channels.values() if c.topic == "/joint_states"}
        for index in summary.chunk_indexes:
            stream.seek(index.chunk_start_offset + 9)
            records = breakup_chunk(Chunk.read(ReadDataStream(stream)), validate_crc=True)
            messages = [r for r in records if isinstance(r, Message)]
            out.append(
                {
                    "offset": index.chunk_start_offset,
                    "length": index.chunk_length,
                    "start": index.message_start_time,
                    "end": index.message_end_time,
                    "messages": len(messages),
                    "states": sum(m.channel_id in states for m in messages),
                }
            )
    return out


def test_a_damaged_bag_is_refused_and_salvaged_as_an_incomplete_run(bags, tmp_path, capsys):
    _, good, _ = bags
    bag = tmp_path / "run" / "damaged"
    shutil.copytree(good, bag)
    mcap_file = bag / "ladrc_0.mcap"
    chunks = _chunks(mcap_file)
    assert len(chunks) >= 3
    k = 1
    data = bytearray(mcap_file.read_bytes())
    data[chunks[k]["offset"] + chunks[k]["length"] // 2] ^= 0xFF  # mid-chunk, a value byte
    mcap_file.write_bytes(bytes(data))
    out = tmp_path / "out"
    assert main([str(bag), "--no-figures", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith(f"[analyze] refused: bag {bag} is damaged: ")
    start, end = chunks[k]["start"] / 1e9, chunks[k]["end"] / 1e9
    assert (
        f"chunk {k} at byte {chunks[k]['offset']} ({chunks[k]['length']} bytes, log time "
        f"{start:.6f}-{end:.6f} s, {chunks[k]['messages']} messages: " in err
    ), err
    assert not (out / "metrics.json").exists()
    # salvaged: the run is analysed from the other chunks and marked incomplete everywhere
    assert main([str(bag), "--no-figures", "--out", str(out), "--salvage", "--labels", "s"]) == 0
    printed = capsys.readouterr().out
    result = json.loads((out / "metrics.json").read_text())
    run = result["runs"]["s"]["run"]
    assert run["incomplete"] is True
    (skipped,) = run["skipped"]
    assert (skipped["chunk"], skipped["offset"], skipped["messages"]) == (
        k,
        chunks[k]["offset"],
        chunks[k]["messages"],
    )
    assert (skipped["start_ns"], skipped["end_ns"]) == (chunks[k]["start"], chunks[k]["end"])
    assert skipped["per_topic"]["/joint_states"] == chunks[k]["states"]
    assert (
        run["integrity"]["readable_messages"]
        == sum(c["messages"] for c in chunks) - (chunks[k]["messages"])
    )
    assert run["integrity"]["missing"]["/joint_states"] == chunks[k]["states"]
    kept_steps = syn.N - chunks[k]["states"]
    assert result["runs"]["s"]["loop_timing"]["steps"] == kept_steps
    assert result["runs"]["s"]["loop_timing"]["stamp_gaps"] == 1  # the hole
    assert "s: INCOMPLETE run (salvaged from a damaged or short bag)" in printed
    assert f"[analyze] {bag}: skipped ladrc_0.mcap chunk {k} at byte" in printed
    report = (out / "report.md").read_text()
    assert "## Integrity: INCOMPLETE runs" in report and f"chunk {k} at byte" in report
    # an intact bag's run is marked complete
    assert main([str(good), "--no-figures", "--out", str(tmp_path / "good")]) == 0
    good_run = json.loads((tmp_path / "good" / "metrics.json").read_text())["runs"]["ladrc"]
    assert good_run["run"]["incomplete"] is False and good_run["run"]["skipped"] == []
    assert "INCOMPLETE" not in capsys.readouterr().out


def test_a_cut_bag_with_its_old_metadata_says_promised_and_found(bags, tmp_path, capsys):
    _, good, _ = bags
    bag = tmp_path / "run" / "cut"
    shutil.copytree(good, bag)
    mcap_file = bag / "ladrc_0.mcap"
    chunks = _chunks(mcap_file)
    m = 2
    mcap_file.write_bytes(mcap_file.read_bytes()[: chunks[m]["offset"] + 1000])
    found = sum(c["states"] for c in chunks[:m])
    total = sum(c["messages"] for c in chunks[:m])
    promised = sum(c["messages"] for c in chunks)
    assert main([str(bag), "--no-figures", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert (
        f"metadata.yaml promises {promised} messages, the files hold {total} (" in err
        and f"/joint_states {syn.N} promised, {found} found" in err
    ), err
    assert main([str(bag), "--no-figures", "--out", str(tmp_path / "o"), "--salvage"]) == 0
    run = json.loads((tmp_path / "o" / "metrics.json").read_text())["runs"]["cut"]["run"]
    assert run["incomplete"] is True
    assert run["integrity"]["promised"]["/joint_states"] == syn.N
    assert run["integrity"]["readable"]["/joint_states"] == found
    assert run["integrity"]["missing"]["/joint_states"] == syn.N - found
