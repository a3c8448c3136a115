"""
What the stack benchmarks share.

``softarm bringup`` as a subprocess, a probe that records arrival times, and a process's CPU time.

The probe runs in a private rclpy context of the benchmark process (the network rule is set by
``softarm bench`` before anything starts rclpy) on rclpy's EventsExecutor in a thread of its own.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np

CLOCK_TICKS = os.sysconf('SC_CLK_TCK')
STARTUP_TIMEOUT = 60.0  # s


class ArrivalProbe:
    """
    Monotonic arrival times [s] of ``Float64MultiArray`` topics.

    For example ``pressure`` and ``valve_command`` of the ``/softarm`` stack;
    ``arrivals[topic]`` is a growing list.
    """

    def __init__(self, name: str, topics, namespace: str = '/softarm') -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.experimental import EventsExecutor
        from softarm_ros.nodes.qos import COMMAND_QOS, SENSOR_QOS
        from std_msgs.msg import Float64MultiArray

        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, namespace=namespace, context=self.context)
        self.arrivals: dict[str, list[float]] = {}
        for topic in topics:
            stamps = self.arrivals.setdefault(topic, [])
            qos = SENSOR_QOS if topic in ('pressure', 'joint_states') else COMMAND_QOS
            self.node.create_subscription(
                Float64MultiArray, topic,
                lambda _, stamps=stamps: stamps.append(time.monotonic()), qos)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        from softarm_ros.nodes.runtime import ExecutorThread

        self._spinner = ExecutorThread(self.executor, name='bench-probe')

    def wait_for(self, topic: str, count: int, timeout: float = STARTUP_TIMEOUT) -> None:
        """Wait until ``count`` messages of ``topic`` arrived; RuntimeError after ``timeout``."""
        deadline = time.monotonic() + timeout
        while len(self.arrivals[topic]) < count:
            if time.monotonic() > deadline:
                raise RuntimeError(f'the stack did not publish {topic}')
            time.sleep(0.05)

    def latencies(self, cause: str, answer: str, start: float, end: float) -> np.ndarray:
        """
        Return the latencies [s] from ``cause`` to ``answer`` arrivals.

        Each ``answer`` arrival in [start, end] minus the latest ``cause`` arrival before it
        (within 0.1 s).
        """
        causes = np.array(self.arrivals[cause])
        out = []
        for t in self.arrivals[answer]:
            if start <= t <= end:
                k = np.searchsorted(causes, t) - 1
                if k >= 0 and t - causes[k] < 0.1:
                    out.append(t - causes[k])
        return np.array(out)

    def close(self) -> None:
        import rclpy

        self._spinner.stop(timeout=10.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def bringup(profile: str, *args: str) -> subprocess.Popen:
    """``softarm bringup PROFILE ARGS...`` as a user starts it (output discarded)."""
    return subprocess.Popen([sys.executable, '-m', 'softarm_ros.cli', 'bringup', profile, *args],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def stop(proc: subprocess.Popen) -> None:
    """SIGINT (vent and exit), then kill after 30 s."""
    interrupt(proc)


def interrupt(proc: subprocess.Popen, timeout: float = 30.0) -> tuple[int, str, str]:
    """
    SIGINT ``proc`` (a stack vents and exits), kill it after ``timeout`` s; reap it.

    Returns (exit status, stdout, stderr); the texts are empty for streams not piped.
    """
    if proc.poll() is None:
        proc.send_signal(2)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    return proc.returncode, out or '', err or ''


def _stat(pid: int) -> list[str]:
    """Return the fields of ``/proc/PID/stat`` after the command name (field 3 on)."""
    with open(f'/proc/{pid}/stat', encoding='ascii') as stat:
        return stat.read().rsplit(')', 1)[1].split()


def cpu_seconds(pid: int, children: bool = False) -> float:
    """
    User + system CPU time [s] of a process so far (``/proc/PID/stat``).

    ``children``: add its live child processes' (the serial link process, the IK solver).
    """
    fields = _stat(pid)
    total = (int(fields[11]) + int(fields[12])) / CLOCK_TICKS  # utime + stime
    if children:
        for entry in os.listdir('/proc'):
            if not entry.isdigit() or int(entry) == pid:
                continue
            try:
                child = _stat(int(entry))
            except OSError:
                continue  # ended meanwhile
            if int(child[1]) == pid:  # ppid
                total += cpu_seconds(int(entry), children=True)
    return total
