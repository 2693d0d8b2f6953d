"""External disturbance torques d(t) injected at the joints.

The plant integrates M thetadd + C thetad + G + F = tau + d(t) (CONTRACTS.md sign), so a
positive d_i pushes joint i towards positive theta_i (arm down). Models, per joint i:

- :class:`NoDisturbance`:     d_i(t) = 0
- :class:`TriangleWave`:      d_i(t) = A_i tri(2 pi f t + phase_i),
  tri(x) = (2/pi) asin(sin x), a zero-mean triangle of peak 1 in phase with sin x
- :class:`StepDisturbance`:   d_i(t) = A_i for t >= t_0, else 0

Each model is a frozen dataclass with ``torque(t) -> (3,)``, a vectorised
``torque_many(ts) -> (n, 3)`` (numpy, the definition) and ``torque_table(t, offsets) -> (n, 3)``,
``torque_many(t + offsets)`` bit for bit from a compiled kernel (``delta_sim._fast``): the plant
reads d at the RK4 stage times of every step through it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from delta_ros.param_spec import brief_repr
from delta_sim import _fast
from delta_sim.errors import ConfigError

__all__ = [
    "Disturbance",
    "NoDisturbance",
    "TriangleWave",
    "StepDisturbance",
    "disturbance_from_config",
    "warm_up_kernels",
    "DISTURBANCE_TYPES",
]

PerJoint = float | Sequence[float]
_AT_T = np.zeros(1)  # the offsets of a table of one time, t itself


class Disturbance(Protocol):
    """Anything with ``torque(t) -> (3,)`` [N m]."""

    def torque(self, t: float) -> NDArray[np.float64]: ...


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )


def _as_float(value: Any) -> float:
    try:
        return float(value)
    except OverflowError:  # an integer beyond any float
        return math.nan


def _per_joint(value: Any, name: str) -> tuple[float, float, float]:
    # The shape is checked before numpy sees the value: np.asarray would walk (and allocate)
    # any nesting it is given, a YAML alias bomb included.
    if _is_number(value):
        items = [value] * 3
    elif (
        isinstance(value, (Sequence, np.ndarray))
        and not isinstance(value, (str, bytes))
        and len(value) in (1, 3)
        and all(_is_number(v) for v in value)
    ):
        items = list(value) * (3 // len(value))
    else:
        raise ConfigError(
            f"disturbance '{name}' must be a number or 3 numbers, got {brief_repr(value)}"
        )
    numbers = [_as_float(v) for v in items]
    if not all(math.isfinite(v) for v in numbers):
        raise ConfigError(f"disturbance '{name}' must be finite, got {brief_repr(value)}")
    return (numbers[0], numbers[1], numbers[2])


def _finite(value: Any, name: str, lower: float | None = None) -> float:
    if not _is_number(value):
        raise ConfigError(f"disturbance '{name}' must be a number, got {brief_repr(value)}")
    v = _as_float(value)
    if not math.isfinite(v) or (lower is not None and v < lower):
        rng = f"[{lower:g}, inf)" if lower is not None else "(-inf, inf)"
        raise ConfigError(f"disturbance '{name}' = {brief_repr(value)} is outside {rng}")
    return v


@dataclass(frozen=True)
class NoDisturbance:
    """d(t) = 0."""

    def torque(self, t: float) -> NDArray[np.float64]:
        """Zero torque [N m], shape (3,)."""
        return np.zeros(3)

    def torque_many(self, ts: ArrayLike) -> NDArray[np.float64]:
        """Zero torque [N m], shape (n, 3)."""
        return np.zeros((np.size(ts), 3))

    def torque_table(self, t: float, offsets: NDArray[np.float64]) -> NDArray[np.float64]:
        """Zero torque [N m] at t + ``offsets`` (n,) [s], shape (n, 3)."""
        return np.zeros((len(offsets), 3))


@dataclass(frozen=True)
class TriangleWave:
    """Zero-mean triangular wave per joint, d_i = A_i tri(2 pi f t + phase_i).

    Parameters
    ----------
    amplitude_nm : float or sequence of 3 floats
        Peak torque A_i [N m] (sign allowed), broadcast to the three joints.
    frequency_hz : float
        f [Hz], [0, inf).
    phase_rad : float or sequence of 3 floats, optional
        phase_i [rad]; 0 gives d_i(0) = 0 rising, like sin.
    """

    amplitude_nm: PerJoint
    frequency_hz: float
    phase_rad: PerJoint = 0.0
    _amp: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _phase: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _turns: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        amp = _per_joint(self.amplitude_nm, "amplitude_nm")
        phase = _per_joint(self.phase_rad, "phase_rad")
        object.__setattr__(self, "amplitude_nm", amp)
        object.__setattr__(self, "phase_rad", phase)
        object.__setattr__(self, "frequency_hz", _finite(self.frequency_hz, "frequency_hz", 0.0))
        object.__setattr__(self, "_amp", np.array(amp))
        object.__setattr__(self, "_phase", np.array(phase))
        object.__setattr__(self, "_turns", self._phase / (2.0 * math.pi))

    def torque_many(self, ts: ArrayLike) -> NDArray[np.float64]:
        """d at times ``ts`` [s], shape (n,) -> (n, 3) [N m]."""
        t = np.atleast_1d(np.asarray(ts, dtype=float))[:, None]
        # cycles since the rising zero crossing, shifted a quarter so the peak sits at 1/4
        x = self.frequency_hz * t + self._phase / (2.0 * math.pi) + 0.25
        frac = x - np.floor(x)
        return self._amp * (1.0 - 4.0 * np.abs(frac - 0.5))

    def torque_table(self, t: float, offsets: NDArray[np.float64]) -> NDArray[np.float64]:
        """d at t + ``offsets`` (n,) [s], shape (n, 3) [N m]: ``torque_many(t + offsets)``."""
        out = np.empty((len(offsets), 3))
        _fast.triangle_table(float(t), offsets, self.frequency_hz, self._turns, self._amp, out)
        return out

    def torque(self, t: float) -> NDArray[np.float64]:
        """d(t) [N m], shape (3,): ``torque_many(t)[0]``."""
        # t + 0.0 is t but for the sign of a zero, which the kernel's + 1/4 drops
        return self.torque_table(t, _AT_T)[0]


@dataclass(frozen=True)
class StepDisturbance:
    """Constant torque switched on at ``start_s``: d_i = A_i for t >= start_s, else 0.

    Parameters
    ----------
    amplitude_nm : float or sequence of 3 floats
        A_i [N m].
    start_s : float, optional
        t_0 [s], finite.
    """

    amplitude_nm: PerJoint
    start_s: float = 0.0
    _amp: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        amp = _per_joint(self.amplitude_nm, "amplitude_nm")
        object.__setattr__(self, "amplitude_nm", amp)
        object.__setattr__(self, "start_s", _finite(self.start_s, "start_s"))
        object.__setattr__(self, "_amp", np.array(amp))

    def torque_many(self, ts: ArrayLike) -> NDArray[np.float64]:
        """d at times ``ts`` [s], shape (n,) -> (n, 3) [N m]."""
        t = np.atleast_1d(np.asarray(ts, dtype=float))[:, None]
        return np.where(t >= self.start_s, self._amp, 0.0)

    def torque_table(self, t: float, offsets: NDArray[np.float64]) -> NDArray[np.float64]:
        """d at t + ``offsets`` (n,) [s], shape (n, 3) [N m]: ``torque_many(t + offsets)``."""
        out = np.empty((len(offsets), 3))
        _fast.step_table(float(t), offsets, self.start_s, self._amp, out)
        return out

    def torque(self, t: float) -> NDArray[np.float64]:
        """d(t) [N m], shape (3,)."""
        return self._amp.copy() if t >= self.start_s else np.zeros(3)


def warm_up_kernels() -> None:
    """Compile (or load from numba's cache) every model's ``torque_table`` kernel now, a few
    milliseconds each the first time in a process, rather than at the first step after a live
    change of the disturbance's type."""
    for model in (TriangleWave(0.0, 0.0), StepDisturbance(0.0)):
        model.torque_table(0.0, _AT_T)


DISTURBANCE_TYPES = ("none", "triangle", "step")
_KEYS = {"type", "amplitude_nm", "frequency_hz", "phase_rad", "start_s"}


def disturbance_from_config(
    config: Mapping[str, Any] | None,
) -> NoDisturbance | TriangleWave | StepDisturbance:
    """Build a disturbance from a mapping.

    Parameters
    ----------
    config : Mapping or None
        ``type``: "none" | "triangle" | "step" (default "none"); ``amplitude_nm`` (number or 3
        numbers; required for triangle and step), ``frequency_hz`` (required for triangle),
        ``phase_rad`` (triangle, default 0), ``start_s`` (step, default 0). Keys that do not
        apply to the chosen type are accepted and ignored (a node passes all of them); any
        other key is an error. ``None`` means no disturbance.

    Raises
    ------
    ConfigError
        Naming an unknown key or type, a missing key, or a bad value.
    """
    if config is None:
        return NoDisturbance()
    if not isinstance(config, Mapping):
        raise ConfigError(f"disturbance must be a mapping, got {type(config).__name__}")
    unknown = sorted((k for k in config if k not in _KEYS), key=repr)
    if unknown:
        raise ConfigError(
            f"unknown disturbance key {brief_repr(unknown[0])} "
            f"(accepted: {', '.join(sorted(_KEYS))})"
        )
    kind = config.get("type", "none")
    if not isinstance(kind, str) or kind not in DISTURBANCE_TYPES:
        raise ConfigError(
            f"disturbance 'type' must be one of {DISTURBANCE_TYPES}, got {brief_repr(kind)}"
        )

    def need(key: str) -> Any:
        if key not in config:
            raise ConfigError(f"disturbance of type '{kind}' needs key '{key}'")
        return config[key]

    if kind == "none":
        return NoDisturbance()
    if kind == "triangle":
        return TriangleWave(
            amplitude_nm=need("amplitude_nm"),
            frequency_hz=need("frequency_hz"),
            phase_rad=config.get("phase_rad", 0.0),
        )
    return StepDisturbance(amplitude_nm=need("amplitude_nm"), start_s=config.get("start_s", 0.0))
