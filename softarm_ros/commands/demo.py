"""
``softarm demo``: the full stack in simulation (``make demo``), or the model demo alone.

Default: bring up the two-segment arm with ``--port`` on the simulated Arduino (serial_bridge_node
over a real pseudo-terminal, pressure controller, ik_node, shape_node in one process, real
time), send the Fig. 4-like tip goals of paper 000 with the 0.294 N load modelled, wait for
each to settle, print goal / reached tip / error / settle time and save
``out/demo_arm_stack.png`` and record the arm run into ``out/demo_bag/`` (a rosbag2 MCAP bag:
``softarm replay out/demo_bag --check``, or open it in the Foxglove app); then run the rPAM
joint with every controller mode on a sine (default and paper gains) and print amplitude, gain
and lag beside what paper 002 says. ``--hardware sim`` swaps the link for the lockstep
sim_hardware_node (faster than real time, settle times in simulated seconds). Exit 0 only if
every goal was reached within ``--tolerance-mm``. Sets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
and a ROS_DOMAIN_ID if unset. The stack logic lives in :mod:`softarm_ros.demos.stack`.

``--model-only``: the model demonstration (FK under the dead load, IK with and without gravity
compensation; :mod:`softarm_ros.demos.arm_model`), no ROS.
"""

from __future__ import annotations

from pathlib import Path
import sys

from softarm_ros.commands._common import (
    add_config,
    add_json,
    announce,
    print_json,
    print_table,
    progress,
)

COMMAND = ('demo',)
HELP = ('the full stack in simulation: arm tip goals through the ROS nodes, then the rPAM '
        'joint (--model-only: the arm model demo without ROS)')
TOLERANCE = 2e-3  # m, the simulated true tip must settle within this of each goal


def add_arguments(parser):
    add_config(parser, 'two_segment_arm')
    parser.add_argument('--out', default='out', metavar='DIR',
                        help='directory for the plot (created; default out/)')
    parser.add_argument('--no-plot', action='store_true', help='skip the PNG')
    parser.add_argument('--model-only', action='store_true',
                        help='only the model demo of the arm (FK/IK, no ROS nodes)')
    parser.add_argument('--tolerance-mm', type=float, default=TOLERANCE * 1e3, metavar='MM',
                        help=f'goal tolerance of the true tip (default {TOLERANCE * 1e3:g} mm)')
    parser.add_argument('--skip-joint', action='store_true', help='skip the rPAM joint part')
    parser.add_argument('--no-bag', action='store_true',
                        help='do not record the arm run (default: OUT/demo_bag, a rosbag2 '
                             'bag for softarm replay and the Foxglove app)')
    parser.add_argument('--closed-loop', action='store_true',
                        help='only the closed-loop part: an arm that is not the model (E +15 %%, '
                             "dead load +20 %%, or the profile's truth section) and a "
                             'simulated tip tracker; the seven goals open loop, then closed '
                             'loop; exit 0 only if every closed-loop error is within '
                             '--tolerance-mm (default 0.5 mm here)')
    parser.add_argument('--hardware', choices=('board', 'sim'), default=None,
                        help='board (default): serial_bridge_node and the simulated Arduino '
                             'on a pseudo-terminal, in real time; sim: the lockstep '
                             'sim_hardware_node, faster than real time. With --closed-loop '
                             'the default is sim (sim_hardware_node in real time, with its '
                             'tracker); board runs the closed loop through the link, the true '
                             "arm driven by the board's chamber pressures")
    add_json(parser)


def run(args) -> int:
    if args.model_only:
        return run_model_demo(args)
    if args.closed_loop:
        with progress('demo'):
            return run_closed_loop(args)
    with progress('demo'):
        return run_stack_demo(args)


