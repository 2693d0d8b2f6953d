"""The Delta robot plant: truth dynamics integrated by fixed-step RK4 under a held torque.

State x = [theta (3) rad, thetad (3) rad/s], input u = tau (3) N m. The plant is::

    xdot = f(t, x, u) = [thetad, M(theta)^-1 (sat(u) + d(t) - C(theta, thetad) thetad
                                              - G(theta) - F(thetad))]

with the thin-rod truth model of :mod:`delta_sim.dynamics`, sat(u) = clip(u, -tau_max, tau_max)
(a non-finite command component applies zero torque) and d(t) the injected disturbance.
:meth:`Plant.step` holds sat(tau_cmd) over one control period [t, t + T) and takes ``substeps``
classical RK4 steps of h = T / substeps, reading d at the stage times t + k h / 2. It is pure:
the same (t, x, tau_cmd) always gives the same x_next; the object keeps no state that affects
the result. A configuration the model cannot evaluate (chains that cannot be assembled, a
singular A or M) makes ``step`` return an all-NaN state and sets ``last_error``; it never
raises inside the loop.

``step`` runs the numba kernel :func:`delta_sim._fast.rk4_step`; ``use_fast=False`` runs the
same scheme on the numpy reference model (slow; for cross-checks).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from delta_sim import _fast
from delta_sim.disturbance import NoDisturbance, warm_up_kernels
from delta_sim.dynamics import TruthDynamics
from delta_sim.errors import ConfigError, DeltaSimError
from delta_sim.params import RobotParams

__all__ = ["Plant"]


def _contiguous(a: ArrayLike, n: int) -> NDArray[np.float64]:
    """``a`` as a C-contiguous float64 array of shape (n,): itself when it is one already."""
    if type(a) is np.ndarray and a.dtype == np.float64 and a.shape == (n,) and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(np.asarray(a, dtype=float).reshape(n))


class Plant:
    """Fixed-step RK4 simulator of the Delta robot's truth model.

    Parameters
    ----------
    params : RobotParams
        Robot parameters of the simulated (true) robot.
    control_period_s : float, optional
        T [s], (0, 1]: the torque is held over one period (default 1e-3).
    substeps : int, optional
        RK4 steps per period, >= 1 (default 5).
    disturbance : object with ``torque(t) -> (3,)``, optional
        Injected d(t) [N m]; ``torque_table(t, offsets) -> (n, 3)`` (d at t + offsets) or else
        ``torque_many(ts) -> (n, 3)`` is used when present. Default none.
    use_fast : bool, optional
        Integrate with the compiled kernel (default) or the numpy reference model.

    Raises
    ------
    ConfigError
        If ``control_period_s`` or ``substeps`` is out of range.
    """

    def __init__(
        self,
        params: RobotParams,
        control_period_s: float = 1e-3,
        substeps: int = 5,
        disturbance: Any = None,
        use_fast: bool = True,
    ) -> None:
        if not (isinstance(control_period_s, (int, float)) and 0.0 < control_period_s <= 1.0):
            raise ConfigError(
                f"plant 'control_period_s' must be in (0, 1] s, got {control_period_s!r}"
            )
        if (
            isinstance(substeps, bool)
            or not isinstance(substeps, (int, np.integer))
            or substeps < 1
        ):
            raise ConfigError(f"plant 'substeps' must be an integer >= 1, got {substeps!r}")
        self.params = params
        self.control_period_s = float(control_period_s)
        self.substeps = int(substeps)
        self.disturbance = disturbance if disturbance is not None else NoDisturbance()
        self.use_fast = bool(use_fast)
        self.torque_limit_nm = params.torque_limit_nm
        self.dynamics = TruthDynamics(params)
        self.last_error: str | None = None
        self._pv = _fast.pack_params(params)
        self._pv_cache: dict[int, tuple[RobotParams, NDArray[np.float64], TruthDynamics]] = {}
        self._half_steps = np.arange(2 * self.substeps + 1) * (
            0.5 * self.control_period_s / self.substeps
        )
        self._zero_dist = np.zeros((2 * self.substeps + 1, 3))
        self._use_disturbance(self.disturbance)
        if self.use_fast:
            warm_up_kernels()  # a live change of the disturbance does not compile mid-run

    def _use_disturbance(self, disturbance: Any) -> None:
        self._no_dist = isinstance(disturbance, NoDisturbance)
        # the reference (use_fast=False) reads the numpy definition, torque_many
        self._dist_table = getattr(disturbance, "torque_table", None) if self.use_fast else None

    def retune(self, params: RobotParams | None = None, disturbance: Any = None) -> None:
        """Use other robot parameters (e.g. another payload) and/or another disturbance from
        the next :meth:`step` on; the period and the substeps stay. The plant holds no state
        of the run, so afterwards it is exactly a plant built with these arguments (the caller
        keeps the robot's state x). None leaves that part as it is; to switch the disturbance
        off, pass :class:`~delta_sim.disturbance.NoDisturbance`.

        Raises
        ------
        TypeError
            ``params`` is not a RobotParams; nothing is changed then.
        """
        if params is not None:
            if not isinstance(params, RobotParams):
                raise TypeError(f"params must be a RobotParams, got {type(params).__name__}")
            pv = _fast.pack_params(params)
            dynamics = TruthDynamics(params)
            self.params = params
            self.torque_limit_nm = params.torque_limit_nm
            self.dynamics = dynamics
            self._pv = pv
            self._pv_cache = {}
        if disturbance is not None:
            self.disturbance = disturbance
            self._use_disturbance(disturbance)

    # ------------------------------------------------------------------------------------
    def saturate(self, tau: ArrayLike) -> NDArray[np.float64]:
        """Applied torque sat(tau) [N m], shape (3,): clipped to the limit, non-finite -> 0."""
        lim = self.torque_limit_nm
        out = []
        # floats, not numpy ufuncs on 3 elements: the same values (the limit is > 0)
        for v in np.asarray(tau, dtype=float).reshape(3).tolist():
            if not math.isfinite(v):
                v = 0.0
            elif v > lim:
                v = lim
            elif v < -lim:
                v = -lim
            out.append(v)
        return np.array(out)

    def stage_times(self, t: float) -> NDArray[np.float64]:
        """Times t + k h / 2, k = 0..2 substeps [s], at which ``step`` reads d."""
        return t + self._half_steps

    def disturbance_table(self, t: float) -> NDArray[np.float64]:
        """d at :meth:`stage_times` [N m], shape (2 substeps + 1, 3)."""
        if self._no_dist:
            return self._zero_dist
        if self._dist_table is not None:
            return np.ascontiguousarray(self._dist_table(t, self._half_steps), dtype=float)
        ts = self.stage_times(t)
        many = getattr(self.disturbance, "torque_many", None)
        if many is not None:
            table = np.asarray(many(ts), dtype=float)
        else:
            table = np.array(
                [np.asarray(self.disturbance.torque(float(s)), dtype=float) for s in ts]
            )
        return np.ascontiguousarray(table.reshape(len(ts), 3))

    def _model_for(self, params: RobotParams | None) -> tuple[NDArray[np.float64], TruthDynamics]:
        if params is None or params is self.params:
            return self._pv, self.dynamics
        if not isinstance(params, RobotParams):
            raise TypeError(f"params must be a RobotParams or None, got {type(params).__name__}")
        hit = self._pv_cache.get(id(params))
        if hit is None or hit[0] is not params:
            hit = (params, _fast.pack_params(params), TruthDynamics(params))
            self._pv_cache = {id(params): hit}
        return hit[1], hit[2]

    def f(
        self, t: float, x: ArrayLike, u: ArrayLike, params: RobotParams | None = None
    ) -> NDArray[np.float64]:
        """State derivative xdot = f(t, x, u, params), shape (6,).

        Parameters
        ----------
        t : float
            Time [s] (for d(t)).
        x : array_like, shape (6,)
            [theta rad, thetad rad/s].
        u : array_like, shape (3,)
            Commanded torque [N m]; saturated as in :meth:`step`.
        params : RobotParams, optional
            Use these robot parameters instead of the plant's (torque limit stays the plant's).

        Returns
        -------
        ndarray, shape (6,)
            [thetad, thetadd]; all NaN where the model cannot be evaluated.
        """
        xv = np.asarray(x, dtype=float).reshape(6)
        tq = self.saturate(u) + np.asarray(self.disturbance.torque(float(t)), dtype=float)
        pv, dyn = self._model_for(params)
        if self.use_fast:
            acc = np.empty(3)
            ok = _fast.truth_accel(xv[:3].copy(), xv[3:].copy(), tq, pv, acc)
            if not ok:
                acc[:] = np.nan
        else:
            try:
                acc = dyn.forward_dynamics(xv[:3], xv[3:], tq)
            except (DeltaSimError, np.linalg.LinAlgError):
                acc = np.full(3, np.nan)
        return np.concatenate([xv[3:], acc])

    def step(self, t: float, x: ArrayLike, tau_cmd: ArrayLike) -> NDArray[np.float64]:
        """Advance one control period under the held, saturated torque.

        Parameters
        ----------
        t : float
            Start of the period t_k [s].
        x : array_like, shape (6,)
            State at t_k: [theta rad, thetad rad/s].
        tau_cmd : array_like, shape (3,)
            Commanded torque [N m], held over [t_k, t_k + T).

        Returns
        -------
        ndarray, shape (6,)
            State at t_k + T; all NaN (and ``last_error`` set) if the integration failed.
        """
        xv = _contiguous(x, 6)
        dist = self.disturbance_table(float(t))
        if self.use_fast:
            out = np.empty(6)
            tau = _contiguous(tau_cmd, 3)
            # the kernel saturates (same rule as saturate()) to save a numpy round trip
            ok = _fast.rk4_step(xv, tau, dist, self.control_period_s, self.substeps, self._pv, out)
        else:
            out, ok = self._step_reference(xv, self.saturate(tau_cmd), dist)
        if ok:
            self.last_error = None
        else:
            self.last_error = self._diagnose(t, xv)
            out = np.full(6, np.nan)
        return out

    def _step_reference(self, x, tau, dist):
        dyn = self.dynamics
        h = self.control_period_s / self.substeps

        def deriv(y, d):
            acc = dyn.forward_dynamics(y[:3], y[3:], tau + d)
            return np.concatenate([y[3:], acc])

        y = x.copy()
        try:
            for j in range(self.substeps):
                k1 = deriv(y, dist[2 * j])
                k2 = deriv(y + 0.5 * h * k1, dist[2 * j + 1])
                k3 = deriv(y + 0.5 * h * k2, dist[2 * j + 1])
                k4 = deriv(y + h * k3, dist[2 * j + 2])
                y = y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        except (DeltaSimError, np.linalg.LinAlgError):
            return y, False
        return y, bool(np.all(np.isfinite(y)))

    def _diagnose(self, t: float, x: NDArray[np.float64]) -> str:
        where = f"step from t = {t:.6f} s, theta = {np.round(x[:3], 6).tolist()} rad"
        if not np.all(np.isfinite(x)):
            return f"{where}: the state is not finite"
        try:
            meas = self.dynamics.kin.singularity_measures(x[:3])
        except DeltaSimError as exc:
            return f"{where}: {exc}"
        return (
            f"{where}: the model could not be evaluated during the period "
            f"(cond(A) = {meas.condition_a:.3g}, transmission = {meas.transmission:.3g} at the "
            f"start; the state left the assembly region or hit a singularity)"
        )

    def energy(self, x: ArrayLike) -> float:
        """Total mechanical energy T + V [J] of state ``x`` (6,) under the truth model."""
        xv = np.asarray(x, dtype=float).reshape(6)
        return self.dynamics.energy(xv[:3], xv[3:])
