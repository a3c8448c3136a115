"""
``softarm replay BAG_DIR``: republish a recording, or ``--check`` it against the models.

Replay: every recorded topic (or ``--topics``) goes out with its original timing (``--rate``
scales it), as the recorded bytes, and ``/clock`` carries the bag's time so nodes started with
``use_sim_time:=true`` follow it (a recorded ``/clock`` is not replayed unless named). Runs
with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and ROS_DOMAIN_ID=42 unless they are set.

``--check`` (no ROS needed): re-runs shape_node's model on the recorded ``pressure`` readings
and compares with the recorded ``tip_pose`` (within ``--tolerance`` m), and ik_node's solver on
the recorded ``tip_goal`` against the recorded ``pressure_setpoint``; prints every mismatch with
its time (s since the bag's start); exit status 0 when everything matches, 2 otherwise. The
profile and node parameters come from the bag (``--config`` overrides the profile).
"""

from __future__ import annotations

import argparse
import signal
import threading

from softarm_ros.commands._common import add_json, print_json, print_table

COMMAND = ('replay',)
HELP = 'republish a recorded bag with its timing and /clock, or --check it against the models'
MISMATCH_STATUS = 2


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('bag', metavar='BAG_DIR', help='rosbag2 bag directory (MCAP storage)')
    parser.add_argument('--rate', type=float, default=1.0, metavar='X',
                        help='replay speed: recorded seconds per wall second (default 1)')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='only these topics (relative names are in /softarm)')
    parser.add_argument('--no-clock', action='store_true', help='do not publish /clock')
    parser.add_argument('--wait', type=float, default=2.0, metavar='S',
                        help='wait up to S s for every topic to have a subscriber before '
                             'starting (default 2)')
    parser.add_argument('--check', action='store_true',
                        help='re-run shape_node (and ik_node) on the recorded inputs and '
                             'compare with the recorded outputs instead of replaying')
    parser.add_argument('--config', metavar='PROFILE',
                        help='--check: this profile instead of the one stored in the bag')
    parser.add_argument('--tolerance', type=float, default=None, metavar='M',
                        help='--check: largest tip difference [m] (default 1e-9)')
    add_json(parser)


def run(args: argparse.Namespace) -> int:
    if args.check:
        return run_check(args)
    return run_replay(args)


def run_check(args: argparse.Namespace) -> int:
    from softarm_ros.recording.check import check_bag, TOLERANCE

    report = check_bag(args.bag, config=args.config,
                       tolerance=TOLERANCE if args.tolerance is None else args.tolerance)
    mismatches = [{'kind': m.kind, 'time': m.time, 'stamp': m.stamp, 'message': m.message,
                   **m.detail} for m in report.mismatches]
    if args.json:
        print_json({'bag': args.bag, 'model': report.model, 'tips': report.tips,
                    'tips_checked': report.tips_checked,
                    'largest_tip_difference': report.largest_tip_difference,
                    'goals': report.goals, 'closed_loop_goals': report.closed_loop_goals,
                    'deadline_goals': report.deadline_goals,
                    'setpoints': report.setpoints,
                    'matched_inputs': report.matched_inputs,
                    'mismatches': mismatches, 'ok': report.ok})
    else:
        print_table([['model', report.model],
                     ['tip poses', f'{report.tips} recorded, {report.tips_checked} reproduced'],
                     ['largest tip difference [m]', f'{report.largest_tip_difference:.3g}'],
                     ['goals / setpoints', f'{report.goals} / {report.setpoints}'],
                     ['closed-loop goals (not compared)', report.closed_loop_goals],
                     ['deadline-stopped goals (judged by their tip)', report.deadline_goals],
                     ['mismatches', len(report.mismatches)]])
        for m in report.mismatches:
            print(f'mismatch ({m.kind}) at t={m.time:.3f} s: {m.message}')
        print('check passed' if report.ok else 'check FAILED')
    return 0 if report.ok else MISMATCH_STATUS


def run_replay(args: argparse.Namespace) -> int:
    from softarm_ros.nodes.runtime import ensure_network_env
    from softarm_ros.recording.bag import BagReader

    reader = BagReader(args.bag)
    ensure_network_env()
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions
    from softarm_ros.recording.player import Player

    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set())
                for sig in (signal.SIGINT, signal.SIGTERM)}
    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = Node('softarm_replay', context=context, enable_rosout=False,
                start_parameter_services=False)
    try:
        player = Player(reader, node, topics=args.topics, rate=args.rate,
                        clock=not args.no_clock)
        print(f'replaying {reader.mcap_path} at {args.rate:g}x '
              f'({len(player.topics)} topics{", /clock" if not args.no_clock else ""})',
              flush=True)
        summary = player.play(stop, wait_for_subscribers=args.wait)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if args.json:
        print_json({'bag': args.bag, 'counts': summary.counts, 'bag_seconds': summary.bag_seconds,
                    'wall_seconds': summary.wall_seconds, 'clock': summary.clock_messages})
    else:
        print(summary.line(args.bag))
    return 0
