"""``softarm sim joint`` and ``softarm calibrate feedforward`` (DESIGN.md CLI)."""

import csv
import json
import math

import numpy as np
import pytest

from softarm_ros.cli import main


def read_rows(path):
    with open(path, newline='', encoding='utf-8') as stream:
        return list(csv.reader(stream))


def test_sim_joint_csv_columns_and_same_seed_same_bytes(tmp_path):
    """DESIGN.md: columns t,reference,angle,duty (s, rad, 0..1); same seed → same bytes."""
    paths = [tmp_path / f'{name}.csv' for name in ('a', 'b', 'c')]
    args = ['sim', 'joint', '--controller', 'smff', '--reference', 'sine', '--duration', '3',
            '--disturbance-torque', '0.05', '--disturbance-time', '1']
    assert main(args + ['--seed', '7', '--csv', str(paths[0])]) == 0
    assert main(args + ['--seed', '7', '--csv', str(paths[1])]) == 0
    assert paths[0].read_bytes() == paths[1].read_bytes()
    rows = read_rows(paths[0])
    assert rows[0] == ['t', 'reference', 'angle', 'duty']
    data = np.array(rows[1:], dtype=float)
    assert data.shape == (300, 4)
    np.testing.assert_allclose(data[:, 0], np.arange(300) * 0.01, atol=1e-9)
    np.testing.assert_allclose(data[:, 1], math.radians(10) * np.sin(2 * math.pi * 0.2
                                                                     * data[:, 0]), atol=1e-8)
    assert np.all((data[:, 3] >= 0) & (data[:, 3] <= 1))
    # A different seed with encoder noise changes the run.
    noisy = ['--config', str(noisy_profile(tmp_path))]
    assert main(args + noisy + ['--seed', '8', '--csv', str(paths[2])]) == 0
    assert paths[2].read_bytes() != paths[0].read_bytes()


def noisy_profile(tmp_path):
    from softarm_ros.profile import resolve

    text = resolve('rpam_joint').read_text().replace('encoder_noise_counts: 0.0',
                                                     'encoder_noise_counts: 1.0')
    path = tmp_path / 'noisy.yaml'
    path.write_text(text)
    return path


def test_sim_joint_step_json_and_plot(tmp_path, capsys):
    """--json reports the step's reaching time; --plot writes a PNG."""
    png = tmp_path / 'step.png'
    assert main(['sim', 'joint', '--controller', 'sm', '--reference', 'step', '--duration',
                 '4', '--csv', str(tmp_path / 's.csv'), '--plot', str(png), '--json']) == 0
    report = json.loads(capsys.readouterr().out)
    assert 0.5 <= report['reaching_time_5pct'] <= 1.5
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_sim_joint_bad_input(tmp_path, capsys):
    assert main(['sim', 'joint', '--controller', 'sm', '--reference', 'sine', '--frequency',
                 '-1', '--csv', str(tmp_path / 'x.csv')]) == 1
    assert 'frequency' in capsys.readouterr().err
    assert not (tmp_path / 'x.csv').exists()


def test_calibrate_feedforward_from_simulated_sweep(tmp_path, capsys):
    """The sweep on the identified plant recovers its linear static map d = 0.5 + α/ĉ."""
    out = tmp_path / 'map.yaml'
    assert main(['calibrate', 'feedforward', '--plant', 'identified', '--duties', '9',
                 '--hold', '5', '--out', str(out), '--json']) == 0
    report = json.loads(capsys.readouterr().out)
    c0, c1, c2, c3 = report['coefficients']
    assert c0 == pytest.approx(0.5, abs=2e-3)
    assert c1 == pytest.approx(1 / 1.6022, rel=0.01)
    from softarm_ros.control.feedforward import FeedforwardMap

    assert FeedforwardMap.from_yaml(out).coefficients == pytest.approx(tuple(
        report['coefficients']))


def test_calibrate_feedforward_from_csv(tmp_path, capsys):
    """Measured pairs from a CSV: the fitted cubic reproduces them."""
    angles = np.linspace(-0.2, 0.2, 15)
    duties = 0.48 + 0.7 * angles + 2.0 * angles ** 3
    data = tmp_path / 'pairs.csv'
    data.write_text('duty,angle\n' + ''.join(f'{d},{a}\n'
                                             for d, a in zip(duties, angles, strict=True)))
    assert main(['calibrate', 'feedforward', '--csv', str(data), '--json']) == 0
    report = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(report['coefficients'], [0.48, 0.7, 0.0, 2.0], atol=1e-9)
    bad = tmp_path / 'bad.csv'
    bad.write_text('x,y\n1,2\n')
    assert main(['calibrate', 'feedforward', '--csv', str(bad)]) == 1
    assert 'duty' in capsys.readouterr().err
