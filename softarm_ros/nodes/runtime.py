"""Running nodes: the network rule, the single-node main loop, stopping an executor."""

from __future__ import annotations

import os
import sys
import threading
import time
from typing import Any, Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

VENT_SPIN = 0.3  # s spun after a node's vent() on Ctrl-C, so its all-vent command goes out
NETWORK_DEFAULTS = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_DOMAIN_ID': '42'}


def ensure_network_env(environ: dict | None = None, private_domain: bool = False) -> dict:
    """
    Apply the network rule: discovery on localhost and a domain id, unless already set.

    ``private_domain``: when no ROS_DOMAIN_ID is set, pick one from the process id (61..100)
    instead of the shared default 42, so that a self-contained run (the demo, a benchmark)
    never talks to a bringup already running on this machine, nor to a test run (1..60, see
    test/conftest.py); ids up to 101 keep the DDS ports below Linux's ephemeral range.
    Returns the mapping it changed (``os.environ`` by default). Must run before ``rclpy.init``.
    """
    env = os.environ if environ is None else environ
    if private_domain:
        env.setdefault('ROS_DOMAIN_ID', str(61 + os.getpid() % 40))
    for key, value in NETWORK_DEFAULTS.items():
        env.setdefault(key, value)
    return env


# --------------------------------------------------------------------------------------------
# Node template
# --------------------------------------------------------------------------------------------

def install_stop_signals() -> threading.Event:
    """
    Make SIGINT and SIGTERM set the returned event.

    SIGINT and SIGTERM set the returned event instead of raising in the middle of rclpy (or of a
    callback) or shutting its context down under running callbacks, so the loop that checks it can
    vent and exit.
    """
    import signal

    stop = threading.Event()

    def request_stop(signum, frame):  # noqa: ARG001 - signal handler signature
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, request_stop)
    return stop


def refuse(name: str, reason: Any) -> int:
    """Print a refusal: one line ``NAME: error: REASON`` on stderr, no traceback; returns 1."""
    sys.stderr.write(f'{name}: error: {" ".join(str(reason).split())}\n')
    sys.stderr.flush()
    return 1


def run_node(node_class: Callable[..., Node], args: Sequence[str] | None = None,
             **node_kwargs: Any) -> int:
    """
    Run one node until SIGINT / SIGTERM or an external shutdown; return the exit status.

    The Jazzy template with the valves' changes. rclpy's own signal handler is off: SIGINT
    and SIGTERM only set a flag the spin loop checks (:func:`install_stop_signals`), so the
    context is still valid on the way out: a node with a ``vent()`` method publishes its
    all-vent command and is spun briefly so it goes out, a node with ``close()`` (the serial
    bridge) closes its port, then the node is destroyed and the context shut down; exit status
    0. A lifecycle node with ``autostart`` is configured and activated first. A node that
    refuses to start (bad arguments, profile or parameter; no board to configure) prints one
    line on stderr and the status is 1, without a traceback.
    """
    from rclpy.exceptions import ParameterException
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions
    from softarm_ros.errors import SoftarmError

    name = node_class.__module__.rsplit('.', 1)[-1]
    stop = install_stop_signals()
    ensure_network_env()
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # noqa: BLE001 - a refusal, not a crash: bad --ros-args
        return refuse(name, exc)
    try:
        node = node_class(**node_kwargs)
    except (ValueError, SoftarmError, ParameterException) as exc:
        rclpy.try_shutdown()
        return refuse(name, exc)
    executor = EventsExecutor()  # its timers hold their rate on a loaded machine
    executor.add_node(node)
    try:
        start = getattr(node, 'autostart', None)
        if callable(start) and node.get_parameter('autostart').value and not start():
            return refuse(name, getattr(node, 'startup_error', '') or
                          'could not configure/activate')
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
        vent = getattr(node, 'vent', None)
        if callable(vent) and rclpy.ok():
            vent()
            deadline = time.monotonic() + VENT_SPIN
            while time.monotonic() < deadline and rclpy.ok():
                executor.spin_once(timeout_sec=0.05)
        return 0
    except ExternalShutdownException:
        return 0
    finally:
        close = getattr(node, 'close', None)
        if callable(close):
            close()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


class ExecutorThread:
    """
    An executor spun on a thread of its own until :meth:`stop`, then shut down.

    ``spin_once`` in a loop until an event, the thread joined, and only then the executor shut
    down (:func:`stop_executor`): shutting an executor down while a thread is inside ``spin()``
    let Jazzy destroy the guard condition under it (``'NoneType' object has no attribute
    'trigger'``, an unhandled exception in that thread). For tests, benches and tools that spin
    beside their own work; bringup's executors are stopped by its ordered shutdown.
    """

    def __init__(self, executor, name: str = 'softarm-executor', poll: float = 0.05) -> None:
        self.executor = executor
        self.poll = poll
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name=name, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=self.poll)

    def stop(self, timeout: float = 5.0) -> None:
        """Stop spinning, wait up to ``timeout`` [s] for the thread, shut the executor down."""
        self._stop.set()
        self._thread.join(timeout)
        stop_executor(self.executor, timeout)


def stop_executor(executor, timeout: float = 5.0) -> None:
    """
    Shut down an executor that is no longer spinning, without failing late callbacks.

    ``Executor.shutdown`` in Jazzy destroys its guard condition at once, without waiting for
    callbacks still queued on a MultiThreadedExecutor's worker pool; those then fail with
    ``InvalidHandle``. Joining the pool first lets them finish normally. Call this only after
    the loop calling ``spin_once`` has stopped.
    """
    pool = getattr(executor, '_executor', None)  # MultiThreadedExecutor's ThreadPoolExecutor
    if pool is not None:
        pool.shutdown(wait=True)
    executor.shutdown(timeout_sec=timeout)
