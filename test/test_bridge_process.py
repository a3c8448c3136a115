"""
The serial_bridge_node executable: signals vent and exit 0; refusals are one line.

Real processes: ``serial_bridge_node`` (the console script) against the simulated board on a
pty, driven over loopback by a probe in this process. Truth: the board's own record of what it
applied and when it vented, the exit status and stderr.
"""

import itertools
import os
import signal
import subprocess
import sys
import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from ros_harness import Spinner
import serial
from softarm_ros.hardware.sim_arduino import SimArduino
from std_msgs.msg import Float64MultiArray

pytestmark = [pytest.mark.ros, pytest.mark.hardware]

BRIDGE = os.path.join(os.path.dirname(sys.executable), 'serial_bridge_node')
RUNS = 10
_namespaces = itertools.count()


def wait_until(predicate, timeout, poll=0.005):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(poll)
    return bool(predicate())


@pytest.fixture(scope='module')
def probe():
    rclpy.init()
    node = rclpy.create_node('bridge_process_probe')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = Spinner(executor)
    yield node
    spinner.stop()
    node.destroy_node()
    rclpy.try_shutdown()


def run_and_signal(probe, link, sig):
    """Start a bridge on ``link``, let it drive the valves, signal it; (rc, stderr, board)."""
    sim = SimArduino(link=link, seed=5).start()
    namespace = f'/bridge_proc_{os.getpid()}_{next(_namespaces)}'
    proc = subprocess.Popen([BRIDGE, '--ros-args', '-r', f'__ns:={namespace}',
                             '-p', f'port:={link}'],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    command = probe.create_publisher(Float64MultiArray, f'{namespace}/valve_command', 10)
    try:
        deadline = time.monotonic() + 30.0
        while not sim.duties.any() and time.monotonic() < deadline:
            command.publish(Float64MultiArray(data=[0.3] * 4))
            time.sleep(0.02)
        assert sim.duties.any(), 'the bridge process never drove the valves'
        time.sleep(0.1)  # the last command is applied; nothing else in flight
        proc.send_signal(sig)
        _, stderr = proc.communicate(timeout=15)
        return proc.returncode, stderr, sim
    finally:
        probe.destroy_publisher(command)
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=10)
        sim.stop()


def last_applied_is_a_vent(sim) -> bool:
    """
    Tell whether the board's last command was the host's VENT.

    Every valve venting since, nothing after.
    """
    vents = [e['mono'] for e in sim.events if e['event'] == 'vent' and e['reason'] == 'host']
    commands = [t for t, _ in sim.applied]
    return bool(vents) and (not commands or vents[-1] > commands[-1]) and not sim.duties.any()


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT], ids=['SIGTERM', 'SIGINT'])
def test_signal_vents_and_exits_0_every_time(probe, tmp_path, sig):
    """
    SIGTERM (10 runs) and SIGINT (10 runs) while the valves are open.

    Exit status 0, no traceback, and the last thing the board applied was the bridge's VENT.
    """
    for run in range(RUNS):
        rc, stderr, sim = run_and_signal(probe, str(tmp_path / f'tty{run}'), sig)
        assert rc == 0, (run, rc, stderr)
        assert 'Traceback' not in stderr, stderr
        assert last_applied_is_a_vent(sim), (run, list(sim.events)[-5:])
        assert not [e for e in sim.events if e['event'] == 'vent' and e['reason'] == 'watchdog']


def refusal(*ros_args, timeout=60):
    result = subprocess.run([BRIDGE, '--ros-args', *ros_args], capture_output=True, text=True,
                            timeout=timeout)
    lines = result.stderr.strip().splitlines()
    assert 'Traceback' not in result.stderr, result.stderr
    assert len(lines) == 1, result.stderr
    return result.returncode, lines[0]


@pytest.mark.parametrize('args, says', [
    (['-p', 'max_duty:=[2.0]'], 'max_duty'),
    (['-p', 'profile:=/nonexistent/robot.yaml'], 'profile not found'),
    (['-p', 'baud:=5'], 'baud'),
    (['-p', 'baud:=fast'], 'baud'),
    (['-p', 'heartbeat_period:=0.5'], 'heartbeat_period'),
], ids=['max_duty', 'profile', 'baud-range', 'baud-type', 'heartbeat'])
def test_bad_parameter_or_profile_is_one_line(args, says):
    rc, line = refusal(*args)
    assert rc == 1 and says in line, (rc, line)


def test_missing_board_is_one_line(tmp_path):
    rc, line = refusal('-p', f'port:={tmp_path / "nothing"}', '-p', 'connect_timeout:=0.5')
    assert rc == 1 and 'no board' in line and 'not found' in line, line


def test_port_held_by_another_process_is_one_line(tmp_path):
    sim = SimArduino(link=str(tmp_path / 'tty')).start()
    holder = serial.Serial(sim.link, 115200, exclusive=True)
    try:
        rc, line = refusal('-p', f'port:={sim.link}', '-p', 'connect_timeout:=1.0')
        assert rc == 1 and 'lock' in line, line
    finally:
        holder.close()
        sim.stop()
