"""``softarm sim joint``: the rPAM joint of paper 002 under SM or SM+FF control, to a CSV.

CSV columns ``t,reference,angle,duty`` (s, rad, rad, 0..1): one row per controller period
(100 Hz); ``angle`` is the encoder reading the controller saw, ``duty`` the duty of rpam_1's
valve (rpam_2 gets 1 - duty). Same seed, same bytes.
"""

from __future__ import annotations

import math

from softarm_ros.commands._common import add_config, add_json, print_json, print_table

COMMAND = ('sim', 'joint')
HELP = 'simulate the antagonistic rPAM joint under sliding-mode (+ feedforward) control'


def add_arguments(parser):
    parser.add_argument('--controller', choices=('sm', 'smff'), required=True,
                        help='sliding mode (eq. 23) or sliding mode + feedforward (eq. 25)')
    parser.add_argument('--reference', choices=('step', 'sine'), required=True,
                        help='step to +amplitude at t = 0, or amplitude*sin(2 pi f t)')
    parser.add_argument('--amplitude-deg', type=float, default=10.0, metavar='A',
                        help='step size or sine amplitude [deg] (default 10)')
    parser.add_argument('--frequency', type=float, default=0.2, metavar='HZ',
                        help='sine frequency [Hz] (default 0.2)')
    parser.add_argument('--duration', type=float, default=10.0, metavar='S',
                        help='simulated time [s] (default 10)')
    parser.add_argument('--disturbance-torque', type=float, default=0.0, metavar='NM',
                        help='external torque [N m] on the joint, + = positive rotation')
    parser.add_argument('--disturbance-time', type=float, default=0.0, metavar='S',
                        help='time the disturbance torque starts [s] (default 0)')
    parser.add_argument('--seed', type=int, default=0, help='plant seed (default 0)')
    parser.add_argument('--csv', required=True, metavar='PATH', help='output CSV')
    parser.add_argument('--plot', metavar='PATH', help='also write a PNG of reference/response')
    add_config(parser, 'rpam_joint')
    parser.add_argument('--plant', choices=('pneumatic', 'identified'), default='pneumatic',
                        help='valves + rPAM model (default) or eq. 12 as identified')
    add_json(parser)


def build(profile, controller: str, plant_kind: str, seed: int):
    """(plant, controller) from a loaded profile."""
    from softarm_ros.control.feedforward import FeedforwardMap
    from softarm_ros.control.sliding_mode import SlidingModeController, SlidingModeParams
    from softarm_ros.profile import section
    from softarm_ros.sim.joint import joint_plant_from_profile

    plant = joint_plant_from_profile(profile, drive=plant_kind, seed=seed)
    params = SlidingModeParams.from_dict(section(profile, 'joint_controller'))
    fmap = FeedforwardMap.from_dict(section(profile, 'feedforward')) if controller == 'smff' \
        else None
    return plant, SlidingModeController(params, fmap)


def write_csv(path: str, run) -> None:
    """Rows t,reference,angle,duty with fixed formatting (byte-reproducible)."""
    with open(path, 'w', encoding='utf-8', newline='\n') as stream:
        stream.write('t,reference,angle,duty\n')
        for t, r, a, d in zip(run.t, run.reference, run.angle, run.duty, strict=True):
            stream.write(f'{t:.4f},{r:.9f},{a:.9f},{d:.9f}\n')


def plot(path: str, run, title: str) -> None:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(8, 5))
    top.plot(run.t, [math.degrees(v) for v in run.reference], 'k--', label='reference')
    top.plot(run.t, [math.degrees(v) for v in run.angle], 'C0', label='encoder angle')
    top.set_ylabel('angle [deg]')
    top.legend(loc='best')
    top.set_title(title)
    bottom.plot(run.t, run.duty, 'C1')
    bottom.set_ylabel('duty rpam_1')
    bottom.set_xlabel('t [s]')
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def run(args) -> int:
    from softarm_ros.profile import load_profile
    from softarm_ros.sim import closed_loop as cl

    if not math.isfinite(args.duration) or args.duration <= 0.0:
        raise ValueError(f'--duration must be > 0, got {args.duration}')
    if not math.isfinite(args.disturbance_torque) or not math.isfinite(args.disturbance_time):
        raise ValueError('--disturbance-torque and --disturbance-time must be finite')
    amplitude = math.radians(args.amplitude_deg)
    reference = cl.reference_signal(args.reference, amplitude, args.frequency)
    plant, controller = build(load_profile(args.config), args.controller, args.plant, args.seed)
    result = cl.run_closed_loop(plant, controller, reference, args.duration,
                                disturbance_torque=args.disturbance_torque,
                                disturbance_time=args.disturbance_time)
    write_csv(args.csv, result)
    summary = {'controller': args.controller, 'reference': args.reference, 'plant': args.plant,
               'duration': args.duration, 'rows': int(result.t.size),
               'rms_error_deg': math.degrees(cl.rms_error(result)), 'csv': args.csv}
    if args.reference == 'step':
        summary['reaching_time_5pct'] = cl.reaching_time(result.t, result.true_angle,
                                                         amplitude, 0.0)
    elif args.duration >= max(2.0 + 2.0 / args.frequency, 1.0 / args.frequency + 2.0):
        ratio, lag = cl.frequency_response(result, args.frequency)
        summary['amplitude_ratio'] = ratio
        summary['phase_lag_deg'] = math.degrees(lag)
    if args.plot:
        plot(args.plot, result, f'{args.controller.upper()} {args.reference} '
                                f'{args.amplitude_deg:g} deg')
        summary['plot'] = args.plot
    if args.json:
        print_json(summary)
    else:
        print_table(list(summary.items()), header=('quantity', 'value'))
    return 0
