"""The floor probe's arithmetic and its handling of a child that hangs after its result
(delta_bringup.floor), and the per-thread CPU sampler (delta_studies.bench.threads), against
independent computations."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np
import pytest

from delta_bringup.floor import _RESULT, _Probe, percentile, steal_fraction
from delta_studies.bench.threads import ThreadSampler, breakdown_lines, process_label


@pytest.mark.parametrize("q", [0.0, 0.25, 0.5, 0.9, 0.99, 1.0])
@pytest.mark.parametrize("n", [1, 2, 7, 100, 1001])
def test_percentile_equals_numpy(q, n):
    values = list(np.random.default_rng(n).exponential(300.0, n))
    assert percentile(values, q) == pytest.approx(float(np.quantile(values, q)), rel=1e-12)


def test_a_probe_that_hangs_after_its_result_keeps_its_figures_and_is_killed(capsys):
    # a stand-in child: prints its figures, then hangs where a middleware teardown would
    script = (
        "import faulthandler, signal, time\n"
        "faulthandler.register(signal.SIGUSR1, all_threads=True)\n"
        f"print({_RESULT!r} + '{{\"rtt_us\": [1.5]}}', flush=True)\n"
        "def teardown():\n    time.sleep(60)\n"
        "teardown()\n"
    )
    probe = _Probe("ping", [sys.executable, "-c", script], dict(os.environ))
    assert probe.result(time.monotonic() + 20.0) == {"rtt_us": [1.5]}
    started = time.monotonic()
    probe.finish(0.5)
    assert time.monotonic() - started < 10.0
    assert probe.popen.returncode == -9
    said = capsys.readouterr().err
    assert "the ping process had not exited 0.5 s after its result (figures kept; killed)" in said
    assert "in teardown" in said  # its stack, as faulthandler wrote it


def test_a_probe_that_fails_before_its_result_is_an_error_with_its_stderr():
    script = "import sys; sys.stderr.write('the other process never connected'); sys.exit(1)"
    probe = _Probe("echo", [sys.executable, "-c", script], dict(os.environ))
    with pytest.raises(RuntimeError, match=r"echo process failed \(exit 1\): the other process"):
        probe.result(time.monotonic() + 20.0)


def test_steal_fraction_from_proc_stat_counters():
    # user nice system idle iowait irq softirq steal guest guest_nice (ticks)
    before = (100, 0, 50, 800, 0, 0, 0, 50, 30, 0)
    after = (160, 0, 70, 900, 0, 0, 0, 70, 60, 0)  # +60 +20 +100 +20 steal: 200 in all
    assert steal_fraction(before, after) == pytest.approx(20 / 200)
    assert steal_fraction((), after) is None
    assert steal_fraction(before, before) is None


def test_thread_sampler_sees_a_busy_child_by_name():
    # a child that spins for 0.6 s of its own CPU time, says so, then sleeps: whatever the load,
    # the sampler must find that CPU time (plus the interpreter's start-up) in its main thread
    with ThreadSampler(period_s=0.05) as sampler:
        mark = sampler.mark()
        child = subprocess.Popen(
            [
                sys.executable,
                "-c",
                "import time\nt=time.process_time()\nwhile time.process_time()-t<0.6: pass\n"
                "print('done', flush=True)\ntime.sleep(30)",
                "__node:=busy",
            ],
            stdout=subprocess.PIPE,
            text=True,
        )
        try:
            assert child.stdout.readline().strip() == "done"
            time.sleep(0.3)  # a few samples after the spin
            used = sampler.since(mark)
        finally:
            child.kill()
            child.wait()
    mine = {k: v for k, v in used.items() if k.pid == child.pid}
    assert mine, "the child's threads were not sampled"
    assert {k.process for k in mine} == {"/busy"}
    assert 0.58 <= sum(mine.values()) < 1.0
    lines = breakdown_lines(used, steps=1000)
    assert any(line.strip().startswith("/busy:") for line in lines)
    assert process_label(os.getpid())  # some label, never an exception
