"""
``softarm calibrate extensor``: fit the eq.-1 length law to measured (pressure, length) pairs.

The CSV needs a header with the columns ``pressure`` [Pa, gauge] and ``length`` [m]; other
columns are ignored; ``--bag`` reads the same columns from a recording
(:mod:`softarm_ros.recording.columns`). The result is written as an ``extensor`` profile
section (YAML) whose ``sigmoid`` entry replaces the eq.-2 defaults for this muscle.

Success: only when ``curve_fit`` converged and a validation fit without every 4th sample
predicts those samples within :data:`~softarm_ros.commands._fit.HELD_OUT_RATIO` times its
training error (+ 0.5 mm). Otherwise a ``softarm: WARNING:`` line says why, ``success`` is
false, the section is still written (or printed) and the exit status is 1. A fit that fails
outright writes nothing (exit 1).
"""

from __future__ import annotations

import argparse

import numpy as np
from softarm_ros.commands import _fit
from softarm_ros.commands._common import (
    add_config,
    add_json,
    announce,
    print_json,
    print_table,
    read_csv_columns,
)
from softarm_ros.recording.columns import add_bag_argument, bag_columns

COMMAND = ('calibrate', 'extensor')
HELP = ('fit the extensor length model (paper 003, eq. 1) to a CSV of pressure,length; exit 1 '
        '(section still written, WARNING on stderr) unless the fit converged and its held-out '
        'RMS error is at most 3x its training error (+ 0.5 mm)')
HELD_OUT_FLOOR = 5e-4  # m: held-out and training errors closer than this are not told apart


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """
    Add the flags of ``softarm calibrate extensor``.

    Flags: --csv DATA | --bag BAG_DIR, --config PROFILE, --out YAML, --fix-rest-length, --json.
    """
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument('--csv', metavar='DATA',
                        help='CSV with header columns pressure [Pa gauge] and length [m]')
    add_bag_argument(source, 'pressure, length')
    add_config(parser, 'extensor_muscle')
    parser.add_argument('--out', metavar='YAML',
                        help='write the fitted extensor section here (default: print it)')
    parser.add_argument('--fix-rest-length', action='store_true',
                        help='keep L(0) = rest_length of the profile instead of fitting it')
    add_json(parser)


def read_pressure_length(path: str) -> tuple[np.ndarray, np.ndarray]:
    """Columns ``pressure`` and ``length`` of a CSV file as float arrays."""
    return read_csv_columns(path, ('pressure', 'length'))


def run(args: argparse.Namespace) -> int:
    """Fit, print the parameters and write (or print) the YAML section."""
    from softarm_ros.models.extensor_muscle import ExtensorMuscle, fit_sigmoid_length
    from softarm_ros.profile import load_profile, section
    import yaml

    base = ExtensorMuscle.from_dict(section(load_profile(args.config), 'extensor'))
    if args.bag:
        pressure, length = bag_columns(args.bag, ('pressure', 'length'))
    else:
        pressure, length = read_pressure_length(args.csv)
    fit = fit_sigmoid_length(pressure, length,
                             base.rest_length if args.fix_rest_length else None)
    if not fit.success:
        raise ValueError(f'calibration failed: {fit.reason}')
    found = fit_problems(pressure, length,
                         base.rest_length if args.fix_rest_length else None)
    law = fit.law.as_dict()
    section_out = {'extensor': {**{k: v for k, v in base.as_dict().items()
                                   if k not in ('sigmoid', 'rest_length')},
                                'rest_length': law['rest_length'], 'sigmoid': law}}
    text = yaml.safe_dump(section_out, sort_keys=False)
    if args.out:
        with open(args.out, 'w', encoding='utf-8') as stream:
            stream.write('# softarm calibrate extensor: eq. 1 fitted to ' + (args.csv or args.bag)
                         + '\n')
            stream.write(text)
        announce(args.out)
    _fit.warn('calibrate extensor', found)
    status = _fit.NOT_ACCEPTED if found else 0
    if args.json:
        print_json({'parameters': law, 'stderr': fit.stderr, 'rms': fit.rms,
                    'samples': int(pressure.size), 'success': not found, 'out': args.out})
        return status
    print_table([[k, law[k], fit.stderr[k]] for k in law],
                header=['parameter', 'value', 'stderr'])
    print(f'rms residual {fit.rms * 1e3:.3g} mm over {pressure.size} samples')
    print(f'success {not found}')
    if not args.out:
        print(text, end='')
    return status


def fit_problems(pressure: np.ndarray, length: np.ndarray, rest_length: float | None
                 ) -> list[str]:
    """
    Why the fit is not accepted (empty: accepted).

    A validation fit on 3 of every 4 samples must predict the 4th within the held-out ratio.
    """
    from softarm_ros.models.extensor_muscle import fit_sigmoid_length

    fit, held = _fit.held_out_split(pressure)
    if fit.size < 5 or not held.size or np.ptp(pressure[fit]) <= 0.0:
        return [f'{pressure.size} samples are too few to hold out a quarter of them']
    check = fit_sigmoid_length(pressure[fit], length[fit], rest_length)
    if not check.success:
        return [f'the fit on 3 of every 4 samples did not converge ({check.reason})']

    def rms(index):
        return float(np.sqrt(np.mean((check.law.length(pressure[index]) - length[index]) ** 2)))

    return _fit.problems(True, '', rms(fit), rms(held), HELD_OUT_FLOOR, 'm')
