"""Benchmark the Delta model: one truth forward-dynamics evaluation (numpy reference and
compiled kernel), one 1 ms plant step (RK4, 5 substeps = 20 evaluations), the plant's
real-time factor, and numba's first-call cost with a cold and a warm cache.

Run inside the environment:  . scripts/env.sh && scripts/bench_model [--no-compile-check]
The last line is machine-readable: plant_step_us=VALUE
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

_FIRST_CALL = r"""
import time, numpy as np
t0 = time.perf_counter()
from delta_sim import kernels
from delta_sim.params import default_robot_params
t1 = time.perf_counter()
pv = kernels.pack_params(default_robot_params())
x = np.array([0.3, 0.3, 0.3, 0.1, -0.1, 0.2]); out = np.empty(6)
kernels.rk4_step(x, np.zeros(3), np.zeros((11, 3)), 1e-3, 5, pv, out)
t2 = time.perf_counter()
print(f"{t1 - t0:.6f} {t2 - t1:.6f}")
"""


def per_call_us(fn, min_time_s: float = 0.3) -> float:
    """Median over 5 batches of the per-call time [us]."""
    n = 1
    while True:
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        dt = time.perf_counter() - t0
        if dt > min_time_s / 5:
            break
        n *= 2
    batches = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        batches.append((time.perf_counter() - t0) / n)
    return 1e6 * float(np.median(batches))


def first_call_seconds(cache_dir: str) -> tuple[float, float]:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run(
        [sys.executable, "-c", _FIRST_CALL], env=env, check=True, capture_output=True, text=True
    ).stdout.split()
    return float(out[0]), float(out[1])


def main() -> int:
    parser = argparse.ArgumentParser(
        prog="scripts/bench_model", description=__doc__.splitlines()[0]
    )
    parser.add_argument(
        "--no-compile-check",
        action="store_true",
        help="skip measuring numba's first-call time in fresh interpreters",
    )
    args = parser.parse_args()

    from delta_sim import kernels
    from delta_sim.disturbance import TriangleWave
    from delta_sim.dynamics import LumpedDynamics, TruthDynamics
    from delta_sim.params import default_robot_params
    from delta_sim.plant import Plant

    params = default_robot_params()
    truth = TruthDynamics(params)
    lumped = LumpedDynamics(params)
    th = truth.kin.inverse([0.1, -0.05, -1.0])
    qd = np.array([1.0, -2.0, 0.5])
    tau = np.array([-20.0, 10.0, -40.0])
    x = np.concatenate([th, qd])
    pv = kernels.pack_params(params)
    acc = np.empty(3)

    t0 = time.perf_counter()
    kernels.truth_accel(th, qd, tau, pv, acc)  # compile or load from cache
    warm = time.perf_counter() - t0
    plant = Plant(params)
    plant_dist = Plant(params, disturbance=TriangleWave([15.0, 15.0, 15.0], 1.0, [0.0, 2.1, 4.2]))
    plant.step(0.0, x, tau)
    dist_table = np.zeros((11, 3))
    out = np.empty(6)

    # alternate two configurations so the kinematics' one-entry memo never hits
    th_pair = [th, th + 1e-3]
    flip = [0]

    def fresh() -> np.ndarray:
        flip[0] ^= 1
        return th_pair[flip[0]]

    ref_us = per_call_us(lambda: truth.forward_dynamics(fresh(), qd, tau))
    lumped_us = per_call_us(lambda: lumped.forward_dynamics(fresh(), qd, tau))
    fast_call_us = per_call_us(lambda: kernels.truth_accel(th, qd, tau, pv, acc))
    kernel_step_us = per_call_us(lambda: kernels.rk4_step(x, tau, dist_table, 1e-3, 5, pv, out))
    step_us = per_call_us(lambda: plant.step(0.0, x, tau))
    step_dist_us = per_call_us(lambda: plant_dist.step(0.0, x, tau))
    ref_plant = Plant(params, use_fast=False)
    ref_step_us = per_call_us(lambda: ref_plant.step(0.0, x, tau), min_time_s=0.5)

    print(
        f"numba available: {kernels.HAVE_NUMBA}; first call in this process "
        f"(compile or cache load): {warm * 1e3:.1f} ms"
    )
    print(f"truth forward dynamics, numpy reference : {ref_us:9.2f} us / evaluation")
    print(f"lumped forward dynamics, numpy          : {lumped_us:9.2f} us / evaluation")
    print(f"truth forward dynamics, compiled kernel : {fast_call_us:9.2f} us / call from Python")
    print(
        f"  inside the RK4 kernel                 : {kernel_step_us / 20:9.2f} us / evaluation "
        f"(kernel step {kernel_step_us:.2f} us / 20)"
    )
    print(f"plant step 1 ms, 5 substeps, reference  : {ref_step_us:9.1f} us")
    print(
        f"plant step 1 ms, 5 substeps, fast       : {step_us:9.2f} us "
        f"(with a triangle disturbance: {step_dist_us:.2f} us)"
    )
    print(
        f"plant real-time factor (1 ms / step)    : {1e3 / step_us:9.1f} x "
        f"(speed-up over the numpy reference: {ref_step_us / step_us:.0f} x)"
    )
    if not args.no_compile_check and kernels.HAVE_NUMBA:
        with tempfile.TemporaryDirectory() as cache:
            imp_cold, cold = first_call_seconds(cache)
            imp_warm, hot = first_call_seconds(cache)
        print(
            f"numba first call, fresh interpreter     : cold cache {cold:.2f} s, "
            f"warm cache {hot:.3f} s (import {imp_cold:.2f} s / {imp_warm:.2f} s)"
        )
    print(f"plant_step_us={step_us:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
