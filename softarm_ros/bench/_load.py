"""
Load for benchmarks and load tests: a flood of tip goals, and CPU burners.

Both run as separate processes, the way a user's operator script and a busy machine load a
stack: the process being measured shares nothing with them but the CPU and the loopback DDS.

``python -m softarm_ros.bench._load flood --rate 1000 --duration 30 --final 0.1245 -0.0592``
publishes random tip goals (uniform in the workspace box, frame ``softarm_base``) at ``rate``
per second for ``duration`` s, then the ``--final`` goal, and prints one JSON line with what it
sent. :class:`CpuBurners` starts processes that spin on the CPU until stopped;
``python -m softarm_ros.bench._load burn --count 2 -- COMMAND ...`` runs a command beside them
(``make test-stress``). ``probe --topic T ...`` records when messages arrive, and ``goals``
sends goals one after another (for a stack split over machines).

Every process that starts rclpy here keeps DDS on the loopback interface
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) unless its caller chose a range (inside the
network namespaces of :mod:`softarm_ros.bench._netns`: that link's subnet).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

ARM_WORKSPACE = (-0.05, 0.16, -0.14, 0.13)  # m, the arm profile's ik_node box
BATCH_PERIOD = 0.005  # s: goals are published in small batches on this period


class CpuBurners:
    """``count`` processes that each keep one core busy (pure Python loop) until stopped."""

    def __init__(self, count: int = 2) -> None:
        self.count = int(count)
        self._procs: list[subprocess.Popen] = []

    def start(self) -> 'CpuBurners':
        self._procs = [subprocess.Popen([sys.executable, '-c', 'while True: pass'],
                                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                       for _ in range(self.count)]
        return self

    def stop(self) -> None:
        for proc in self._procs:
            proc.kill()
        for proc in self._procs:
            proc.wait(timeout=10)
        self._procs = []

    def __enter__(self) -> 'CpuBurners':
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def flood_goals(rate: float, duration: float, final=None, seed: int = 0,
                namespace: str = '/softarm', workspace=ARM_WORKSPACE,
                wait_for_subscriber: float = 30.0, settle: float = 0.0) -> dict:
    """
    Publish random ``tip_goal`` messages at ``rate`` [1/s] for ``duration`` [s].

    Goals are uniform in ``workspace`` = (x_min, x_max, y_min, y_max) [m], z = 0, frame
    ``softarm_base``. ``final`` (x, y) [m], if given, is published last. Waits up to
    ``wait_for_subscriber`` s for ik_node first, then ``settle`` s more, so that the flood
    starts after this process's participant has been discovered (a participant joining the
    domain can hold a publish in every other process for ~0.35 s: docs/architecture.md,
    "A new participant"). Returns counts, the monotonic time the subscriber matched
    (``joined``) and the flood's monotonic start and end times [s].
    """
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    from geometry_msgs.msg import PointStamped
    import rclpy
    from rclpy.context import Context
    from softarm_ros.nodes.base import BASE_FRAME
    from softarm_ros.nodes.qos import COMMAND_QOS

    rng = np.random.default_rng(seed)
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node('goal_flood', namespace=namespace, context=context)
    try:
        pub = node.create_publisher(PointStamped, 'tip_goal', COMMAND_QOS)
        deadline = time.monotonic() + wait_for_subscriber
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        joined = time.monotonic()
        time.sleep(max(0.0, settle))
        msg = PointStamped()
        msg.header.frame_id = BASE_FRAME
        x_min, x_max, y_min, y_max = workspace
        sent = 0
        start = time.monotonic()
        end = start + duration
        while True:
            now = time.monotonic()
            if now >= end:
                break
            due = int((now - start) * rate) + 1
            for x, y in zip(rng.uniform(x_min, x_max, due - sent),
                            rng.uniform(y_min, y_max, due - sent), strict=True):
                msg.point.x, msg.point.y = float(x), float(y)
                pub.publish(msg)
            sent = max(sent, due)
            time.sleep(BATCH_PERIOD)
        flood_end = time.monotonic()
        if final is not None:
            msg.point.x, msg.point.y = float(final[0]), float(final[1])
            pub.publish(msg)
            time.sleep(0.5)  # a reliable publisher hands the last goal over before it goes
        return {'sent': sent, 'final': list(final) if final is not None else None,
                'joined': joined, 'start': start, 'end': flood_end,
                'rate': sent / max(flood_end - start, 1e-9)}
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def send_goals(goals, hold: float, namespace: str = '/softarm',
               wait_for_subscriber: float = 60.0, ready=(), settle: float = 0.0) -> dict:
    """
    Publish each (x, y) goal [m] in turn and hold it ``hold`` s; return when each was sent.

    For a stack split over machines: the sender runs where the IK runs, and the caller judges
    from its own truth whether each goal was reached in its window. ``ready``: topics (relative
    to ``namespace``) that must have a subscriber somewhere in the graph before the first goal
    goes out, e.g. ``pressure_setpoint`` when the pressure controller runs on another host.
    ``settle`` [s]: wait this long after that before the first goal. This sender's view of the
    graph says the subscriber exists, not that the IK node's own publisher has matched it yet
    (each process is a participant of its own; across a link the matching can lag the view).
    """
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    from geometry_msgs.msg import PointStamped
    import rclpy
    from rclpy.context import Context
    from softarm_ros.nodes.base import BASE_FRAME
    from softarm_ros.nodes.qos import COMMAND_QOS

    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node('goal_sender', namespace=namespace, context=context)
    try:
        pub = node.create_publisher(PointStamped, 'tip_goal', COMMAND_QOS)
        deadline = time.monotonic() + wait_for_subscriber
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        if pub.get_subscription_count() == 0:
            raise RuntimeError(f'no subscriber on {namespace}/tip_goal')
        for topic in ready:
            name = f'{namespace.rstrip("/")}/{topic}'
            while node.count_subscribers(name) == 0 and time.monotonic() < deadline:
                time.sleep(0.05)
            if node.count_subscribers(name) == 0:
                raise RuntimeError(f'no subscriber on {name}')
        time.sleep(settle)
        sent = []
        msg = PointStamped()
        msg.header.frame_id = BASE_FRAME
        for x, y in goals:
            msg.point.x, msg.point.y = float(x), float(y)
            pub.publish(msg)
            sent.append(time.monotonic())
            time.sleep(hold)
        return {'sent': sent, 'goals': [list(map(float, g)) for g in goals], 'hold': hold}
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def probe_arrivals(topics, duration: float, namespace: str = '/softarm') -> dict:
    """
    Record the arrival times (monotonic [s]) of ``Float64MultiArray`` topics.

    For ``duration`` s or until SIGINT. Prints ``{"ready": t}`` on stdout once subscribed, so a
    caller knows when to begin; returns ``{"arrivals": {topic: [t, ...]}}``. Monotonic times
    compare across processes, and across network namespaces of one machine (one kernel clock).
    """
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    import signal
    import threading

    from softarm_ros.bench._stack import ArrivalProbe

    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    probe = ArrivalProbe('latency_probe', topics, namespace=namespace)
    try:
        print(json.dumps({'ready': time.monotonic()}), flush=True)
        stop.wait(duration)
        return {'arrivals': {topic: list(times) for topic, times in probe.arrivals.items()}}
    finally:
        probe.close()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='python -m softarm_ros.bench._load',
                                     description=__doc__.strip().split('\n\n')[0])
    sub = parser.add_subparsers(dest='what', required=True)
    flood = sub.add_parser('flood', help='publish random tip goals at a rate')
    flood.add_argument('--rate', type=float, default=1000.0, help='goals per second')
    flood.add_argument('--duration', type=float, default=30.0, help='seconds of flood')
    flood.add_argument('--final', type=float, nargs=2, metavar=('X', 'Y'),
                       help='goal published after the flood [m]')
    flood.add_argument('--seed', type=int, default=0)
    flood.add_argument('--namespace', default='/softarm')
    flood.add_argument('--settle', type=float, default=0.0, metavar='S',
                       help='seconds to wait after ik_node matched before the flood starts')
    goals = sub.add_parser('goals', help='publish goals in turn, each held for a while')
    goals.add_argument('--goal', type=float, nargs=2, action='append', metavar=('X', 'Y'),
                       required=True, help='a goal [m]; repeat for more')
    goals.add_argument('--hold', type=float, default=4.0, help='seconds each goal is held')
    goals.add_argument('--namespace', default='/softarm')
    goals.add_argument('--ready', nargs='*', default=[], metavar='TOPIC',
                       help='topics that must have a subscriber before the first goal')
    goals.add_argument('--settle', type=float, default=0.0, metavar='S',
                       help='seconds to wait after --ready before the first goal (endpoint '
                            'matching across hosts can lag the graph)')
    probe = sub.add_parser('probe', help='record arrival times of Float64MultiArray topics')
    probe.add_argument('--topic', action='append', required=True,
                       help='a topic (relative to --namespace); repeat for more')
    probe.add_argument('--duration', type=float, default=600.0,
                       help='seconds at most (SIGINT ends it sooner)')
    probe.add_argument('--namespace', default='/softarm')
    burn = sub.add_parser('burn', help='run a command with CPU burners beside it')
    burn.add_argument('--count', type=int, default=2, help='burning processes')
    burn.add_argument('command', nargs=argparse.REMAINDER,
                      help='the command (after --); its exit status is returned')
    args = parser.parse_args(argv)
    if args.what == 'burn':
        command = args.command[1:] if args.command[:1] == ['--'] else args.command
        if not command:
            parser.error('burn needs a command after --')
        with CpuBurners(args.count):
            return subprocess.call(command)
    if args.what == 'goals':
        print(json.dumps(send_goals(args.goal, args.hold, namespace=args.namespace,
                                    ready=args.ready, settle=args.settle)), flush=True)
        return 0
    if args.what == 'probe':
        print(json.dumps(probe_arrivals(args.topic, args.duration, args.namespace)), flush=True)
        return 0
    if args.what == 'flood':
        result = flood_goals(args.rate, args.duration, final=args.final, seed=args.seed,
                             namespace=args.namespace, settle=args.settle)
        print(json.dumps(result), flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
