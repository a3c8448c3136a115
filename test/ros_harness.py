"""
In-process ROS harness for integration tests: real nodes, real messages, one executor.

Each :class:`RosHarness` owns its own rclpy context, an executor spinning in a background
thread and a probe node that records messages. Every wait has a timeout.

The default executor is rclpy's EventsExecutor: measured here, a lockstep arm stack (sim,
pressure controller, IK, shape) ran 35 s of simulated time in 5.6 s of wall time with it and in
165-185 s with the MultiThreadedExecutor, whose Python wait-set rebuilding dominates the CPU
(docs/benchmarks.md, "Node suite"). ``executor='multi-threaded'`` is still available; bringup
itself is tested with its multi-threaded default in test_bringup.py (a subprocess).
"""

from __future__ import annotations

import threading
import time
from typing import Any, Callable

import rclpy
from rclpy.context import Context
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from softarm_ros.nodes.messages import stamp_seconds
from softarm_ros.nodes.qos import COMMAND_QOS, SENSOR_QOS
from softarm_ros.nodes.runtime import ExecutorThread as Spinner  # also for the tests

NAMESPACE = '/softarm'


class Recorder:
    """Messages of one topic with the wall time they arrived."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.items: list[tuple[float, Any]] = []

    def __call__(self, msg: Any) -> None:
        with self.lock:
            self.items.append((time.monotonic(), msg))

    def stamped(self) -> list[tuple[float, Any]]:
        """(arrival time [s, time.monotonic], message) pairs, oldest first (a copy)."""
        with self.lock:
            return list(self.items)

    def messages(self) -> list:
        with self.lock:
            return [m for _, m in self.items]

    def last(self):
        with self.lock:
            return self.items[-1][1] if self.items else None

    def __len__(self) -> int:
        with self.lock:
            return len(self.items)


class RosHarness:
    """Start nodes in-process; record topics; publish; wait with timeouts."""

    def __init__(self, threads: int = 4, executor: str = 'events') -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        if executor == 'events':
            # One thread, timers that hold their rate on a loaded machine (docs/benchmarks.md).
            from rclpy.experimental import EventsExecutor

            self.executor = EventsExecutor(context=self.context)
        else:
            self.executor = MultiThreadedExecutor(num_threads=threads, context=self.context)
        self.probe = Node('probe', namespace=NAMESPACE, context=self.context)
        self.executor.add_node(self.probe)
        self.nodes: list[Node] = []
        self._publishers: dict = {}
        self._clients: dict = {}
        self._spinner = Spinner(self.executor, name='ros-harness')

    def add(self, node_class: Callable[..., Node], **overrides: Any) -> Node:
        """Construct a node in this context with parameter overrides and spin it."""
        node = node_class(context=self.context, overrides=overrides)
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def record(self, topic: str, msg_type, qos=None) -> Recorder:
        recorder = Recorder()
        self.probe.create_subscription(msg_type, topic, recorder,
                                       qos if qos is not None else COMMAND_QOS)
        return recorder

    def record_sensor(self, topic: str, msg_type) -> Recorder:
        return self.record(topic, msg_type, SENSOR_QOS)

    def publish(self, topic: str, msg) -> None:
        key = (topic, type(msg))
        if key not in self._publishers:
            self._publishers[key] = self.probe.create_publisher(type(msg), topic, COMMAND_QOS)
        self._publishers[key].publish(msg)

    def wait_for_subscribers(self, topic: str, msg_type, count: int = 1,
                             timeout: float = 20.0) -> None:
        key = (topic, msg_type)
        if key not in self._publishers:
            self._publishers[key] = self.probe.create_publisher(msg_type, topic, COMMAND_QOS)
        wait_until(lambda: self._publishers[key].get_subscription_count() >= count, timeout,
                   f'{count} subscriber(s) on {topic}')

    def call(self, srv_type, name: str, request, timeout: float = 20.0, resend: float = 2.0):
        """
        Return the response of an idempotent service call from the probe (see :func:`call`).

        ``name`` is resolved in the probe's namespace, as topics are.
        """
        key = (name, srv_type)
        if key not in self._clients:
            self._clients[key] = self.probe.create_client(srv_type, name)
        return call(self._clients[key], request, timeout, resend)

    def shutdown(self) -> None:
        self._spinner.stop(timeout=10.0)
        for node in self.nodes:
            node.destroy_node()
        self.probe.destroy_node()
        rclpy.try_shutdown(context=self.context)


def wait_until(predicate: Callable[[], bool], timeout: float, what: str = 'condition',
               poll: float = 0.01) -> None:
    """Poll ``predicate`` until true; fail the test with ``what`` after ``timeout`` wall s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(poll)
    raise AssertionError(f'timed out after {timeout} s waiting for {what}')


def call(client, request, timeout: float = 20.0, resend: float = 2.0):
    """
    Return the response to ``request`` on ``client``; fail the test after ``timeout`` wall s.

    For idempotent requests (parameters, vent): the request is sent again every ``resend`` s
    until one is answered. Seen with two test workers: a SetParameters call to a freshly
    started ik_node unanswered for 20 s after ``wait_for_service`` had returned. The likely
    cause: ``wait_for_service`` is true once the server's request reader has matched the
    client, and a response written before the server has matched the client's response reader
    is lost.
    """
    deadline = time.monotonic() + timeout
    assert client.wait_for_service(timeout_sec=timeout), f'no {client.srv_name} service'
    futures = []
    while time.monotonic() < deadline:
        futures.append(client.call_async(request))
        resent = min(time.monotonic() + resend, deadline)
        while time.monotonic() < resent:
            for future in futures:
                if future.done():
                    return future.result()
            time.sleep(0.01)
    raise AssertionError(f'timed out after {timeout} s waiting for {client.srv_name}')


def sim_time(recorder: Recorder) -> float:
    """Return simulated time of the last stamped message of ``recorder`` (-inf if none yet)."""
    last = recorder.last()
    return stamp_seconds(last.header.stamp) if last is not None else float('-inf')
