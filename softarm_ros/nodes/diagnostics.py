"""Diagnostics: one ``diagnostic_msgs/DiagnosticStatus`` per node on ``/diagnostics``."""

from __future__ import annotations

import threading
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from softarm_ros.nodes.qos import COMMAND_QOS

DIAGNOSTICS_TOPIC = '/diagnostics'
OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR


class Diagnostics:
    """
    Publishes this node's ``DiagnosticStatus`` on ``/diagnostics``.

    ``report(level, message, **values)`` publishes at once (for events such as a rejected
    goal); ``update`` only records the status, which :meth:`publish` (called from the node's
    periodic timer) sends. The status name is ``<namespace>/<node name>`` like the ROS
    diagnostic aggregators expect; ``hardware_id`` names the robot profile. Thread-safe: a
    node may report from a worker thread (``ik_node``'s solver) and its executor at once.
    """

    def __init__(self, node: Node, hardware_id: str = '') -> None:
        self._node = node
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, COMMAND_QOS)
        ns = node.get_namespace().rstrip('/')
        self.name = f'{ns}/{node.get_name()}'.lstrip('/')
        self.hardware_id = hardware_id
        self.level = OK
        self.message = 'starting'
        self.values: dict[str, Any] = {}
        self.counters: dict[str, int] = {}
        self._lock = threading.RLock()

    def count(self, key: str, increment: int = 1) -> int:
        """Increment a named counter (reported with every status); return its new value."""
        with self._lock:
            self.counters[key] = self.counters.get(key, 0) + increment
            return self.counters[key]

    def counts(self) -> dict[str, int]:
        """Return a copy of the counters (safe while another thread counts)."""
        with self._lock:
            return dict(self.counters)

    def update(self, level: int, message: str, **values: Any) -> None:
        """Record the current status (sent at the next :meth:`publish`)."""
        with self._lock:
            self.level = level
            self.message = message
            self.values.update(values)

    def set_values(self, **values: Any) -> None:
        """Record key/values, keeping the level and message (sent at the next :meth:`publish`)."""
        with self._lock:
            self.values.update(values)

    def report(self, level: int, message: str, **values: Any) -> None:
        """Record and publish now."""
        with self._lock:
            self.update(level, message, **values)
            self.publish()

    def status(self) -> DiagnosticStatus:
        """Return the current status as a message."""
        with self._lock:
            items = {**self.values, **self.counters}
            level, message = self.level, self.message
        return DiagnosticStatus(
            level=level, name=self.name, message=message,
            hardware_id=self.hardware_id,
            values=[KeyValue(key=str(k), value=_fmt(v)) for k, v in items.items()])

    def publish_status(self, status: DiagnosticStatus) -> None:
        """Publish a status the node built itself (e.g. the serial link's), stamped now."""
        msg = DiagnosticArray()
        msg.header.stamp = self._node.get_clock().now().to_msg()
        msg.status = [status]
        self._pub.publish(msg)

    def publish(self) -> None:
        """Publish the current status in a ``DiagnosticArray`` stamped with the node clock."""
        msg = DiagnosticArray()
        msg.header.stamp = self._node.get_clock().now().to_msg()
        msg.status = [self.status()]
        self._pub.publish(msg)


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f'{value:.6g}'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_fmt(v) for v in value) + ']'
    return str(value)


def key_values(status: DiagnosticStatus) -> dict[str, str]:
    """Return a status's key/value pairs as a dict (for tests and tools)."""
    return {kv.key: kv.value for kv in status.values}
