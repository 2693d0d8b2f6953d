"""Offline closed loop: the reference result that every ROS run must reproduce.

Discrete-time semantics (identical to the lockstep node graph, step k, t_k = k h):

    y_k   = Q(q(t_k) + n_k)                      measurement: seeded noise n_k, quantizer Q
    r_k   = reference.sample(t_k)                (q_ref, qd_ref, qdd_ref), each (3,)
    u_k,i = controller_i.update(y_k,i, r_k,i, h) one command per joint, from y_k and r_k only
    x(t_k+1) = plant.step(t_k, x(t_k), u_k-n)    u_k-n held over [t_k, t_k+1), RK4 substeps

with n = ``command_delay_steps`` (default 0, the lockstep graph): the command computed at t_k acts
over [t_k+n, t_k+n+1), the model of a link that delays every command by n samples; over the first
n periods the plant holds 0 N m, as the realtime plant does before a command has arrived. The
controllers are not told: LADRC's observer is fed the command it issued, as on the real link.

A scheduled parameter change of step k (``on_step(k)``, e.g. ``Ladrc.retune``, ``Plant.retune``)
is made before anything of step k is computed, as the nodes make it at their step boundary.

The controllers and the reference come in through small protocols (below), so this module never
imports delta_ladrc or delta_trajectory; the scripts compose them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from delta_ros.param_spec import brief_repr
from delta_sim.errors import ConfigError


class JointController(Protocol):
    """One joint's controller (delta_ladrc.Ladrc, delta_ladrc.Pid, or a stand-in)."""

    def reset(self, position_rad: float, command_nm: float = 0.0) -> None: ...

    def update(
        self,
        position_rad: float,
        ref_position_rad: float,
        ref_velocity_rad_s: float,
        ref_acceleration_rad_s2: float,
        dt_s: float,
    ) -> float: ...


class JointReferenceSampler(Protocol):
    """A reference: ``sample(t) -> (q, qd, qdd)``, arrays of shape (3,)."""

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


