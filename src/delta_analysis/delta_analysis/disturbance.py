"""The observer's disturbance estimate against the truth.

LADRC treats joint i as  qdd_i = f_i + b0_i u_i  with f_i the TOTAL disturbance: gravity,
coupling, friction, the input-gain error (b - b0) u and the injected torque together. Its ESO's
z3 estimates f; the controller publishes z3 / b0 (an equivalent torque) on /jointN/eso_state.
The plant integrates (docs/CONTRACTS.md)

    M(q) qdd + C(q, qd) qd + G(q) + F(qd) = u + d      =>  qdd_true = FD(q, qd, u + d)

with the truth model (delta_sim.dynamics.TruthDynamics), so the true total disturbance in the
observer's own units is

    f_true / b0 = qdd_true / b0 - u,

u the torque applied over the period before t_k (the input the observer used at its step k),
d(t_k) the injected torque. Numbers over the samples with t_k >= settle_s, in N m:

    disturbance_injected_rms_nm               RMS d: the size of the injected wave
    disturbance_total_rms_nm                  RMS f_true/b0: the size of what the observer tracks
    disturbance_estimate_vs_injected_rms_nm   (a) RMS(z3/b0 - d). NOT an observer error: the
                                              estimate also holds gravity (~20 N m), coupling and
                                              model error, so this is large by design
    disturbance_estimate_vs_total_rms_nm      (b) RMS(z3/b0 - f_true/b0): the observer's error
    disturbance_estimate_vs_total_max_nm      max |z3/b0 - f_true/b0|
    disturbance_estimate_lag_ms               L* = the delay (whole steps, 0..max_lag) that
                                              minimises RMS(z3/b0(t_k) - f_true/b0(t_k - L));
                                              for the ZOH ESO, z3 = w_o^3/(s + w_o)^3 f at low
                                              frequency, a delay of about 3 / w_o
    disturbance_estimate_vs_total_lagged_rms_nm  that minimum: the error left once the lag is
                                              taken out (how well the estimate keeps the shape)

All RMS values are over every sample and joint; ``per_joint`` holds them joint by joint.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from delta_analysis.metrics import finite_rms, max_abs
from delta_sim import kernels
from delta_sim.dynamics import TruthDynamics
from delta_sim.errors import DeltaSimError

__all__ = [
    "DISTURBANCE_KEYS",
    "total_disturbance_torque",
    "estimate_lag_steps",
    "disturbance_metrics",
]

DISTURBANCE_KEYS = (
    "disturbance_injected_rms_nm",
    "disturbance_total_rms_nm",
    "disturbance_estimate_vs_injected_rms_nm",
    "disturbance_estimate_vs_total_rms_nm",
    "disturbance_estimate_vs_total_max_nm",
    "disturbance_estimate_lag_ms",
    "disturbance_estimate_vs_total_lagged_rms_nm",
)


def total_disturbance_torque(
    dynamics: TruthDynamics,
    q: np.ndarray,
    qd: np.ndarray,
    applied: np.ndarray,
    injected: np.ndarray,
    b0: np.ndarray,
    use_fast: bool = True,
) -> np.ndarray:
    """True total disturbance in torque units, f_true / b0 = FD(q, qd, u + d) / b0 - u.

    Parameters
    ----------
    dynamics : TruthDynamics
        The plant's true model (payload included).
    q, qd : (n, 3)
        Joint angles [rad] and rates [rad/s].
    applied : (n, 3)
        Torque u applied at the sample [N m].
    injected : (n, 3)
        Injected disturbance d [N m] (NaN rows are taken as 0: no disturbance recorded).
    b0 : (3,)
        Observer input gains [rad/s^2 per N m].
    use_fast : bool
        Evaluate FD with the plant's compiled kernel (``delta_sim.kernels.truth_accel``, the
        same equations, ~50x faster) instead of ``dynamics.forward_dynamics``.

    Returns
    -------
    (n, 3) ndarray
        f_true / b0 [N m]; NaN rows where an input is non-finite or the model fails.
    """
    q, qd, u = (np.asarray(a, dtype=float).reshape(-1, 3) for a in (q, qd, applied))
    d = np.nan_to_num(np.asarray(injected, dtype=float).reshape(-1, 3), nan=0.0)
    b0 = np.asarray(b0, dtype=float).reshape(3)
    out = np.full(q.shape, np.nan)
    ok = np.all(np.isfinite(q) & np.isfinite(qd) & np.isfinite(u), axis=1)
    if use_fast:
        pv = kernels.pack_params(dynamics.params)
        acc = np.empty(3)
        tau = u + d
        for k in np.flatnonzero(ok):
            if kernels.truth_accel(q[k].copy(), qd[k].copy(), tau[k].copy(), pv, acc):
                out[k] = acc / b0 - u[k]
        return out
    for k in np.flatnonzero(ok):
        try:
            qdd = dynamics.forward_dynamics(q[k], qd[k], u[k] + d[k])
        except (DeltaSimError, np.linalg.LinAlgError):
            continue
        out[k] = qdd / b0 - u[k]
    return out


def estimate_lag_steps(
    estimate: np.ndarray, truth: np.ndarray, start: int, max_lag: int
) -> tuple[int, float, list[float]]:
    """The delay L in 0..max_lag steps minimising RMS(estimate[k] - truth[k - L]), k >= start.

    Returns (L*, the RMS at L* [N m], the RMS per joint at L*). The compared samples are
    k >= max(start, max_lag) for every L, so all candidates are judged on the same samples.
    """
    n = len(estimate)
    first = max(start, max_lag)
    if first >= n:
        return 0, math.nan, [math.nan] * 3
    best = (0, math.inf)
    for lag in range(max_lag + 1):
        diff = estimate[first:] - truth[first - lag : n - lag]
        value = finite_rms(diff)
        if value < best[1]:
            best = (lag, value)
    lag = best[0]
    diff = estimate[first:] - truth[first - lag : n - lag]
    return lag, best[1], [finite_rms(diff[:, i]) for i in range(3)]


def disturbance_metrics(
    t: np.ndarray,
    estimate: np.ndarray | None,
    injected: np.ndarray,
    total: np.ndarray | None,
    settle_s: float = 0.0,
    max_lag_s: float = 0.1,
) -> dict[str, Any]:
    """The numbers of the module docstring (NaN where an input is missing).

    Parameters
    ----------
    t : (n,)
        Sample times [s] (uniform step).
    estimate : (n, 3) or None
        z3 / b0 [N m].
    injected : (n, 3)
        d [N m].
    total : (n, 3) or None
        f_true / b0 [N m] (:func:`total_disturbance_torque`).
    settle_s : float
        Start of the window [s].
    max_lag_s : float
        Longest delay tried for the lag [s].
    """
    t = np.asarray(t, dtype=float)
    window = t >= settle_s - 1e-12
    nan3 = [math.nan] * 3
    d = np.asarray(injected, dtype=float)[window]
    out: dict[str, Any] = {k: math.nan for k in DISTURBANCE_KEYS}
    per: dict[str, list[float]] = {k: list(nan3) for k in DISTURBANCE_KEYS}
    out["disturbance_injected_rms_nm"] = finite_rms(d)
    per["disturbance_injected_rms_nm"] = [finite_rms(d[:, i]) for i in range(3)]
    if total is not None:
        f = np.asarray(total, dtype=float)[window]
        out["disturbance_total_rms_nm"] = finite_rms(f)
        per["disturbance_total_rms_nm"] = [finite_rms(f[:, i]) for i in range(3)]
    if estimate is not None and np.any(np.isfinite(estimate)):
        z = np.asarray(estimate, dtype=float)
        zw = z[window]
        diff = zw - d
        out["disturbance_estimate_vs_injected_rms_nm"] = finite_rms(diff)
        per["disturbance_estimate_vs_injected_rms_nm"] = [finite_rms(diff[:, i]) for i in range(3)]
        if total is not None:
            f_all = np.asarray(total, dtype=float)
            diff = zw - f_all[window]
            out["disturbance_estimate_vs_total_rms_nm"] = finite_rms(diff)
            out["disturbance_estimate_vs_total_max_nm"] = max_abs(diff)
            per["disturbance_estimate_vs_total_rms_nm"] = [finite_rms(diff[:, i]) for i in range(3)]
            per["disturbance_estimate_vs_total_max_nm"] = [max_abs(diff[:, i]) for i in range(3)]
            h = float(np.median(np.diff(t))) if len(t) > 1 else math.nan
            if math.isfinite(h) and h > 0.0:
                start = int(np.argmax(window)) if np.any(window) else len(t)
                lag, rms, rms_joint = estimate_lag_steps(z, f_all, start, int(round(max_lag_s / h)))
                out["disturbance_estimate_lag_ms"] = lag * h * 1e3
                out["disturbance_estimate_vs_total_lagged_rms_nm"] = rms
                per["disturbance_estimate_vs_total_lagged_rms_nm"] = rms_joint
    out["per_joint"] = {k: v for k, v in per.items() if k != "disturbance_estimate_lag_ms"}
    return out