def run_stack_demo(args) -> int:
    """Run the full stack: arm goals through the nodes, then the rPAM joint's controller modes."""
    import time

    from softarm_ros.nodes.runtime import ensure_network_env
    from softarm_ros.thread_priority import raise_priority

    ensure_network_env(private_domain=True)
    raise_priority()  # the stack and the board in this process: as softarm bringup does
    from softarm_ros.demos.arm_model import demo_targets
    from softarm_ros.demos.stack import plot_stack_demo, run_arm_stack, run_arm_stack_on_board
    from softarm_ros.models.discretized import arm_operating_point, PlanarArm
    from softarm_ros.profile import load_profile, section

    started = time.monotonic()
    profile = load_profile(args.config)
    arm_section = section(profile, 'arm')
    load, _ = arm_operating_point(arm_section)
    goals = demo_targets(PlanarArm.from_dict(arm_section), load)
    tolerance = args.tolerance_mm * 1e-3
    log = (lambda *a, **k: None) if args.json else print
    board = args.hardware != 'sim'
    where = ('the serial bridge and the simulated Arduino (real time)' if board
             else 'the lockstep simulated bench')
    log(f'Two-segment arm, full stack through {where}: {len(goals)} tip goals (paper 000 '
        f'Fig. 4-like), dead load ({load[0]:g}, {load[1]:g}) N modelled')
    bag = None if args.no_bag or not board else _fresh_bag_dir(Path(args.out) / 'demo_bag')
    if board:
        result = run_arm_stack_on_board(profile, goals, tolerance=tolerance, log=log,
                                        record=bag)
    else:
        result = run_arm_stack(profile, goals, tolerance=tolerance, log=log)
    plot_path = None
    if not args.no_plot:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        plot_path = out / 'demo_arm_stack.png'
        plot_stack_demo(result, plot_path)
        announce(plot_path)
    rows = [[f'{g.goal[0] * 1e3:.1f}', f'{g.goal[1] * 1e3:.1f}',
             f'{g.reached[0] * 1e3:.2f}', f'{g.reached[1] * 1e3:.2f}',
             f'{g.error * 1e3:.2f}', f'{g.predicted_error * 1e3:.2f}',
             f'{g.settle_time:.2f}', 'yes' if g.ok else 'NO'] for g in result.goals]
    joint = None if args.skip_joint else _joint_demo(log)
    joint_plot = None
    if joint is not None and not args.no_plot:
        from softarm_ros.demos.joint import plot_joint_sine

        joint_plot = Path(args.out) / 'demo_joint_sine.png'
        plot_joint_sine(joint, joint_plot)
        announce(joint_plot)
        joint = {k: v for k, v in joint.items() if k != 'traces'}
    elif joint is not None:
        joint = {k: v for k, v in joint.items() if k != 'traces'}
    elapsed = time.monotonic() - started
    if args.json:
        print_json({'goals': [g.goal for g in result.goals],
                    'reached': [g.reached for g in result.goals],
                    'error': [g.error for g in result.goals],
                    'predicted_error': [g.predicted_error for g in result.goals],
                    'settle_time': [g.settle_time for g in result.goals],
                    'tolerance': tolerance, 'joint': joint, 'elapsed': elapsed,
                    'hardware': 'board' if board else 'sim',
                    'link': {k: v for k, v in result.link.items() if k not in ('applied', 'bag')},
                    'bag': str(bag) if bag else None,
                    'plot': str(plot_path) if plot_path else None,
                    'joint_plot': str(joint_plot) if joint_plot else None, 'ok': result.ok})
    else:
        print()
        print_table(rows, header=['goal x mm', 'goal y mm', 'tip x mm', 'tip y mm', 'error mm',
                                  'pred. err mm', 'settle s', 'reached'])
        if result.link.get('bag'):
            print(result.link['bag'])
        clock = 'wall' if board else 'simulated'
        print(f'{"all" if result.ok else "NOT all"} goals reached within {args.tolerance_mm:g} '
              f'mm (settle times in {clock} seconds)')
        if joint is not None:
            _print_joint(joint)
        print(f'demo took {elapsed:.1f} s')
    return 0 if result.ok else 1


