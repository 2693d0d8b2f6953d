"""Tracking and effort metrics of one run, the numbers the paper's figures show.

With t_k the sample times, q and q_ref (n, 3) the true and reference joint angles, tau (n, 3) the
applied torques, and p = FK(q), p_ref = FK(q_ref) the platform positions, over the samples with
t_k >= settle_s:

    joint error      e_q = q_ref - q                 joint_rms_mrad, joint_max_mrad (all joints)
    Cartesian error  e_p = |p_ref - p|               cartesian_rms_mm, cartesian_max_mm
    torque           torque_rms_nm (all joints), torque_peak_nm = max |tau|
    saturation       saturation_time_s = time with any |tau_i| >= limit (1e-9 relative)

RMS over joints is the root of the mean of e^2 over every sample and joint. Per-joint values are
in ``per_joint``. Keys are the same for offline runs (scripts/simulate) and bags (analyze).
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass

import numpy as np

from delta_sim.errors import DeltaSimError
from delta_sim.kinematics import DeltaKinematics

METRIC_KEYS = (
    "cartesian_rms_mm",
    "cartesian_max_mm",
    "joint_rms_mrad",
    "joint_max_mrad",
    "torque_rms_nm",
    "torque_peak_nm",
    "saturation_time_s",
)


@dataclass(frozen=True)
class RunSeries:
    """The time series the metrics need. Shapes: t (n,), the rest (n, 3)."""

    t: np.ndarray
    q: np.ndarray
    q_ref: np.ndarray
    torque: np.ndarray


def forward_many(kinematics: DeltaKinematics, q: np.ndarray) -> np.ndarray:
    """FK of each row of ``q`` (n, 3) rad -> (n, 3) m; NaN rows where FK fails.

    The finite rows go through ``DeltaKinematics.forward_batch`` at once (same formula as
    ``forward``, equal to it within 1e-15 m); only when that refuses the block (a row that
    cannot be assembled or is singular) are the rows done one by one, so that just the bad
    rows become NaN.
    """
    q = np.asarray(q, dtype=float).reshape(-1, 3)
    out = np.full((len(q), 3), np.nan)
    finite = np.all(np.isfinite(q), axis=1)
    if not np.any(finite):
        return out
    try:
        out[finite] = kinematics.forward_batch(q[finite])
        return out
    except DeltaSimError:
        pass
    for k in np.flatnonzero(finite):
        with contextlib.suppress(DeltaSimError):
            out[k] = kinematics.forward(q[k])
    return out


def finite_rms(x: np.ndarray) -> float:
    """sqrt(mean(x^2)) over the finite entries of ``x`` (NaN if none)."""
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x**2))) if x.size else math.nan


def max_abs(x: np.ndarray) -> float:
    """max |x| over the finite entries of ``x`` (NaN if none)."""
    x = x[np.isfinite(x)]
    return float(np.max(np.abs(x))) if x.size else math.nan


def tracking_metrics(
    series: RunSeries, kinematics: DeltaKinematics, torque_limit_nm: float, settle_s: float = 0.0
) -> dict:
    """Metrics of ``series`` after ``settle_s`` seconds (module docstring gives the formulas).

    Returns a dict with the keys of ``METRIC_KEYS`` plus ``per_joint`` (lists of 3) and
    ``samples`` / ``duration_s`` of the window. A run that diverged (non-finite states) gives
    infinite errors rather than silently dropping the samples.
    """
    window = series.t >= settle_s - 1e-12
    t = series.t[window]
    q, q_ref, tau = series.q[window], series.q_ref[window], series.torque[window]
    diverged = not np.all(np.isfinite(q))
    e_q = q_ref - q
    p = forward_many(kinematics, q)
    p_ref = forward_many(kinematics, q_ref)
    e_p = np.linalg.norm(p_ref - p, axis=1)
    dt = float(np.median(np.diff(series.t))) if len(series.t) > 1 else 0.0
    saturated = np.any(np.abs(tau) >= torque_limit_nm * (1.0 - 1e-9), axis=1)
    metrics = {
        "cartesian_rms_mm": math.inf if diverged else finite_rms(e_p) * 1e3,
        "cartesian_max_mm": math.inf if diverged else max_abs(e_p) * 1e3,
        "joint_rms_mrad": math.inf if diverged else finite_rms(e_q) * 1e3,
        "joint_max_mrad": math.inf if diverged else max_abs(e_q) * 1e3,
        "torque_rms_nm": finite_rms(tau),
        "torque_peak_nm": max_abs(tau),
        "saturation_time_s": float(np.count_nonzero(saturated)) * dt,
        "samples": int(len(t)),
        "duration_s": float(t[-1] - t[0]) if len(t) else 0.0,
        "diverged": bool(diverged),
        "per_joint": {
            "joint_rms_mrad": [finite_rms(e_q[:, i]) * 1e3 for i in range(3)],
            "joint_max_mrad": [max_abs(e_q[:, i]) * 1e3 for i in range(3)],
            "torque_rms_nm": [finite_rms(tau[:, i]) for i in range(3)],
            "torque_peak_nm": [max_abs(tau[:, i]) for i in range(3)],
        },
    }
    return metrics


def estimate_error_metrics(
    t: np.ndarray, estimate: np.ndarray, truth: np.ndarray, settle_s: float = 0.0
) -> dict:
    """RMS and max of ``estimate - truth`` (n, 3) after ``settle_s``, plus the RMS of ``truth``."""
    window = t >= settle_s - 1e-12
    diff = estimate[window] - truth[window]
    return {
        "rms_nm": finite_rms(diff),
        "max_nm": max_abs(diff),
        "truth_rms_nm": finite_rms(truth[window]),
        "per_joint_rms_nm": [finite_rms(diff[:, i]) for i in range(3)],
    }
