"""Metrics of the evaluation bench beyond ``delta_analysis.metrics``: rejection, recovery, timing.

With t_k the sample times and e = q_ref - q (n, 3) the joint errors:

- disturbance-rejection ratio of a disturbed run against its undisturbed twin (the same
  controller, trajectory and duration; in lockstep both are deterministic, so their
  difference is the disturbance's own effect), over t_k >= window_s::

      deviation_rms = rms over k, i of (q_dist - q_nominal)_k,i          [mrad]
      rejection     = deviation_rms / rms over k, i of d_k,i             [mrad per N m]

  the joint deviation the controller lets through per N m of injected torque (smaller is
  better; 0: rejected completely);
- step response of a torque step at t_0: the pre-step error e_pre,i (mean of e_i over
  [t_0 - pre_window_s, t_0)), the deviation dev_k = max_i |e_k,i - e_pre,i| for t_k >= t_0, its
  peak, and the recovery time: t_r - t_0 where t_r is the first sample time after which dev
  stays within ``band`` up to the end of the run (0 if it never left the band, inf if it is
  outside the band at the last sample); ``final_deviation`` is dev at the last sample;
- the realtime loop timing the plant announced at the end of the run (command ages, deadline
  misses), as the bag's /plant/run_end holds it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np


def _rms(x: np.ndarray) -> float:
    x = np.asarray(x, dtype=float)
    if not x.size:
        return math.nan
    return float(np.sqrt(np.mean(x**2))) if np.all(np.isfinite(x)) else math.inf


def disturbance_rejection(
    t: np.ndarray,
    q_disturbed: np.ndarray,
    q_nominal: np.ndarray,
    disturbance: np.ndarray,
    window_s: float = 0.0,
) -> dict[str, float]:
    """Rejection ratio of a disturbed run against its undisturbed twin (module docstring).

    Parameters
    ----------
    t : array (n,)
        Sample times of both runs [s] (one grid).
    q_disturbed, q_nominal : array (n, 3)
        Joint angles of the disturbed run and of its undisturbed twin [rad].
    disturbance : array (n, 3)
        The injected torque d at t [N m].
    window_s : float
        Start of the window [s].

    Returns
    -------
    dict
        ``deviation_rms_mrad``, ``disturbance_rms_nm``, ``rejection_mrad_per_nm`` (NaN when
        the disturbance is zero over the window, inf when a run is not finite).
    """
    t = np.asarray(t, dtype=float)
    window = t >= window_s - 1e-12
    a, b = np.asarray(q_disturbed, dtype=float), np.asarray(q_nominal, dtype=float)
    d = np.asarray(disturbance, dtype=float)
    if a.shape != b.shape or a.shape != d.shape or a.shape != (len(t), 3):
        raise ValueError(
            f"disturbance_rejection: shapes {a.shape}, {b.shape}, {d.shape} for {len(t)} samples"
        )
    deviation = _rms(a[window] - b[window]) * 1e3
    d_rms = _rms(d[window])
    ratio = deviation / d_rms if d_rms > 0 else math.nan
    return {
        "deviation_rms_mrad": deviation,
        "disturbance_rms_nm": d_rms,
        "rejection_mrad_per_nm": ratio,
    }


def step_recovery(
    t: np.ndarray,
    error: np.ndarray,
    start_s: float,
    band_rad: float,
    pre_window_s: float = 0.2,
) -> dict[str, Any]:
    """Response to a torque step at ``start_s`` (module docstring).

    Parameters
    ----------
    t : array (n,)
        Sample times [s].
    error : array (n, 3)
        Joint errors q_ref - q [rad].
    start_s : float
        The step's time t_0 [s]; samples before it must cover ``pre_window_s``.
    band_rad : float
        Recovered: every joint within this of its pre-step error [rad], > 0.
    pre_window_s : float
        Length of the pre-step averaging window [s], > 0.

    Returns
    -------
    dict
        ``pre_step_error_mrad`` (3), ``peak_deviation_mrad``, ``peak_time_s`` (after the step),
        ``recovery_time_s`` (0, a time, or inf), ``final_deviation_mrad``.
    """
    if not (band_rad > 0 and pre_window_s > 0):
        raise ValueError(f"step_recovery: band {band_rad} and window {pre_window_s} must be > 0")
    t = np.asarray(t, dtype=float)
    e = np.asarray(error, dtype=float)
    pre = (t >= start_s - pre_window_s - 1e-12) & (t < start_s - 1e-12)
    after = t >= start_s - 1e-12
    if not np.any(pre) or not np.any(after):
        raise ValueError(
            f"step_recovery: the samples ({t[0]:g}-{t[-1]:g} s) do not cover "
            f"[{start_s - pre_window_s:g}, {start_s:g}) s and the time after it"
        )
    e_pre = np.mean(e[pre], axis=0)
    dev = np.max(np.abs(e[after] - e_pre), axis=1)
    ta = t[after]
    if not np.all(np.isfinite(dev)):
        dev = np.where(np.isfinite(dev), dev, math.inf)
    peak = int(np.argmax(dev))
    outside = np.flatnonzero(dev > band_rad)
    if not outside.size:
        recovery = 0.0
    elif outside[-1] == len(dev) - 1:
        recovery = math.inf
    else:
        recovery = float(ta[outside[-1] + 1] - start_s)
    return {
        "pre_step_error_mrad": [float(v) * 1e3 for v in e_pre],
        "peak_deviation_mrad": float(dev[peak]) * 1e3,
        "peak_time_s": float(ta[peak] - start_s),
        "recovery_time_s": recovery,
        "final_deviation_mrad": float(dev[-1]) * 1e3,
    }


TIMING_KEYS = (
    "command_age_p50_us",
    "command_age_p99_us",
    "command_age_max_us",
    "deadline_miss_rate",
    "periods",
)


def realtime_timing(plant_timing: Mapping[str, Any] | None) -> dict[str, float]:
    """Command ages [us] and the deadline-miss rate of a realtime run, from the plant's timing
    summary (``delta_analysis.runs.Run.plant_timing``); NaN for what it does not hold (a lockstep
    run holds none)."""
    out: dict[str, float] = {}
    for key in TIMING_KEYS:
        value = (plant_timing or {}).get(key)
        out[key] = float(value) if isinstance(value, (int, float)) else math.nan
    return out


def decimate(values: np.ndarray, every: int) -> np.ndarray:
    """Every ``every``-th row of ``values`` from the first (for the figures' series)."""
    if every < 1:
        raise ValueError(f"decimate: every must be >= 1, got {every}")
    return np.asarray(values)[::every]