def run_closed_loop(args) -> int:
    """Run the closed-loop demo: the mismatched arm open loop, then closed loop."""
    import math
    import time

    from softarm_ros.nodes.runtime import ensure_network_env
    from softarm_ros.thread_priority import raise_priority

    ensure_network_env(private_domain=True)
    raise_priority()
    from softarm_ros.demos.arm_model import demo_targets
    from softarm_ros.demos.closed_loop import (
        plot_closed_loop,
        run_closed_loop_demo,
        run_closed_loop_on_board,
        write_profile_with_truth,
    )
    from softarm_ros.models.discretized import arm_operating_point, PlanarArm
    from softarm_ros.profile import load_profile, section

    started = time.monotonic()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    profile = write_profile_with_truth(load_profile(args.config),
                                       out / 'demo_closed_loop_profile.yaml')
    announce(profile['_path'])
    arm_section = section(profile, 'arm')
    goals = demo_targets(PlanarArm.from_dict(arm_section), arm_operating_point(arm_section)[0])
    tolerance = (args.tolerance_mm if args.tolerance_mm != TOLERANCE * 1e3 else 0.5) * 1e-3
    log = (lambda *a, **k: None) if args.json else print
    run_demo = run_closed_loop_on_board if args.hardware == 'board' else run_closed_loop_demo
    result = run_demo(profile, goals, tolerance=tolerance, log=log)
    plot_path = None
    if not args.no_plot:
        plot_path = out / 'demo_closed_loop.png'
        plot_closed_loop(result, plot_path)
        announce(plot_path)
    ok = all(e <= tolerance for e in result['closed_loop_errors'])
    if args.json:
        print_json({'open_loop_errors': result['open_loop_errors'],
                    'closed_loop_errors': result['closed_loop_errors'],
                    'settle_times': [s if math.isfinite(s) else None
                                     for s in result['settle_times']],
                    'truth': result['truth'], 'goals': result['goals'],
                    'tolerance': tolerance, 'elapsed': time.monotonic() - started,
                    'plot': str(plot_path) if plot_path else None, 'ok': ok})
    else:
        rows = [[f'{g[0] * 1e3:.1f}', f'{g[1] * 1e3:.1f}', f'{o * 1e3:.2f}', f'{c * 1e3:.3f}',
                 f'{s:.2f}' if math.isfinite(s) else 'never', 'yes' if c <= tolerance else 'NO']
                for g, o, c, s in zip(result['goals'], result['open_loop_errors'],
                                      result['closed_loop_errors'], result['settle_times'],
                                      strict=True)]
        print()
        print_table(rows, header=['goal x mm', 'goal y mm', 'open loop err mm',
                                  'closed loop err mm', f'within {tolerance * 1e3:g} mm after s',
                                  'reached'])
        print(f'{"all" if ok else "NOT all"} goals reached closed loop within '
              f'{tolerance * 1e3:g} mm (true tip; times in wall seconds)')
    return 0 if ok else 1


def _fresh_bag_dir(path: Path) -> Path:
    """``path`` emptied of the previous demo's recording (only a bag's own files go)."""
    if path.is_dir():
        for item in path.iterdir():
            if item.name == 'metadata.yaml' or item.suffix == '.mcap':
                item.unlink()
    return path


def _joint_demo(log):
    """Run the rPAM joint's controller modes on a sine (paper 002); None if unavailable."""
    try:
        from softarm_ros.demos.joint import run_joint_sine
    except ImportError:
        log('rPAM joint: the SM/SM+FF simulation is not available in this build')
        return None
    return run_joint_sine()


def _print_joint(joint) -> None:
    from softarm_ros.demos.joint import joint_rows

    print()
    print(f'rPAM joint tracking a {joint["amplitude_deg"]:g} deg, {joint["frequency"]:g} Hz '
          f'sine (reference amplitude {joint["amplitude_deg"]:g} deg; the valves at full swing '
          f'reach {joint["valve_bound_deg"]:.1f} deg at this frequency):')
    header, rows = joint_rows(joint)
    print_table(rows, header=header)
    print('gain = joint amplitude / reference amplitude; lag = phase lag of the joint. The paper '
          'gains amplify the sine (gain > 1): on this plant their loop has a ~30 deg phase '
          'margin (docs/models.md, paper 002).')


def run_model_demo(args) -> int:
    """Run the model demo: FK under load, IK with and without gravity compensation."""
    from softarm_ros.demos.arm_model import demo_rows, plot_arm_demo, run_arm_demo
    from softarm_ros.models.discretized import arm_operating_point, PlanarArm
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
        try:
            plot_arm_demo(result, plot_path)
            announce(plot_path)
        except ImportError:
            print('softarm: matplotlib is not installed (pip extra "plot"); no plot',
                  file=sys.stderr)
            plot_path = None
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
        print('all targets reached' if result.ok else 'NOT all targets reached')
    return 0 if result.ok else 1
