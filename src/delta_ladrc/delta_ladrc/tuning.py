"""Stability and robustness analysis of the LADRC (and PID) joint loop.

Plant: P(s) = k0 / (s^2 + a1 s + a2) (paper eq. 16), input torque in N m, output angle in rad.
LADRC designed with b0 (w_c, w_o bandwidths); g = k0 / b0 is the true-to-nominal gain ratio.

Continuous analysis (the continuous design: kp = w_c^2, kd = 2 w_c, beta = 3 w_o, 3 w_o^2,
w_o^3):

- characteristic polynomial, paper eq. 18::

    D(s) = b0 s^5 + b0 (beta1 + kd + a1) s^4
         + b0 (beta2 + kp + kd beta1 + a1 (beta1 + kd) + a2) s^3
         + [b0 a1 (beta2 + kp + kd beta1) + b0 a2 (beta1 + kd)
            + k0 (kp beta1 + kd beta2 + beta3)] s^2
         + [b0 a2 (beta2 + kp + kd beta1) + k0 (kp beta2 + kd beta3)] s + k0 kp beta3

  and its bandwidth form (docs/model.md 5; with g = 1, a1 = a2 = 0 it is (s + w_c)^2 (s + w_o)^3);
- the Routh array (paper eq. 20) with zero first-column entries replaced by a small epsilon and
  all-zero rows by the derivative of the auxiliary polynomial; stable iff every first-column
  entry is strictly positive (any zero means roots on the imaginary axis or to its right);
- the equivalent two-degree-of-freedom loop, feedback part::

    C(s) = [(b1 kp + b2 kd + b3) s^2 + (b2 kp + b3 kd) s + b3 kp]
           / [b0 s (s^2 + (b1 + kd) s + b1 kd + b2 + kp)]

  loop gain L = C P, crossover, phase margin, upper and lower gain margins (the double-integrator
  loop is conditionally stable: L ~ 1/s^3 at both ends), peak sensitivity Ms = max |1/(1 + L)|.

Discrete analysis (the implementation at sample time h): ZOH plant x(k+1) = Phi x(k) + Gamma
u(k - d), the current-form ESO z(k) = M z(k-1) + N u(k-1) + L y(k) (fed the command it issued,
it does not know about the delay d) and u(k) = -(kp z1 + kd z2 + z3) / b0 with the discrete or
quasi-continuous gains; closed-loop state [x(k), z(k-1), u(k-1), ..., u(k-max(d,1))]. For the
nominal loop without delay its eigenvalues are exactly {z_c, z_c, beta, beta, beta, 0}.

Sampled-loop predictions the offline studies test against simulation (delta_studies):
``linear_noise_torque_rms``, the torque RMS white measurement noise of std sigma causes,
sigma sqrt(sum_k h_k^2) with h the impulse response from the measurement to u of the loop above
(d = 0, zero reference, no limits); ``predict_stability``, the verdict of the sampled and the
continuous stable g intervals (``b0_mismatch_range``) on an interval [g_min, g_max] of g.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from delta_ladrc.errors import ConfigError
from delta_ladrc.eso import observer_update_matrices
from delta_ladrc.ladrc import GAINS_MODES, controller_gains

__all__ = [
    "linear_noise_torque_rms",
    "predict_stability",
    'RouthResult',
    'LoopMargins',
    'GainRange',
    'LadrcAnalysis',
    'continuous_eso_gains',
    'ladrc_characteristic_polynomial',
    'bandwidth_characteristic_polynomial',
    'routh_array',
    'equivalent_feedback',
    'plant_transfer_function',
    'loop_transfer_function',
    'loop_margins',
    'zoh_plant',
    'ladrc_discrete_closed_loop',
    'spectral_radius',
    'stable_gain_range',
    'b0_mismatch_range',
    'pid_characteristic_polynomial',
    'pid_discrete_closed_loop',
    'nominal_loop_radius',
    'delay_margin',
    'nominal_delay_margin',
    'simulate_joint_loop',
    'analyse_ladrc',
]


def _positive(name: str, value: float, unit: str) -> float:
    v = float(value)
    if not math.isfinite(v) or v <= 0.0:
        raise ConfigError(f'{name} must be finite and > 0 ({unit}), got {value!r}')
    return v


def _finite(name: str, value: float, unit: str) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise ConfigError(f'{name} must be finite ({unit}), got {value!r}')
    return v


# --------------------------------------------------------------------------- polynomials


def continuous_eso_gains(observer_bandwidth_rad_s: float) -> tuple[float, float, float]:
    """(beta1, beta2, beta3) = (3 w_o, 3 w_o^2, w_o^3) of the continuous ESO, poles at -w_o."""
    w_o = _positive('observer_bandwidth_rad_s', observer_bandwidth_rad_s, 'rad/s')
    return 3.0 * w_o, 3.0 * w_o * w_o, w_o**3


def ladrc_characteristic_polynomial(
    kp: float,
    kd: float,
    beta1: float,
    beta2: float,
    beta3: float,
    b0: float,
    k0: float,
    a1: float = 0.0,
    a2: float = 0.0,
) -> np.ndarray:
    """Closed-loop characteristic polynomial D(s) of the paper's eq. 18 (leading coefficient b0).

    Parameters
    ----------
    kp, kd : float
        Law gains (1/s^2, 1/s).
    beta1, beta2, beta3 : float
        Continuous ESO gains (1/s, 1/s^2, 1/s^3).
    b0 : float
        Design input gain, rad/s^2 per N m.
    k0, a1, a2 : float
        Plant k0 / (s^2 + a1 s + a2).

    Returns
    -------
    ndarray, shape (6,)
        Coefficients of s^5 ... s^0.
    """
    b1, b2, b3 = beta1, beta2, beta3
    return np.array(
        [
            b0,
            b0 * (b1 + kd + a1),
            b0 * (b2 + kp + kd * b1 + a1 * (b1 + kd) + a2),
            b0 * a1 * (b2 + kp + kd * b1) + b0 * a2 * (b1 + kd) + k0 * (kp * b1 + kd * b2 + b3),
            b0 * a2 * (b2 + kp + kd * b1) + k0 * (kp * b2 + kd * b3),
            k0 * kp * b3,
        ],
        dtype=float,
    )


def bandwidth_characteristic_polynomial(
    controller_bandwidth_rad_s: float,
    observer_bandwidth_rad_s: float,
    gain_ratio: float,
    a1: float = 0.0,
    a2: float = 0.0,
) -> np.ndarray:
    """Monic D(s) / b0 written out in the bandwidth parameterisation (docs/model.md 5).

    Parameters
    ----------
    controller_bandwidth_rad_s, observer_bandwidth_rad_s : float
        w_c, w_o in rad/s.
    gain_ratio : float
        g = k0 / b0 (dimensionless).
    a1, a2 : float
        Plant denominator s^2 + a1 s + a2 (1/s, 1/s^2).

    Returns
    -------
    ndarray, shape (6,)
    """
    wc, wo, g = (
        float(controller_bandwidth_rad_s),
        float(observer_bandwidth_rad_s),
        float(gain_ratio),
    )
    q = wc * wc + 6.0 * wc * wo + 3.0 * wo * wo
    p = 2.0 * wc + 3.0 * wo
    return np.array(
        [
            1.0,
            a1 + p,
            a2 + a1 * p + q,
            a1 * q + a2 * p + g * (3.0 * wc * wc * wo + 6.0 * wc * wo * wo + wo**3),
            a2 * q + g * (3.0 * wc * wc * wo * wo + 2.0 * wc * wo**3),
            g * wc * wc * wo**3,
        ]
    )


def pid_characteristic_polynomial(
    kp_nm_rad: float,
    ki_nm_rad_s: float,
    kd_nm_s_rad: float,
    derivative_filter_time_s: float,
    k0: float,
    a1: float = 0.0,
    a2: float = 0.0,
) -> np.ndarray:
    """Closed-loop polynomial of P = k0/(s^2 + a1 s + a2) with kp + ki/s + kd s/(Tf s + 1).

    s (Tf s + 1)(s^2 + a1 s + a2) + k0 [(kp s + ki)(Tf s + 1) + kd s^2]; degree 4 for Tf > 0,
    3 for Tf = 0 (leading zeros stripped). Where the derivative acts (error or measurement)
    changes the zeros, not this polynomial.
    """
    tf = float(derivative_filter_time_s)
    plant = np.array([1.0, a1, a2])
    left = np.polymul(np.polymul([1.0, 0.0], [tf, 1.0]), plant)
    right = k0 * np.polyadd(
        np.polymul([kp_nm_rad, ki_nm_rad_s], [tf, 1.0]), [kd_nm_s_rad, 0.0, 0.0]
    )
    return np.trim_zeros(np.polyadd(left, right), 'f')


# --------------------------------------------------------------------------- Routh


@dataclass(frozen=True)
class RouthResult:
    """Routh array of a polynomial and its verdict.

    Attributes
    ----------
    coefficients : ndarray, shape (n+1,)
        The polynomial, highest power first, leading coefficient made positive.
    table : ndarray, shape (n+1, n//2 + 1)
        Rows s^n ... s^0 (epsilon and auxiliary-polynomial substitutions included).
    first_column : ndarray, shape (n+1,)
    stable : bool
        True iff all roots lie strictly in the left half plane.
    rhp_roots : int
        Sign changes of the first column = roots in the open right half plane.
    zero_first_column : bool
        A zero first-column entry was replaced by epsilon (not asymptotically stable).
    zero_row : bool
        An all-zero row was replaced by the derivative of its auxiliary polynomial (roots
        symmetric about the origin, e.g. on the imaginary axis).
    """

    coefficients: np.ndarray
    table: np.ndarray
    first_column: np.ndarray
    stable: bool
    rhp_roots: int
    zero_first_column: bool
    zero_row: bool

    def format(self, precision: int = 6) -> str:
        """The table as text, one row per power of s."""
        n = self.table.shape[0] - 1
        lines = []
        for i, row in enumerate(self.table):
            ncols = (n - i) // 2 + 1
            cells = ' '.join(f'{v: .{precision}g}'.rjust(precision + 8) for v in row[:ncols])
            lines.append(f's^{n - i}:'.ljust(6) + cells)
        return '\n'.join(lines)


def routh_array(coefficients: Sequence[float], rtol: float = 1e-10) -> RouthResult:
    """Routh array and verdict of a real polynomial (highest power first).

    Parameters
    ----------
    coefficients : sequence of float
        Polynomial coefficients, highest power first; leading zeros are dropped.
    rtol : float
        An entry a d - b c is taken as exactly zero when
        |a d - b c| <= rtol (|a d| + |b c|) (cancellation at round-off level).

    Returns
    -------
    RouthResult
    """
    c = np.trim_zeros(np.asarray(coefficients, dtype=float).ravel(), 'f')
    if c.size == 0 or not np.all(np.isfinite(c)):
        raise ConfigError(f'coefficients must be finite and not all zero, got {coefficients!r}')
    if c[0] < 0:
        c = -c
    n = c.size - 1
    m = n // 2 + 1
    table = np.zeros((n + 1, m))
    table[0, : len(c[0::2])] = c[0::2]
    if n >= 1:
        table[1, : len(c[1::2])] = c[1::2]
    zero_first = False
    zero_row = False

    def fix_row(i: int) -> None:
        nonlocal zero_first, zero_row
        row = table[i]
        if i >= 1 and not np.any(row):
            # all-zero row: derivative of the auxiliary polynomial of the row above
            zero_row = True
            p = n - (i - 1)
            above = table[i - 1]
            for j in range(m):
                table[i, j] = above[j] * (p - 2 * j) if p - 2 * j > 0 else 0.0
            row = table[i]
        if row[0] == 0.0:
            zero_first = True
            scale = np.max(np.abs(table[max(i - 1, 0)])) or 1.0
            table[i, 0] = 1e-9 * scale

    if n >= 1:
        fix_row(1)
    for i in range(2, n + 1):
        a = table[i - 1, 0]
        for j in range(m - 1):
            t1 = a * table[i - 2, j + 1]
            t2 = table[i - 2, 0] * table[i - 1, j + 1]
            num = t1 - t2
            if abs(num) <= rtol * (abs(t1) + abs(t2)):
                num = 0.0
            table[i, j] = num / a
        fix_row(i)
    first = table[:, 0].copy()
    signs = np.sign(first)
    changes = int(np.sum(signs[1:] != signs[:-1]))
    stable = bool(not zero_first and not zero_row and np.all(first > 0))
    return RouthResult(
        coefficients=c,
        table=table,
        first_column=first,
        stable=stable,
        rhp_roots=changes,
        zero_first_column=zero_first,
        zero_row=zero_row,
    )


# --------------------------------------------------------------------------- loop shapes


def equivalent_feedback(
    kp: float, kd: float, beta1: float, beta2: float, beta3: float, b0: float
) -> tuple[np.ndarray, np.ndarray]:
    """Feedback part C(s) of the LADRC as a two-degree-of-freedom loop, (num, den) in s.

    u = C_r(s) r - C(s) y; C has an integrator and relative degree 1.
    """
    num = np.array([beta1 * kp + beta2 * kd + beta3, beta2 * kp + beta3 * kd, beta3 * kp])
    den = b0 * np.array([1.0, beta1 + kd, beta1 * kd + beta2 + kp, 0.0])
    return num, den


def plant_transfer_function(
    k0: float, a1: float = 0.0, a2: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """P(s) = k0 / (s^2 + a1 s + a2) as (num, den)."""
    return np.array([float(k0)]), np.array([1.0, float(a1), float(a2)])


def loop_transfer_function(
    controller_bandwidth_rad_s: float,
    observer_bandwidth_rad_s: float,
    b0: float,
    k0: float,
    a1: float = 0.0,
    a2: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Loop gain L(s) = C(s) P(s) of the continuous bandwidth design, (num, den)."""
    wc = _positive('controller_bandwidth_rad_s', controller_bandwidth_rad_s, 'rad/s')
    b1, b2, b3 = continuous_eso_gains(observer_bandwidth_rad_s)
    cn, cd = equivalent_feedback(wc * wc, 2.0 * wc, b1, b2, b3, _positive('b0', b0, '1/(kg m^2)'))
    pn, pd = plant_transfer_function(k0, a1, a2)
    return np.polymul(cn, pn), np.polymul(cd, pd)


@dataclass(frozen=True)
class LoopMargins:
    """Classical margins of a loop gain L(jw).

    Gain margins are factors k on L (the stable range of k is (lower, upper) when the nominal
    loop is stable): ``upper_gain_margin`` > 1 (inf if the Nyquist plot never crosses the
    negative real axis inside the unit circle), ``lower_gain_margin`` < 1 (0 if none).
    """

    crossover_rad_s: float  # gain crossover with the smallest phase margin, rad/s
    phase_margin_deg: float  # 180 + arg L at that crossover, wrapped to (-180, 180]
    crossovers_rad_s: tuple[float, ...]
    upper_gain_margin: float
    upper_gain_margin_rad_s: float
    lower_gain_margin: float
    lower_gain_margin_rad_s: float
    peak_sensitivity: float  # Ms = max |1/(1 + L)|
    peak_sensitivity_rad_s: float

    @property
    def upper_gain_margin_db(self) -> float:
        return 20.0 * math.log10(self.upper_gain_margin)

    @property
    def lower_gain_margin_db(self) -> float:
        return (
            20.0 * math.log10(self.lower_gain_margin) if self.lower_gain_margin > 0 else -math.inf
        )


def _frequency_range(num: np.ndarray, den: np.ndarray) -> tuple[float, float]:
    mags = (
        np.abs(np.concatenate([np.roots(num), np.roots(den)]))
        if (len(num) > 1 or len(den) > 1)
        else np.array([])
    )
    mags = mags[mags > 1e-12]
    if mags.size == 0:
        return 1e-3, 1e3
    return float(mags.min()) * 1e-3, float(mags.max()) * 1e3


def loop_margins(
    num: Sequence[float],
    den: Sequence[float],
    w_min_rad_s: float | None = None,
    w_max_rad_s: float | None = None,
    points: int = 20000,
) -> LoopMargins:
    """Crossover, phase margin, upper and lower gain margins and Ms of L = num/den.

    Parameters
    ----------
    num, den : sequence of float
        L(s) coefficients, highest power first.
    w_min_rad_s, w_max_rad_s : float, optional
        Frequency range searched; default three decades beyond the pole/zero magnitudes.
    points : int
        Log-spaced grid points; crossings found on the grid are refined with Brent's method.
    """
    from scipy.optimize import brentq, minimize_scalar  # here: a node need not load scipy

    num = np.asarray(num, dtype=float)
    den = np.asarray(den, dtype=float)
    lo, hi = _frequency_range(num, den)
    lo = w_min_rad_s or lo
    hi = w_max_rad_s or hi
    w = np.logspace(math.log10(lo), math.log10(hi), points)

    def lval(x: float) -> complex:
        s = 1j * x
        return complex(np.polyval(num, s) / np.polyval(den, s))

    lw = np.polyval(num, 1j * w) / np.polyval(den, 1j * w)
    logmag = np.log(np.abs(lw))
    crossovers = []
    for i in np.nonzero(np.sign(logmag[1:]) != np.sign(logmag[:-1]))[0]:
        crossovers.append(
            brentq(lambda x: math.log(abs(lval(x))), w[i], w[i + 1], xtol=1e-14, rtol=1e-13)
        )
    pms = [((180.0 + math.degrees(np.angle(lval(x)))) + 180.0) % 360.0 - 180.0 for x in crossovers]
    if pms:
        k = int(np.argmin(pms))
        w_c, pm = crossovers[k], pms[k]
    else:
        w_c, pm = math.nan, math.inf
    upper, w_up, lower, w_low = math.inf, math.nan, 0.0, math.nan
    im = lw.imag
    for i in np.nonzero(np.sign(im[1:]) != np.sign(im[:-1]))[0]:
        x = brentq(lambda x: lval(x).imag, w[i], w[i + 1], xtol=1e-14, rtol=1e-13)
        val = lval(x)
        if val.real >= 0:
            continue
        k_gain = 1.0 / abs(val)
        if k_gain > 1.0 and k_gain < upper:
            upper, w_up = k_gain, x
        elif k_gain < 1.0 and k_gain > lower:
            lower, w_low = k_gain, x
    sens = np.abs(1.0 / (1.0 + lw))
    i = int(np.argmax(sens))
    a, b = math.log(w[max(i - 1, 0)]), math.log(w[min(i + 1, len(w) - 1)])
    res = minimize_scalar(
        lambda lx: -abs(1.0 / (1.0 + lval(math.exp(lx)))),
        bounds=(a, b),
        method='bounded',
        options={'xatol': 1e-12},
    )
    ms, w_ms = (-res.fun, math.exp(res.x)) if -res.fun >= sens[i] else (sens[i], w[i])
    return LoopMargins(
        crossover_rad_s=w_c,
        phase_margin_deg=pm,
        crossovers_rad_s=tuple(crossovers),
        upper_gain_margin=upper,
        upper_gain_margin_rad_s=w_up,
        lower_gain_margin=lower,
        lower_gain_margin_rad_s=w_low,
        peak_sensitivity=float(ms),
        peak_sensitivity_rad_s=float(w_ms),
    )


# --------------------------------------------------------------------------- discrete loop


def zoh_plant(
    k0: float, a1: float, a2: float, sample_time_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """ZOH discretisation of xdot = [[0, 1], [-a2, -a1]] x + [0, k0] u, x = [y, ydot].

    Returns
    -------
    Phi : ndarray, shape (2, 2)
    Gamma : ndarray, shape (2,)
    """
    h = _positive('sample_time_s', sample_time_s, 's')
    aug = np.zeros((3, 3))
    aug[0, 1] = 1.0
    aug[1, 0] = -float(a2)
    aug[1, 1] = -float(a1)
    aug[1, 2] = float(k0)
    e = _expm(aug * h)
    return e[:2, :2], e[:2, 2]


def _expm(m: np.ndarray) -> np.ndarray:
    """Matrix exponential of a small matrix: scaling and squaring with an 18-term Taylor series.

    (scipy.linalg.expm costs ~30 ms per 3x3 call here; this is ~50 us and agrees to round-off,
    which the tests check.)
    """
    norm = float(np.max(np.sum(np.abs(m), axis=1)))
    squarings = max(0, int(math.ceil(math.log2(norm / 0.25)))) if norm > 0.25 else 0
    a = m / (2.0**squarings)
    result = np.eye(m.shape[0])
    term = np.eye(m.shape[0])
    for k in range(1, 19):
        term = term @ a / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


def ladrc_discrete_closed_loop(
    controller_bandwidth_rad_s: float,
    observer_bandwidth_rad_s: float,
    b0: float,
    k0: float,
    a1: float,
    a2: float,
    sample_time_s: float,
    gains: str = 'discrete',
    delay_samples: int = 0,
) -> np.ndarray:
    """Closed-loop transition matrix of the sampled LADRC loop (zero reference, no limits).

    Parameters
    ----------
    controller_bandwidth_rad_s, observer_bandwidth_rad_s : float
        w_c, w_o in rad/s.
    b0 : float
        Design input gain (rad/s^2 per N m).
    k0, a1, a2 : float
        Plant k0 / (s^2 + a1 s + a2).
    sample_time_s : float
        h in s.
    gains : {'discrete', 'quasi_continuous'}
    delay_samples : int
        Input delay d >= 0 in samples: the command computed at t(k) acts over [t(k+d), t(k+d+1)).

    Returns
    -------
    ndarray, shape (5 + max(d, 1), 5 + max(d, 1))
        Acting on [y, ydot, z1, z2, z3 (of the previous step), u(k-1), ..., u(k-max(d,1))].
    """
    if gains not in GAINS_MODES:
        raise ConfigError(f'gains must be one of {GAINS_MODES}, got {gains!r}')
    d = int(delay_samples)
    if d < 0 or d != delay_samples:
        raise ConfigError(f'delay_samples must be an integer >= 0, got {delay_samples!r}')
    h = _positive('sample_time_s', sample_time_s, 's')
    kp, kd = controller_gains(
        _positive('controller_bandwidth_rad_s', controller_bandwidth_rad_s, 'rad/s'), h, gains
    )
    observer = observer_update_matrices(observer_bandwidth_rad_s, b0, h)
    phi, gam = zoh_plant(k0, a1, a2, h)
    return _closed_loop_matrix(kp, kd, observer, b0, phi, gam, d)


def _closed_loop_matrix(
    kp: float,
    kd: float,
    observer: tuple[np.ndarray, np.ndarray, np.ndarray],
    b0: float,
    phi: np.ndarray,
    gam: np.ndarray,
    d: int,
) -> np.ndarray:
    m_obs, n_obs, l_obs = observer
    nu = max(d, 1)
    n = 5 + nu
    a = np.zeros((n, n))
    k_law = np.array([kp, kd, 1.0]) / b0
    # z(k) = M z(k-1) + N u(k-1) + L C x(k), C = [1, 0]
    zrow = np.zeros((3, n))
    zrow[:, 2:5] = m_obs
    zrow[:, 5] = n_obs
    zrow[:, 0] = l_obs
    urow = -k_law @ zrow  # u(k) = -K z(k)
    a[0:2, 0:2] = phi
    if d == 0:
        a[0:2, :] += np.outer(gam, urow)
    else:
        a[0:2, 5 + d - 1] += gam
    a[2:5, :] = zrow
    a[5, :] = urow
    for j in range(1, nu):
        a[5 + j, 5 + j - 1] = 1.0
    return a


def spectral_radius(matrix: np.ndarray) -> float:
    """max |eigenvalue| of a square matrix."""
    return float(np.max(np.abs(np.linalg.eigvals(np.asarray(matrix, dtype=float)))))


def pid_discrete_closed_loop(
    kp_nm_rad: float,
    ki_nm_rad_s: float,
    kd_nm_s_rad: float,
    derivative_filter_time_s: float,
    k0: float,
    a1: float,
    a2: float,
    sample_time_s: float,
    delay_samples: int = 0,
) -> np.ndarray:
    """Closed-loop transition matrix of the sampled PID loop as :class:`delta_ladrc.pid.Pid`
    computes it (zero reference, no limits, no feedforward), on the ZOH plant k0/(s^2 + a1 s + a2).

    With e(k) = -y(k) and c = 1/(Tf + h) the controller's step is I(k) = I(k-1) - ki h y(k),
    D(k) = c (Tf D(k-1) - kd (y(k) - y(k-1))), u(k) = -kp y(k) + I(k) + D(k), and u(k) is held
    over [t(k + d), t(k + d + 1)) (``delay_samples`` d >= 0; d = 0: over [t(k), t(k+1))).

    Returns
    -------
    ndarray, shape (5 + d, 5 + d)
        Acting on [y(k), ydot(k), I(k-1), D(k-1), y(k-1), u(k-1), ..., u(k-d)].
    """
    d = int(delay_samples)
    if d < 0 or d != delay_samples:
        raise ConfigError(f'delay_samples must be an integer >= 0, got {delay_samples!r}')
    h = _positive('sample_time_s', sample_time_s, 's')
    kp, ki, kd = (
        _finite(n, v, u)
        for n, v, u in (
            ('kp_nm_rad', kp_nm_rad, 'N m/rad'),
            ('ki_nm_rad_s', ki_nm_rad_s, 'N m/(rad s)'),
            ('kd_nm_s_rad', kd_nm_s_rad, 'N m s/rad'),
        )
    )
    tf = _finite('derivative_filter_time_s', derivative_filter_time_s, 's')
    if tf < 0.0:
        raise ConfigError(f'derivative_filter_time_s must be >= 0 (s), got {tf!r}')
    phi, gam = zoh_plant(k0, a1, a2, h)
    c = 1.0 / (tf + h)
    n = 5 + d
    i_row = np.zeros(n)
    i_row[[0, 2]] = -ki * h, 1.0
    d_row = np.zeros(n)
    d_row[[0, 3, 4]] = -kd * c, tf * c, kd * c
    u_row = i_row + d_row
    u_row[0] -= kp
    a = np.zeros((n, n))
    a[0:2, 0:2] = phi
    if d == 0:
        a[0:2, :] += np.outer(gam, u_row)
    else:
        a[0:2, 5 + d - 1] += gam  # u(k - d) acts over [t(k), t(k+1))
        a[5, :] = u_row
        for j in range(1, d):
            a[5 + j, 5 + j - 1] = 1.0
    a[2, :] = i_row
    a[3, :] = d_row
    a[4, 0] = 1.0
    return a


def nominal_loop_radius(params: object, plant_gain: float, sample_time_s: float) -> float:
    """Spectral radius of the sampled loop of a joint controller on its nominal plant.

    The nominal plant is the double integrator k0/s^2 with k0 = ``plant_gain`` (1/M_ii of the
    nominal model, rad/s^2 per N m), sampled at ``sample_time_s`` with the command of step k
    held over [t(k), t(k+1)), as in lockstep; limits and feedforward do not enter. ``params`` is
    a :class:`~delta_ladrc.ladrc.LadrcParams` (:func:`ladrc_discrete_closed_loop`) or a
    :class:`~delta_ladrc.pid.PidParams` (:func:`pid_discrete_closed_loop`). Below 1: stable.
    """
    from delta_ladrc.ladrc import LadrcParams
    from delta_ladrc.pid import PidParams

    k0 = _positive('plant_gain', plant_gain, 'rad/s^2 per N m')
    if isinstance(params, LadrcParams):
        matrix = ladrc_discrete_closed_loop(
            params.controller_bandwidth_rad_s,
            params.observer_bandwidth_rad_s,
            params.b0,
            k0,
            0.0,
            0.0,
            sample_time_s,
            params.gains,
        )
    elif isinstance(params, PidParams):
        matrix = pid_discrete_closed_loop(
            params.kp_nm_rad,
            params.ki_nm_rad_s,
            params.kd_nm_s_rad,
            params.derivative_filter_time_s,
            k0,
            0.0,
            0.0,
            sample_time_s,
        )
    else:
        raise ConfigError(f'params must be LadrcParams or PidParams, got {type(params).__name__}')
    return spectral_radius(matrix)


DELAY_SEARCH_SAMPLES = 200  # samples; the delay margin search stops here


def delay_margin(is_stable: Callable[[int], bool], max_samples: int = DELAY_SEARCH_SAMPLES) -> int:
    """Delay margin of a sampled loop: the largest d such that the loop is stable with every
    input delay 0, 1, ..., d samples.

    ``is_stable(d)`` says whether the loop with d samples of delay is stable. Returns -1 when
    the loop is unstable without delay, and ``max_samples`` when it is stable up to the search
    limit (a lower bound then). The first unstable delay is ``delay_margin + 1``: a loop can be
    stable again at a larger delay (stability in d need not be monotonic), which this margin,
    like a phase margin, does not count.
    """
    if int(max_samples) != max_samples or max_samples < 0:
        raise ConfigError(f'max_samples must be an integer >= 0, got {max_samples!r}')
    for d in range(int(max_samples) + 1):
        if not is_stable(d):
            return d - 1
    return int(max_samples)


def nominal_delay_margin(
    params: object,
    plant_gain: float,
    sample_time_s: float,
    a1: float = 0.0,
    a2: float = 0.0,
    max_samples: int = DELAY_SEARCH_SAMPLES,
) -> int:
    """Delay margin in samples (:func:`delay_margin`) of a joint controller's sampled loop on the
    plant k0/(s^2 + a1 s + a2), k0 = ``plant_gain`` (the nominal plant: a1 = a2 = 0).

    The command of step k acts over [t(k + d), t(k + d + 1)); the controller does not know the
    delay (LADRC's observer is fed the command it issued). ``params``: a
    :class:`~delta_ladrc.ladrc.LadrcParams` or :class:`~delta_ladrc.pid.PidParams`.
    """
    from delta_ladrc.ladrc import LadrcParams
    from delta_ladrc.pid import PidParams

    k0 = _positive('plant_gain', plant_gain, 'rad/s^2 per N m')
    h = _positive('sample_time_s', sample_time_s, 's')
    if isinstance(params, LadrcParams):
        kp, kd = controller_gains(params.controller_bandwidth_rad_s, h, params.gains)
        observer = observer_update_matrices(params.observer_bandwidth_rad_s, params.b0, h)
        phi, gam = zoh_plant(k0, a1, a2, h)

        def matrix(d: int) -> np.ndarray:
            return _closed_loop_matrix(kp, kd, observer, params.b0, phi, gam, d)
    elif isinstance(params, PidParams):

        def matrix(d: int) -> np.ndarray:
            return pid_discrete_closed_loop(
                params.kp_nm_rad,
                params.ki_nm_rad_s,
                params.kd_nm_s_rad,
                params.derivative_filter_time_s,
                k0,
                a1,
                a2,
                h,
                d,
            )
    else:
        raise ConfigError(f'params must be LadrcParams or PidParams, got {type(params).__name__}')
    return delay_margin(lambda d: spectral_radius(matrix(d)) < 1.0, max_samples)


# --------------------------------------------------------------------------- gain sweeps


@dataclass(frozen=True)
class GainRange:
    """Interval (low, high) of the gain ratio g = k0/b0 that keeps the loop stable.

    ``low`` = 0 or ``high`` = inf mean the search limits were reached (reported as such).
    ``nominal_stable`` tells whether g = 1 itself is stable; the interval is the one containing
    g = 1 if so, else the widest stable interval found (empty: low = high = nan).
    """

    low: float
    high: float
    nominal_stable: bool


def stable_gain_range(
    is_stable: Callable[[float], bool],
    g_min: float = 1e-4,
    g_max: float = 1e4,
    points: int = 241,
    rtol: float = 1e-6,
) -> GainRange:
    """Stable interval of a gain ratio by a log grid scan and bisection of its edges.

    Parameters
    ----------
    is_stable : callable g -> bool
    g_min, g_max : float
        Search limits (> 0). A stable edge at a limit is reported as 0 or inf.
    points : int
        Grid points of the scan (log-spaced); 1.0 is always included.
    rtol : float
        Relative accuracy of the edges.
    """
    grid = np.unique(
        np.concatenate([np.logspace(math.log10(g_min), math.log10(g_max), points), [1.0]])
    )
    flags = np.array([bool(is_stable(float(g))) for g in grid])
    i_one = int(np.searchsorted(grid, 1.0))
    nominal = bool(flags[i_one])
    if nominal:
        i0 = i_one
    else:
        runs, start = [], None
        for i, f in enumerate(flags):
            if f and start is None:
                start = i
            if (not f or i == len(flags) - 1) and start is not None:
                end = i if f else i - 1
                runs.append((start, end))
                start = None
        if not runs:
            return GainRange(math.nan, math.nan, False)
        i0 = max(runs, key=lambda se: grid[se[1]] / grid[se[0]])[0]
    lo_i = i0
    while lo_i > 0 and flags[lo_i - 1]:
        lo_i -= 1
    hi_i = i0
    while hi_i < len(grid) - 1 and flags[hi_i + 1]:
        hi_i += 1

    def edge(a: float, b: float) -> float:  # a stable, b unstable
        while abs(b - a) > rtol * min(a, b):
            mid = math.sqrt(a * b)
            if is_stable(mid):
                a = mid
            else:
                b = mid
        return math.sqrt(a * b)

    low = 0.0 if lo_i == 0 else edge(grid[lo_i], grid[lo_i - 1])
    high = math.inf if hi_i == len(grid) - 1 else edge(grid[hi_i], grid[hi_i + 1])
    return GainRange(low, high, nominal)


def b0_mismatch_range(
    controller_bandwidth_rad_s: float,
    observer_bandwidth_rad_s: float,
    a1: float = 0.0,
    a2: float = 0.0,
    sample_time_s: float | None = None,
    gains: str = 'discrete',
    delay_samples: int = 0,
    g_min: float = 1e-4,
    g_max: float = 1e4,
) -> GainRange:
    """Stable range of g = k0/b0 (how far the true gain may be from the design b0).

    Continuous (Routh on the bandwidth polynomial) when ``sample_time_s`` is None, else the
    sampled loop (spectral radius < 1 of :func:`ladrc_discrete_closed_loop`, with delay).
    """
    wc, wo = float(controller_bandwidth_rad_s), float(observer_bandwidth_rad_s)
    if sample_time_s is None:

        def ok(g: float) -> bool:
            return routh_array(bandwidth_characteristic_polynomial(wc, wo, g, a1, a2)).stable
    else:
        # the loop depends on k0 and b0 only through g: b0 = 1, k0 = g, and Gamma is linear in k0
        d = int(delay_samples)
        if d < 0 or d != delay_samples:
            raise ConfigError(f'delay_samples must be an integer >= 0, got {delay_samples!r}')
        h = _positive('sample_time_s', sample_time_s, 's')
        if gains not in GAINS_MODES:
            raise ConfigError(f'gains must be one of {GAINS_MODES}, got {gains!r}')
        kp, kd = controller_gains(_positive('controller_bandwidth_rad_s', wc, 'rad/s'), h, gains)
        observer = observer_update_matrices(wo, 1.0, h)
        phi, gam1 = zoh_plant(1.0, a1, a2, h)

        def ok(g: float) -> bool:
            a = _closed_loop_matrix(kp, kd, observer, 1.0, phi, g * gam1, d)
            return spectral_radius(a) < 1.0

    return stable_gain_range(ok, g_min, g_max)


# --------------------------------------------------------------------------- simulation


def simulate_joint_loop(
    controller: object,
    k0: float,
    a1: float,
    a2: float,
    sample_time_s: float,
    n_steps: int,
    reference: Callable[[float], tuple[float, float, float]],
    disturbance_nm: Callable[[float], float] | None = None,
    y0: float = 0.0,
    v0: float = 0.0,
    command0_nm: float = 0.0,
    delay_samples: int = 0,
) -> dict[str, np.ndarray]:
    """Sampled closed loop of one joint with the exact ZOH plant k0/(s^2 + a1 s + a2).

    Step k: y(k) measured, (r, rdot, rddot) = reference(t_k), u(k) = controller.update(...),
    the plant holds u(k - d) + disturbance_nm(t_k) over [t_k, t_k+1). The controller is reset
    to (y0, command0_nm) first.

    Returns
    -------
    dict of ndarray, each shape (n_steps,)
        't' (s), 'y' (rad), 'v' (rad/s), 'u' (N m, command), 'r' (rad), 'd' (N m).
    """
    phi, gam = zoh_plant(k0, a1, a2, sample_time_s)
    h = float(sample_time_s)
    x = np.array([y0, v0], dtype=float)
    out = {key: np.zeros(n_steps) for key in ('t', 'y', 'v', 'u', 'r', 'd')}
    queue = [float(command0_nm)] * int(delay_samples)
    controller.reset(y0, command0_nm)
    for k in range(n_steps):
        t = k * h
        r, rd, rdd = reference(t)
        u = controller.update(float(x[0]), r, rd, rdd, h)
        queue.append(u)
        u_act = queue.pop(0)
        dist = disturbance_nm(t) if disturbance_nm is not None else 0.0
        out['t'][k], out['y'][k], out['v'][k] = t, x[0], x[1]
        out['u'][k], out['r'][k], out['d'][k] = u, r, dist
        x = phi @ x + gam * (u_act + dist)
    return out


# --------------------------------------------------------------------------- one-call analysis


@dataclass(frozen=True)
class LadrcAnalysis:
    """Everything :func:`analyse_ladrc` computes (see the module docstring)."""

    controller_bandwidth_rad_s: float
    observer_bandwidth_rad_s: float
    b0: float
    k0: float
    a1: float
    a2: float
    sample_time_s: float
    gains: str
    delay_samples: int
    polynomial: np.ndarray  # monic continuous D(s)/b0, s^5..s^0
    routh: RouthResult
    roots: np.ndarray  # continuous closed-loop roots, 1/s
    margins: LoopMargins
    discrete_eigenvalues: np.ndarray  # with the given delay
    discrete_radius: float
    discrete_radius_no_delay: float
    continuous_gain_range: GainRange
    discrete_gain_range: GainRange
    kp: float = field(default=math.nan)  # gains of the implementation at h
    kd: float = field(default=math.nan)
    delay_margin_samples: int = -1  # largest d with the loop stable for every delay 0..d

    @property
    def continuous_stable(self) -> bool:
        return self.routh.stable

    @property
    def discrete_stable(self) -> bool:
        return self.discrete_radius < 1.0

    @property
    def stable(self) -> bool:
        """Both the continuous design and the sampled implementation (with delay) are stable."""
        return self.continuous_stable and self.discrete_stable


def analyse_ladrc(
    controller_bandwidth_rad_s: float,
    observer_bandwidth_rad_s: float,
    b0: float,
    k0: float | None = None,
    a1: float = 0.0,
    a2: float = 0.0,
    sample_time_s: float = 1e-3,
    gains: str = 'discrete',
    delay_samples: int = 0,
) -> LadrcAnalysis:
    """Continuous and sampled stability analysis of one LADRC joint loop.

    Parameters
    ----------
    controller_bandwidth_rad_s, observer_bandwidth_rad_s : float
        w_c, w_o in rad/s, > 0.
    b0 : float
        Design input gain, rad/s^2 per N m, > 0.
    k0 : float, optional
        True plant gain (default b0), rad/s^2 per N m.
    a1, a2 : float
        Plant denominator s^2 + a1 s + a2.
    sample_time_s : float
        h in s.
    gains : {'discrete', 'quasi_continuous'}
        Gains of the sampled implementation.
    delay_samples : int
        Input delay of the sampled loop, samples.
    """
    wc = _positive('controller_bandwidth_rad_s', controller_bandwidth_rad_s, 'rad/s')
    wo = _positive('observer_bandwidth_rad_s', observer_bandwidth_rad_s, 'rad/s')
    b0 = _positive('b0', b0, 'rad/s^2 per N m')
    k0 = b0 if k0 is None else _finite('k0', k0, 'rad/s^2 per N m')
    a1 = _finite('a1', a1, '1/s')
    a2 = _finite('a2', a2, '1/s^2')
    h = _positive('sample_time_s', sample_time_s, 's')
    if gains not in GAINS_MODES:
        raise ConfigError(f'gains must be one of {GAINS_MODES}, got {gains!r}')
    if int(delay_samples) != delay_samples or delay_samples < 0:
        raise ConfigError(f'delay_samples must be an integer >= 0, got {delay_samples!r}')
    g = k0 / b0
    poly = bandwidth_characteristic_polynomial(wc, wo, g, a1, a2)
    routh = routh_array(poly)
    roots = np.roots(poly)
    num, den = loop_transfer_function(wc, wo, b0, k0, a1, a2)
    margins = loop_margins(num, den)
    a_d = ladrc_discrete_closed_loop(wc, wo, b0, k0, a1, a2, h, gains, delay_samples)
    eig = np.linalg.eigvals(a_d)
    radius = float(np.max(np.abs(eig)))
    radius0 = spectral_radius(ladrc_discrete_closed_loop(wc, wo, b0, k0, a1, a2, h, gains, 0))
    cont_range = b0_mismatch_range(wc, wo, a1, a2)
    disc_range = b0_mismatch_range(wc, wo, a1, a2, h, gains, delay_samples)
    kp, kd = controller_gains(wc, h, gains)
    observer = observer_update_matrices(wo, b0, h)
    phi, gam = zoh_plant(k0, a1, a2, h)
    margin = delay_margin(
        lambda d: spectral_radius(_closed_loop_matrix(kp, kd, observer, b0, phi, gam, d)) < 1.0
    )
    return LadrcAnalysis(
        controller_bandwidth_rad_s=wc,
        observer_bandwidth_rad_s=wo,
        b0=b0,
        k0=k0,
        a1=a1,
        a2=a2,
        sample_time_s=h,
        gains=gains,
        delay_samples=int(delay_samples),
        polynomial=poly,
        routh=routh,
        roots=roots,
        margins=margins,
        discrete_eigenvalues=eig,
        discrete_radius=radius,
        discrete_radius_no_delay=radius0,
        continuous_gain_range=cont_range,
        discrete_gain_range=disc_range,
        kp=kp,
        kd=kd,
        delay_margin_samples=margin,
    )


# --------------------------------------------------------------------------- sampled-loop
# predictions (the studies compare them with simulation: delta_studies.sweep, .stability)


def linear_noise_torque_rms(
    controller_bandwidth_rad_s: float,
    observer_bandwidth_rad_s: float,
    b0: float,
    k0: float,
    sample_time_s: float,
    noise_std_rad: float,
    gains: str = "discrete",
    steps: int = 20000,
) -> float:
    """RMS torque [N m] that white measurement noise of std ``noise_std_rad`` causes in the
    sampled single-joint LADRC loop (plant k0/s^2 with ZOH, zero reference, no limits).

    State s(k) = [y, ydot, z(k-1) (3), u(k-1)]; z(k) = M z(k-1) + N u(k-1) + L (y(k) + n(k)),
    u(k) = -(kp z1 + kd z2 + z3)/b0, x(k+1) = Phi x(k) + Gamma u(k). The variance is
    sigma^2 sum_k h_k^2 with h the impulse response from n to u (summed until it has decayed).
    """
    h = float(sample_time_s)
    kp, kd = controller_gains(controller_bandwidth_rad_s, h, gains)
    m, n_obs, l_obs = observer_update_matrices(observer_bandwidth_rad_s, b0, h)
    phi, gam = zoh_plant(k0, 0.0, 0.0, h)
    k_law = np.array([kp, kd, 1.0]) / b0
    x = np.zeros(2)
    z = np.zeros(3)
    u_prev = 0.0
    total = 0.0
    for k in range(steps):
        noise = 1.0 if k == 0 else 0.0
        z = m @ z + n_obs * u_prev + l_obs * (x[0] + noise)
        u = -float(k_law @ z)
        total += u * u
        x = phi @ x + gam * u
        u_prev = u
        if k > 100 and abs(u) < 1e-14 * math.sqrt(total):
            break
    return float(noise_std_rad) * math.sqrt(total)


def predict_stability(
    controller_bandwidth_rad_s: float,
    observer_bandwidth_rad_s: float,
    sample_time_s: float,
    g_min: float,
    g_max: float,
    gains: str = "discrete",
) -> dict[str, object]:
    """The tuning tool's verdict for the gain-ratio interval [g_min, g_max] (g = k0/b0, the
    plant's true gain over the controller's b0, e.g. its range along a reference).

    Returns
    -------
    dict
        ``sampled_range`` and ``continuous_range`` (stable g intervals of
        :func:`b0_mismatch_range`, sampled at h without delay and continuous
        Routh), ``predicted`` and ``predicted_continuous`` ('stable': the interval lies
        inside, 'unstable': wholly outside, 'straddles'), and the sampled loop's spectral
        radius at both ends (``radius_at_g_min``, ``radius_at_g_max``).
    """
    wc, wo = float(controller_bandwidth_rad_s), float(observer_bandwidth_rad_s)
    sampled = b0_mismatch_range(wc, wo, sample_time_s=sample_time_s, gains=gains, delay_samples=0)
    continuous = b0_mismatch_range(wc, wo)

    def verdict(rng) -> str:
        if rng.low < g_min and g_max < rng.high:
            return "stable"
        if g_max <= rng.low or g_min >= rng.high:
            return "unstable"
        return "straddles"

    radius = [
        spectral_radius(
            ladrc_discrete_closed_loop(wc, wo, 1.0, g, 0.0, 0.0, sample_time_s, gains, 0)
        )
        for g in (g_min, g_max)
    ]
    return {
        "sampled_range": [sampled.low, sampled.high],
        "continuous_range": [continuous.low, continuous.high],
        "predicted": verdict(sampled),
        "predicted_continuous": verdict(continuous),
        "radius_at_g_min": radius[0],
        "radius_at_g_max": radius[1],
    }
