"""The studies on the Dask engine give the serial run's numbers, to the last bit.

A local cluster of two worker processes (127.0.0.1, no dashboard) runs small versions of the
sweep, the Monte Carlo and the stability study as batched tasks whose sizes do not divide the
number of cases (so a batch boundary that lost or reordered a case would show), and the command
line with ``--scheduler`` against ``--serial``.
"""

from __future__ import annotations

import json

import pytest

import delta_studies.studies as ds
from delta_studies import cases as dc
from delta_studies import robustness as rob
from delta_studies import stability as stab
from delta_studies import sweep as swp
from delta_studies.engine import BatchMap, make_client

pytestmark = pytest.mark.slow
SHORT_S = 2.5


@pytest.fixture(scope="module")
def client():
    with make_client(workers=2, say=lambda _: None, cores_per_task=1) as client:
        client.wait_for_workers(2, timeout=60)
        yield client


def numbers(result: dict) -> str:
    """The study's numbers as JSON text (inf and NaN spelled out), without its timing."""
    return json.dumps(dc.number({k: v for k, v in result.items() if k != "throughput"}))


@pytest.mark.parametrize(
    "study,config,batch",
    [
        (
            swp.bandwidth_sweep,
            swp.SweepConfig((20.0, 40.0, 80.0), (5.0,), duration_s=SHORT_S),
            2,
        ),
        (
            rob.monte_carlo,
            rob.MonteCarloConfig(runs=3, seed=11, duration_s=SHORT_S),
            4,
        ),
        (
            stab.stability_study,
            stab.StabilityConfig(
                designs=((40.0, 200.0),), b0_scales=(0.25, 1.0, 8.0), duration_s=3.0
            ),
            None,
        ),
    ],
    ids=["sweep", "montecarlo", "stability"],
)
def test_a_study_on_the_engine_equals_the_serial_run(client, study, config, batch):
    mapper = BatchMap(client, batch, say=lambda _: None)
    assert mapper.cores == 2
    on_engine = study(config, 1, mapper)
    serial = study(config, 1)
    assert numbers(on_engine) == numbers(serial)
    assert on_engine["throughput"]["cores"] == 2 and serial["throughput"]["cores"] == 1
    cases = config.cases()
    simulated = sum(c.duration_s * (2 if c.noise_free_twin else 1) for c in cases)
    assert on_engine["throughput"]["simulated_s"] == pytest.approx(simulated)
    assert on_engine["throughput"]["per_core"] > 0


def test_the_command_line_on_a_scheduler_equals_its_serial_run(client, tmp_path, capsys):
    common = ["montecarlo", "--quick", "--runs", "3", "--seed", "5"]
    engine_out, serial_out = tmp_path / "engine", tmp_path / "serial"
    address = client.scheduler.address
    assert ds.main([*common, "--scheduler", address, "--batch", "4", "--out", str(engine_out)]) == 0
    printed = capsys.readouterr().out
    assert f"[engine] scheduler {address}: 2 workers, 2 threads" in printed
    assert "6 items in 2 tasks of <= 4" in printed
    assert "throughput=" in printed and "on 2 core(s)" in printed
    assert ds.main([*common, "--serial", "--out", str(serial_out)]) == 0
    engine = json.loads((engine_out / "summary.json").read_text())
    serial = json.loads((serial_out / "summary.json").read_text())
    assert (engine["engine"], engine["processes"]) == ("dask", 2)
    assert (serial["engine"], serial["processes"]) == ("serial", 1)
    engine["montecarlo"].pop("throughput")
    serial["montecarlo"].pop("throughput")
    assert engine["montecarlo"] == serial["montecarlo"]
