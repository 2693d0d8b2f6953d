"""The tune command line: report, verdict line, exit codes, plots."""

import os
import subprocess
import sys

import pytest

from delta_ladrc.tune import main

BASE = ['--wc', '40', '--wo', '200', '--b0', '0.45']


def run_main(capsys, argv):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_stable_case_reports_everything(capsys):
    code, out, err = run_main(capsys, BASE)
    assert code == 0
    lines = out.strip().splitlines()
    assert lines[-1] == 'stable: yes'
    assert 'Routh table' in out and 's^5:' in out and 's^0:' in out
    assert 'Closed-loop roots' in out
    assert 'phase margin: 41.24 deg' in out
    assert 'crossover: 109.42 rad/s (2.74 w_c)' in out
    assert 'upper gain margin: 5.117' in out and 'lower gain margin: 0.1707' in out
    assert 'peak sensitivity Ms: 1.622' in out
    assert 'discrete eigenvalue radius: 0.96078944' in out  # exp(-w_c h) = 0.9607894
    assert err == ''


def test_unstable_gain_ratio_says_no_with_exit_code_zero(capsys):
    code, out, _ = run_main(capsys, BASE + ['--k0', str(9 * 0.45)])
    assert code == 0
    assert out.strip().splitlines()[-1] == 'stable: no'
    assert 'Routh verdict: unstable (2 sign change(s)' in out


def test_delay_can_make_only_the_sampled_loop_unstable(capsys):
    code, out, err = run_main(capsys, ['--wc', '300', '--wo', '1500', '--b0', '0.45', '--delay'])
    assert code == 0
    assert 'continuous: stable; sampled: unstable' in out
    assert out.strip().splitlines()[-1] == 'stable: no'
    assert 'input delay 1 sample(s)' in out
    assert 'warning: observer_bandwidth_rad_s' in err  # w_o h = 1.5 > 0.5
    code, out, _ = run_main(capsys, ['--wc', '300', '--wo', '1500', '--b0', '0.45'])
    assert out.strip().splitlines()[-1] == 'stable: yes'


def test_plant_and_gain_options(capsys):
    code, out, _ = run_main(
        capsys,
        BASE
        + [
            '--a1',
            '2',
            '--a2',
            '30',
            '--h',
            '0.0005',
            '--gains',
            'quasi_continuous',
            '--delay',
            '2',
        ],
    )
    assert code == 0
    assert 'plant k0/(s^2 + 2 s + 30)' in out
    assert 'gains quasi_continuous (kp = 1600 1/s^2, kd = 80 1/s)' in out
    assert 'input delay 2 sample(s)' in out


@pytest.mark.parametrize(
    'argv, needle',
    [
        (['--wo', '200', '--b0', '0.45'], '--wc'),
        (BASE[:2] + ['--wo', '-200', '--b0', '0.45'], '--wo'),
        (['--wc', '0', '--wo', '200', '--b0', '0.45'], '--wc'),
        (['--wc', '40', '--wo', '200', '--b0', '0'], '--b0'),
        (BASE + ['--h', '0'], '--h'),
        (BASE + ['--gains', 'tustin'], '--gains'),
        (BASE + ['--delay', '-1'], '--delay'),
        (BASE + ['--wc', 'fast'], '--wc'),
        (
            ['--wc', '1200', '--wo', '3600', '--b0', '0.45', '--gains', 'quasi_continuous'],
            'w_c h < 1',
        ),
    ],
)
def test_bad_arguments_exit_2_with_a_message(capsys, argv, needle):
    code, out, err = run_main(capsys, argv)
    assert code == 2
    assert needle in err
    assert 'stable:' not in out


def test_plot_writes_png_files(capsys, tmp_path):
    code, out, _ = run_main(capsys, BASE + ['--delay', '--plot', str(tmp_path / 'plots')])
    assert code == 0
    for name in ('bode.png', 'step.png'):
        path = tmp_path / 'plots' / name
        data = path.read_bytes()
        assert data[:8] == b'\x89PNG\r\n\x1a\n'
        assert len(data) > 20_000
        assert f'wrote {path}' in out


def test_module_entry_point_runs():
    env = dict(os.environ, MPLBACKEND='Agg')
    proc = subprocess.run(
        [sys.executable, '-m', 'delta_ladrc.tune'] + BASE,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == 'stable: yes'
    bad = subprocess.run(
        [sys.executable, '-m', 'delta_ladrc.tune', '--wc', '1'],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert bad.returncode == 2