class PlantStepper(Protocol):
    """The plant: ``step(t, x, tau) -> x_next`` over one control period; ``disturbance``."""

    control_period_s: float

    def step(self, t: float, x: np.ndarray, tau_cmd: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class SensorModel:
    """Joint-angle sensor: additive Gaussian noise, then a uniform quantizer.

    Both default to off. The noise sequence depends only on ``seed``, so a run is repeatable and
    the plant node, which applies the same model, reproduces it exactly.
    """

    noise_std_rad: float = 0.0  # rad, >= 0; standard deviation of the additive noise
    quantization_rad: float = 0.0  # rad, >= 0; quantizer step (0: none)
    seed: int = 0  # seed of numpy's default_rng for the noise

    def __post_init__(self) -> None:
        for name in ("noise_std_rad", "quantization_rad"):
            value = getattr(self, name)
            try:  # math, not numpy: numpy refuses an integer beyond int64 with a TypeError
                ok = not isinstance(value, bool) and math.isfinite(value) and value >= 0.0
            except (TypeError, OverflowError):
                ok = False
            if not ok:
                raise ConfigError(
                    f"sensor.{name} must be a finite number >= 0 rad, got {brief_repr(value)}"
                )

    def make(self) -> Sensor:
        """A fresh sensor with its own random stream."""
        return Sensor(self)


class Sensor:
    """Stateful measurement of joint angles (one draw of 3 noise samples per step)."""

    def __init__(self, model: SensorModel) -> None:
        self.model = model
        self._rng = np.random.default_rng(model.seed)

    def measure(self, q: np.ndarray) -> np.ndarray:
        """Measured joint angles (rad, shape (3,)) for the true angles ``q``."""
        y = np.array(q, dtype=float)
        if self.model.noise_std_rad > 0.0:
            y = y + self._rng.normal(0.0, self.model.noise_std_rad, size=3)
        if self.model.quantization_rad > 0.0:
            y = np.round(y / self.model.quantization_rad) * self.model.quantization_rad
        return y


@dataclass
class ClosedLoopResult:
    """Time series of one run; row k belongs to t_k (n = number of steps + 1 for states).

    Shapes: ``t`` (n,), ``q``/``qd`` (n, 3) true joint state at t_k, ``measured`` (n, 3),
    ``q_ref``/``qd_ref``/``qdd_ref`` (n, 3), ``command`` (n, 3) torque computed at t_k (N m, the
    last row is the command of the final measurement, never applied), ``disturbance`` (n, 3)
    injected disturbance torque d(t_k), ``observer`` (n, 3, 3) (z1, z2, z3) per joint when the
    controllers expose ``observer_state``, else NaN.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    measured: np.ndarray
    q_ref: np.ndarray
    qd_ref: np.ndarray
    qdd_ref: np.ndarray
    command: np.ndarray
    disturbance: np.ndarray
    observer: np.ndarray
    faults: list[str] = field(default_factory=list)
    parameter_changes: list[dict] = field(default_factory=list)
    """Changes made during the run: {"step", "t_s", "node", "changes": {name: value}}, in order
    (filled by the caller that made them, delta_bringup.compose.run_offline)."""

    @property
    def joint_error(self) -> np.ndarray:
        """Reference minus true joint angle (rad), shape (n, 3)."""
        return self.q_ref - self.q


def run_closed_loop(
    plant: PlantStepper,
    controllers: Sequence[JointController],
    reference: JointReferenceSampler,
    duration_s: float,
    x0: np.ndarray | None = None,
    sensor: SensorModel | None = None,
    disturbance=None,
    on_step: Callable[[int], None] | None = None,
    command_delay_steps: int = 0,
) -> ClosedLoopResult:
    """Simulate the sampled-data loop for ``duration_s`` seconds.

    Parameters
    ----------
    plant : PlantStepper
        Provides ``control_period_s`` (h, s) and ``step(t, x, tau) -> x_next``.
    controllers : sequence of 3 JointController
        Joint i's controller gets measurement i and reference i.
    reference : JointReferenceSampler
        Sampled at t_k = k h.
    duration_s : float
        Simulated time (s); the loop runs ``round(duration_s / h)`` steps.
    x0 : array (6,), optional
        Initial [q, qd]; default: at rest on the reference at t = 0.
    sensor : SensorModel, optional
        Measurement noise and quantization (default: perfect sensor).
    disturbance : object with ``torque(t) -> (3,)``, optional
        Only recorded here (the plant applies its own); default: ``plant.disturbance`` if any,
        read at every step (a retuned plant's new disturbance is recorded from its step on).
    on_step : callable k -> None, optional
        Called at the start of step k, before the measurement: where scheduled parameter
        changes are made.
    command_delay_steps : int, optional
        n >= 0: the command of step k is applied over period k + n (0 N m before it).

    Returns
    -------
    ClosedLoopResult
    """
    if len(controllers) != 3:
        raise ConfigError(f"run_closed_loop needs 3 joint controllers, got {len(controllers)}")
    h = float(plant.control_period_s)
    steps = int(round(duration_s / h))
    if steps < 1:
        raise ConfigError(f"duration_s must cover at least one control period, got {duration_s}")
    delay = command_delay_steps
    if isinstance(delay, bool) or not isinstance(delay, int) or delay < 0:
        raise ConfigError(
            f"command_delay_steps must be an integer >= 0, got {brief_repr(command_delay_steps)}"
        )
    # commands in flight, oldest first: pending[0] is the one applied over the current period
    pending = [np.zeros(3) for _ in range(delay)]
    fixed_disturbance = disturbance
    sensor_state = (sensor or SensorModel()).make()

    if x0 is None:
        q0, _, _ = reference.sample(0.0)
        x = np.concatenate([np.asarray(q0, dtype=float), np.zeros(3)])
    else:
        x = np.array(x0, dtype=float)

    n = steps + 1
    out = {
        name: np.full((n, 3), np.nan)
        for name in ("q", "qd", "measured", "q_ref", "qd_ref", "qdd_ref", "command", "disturbance")
    }
    observer = np.full((n, 3, 3), np.nan)
    t_axis = np.arange(n) * h
    faults: list[str] = []

    for k in range(n):
        t = k * h
        if on_step is not None:
            on_step(k)
        y = sensor_state.measure(x[:3])
        q_ref, qd_ref, qdd_ref = reference.sample(t)
        if k == 0:
            for i, controller in enumerate(controllers):
                controller.reset(float(y[i]))
        tau = np.empty(3)
        for i, controller in enumerate(controllers):
            tau[i] = controller.update(
                float(y[i]), float(q_ref[i]), float(qd_ref[i]), float(qdd_ref[i]), h
            )
            fault = getattr(controller, "fault", None)
            if fault:
                faults.append(f"t={t:.4f} s joint{i + 1}: {fault}")
            state = getattr(controller, "observer_state", None)
            if state is not None:
                observer[k, i, :] = state
        out["q"][k], out["qd"][k] = x[:3], x[3:]
        out["measured"][k] = y
        out["q_ref"][k], out["qd_ref"][k], out["qdd_ref"][k] = q_ref, qd_ref, qdd_ref
        out["command"][k] = tau
        disturbance = (
            fixed_disturbance
            if fixed_disturbance is not None
            else getattr(plant, "disturbance", None)
        )
        out["disturbance"][k] = disturbance.torque(t) if disturbance is not None else 0.0
        if k < steps:
            pending.append(tau)
            x = plant.step(t, x, pending.pop(0))
            if not np.all(np.isfinite(x)):
                faults.append(f"t={t:.4f} s: plant state became non-finite; run stopped")
                break
    return ClosedLoopResult(t=t_axis, observer=observer, faults=faults, **out)
