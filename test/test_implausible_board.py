"""
A board that lies: the bridge publishes none of it, says ERROR, and the valves vent.

The board is ``fake_board.FakeBoard``, written from docs/protocol.md alone (its own COBS and
CRC), on a real pty. It announces 4 sensors and 1 encoder in HELLO, reports plausible values
until the pressure loop is driving the valves, then ±2³¹ Pa, 0 and 8 pressures and absurd
encoder counts, then plausible values again. Against it run the real serial_bridge_node and
pressure_controller_node (rclpy, loopback). Truth: what the board sent and received, and what
the two nodes published.
"""

import itertools
import os
import struct
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from fake_board import FakeBoard, frame, I32_MAX, I32_MIN, VALVE_COMMAND, VENT
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from ros_harness import Spinner
from sensor_msgs.msg import JointState
from softarm_ros.nodes.pressure_controller_node import PressureControllerNode
from softarm_ros.nodes.serial_bridge_node import autostart, SerialBridgeNode
from std_msgs.msg import Float64MultiArray

pytestmark = [pytest.mark.ros, pytest.mark.hardware]

GOOD_PRESSURES = [10_000] * 4  # Pa, what the fake board reports when it tells the truth
LIES = [([I32_MAX] * 4, [0]), ([I32_MIN] * 4, [0]), ([], [0]), ([10_000] * 8, [0]),
        (GOOD_PRESSURES, [I32_MAX]), (GOOD_PRESSURES, [I32_MIN]),
        (GOOD_PRESSURES, [10 ** 6])]  # (pressures [Pa], encoder counts), cycled
N_LIES = 150  # reports, 1.5 s at the board's 10 ms: longer than the controller's 0.5 s timeout
ERROR_LATENCY = 0.5  # s from the third lie leaving the board to ERROR at the probe (loaded)
_namespaces = itertools.count()


def wait_until(predicate, timeout, poll=0.005):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(poll)
    return bool(predicate())


def duties(payload):
    """VALVE_COMMAND payload -> duties 0..1 (n:u8, duty:u16 × n)."""
    n = payload[0]
    return [d / 65535 for d in struct.unpack(f'<{n}H', payload[1:1 + 2 * n])]


class Probe:
    def __init__(self, namespace):
        self.node = rclpy.create_node('lie_probe', namespace=namespace)
        self.bridge_status = f'{namespace}/serial_bridge: serial link'
        self.controller_status = f'{namespace.lstrip("/")}/pressure_controller_node'
        self.lock = threading.Lock()
        self.pressure, self.joints, self.commands, self.status = [], [], [], []
        sub = self.node.create_subscription
        sub(Float64MultiArray, 'pressure', lambda m: self._add(self.pressure, list(m.data)), 50)
        sub(JointState, 'joint_states', lambda m: self._add(self.joints, list(m.position)), 50)
        sub(Float64MultiArray, 'valve_command',
            lambda m: self._add(self.commands, list(m.data)), 50)
        sub(DiagnosticArray, '/diagnostics', self._on_diag, 50)
        self.setpoint = self.node.create_publisher(Float64MultiArray, 'pressure_setpoint', 10)

    def _add(self, where, value):
        with self.lock:
            where.append((time.monotonic(), value))

    def _on_diag(self, msg):
        for s in msg.status:
            self._add(self.status, (s.name, s.level, s.message,
                                    {kv.key: kv.value for kv in s.values}))

    def statuses(self, name, since=0.0):
        with self.lock:
            return [(t, level, message, values) for t, (n, level, message, values)
                    in self.status if n == name and t >= since]

    def since(self, where, t0):
        with self.lock:
            return [v for t, v in where if t >= t0]


def test_fake_board_speaks_the_documented_bytes():
    """The fake board's own encoder against docs/protocol.md's examples."""
    assert frame(0x04, 7) == bytes.fromhex('05 04 07 2c a1 00')
    command = struct.pack('<B4H', 4, 0x8000, 0, 0xFFFF, 0x4000)
    assert frame(0x02, 7, command) == bytes.fromhex('04 02 07 04 02 80 01 03 ff ff 04 40 54 '
                                                    '93 00')


