"""
Node suite: pressure → valve_command latency through a controller node; loop-rate jitter.

Latency: a probe publishes one ``pressure`` reading and waits for the ``valve_command`` it
causes (ping-pong, one message in flight), through pressure_controller_node, under the
multi-threaded executor ``softarm bringup`` uses, the single-threaded executor and the
EventsExecutor. Baseline in the same run: a bare echo node (subscribe, publish the same
array) under the same executor, i.e. the cost of the middleware and the executor alone.

Jitter: joint_controller_node in timer mode at 30 Hz (the PWM rate) and 200 Hz, fed encoder
readings at 100 Hz; the period error of its ``valve_command`` stream as received by the probe
(|Δt − 1/rate|, median and p99). Baseline: a bare rclpy timer node publishing at the same rate.
All in one process on loopback, ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.
"""

from __future__ import annotations

import threading
import time

import numpy as np

NAME = 'nodes'
ENCODER_PERIOD = 0.01  # s, encoder readings at 100 Hz (the board's report period)
TITLE = 'node suite: pressure -> valve_command latency; controller loop-rate jitter'


class _Spinner:
    """An executor spinning ``nodes`` in a background thread, in its own context."""

    def __init__(self, executor_kind: str, make_nodes) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
        from rclpy.experimental import EventsExecutor

        self.context = Context()
        rclpy.init(context=self.context)
        kinds = {'multi-threaded': lambda: MultiThreadedExecutor(
                     num_threads=4, context=self.context),
                 'single-threaded': lambda: SingleThreadedExecutor(context=self.context),
                 'events': lambda: EventsExecutor(context=self.context)}
        self.executor = kinds[executor_kind]()
        self.nodes = make_nodes(self.context)
        for node in self.nodes:
            self.executor.add_node(node)
        from softarm_ros.nodes.runtime import ExecutorThread

        self._spinner = ExecutorThread(self.executor, name='bench-nodes')

    def close(self) -> None:
        import rclpy

        self._spinner.stop(timeout=10.0)
        for node in self.nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _probe(context, record_topic: str, rate_topic: str | None = None, rate_hz: float = 0.0):
    """Return a probe node recording arrival times of ``record_topic`` (Float64MultiArray)."""
    from rclpy.node import Node
    from softarm_ros.nodes.qos import COMMAND_QOS
    from std_msgs.msg import Float64MultiArray

    node = Node('bench_probe', namespace='/softarm', context=context)
    node.arrivals = []
    node.event = threading.Event()

    def on_msg(msg) -> None:
        node.arrivals.append(time.perf_counter())
        node.event.set()

    node.create_subscription(Float64MultiArray, record_topic, on_msg, COMMAND_QOS)
    return node


def _echo(context):
    """Baseline: pressure in, the same array out on valve_command (no controller)."""
    from rclpy.node import Node
    from softarm_ros.nodes.qos import COMMAND_QOS, SENSOR_QOS
    from std_msgs.msg import Float64MultiArray

    node = Node('bench_echo', namespace='/softarm', context=context)
    pub = node.create_publisher(Float64MultiArray, 'valve_command', COMMAND_QOS)
    node.create_subscription(Float64MultiArray, 'pressure', pub.publish, SENSOR_QOS)
    return node


def _latency(executor_kind: str, with_controller: bool, samples: int) -> np.ndarray:
    from softarm_ros.nodes.pressure_controller_node import PressureControllerNode
    from softarm_ros.nodes.qos import SENSOR_QOS
    from std_msgs.msg import Float64MultiArray

    def make(context):
        target = (PressureControllerNode(context=context, overrides={'sensor_timeout': 60.0})
                  if with_controller else _echo(context))
        return [target, _probe(context, 'valve_command')]

    spinner = _Spinner(executor_kind, make)
    probe = spinner.nodes[-1]
    pub = probe.create_publisher(Float64MultiArray, 'pressure', SENSOR_QOS)
    reading = Float64MultiArray(data=[10e3, 0.0, 5e3, 0.0])
    deadline = time.monotonic() + 20.0
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.3)  # discovery settles
    durations = []
    for i in range(samples + 20):
        probe.event.clear()
        start = time.perf_counter()
        pub.publish(reading)
        if not probe.event.wait(1.0):
            continue  # a best-effort reading lost: not a latency sample
        if i >= 20:
            durations.append(probe.arrivals[-1] - start)
        time.sleep(0.002)
    spinner.close()
    return np.array(durations)


