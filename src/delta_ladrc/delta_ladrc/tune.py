"""Command-line LADRC tuning check: Routh table, roots, margins, sampled eigenvalues, verdict.

    ros2 run delta_ladrc tune --wc 40 --wo 200 --b0 0.45 [--k0 0.5 --a1 0 --a2 0 --h 0.001]
                              [--gains discrete|quasi_continuous] [--delay [N]] [--plot DIR]

Plant k0 / (s^2 + a1 s + a2) (k0 defaults to b0), LADRC designed with (w_c, w_o, b0). Prints the
continuous analysis of the bandwidth design (paper eqs. 18-20 and the equivalent 2-DOF loop,
see :mod:`delta_ladrc.tuning`), the sampled loop's eigenvalue radius (with N samples of input
delay; ``--delay`` alone means 1), the stable k0/b0 ranges, and a last line ``stable: yes`` when
both the continuous design and the sampled loop are stable, else ``stable: no``. Exit code 0
either way; 2 on bad arguments (a one-line message naming the parameter). ``--plot DIR`` writes
``bode.png`` (loop gain, sensitivities) and ``step.png`` (sampled closed loop with the
implementation: reference step, then an input-torque disturbance step).
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from delta_ladrc.errors import ConfigError, ObserverTooFastWarning
from delta_ladrc.ladrc import GAINS_MODES, Ladrc, LadrcParams
from delta_ladrc.tuning import (
    DELAY_SEARCH_SAMPLES,
    LadrcAnalysis,
    analyse_ladrc,
    loop_transfer_function,
    simulate_joint_loop,
)

__all__ = ['main', 'format_report', 'write_plots']


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit code 2
        self.print_usage(sys.stderr)
        print(f'{self.prog}: error: {message}', file=sys.stderr)
        raise SystemExit(2) from None


def _parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog='ros2 run delta_ladrc tune', description='Stability analysis of one LADRC joint loop.'
    )
    p.add_argument('--wc', type=float, required=True, help='controller bandwidth w_c [rad/s]')
    p.add_argument('--wo', type=float, required=True, help='observer bandwidth w_o [rad/s]')
    p.add_argument('--b0', type=float, required=True, help='design input gain [rad/s^2 per N m]')
    p.add_argument(
        '--k0', type=float, default=None, help='true plant gain [rad/s^2 per N m] (default: b0)'
    )
    p.add_argument('--a1', type=float, default=0.0, help='plant s coefficient a1 [1/s]')
    p.add_argument('--a2', type=float, default=0.0, help='plant constant a2 [1/s^2]')
    p.add_argument('--h', type=float, default=1e-3, help='sample time [s] (default 0.001)')
    p.add_argument(
        '--gains',
        choices=GAINS_MODES,
        default='discrete',
        help='controller gains of the sampled loop (default discrete)',
    )
    p.add_argument(
        '--delay',
        type=int,
        nargs='?',
        const=1,
        default=0,
        metavar='N',
        help='input delay of the sampled loop in samples (flag alone: 1)',
    )
    p.add_argument(
        '--plot',
        type=Path,
        default=None,
        metavar='DIR',
        help='write bode.png and step.png into DIR',
    )
    return p


_FLAGS = {
    'controller_bandwidth_rad_s': '--wc',
    'observer_bandwidth_rad_s': '--wo',
    'b0': '--b0',
    'k0': '--k0',
    'a1': '--a1',
    'a2': '--a2',
    'sample_time_s': '--h',
    'gains': '--gains',
    'delay_samples': '--delay',
}


def _fmt_range(lo: float, hi: float) -> str:
    if math.isnan(lo):
        return 'none'
    lo_s = '0 (search limit)' if lo == 0.0 else f'{lo:.4g}'
    hi_s = 'inf (search limit)' if math.isinf(hi) else f'{hi:.4g}'
    return f'({lo_s}, {hi_s})'


def _fmt_complex(z: complex, unit: str = '') -> str:
    if abs(z.imag) <= 1e-9 * max(abs(z), 1e-300):
        return f'{z.real: .6g}{unit}'
    return f'{z.real: .6g} {"+" if z.imag >= 0 else "-"} {abs(z.imag):.6g}j{unit}'


def _fmt_delay_margin(a: LadrcAnalysis) -> str:
    d, h = a.delay_margin_samples, a.sample_time_s
    head = 'Delay margin of the sampled loop (input delay it tolerates, k0/b0 as given): '
    if d < 0:
        return head + 'none (unstable without delay)'
    bound = ' or more (search limit)' if d >= DELAY_SEARCH_SAMPLES else ''
    return head + f'{d} sample(s){bound} = {d * h * 1e3:.4g} ms; unstable at {d + 1}'


def format_report(a: LadrcAnalysis) -> str:
    """Human-readable report of an analysis; its last line is ``stable: yes`` or ``stable: no``."""
    m = a.margins
    wc = a.controller_bandwidth_rad_s
    g = a.k0 / a.b0
    lines = [
        f'LADRC joint loop: w_c = {wc:g} rad/s, w_o = {a.observer_bandwidth_rad_s:g} rad/s '
        f'(w_o/w_c = {a.observer_bandwidth_rad_s / wc:.4g}), b0 = {a.b0:g}, k0 = {a.k0:g} '
        f'(k0/b0 = {g:.4g}), plant k0/(s^2 + {a.a1:g} s + {a.a2:g})',
        '',
        'Continuous design (kp = w_c^2, kd = 2 w_c, ESO poles at -w_o), paper eq. 18:',
        '  D(s)/b0 = ' + ' '.join(f'{c:+.6g}' for c in a.polynomial) + '  (s^5 ... s^0)',
        'Routh table (paper eq. 20):',
    ]
    lines += ['  ' + row for row in a.routh.format().splitlines()]
    r = a.routh
    notes = []
    if r.zero_first_column:
        notes.append('zero first-column entry replaced by epsilon')
    if r.zero_row:
        notes.append('zero row replaced by the auxiliary polynomial derivative')
    lines.append(
        f'Routh verdict: {"stable" if r.stable else "unstable"} '
        f'({r.rhp_roots} sign change(s) in the first column'
        + (f'; {"; ".join(notes)}' if notes else '')
        + ')'
    )
    lines.append('Closed-loop roots [1/s]:')
    for z in sorted(a.roots, key=lambda z: (z.real, z.imag)):
        lines.append('  ' + _fmt_complex(complex(z)))
    lines.append('Loop gain L = C P (equivalent 2-DOF feedback part):')
    if math.isnan(m.crossover_rad_s):
        lines.append('  crossover: none found')
    else:
        lines.append(
            f'  crossover: {m.crossover_rad_s:.5g} rad/s ({m.crossover_rad_s / wc:.3g} w_c)'
        )
        lines.append(f'  phase margin: {m.phase_margin_deg:.4g} deg')
    if math.isinf(m.upper_gain_margin):
        lines.append('  upper gain margin: inf')
    else:
        lines.append(
            f'  upper gain margin: {m.upper_gain_margin:.4g} ({m.upper_gain_margin_db:.4g} dB)'
            f' at {m.upper_gain_margin_rad_s:.5g} rad/s'
        )
    if m.lower_gain_margin == 0.0:
        lines.append('  lower gain margin: none (0)')
    else:
        lines.append(
            f'  lower gain margin: {m.lower_gain_margin:.4g} ({m.lower_gain_margin_db:.4g} dB)'
            f' at {m.lower_gain_margin_rad_s:.5g} rad/s'
        )
    lines.append(
        f'  peak sensitivity Ms: {m.peak_sensitivity:.4g} at {m.peak_sensitivity_rad_s:.5g} rad/s'
    )
    lines += [
        '',
        f'Sampled loop: h = {a.sample_time_s:g} s, gains {a.gains} (kp = {a.kp:.6g} 1/s^2, '
        f'kd = {a.kd:.6g} 1/s), input delay {a.delay_samples} sample(s), w_o h = '
        f'{a.observer_bandwidth_rad_s * a.sample_time_s:.4g}, w_c h = {wc * a.sample_time_s:.4g}',
        f'  discrete eigenvalue radius: {a.discrete_radius:.8g}'
        + (f' (without delay: {a.discrete_radius_no_delay:.8g})' if a.delay_samples else ''),
        '  eigenvalues:',
    ]
    for z in sorted(a.discrete_eigenvalues, key=lambda z: -abs(z)):
        lines.append(f'    {_fmt_complex(complex(z))}   |z| = {abs(z):.8g}')
    lines += [
        'Stable k0/b0 range (gain mismatch the loop tolerates):',
        '  continuous (Routh): '
        f'{_fmt_range(a.continuous_gain_range.low, a.continuous_gain_range.high)}',
        '  sampled (h, gains, delay): '
        f'{_fmt_range(a.discrete_gain_range.low, a.discrete_gain_range.high)}',
        _fmt_delay_margin(a),
        '',
        f'continuous: {"stable" if a.continuous_stable else "unstable"}; '
        f'sampled: {"stable" if a.discrete_stable else "unstable"}',
        f'stable: {"yes" if a.stable else "no"}',
    ]
    return '\n'.join(lines)


def write_plots(a: LadrcAnalysis, directory: Path) -> list[Path]:
    """Write ``bode.png`` and ``step.png`` for an analysis into ``directory``; returns the paths."""
    from matplotlib.figure import Figure  # a bare Figure: no pyplot state, works headless

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    wc = a.controller_bandwidth_rad_s
    title = (
        f'w_c = {wc:g} rad/s, w_o = {a.observer_bandwidth_rad_s:g} rad/s, k0/b0 = {a.k0 / a.b0:.3g}'
    )
    num, den = loop_transfer_function(wc, a.observer_bandwidth_rad_s, a.b0, a.k0, a.a1, a.a2)
    w = np.logspace(math.log10(wc) - 2.5, math.log10(a.observer_bandwidth_rad_s) + 2.0, 2000)
    lw = np.polyval(num, 1j * w) / np.polyval(den, 1j * w)
    phase = np.degrees(np.unwrap(np.angle(lw)))
    # start the unwrapped phase in (-360, 0]: -270 deg for the double-integrator loop
    phase -= 360.0 * math.ceil(phase[0] / 360.0)
    fig = Figure(figsize=(8, 7))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.semilogx(w, 20 * np.log10(np.abs(lw)), label='loop gain |L| = |C P|')
    ax1.semilogx(w, 20 * np.log10(np.abs(1 / (1 + lw))), label='sensitivity |S| = |1/(1+L)|')
    ax1.semilogx(w, 20 * np.log10(np.abs(lw / (1 + lw))), label='complementary |T| = |L/(1+L)|')
    ax1.axhline(0.0, color='k', lw=0.6)
    ax1.set_ylabel('magnitude [dB]')
    ax1.set_ylim(-80, 80)
    ax1.grid(True, which='both', alpha=0.3)
    ax1.legend(loc='lower left')
    ax1.set_title(f'LADRC loop gain (continuous design)\n{title}')
    ax2.semilogx(w, phase, label='arg L')
    ax2.axhline(-180.0, color='r', lw=0.8, ls='--', label='-180 deg')
    if not math.isnan(a.margins.crossover_rad_s):
        ax2.axvline(
            a.margins.crossover_rad_s,
            color='g',
            lw=0.8,
            ls=':',
            label=f'crossover {a.margins.crossover_rad_s:.3g} rad/s, '
            f'PM {a.margins.phase_margin_deg:.3g} deg',
        )
    ax2.set_xlabel('frequency [rad/s]')
    ax2.set_ylabel('phase [deg]')
    ax2.grid(True, which='both', alpha=0.3)
    ax2.legend(loc='lower left')
    fig.tight_layout()
    bode = directory / 'bode.png'
    fig.savefig(bode, dpi=110)

    # Sampled closed loop with the implementation itself, no limits.
    h = a.sample_time_s
    duration = max(0.3, 24.0 / wc)
    n = int(round(duration / h))
    t_ref, t_dist = 0.05 * duration, 0.5 * duration
    step_rad = 0.1
    dist_nm = 0.1 * step_rad * a.kp / a.b0  # a tenth of the step's initial proportional torque
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', ObserverTooFastWarning)
        params = LadrcParams(
            wc,
            a.observer_bandwidth_rad_s,
            a.b0,
            sample_time_s=h,
            gains=a.gains,
            torque_limit_nm=math.inf,
            z3_limit_factor=math.inf,
        )
    sim = simulate_joint_loop(
        Ladrc(params),
        a.k0,
        a.a1,
        a.a2,
        h,
        n,
        reference=lambda t: (step_rad if t >= t_ref else 0.0, 0.0, 0.0),
        disturbance_nm=lambda t: dist_nm if t >= t_dist else 0.0,
        delay_samples=a.delay_samples,
    )
    y = np.clip(sim['y'], -1e3, 1e3)
    u = np.clip(sim['u'], -1e9, 1e9)
    fig = Figure(figsize=(8, 7))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.plot(sim['t'], sim['r'], 'k--', label='reference r')
    ax1.plot(sim['t'], y, label='joint angle y')
    ax1.axvline(t_dist, color='r', lw=0.8, ls=':', label=f'disturbance step {dist_nm:.3g} N m')
    ax1.set_ylabel('angle [rad]')
    ax1.grid(True, alpha=0.3)
    ax1.legend(loc='lower right')
    ax1.set_title(
        f'Sampled closed loop (h = {h:g} s, gains {a.gains}, delay '
        f'{a.delay_samples} sample(s))\n{title}'
    )
    ax2.plot(sim['t'], u, label='command u')
    ax2.plot(sim['t'], sim['d'], 'r--', label='input disturbance d')
    ax2.set_xlabel('time [s]')
    ax2.set_ylabel('torque [N m]')
    ax2.grid(True, alpha=0.3)
    ax2.legend(loc='upper right')
    fig.tight_layout()
    step = directory / 'step.png'
    fig.savefig(step, dpi=110)
    return [bode, step]


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (0 analysed, 2 bad arguments)."""
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a bad argument
        if exc.code in (0, None):
            return 0
        if isinstance(exc.code, str):
            print(exc.code, file=sys.stderr)
        return 2
    try:
        if args.delay < 0:
            raise ConfigError(f'--delay must be >= 0 samples, got {args.delay}')
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter('always', ObserverTooFastWarning)
            LadrcParams(args.wc, args.wo, args.b0, sample_time_s=args.h, gains=args.gains)
        for warning in caught:
            print(f'warning: {warning.message}', file=sys.stderr)
        analysis = analyse_ladrc(
            args.wc, args.wo, args.b0, args.k0, args.a1, args.a2, args.h, args.gains, args.delay
        )
    except ConfigError as exc:
        message = str(exc)
        flag = next((f for name, f in _FLAGS.items() if message.startswith(name)), None)
        print(f'{parser.prog}: error: ' + (f'{flag}: ' if flag else '') + message, file=sys.stderr)
        return 2
    print(format_report(analysis))
    if args.plot is not None:
        for path in write_plots(analysis, args.plot):
            print(f'wrote {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
