"""``softarm demo``: for now the model demonstration of the two-segment arm (paper 000 Fig. 4).

FK under the dead load, then IK to a jagged set of targets with and without gravity
compensation, printed as a table and saved as a PNG. Exit 0 only if the compensated IK
reaches every target. The logic lives in :mod:`softarm_ros.arm_demo`.
"""

from __future__ import annotations

from pathlib import Path

from softarm_ros.commands._common import add_config, add_json, print_json, print_table

COMMAND = ('demo',)
HELP = 'model demonstration: FK under load and IK with/without gravity compensation'


def add_arguments(parser):
    add_config(parser, 'two_segment_arm')
    parser.add_argument('--out', default='out', metavar='DIR',
                        help='directory for the plot (created; default out/)')
    parser.add_argument('--no-plot', action='store_true', help='skip the PNG')
    add_json(parser)


def run(args) -> int:
    from softarm_ros.arm_demo import demo_rows, plot_arm_demo, run_arm_demo
    from softarm_ros.models.discretized import PlanarArm, arm_operating_point
    from softarm_ros.profile import load_profile, section

    arm_section = section(load_profile(args.config), 'arm')
    arm = PlanarArm.from_dict(arm_section)
    load, max_pressure = arm_operating_point(arm_section)
    result = run_arm_demo(arm, load, max_pressure)
    plot_path = None
    if not args.no_plot:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        plot_path = out / 'arm_model_demo.png'
        plot_arm_demo(result, plot_path)
    fk = result.fk
    load_text = f'({load[0]:g}, {load[1]:g}) N'
    if args.json:
        print_json({'targets': result.targets, 'dead_load': load,
                    'pressures': result.pressures, 'reached': result.reached,
                    'miss': result.miss, 'success': result.success,
                    'fk': {'pressures': fk['pressures'], 'unloaded_tip': fk['unloaded'].tip,
                           'loaded_tip': fk['loaded'].tip},
                    'plot': str(plot_path) if plot_path else None, 'ok': result.ok})
    else:
        p = fk['pressures']
        print(f'FK at p = {p[0]:g}, {p[1]:g} Pa:')
        print_table([['unloaded', *fk['unloaded'].tip], [f'load {load_text}', *fk['loaded'].tip]],
                    header=['case', 'tip x m', 'tip y m', 'heading rad'])
        print(f'\nIK to {len(result.targets)} targets (Fig. 4-like), the arm carrying '
              f'{load_text}; "comp" models the load, "no-comp" ignores it:')
        header, rows = demo_rows(result)
        print_table(rows, header=header)
        print(f'\nmean miss: compensated {result.miss["compensated"].mean() * 1e3:.3g} mm, '
              f'uncompensated {result.miss["uncompensated"].mean() * 1e3:.3g} mm')
        if plot_path:
            print(f'plot: {plot_path}')
        print('all targets reached' if result.ok else 'NOT all targets reached')
    return 0 if result.ok else 1