def _jitter(rate: float, with_controller: bool, duration: float,
            executor_kind: str = 'multi-threaded') -> np.ndarray:
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from softarm_ros.nodes.joint_controller_node import JointControllerNode
    from softarm_ros.nodes.qos import COMMAND_QOS, SENSOR_QOS
    from std_msgs.msg import Float64MultiArray

    def bare_timer(context):
        node = Node('bench_timer', namespace='/softarm', context=context)
        pub = node.create_publisher(Float64MultiArray, 'valve_command', COMMAND_QOS)
        msg = Float64MultiArray(data=[0.5, 0.5])
        node.create_timer(1.0 / rate, lambda: pub.publish(msg))
        return node

    def make(context):
        target = (JointControllerNode(context=context, overrides={'rate': rate})
                  if with_controller else bare_timer(context))
        feeder = Node('bench_encoder', namespace='/softarm', context=context)
        joint_pub = feeder.create_publisher(JointState, 'joint_states', SENSOR_QOS)
        state = JointState(name=['rpam_joint'], position=[0.0])
        feeder.create_timer(ENCODER_PERIOD, lambda: joint_pub.publish(state))
        return [target, feeder, _probe(context, 'valve_command')]

    spinner = _Spinner(executor_kind, make)
    probe = spinner.nodes[-1]
    time.sleep(1.0)
    start = len(probe.arrivals)
    time.sleep(duration)
    arrivals = np.array(probe.arrivals[start:])
    spinner.close()
    return np.abs(np.diff(arrivals) - 1.0 / rate)


def run(quick: bool) -> list[dict]:
    from softarm_ros.nodes.runtime import ensure_network_env

    ensure_network_env(private_domain=True)
    samples = 100 if quick else 1000
    rows = []
    for kind in ('multi-threaded', 'single-threaded', 'events'):
        base = _latency(kind, False, samples)
        ctl = _latency(kind, True, samples)
        rows.append({'case': f'latency pressure->valve_command, pressure_controller_node, '
                             f'{kind}', 'median_s': float(np.median(ctl)),
                     'p99_s': float(np.percentile(ctl, 99)), 'n': int(ctl.size),
                     'vs_echo': float(np.median(ctl) / np.median(base))})
        rows.append({'case': f'latency, bare echo node (baseline), {kind}',
                     'median_s': float(np.median(base)), 'p99_s': float(np.percentile(base, 99)),
                     'n': int(base.size)})
    duration = 3.0 if quick else 20.0
    for rate, kind in ((30.0, 'multi-threaded'), (200.0, 'multi-threaded'),
                       (30.0, 'events'), (200.0, 'events')):
        ctl = _jitter(rate, True, duration, kind)
        base = _jitter(rate, False, duration, kind)
        rows.append({'case': f'period error, joint_controller_node timer at {rate:g} Hz, '
                             f'{kind}',
                     'median_s': float(np.median(ctl)), 'p99_s': float(np.percentile(ctl, 99)),
                     'n': int(ctl.size), 'rate_hz': float(ctl.size / duration)})
        rows.append({'case': f'period error, bare timer (baseline) at {rate:g} Hz, {kind}',
                     'median_s': float(np.median(base)), 'p99_s': float(np.percentile(base, 99)),
                     'n': int(base.size), 'rate_hz': float(base.size / duration)})
    return rows