def test_implausible_reports_are_not_published_and_vent(tmp_path):
    rclpy.init()
    namespace = f'/lies_{os.getpid()}_{next(_namespaces)}'
    board = FakeBoard(str(tmp_path / 'tty'))
    bridge = SerialBridgeNode(namespace=namespace,
                              parameter_overrides=[Parameter('port', value=board.link)])
    controller = PressureControllerNode(namespace=namespace,
                                        overrides={'profile': 'two_segment_arm'})
    probe = Probe(namespace)
    executor = SingleThreadedExecutor()
    for node in (bridge, controller, probe.node):
        executor.add_node(node)
    spinner = Spinner(executor)
    try:
        assert autostart(bridge)
        assert wait_until(lambda: probe.setpoint.get_subscription_count() >= 1, 20.0)
        probe.setpoint.publish(Float64MultiArray(data=[50e3] * 4))
        # the truth first: the loop drives the valves through the bridge
        assert wait_until(lambda: any(any(duties(f[3])) for f in board.frames_of(
            VALVE_COMMAND)), 20.0), 'the pressure loop never opened a valve'
        # then the lies
        board.queue([LIES[k % len(LIES)] for k in range(N_LIES)])
        assert wait_until(lambda: len(board.queued) == 0, 10.0 + N_LIES * board.period)
        lies = [r for r in board.sent_reports
                if (r[1], r[2]) != (GOOD_PRESSURES, [0])][:N_LIES]
        t_lies, t_third, t_last_lie = lies[0][0], lies[2][0], lies[-1][0]
        # the pressure controller went silent-blind and vented; its last command is all-vent
        commands = probe.since(probe.commands, 0.0)
        assert commands and not any(commands[-1]), commands[-1]
        assert wait_until(lambda: any(
            level == DiagnosticStatus.ERROR and 'no reading' in message
            for _, level, message, _ in probe.statuses(probe.controller_status, t_lies)), 3.0)
        # nothing the board lied about was published
        assert all(p == [float(v) for v in GOOD_PRESSURES]
                   for p in probe.since(probe.pressure, 0.0))
        assert all(j == [0.0] for j in probe.since(probe.joints, 0.0))
        # ERROR at the third lie in a row, naming the field; the board was vented
        errors = [s for s in probe.statuses(probe.bridge_status, t_lies)
                  if s[1] == DiagnosticStatus.ERROR]
        assert errors, 'the bridge never reported the lies as ERROR'
        t_error, _, message, values = errors[0]
        assert int(values['implausible_reports']) == 3, values
        assert 'implausible' in message and '0 pressures, the board announced 4' in message
        assert t_error - t_third <= ERROR_LATENCY, t_error - t_third
        vents = board.frames_of(VENT, t_lies)
        assert vents and vents[0][0] - t_third <= ERROR_LATENCY
        # no valve opened again while the lies went on
        opened = [f for f in board.frames_of(VALVE_COMMAND, vents[0][0])
                  if f[0] <= t_last_lie and any(duties(f[3]))]
        assert not opened, opened
        assert wait_until(lambda: bridge.link_stats()['implausible_reports'] == N_LIES, 5.0), \
            (bridge.link_stats(), bridge._transport.last_traceback)  # every lie counted once
        print(f'\nlies: bridge ERROR {(t_error - t_third) * 1e3:.1f} ms after the third, board '
              f'vented {(vents[0][0] - t_third) * 1e3:.1f} ms after it; controller '
              f'all-vent; {N_LIES} reports dropped, none published')
        # the truth again: published, control resumes, the bridge's ERROR clears
        assert wait_until(lambda: probe.since(probe.pressure, t_last_lie + 0.05), 5.0)
        assert wait_until(lambda: any(any(duties(f[3])) for f in board.frames_of(
            VALVE_COMMAND, t_last_lie)), 10.0), 'control never resumed'
        assert wait_until(lambda: probe.statuses(probe.bridge_status, t_last_lie) and probe.
                          statuses(probe.bridge_status, t_last_lie)[-1][1] != DiagnosticStatus.
                          ERROR, 5.0)
    finally:
        spinner.stop()
        bridge.close()
        for node in (controller, bridge, probe.node):
            node.destroy_node()
        board.close()
        rclpy.try_shutdown()
