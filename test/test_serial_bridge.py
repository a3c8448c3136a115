"""
Hardware in the loop: serial_bridge_node (real rclpy) against the simulated board on a pty.

handshake, commands applied (clamped), reports published; the link
dies -> the board vents within 250 ms of the last valid frame and the bridge reports ERROR
within 500 ms, keeps serving, and reconnects within 5 s; the host dies (SIGKILL) -> the board
vents within 250 ms; 1 byte in 1,000 corrupted -> no corrupted command applied, counters
rise; a second process cannot open the port. Every wait has a timeout.
"""

import itertools
import os
import signal
import subprocess
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from noisy_link import CorruptingRelay
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from ros_harness import call, Spinner
from sensor_msgs.msg import JointState
from softarm_ros.control.pressure import PressureController
from softarm_ros.hardware import protocol as p
from softarm_ros.hardware.board import HardwareParams
from softarm_ros.hardware.sim_arduino import SimArduino
from softarm_ros.hardware.transport import INCOMPATIBLE, SerialTransport
from softarm_ros.nodes.serial_bridge_node import autostart, SerialBridgeNode
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

pytestmark = [pytest.mark.ros, pytest.mark.hardware]

VENT_BOUND = 0.25  # s, board vents after the last valid frame
ERROR_BOUND = 0.5  # s, bridge diagnostics ERROR after the link dies
# s of streaming after the bridge first drives the valves, before it is signalled: a participant
# joining the domain can hold a publish of any rclpy process, the bridge's I/O thread with its
# heartbeats included, for ~0.35 s in the first 1.3 s after the join (docs/architecture.md, "A
# new participant"); this test is about the shutdown, not the join.
JOIN_SETTLE = 2.0
RECONNECT_BOUND = 5.0  # s, bridge back after the board returns
PATTERNS = [(0.1, 0.2, 0.3, 0.4), (0.4, 0.3, 0.2, 0.1), (0.2, 0.2, 0.2, 0.2),
            (0.3, 0.1, 0.4, 0.2)]


_namespaces = itertools.count()


def unique_namespace():
    """
    Return a namespace of its own for each rig.

    Tests of other runs on the same ROS domain (the Makefile's default ROS_DOMAIN_ID is shared)
    must not reach this bridge.
    """
    return f'/bridgetest_{os.getpid()}_{next(_namespaces)}'


def quantised(duties):
    return tuple(round(d * p.DUTY_FULL_SCALE) / p.DUTY_FULL_SCALE for d in duties)


def wait_until(predicate, timeout, poll=0.005):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(poll)
    return bool(predicate())


@pytest.fixture(scope='module')
def ros():
    rclpy.init()
    yield
    rclpy.try_shutdown()


class Probe:
    """The rest of the ROS graph: publishes valve_command, records what the bridge sends."""

    def __init__(self, namespace):
        self.node = rclpy.create_node('bridge_probe', namespace=namespace)
        self.diag_name = f'{namespace}/serial_bridge: serial link'
        self.pressure = []  # (t, data)
        self.joints = []
        self.diagnostics = []  # (t, level, message, values)
        self.node.create_subscription(Float64MultiArray, 'pressure', self._on_pressure,
                                      qos_profile_sensor_data)
        self.node.create_subscription(JointState, 'joint_states',
                                      lambda m: self.joints.append(m), 10)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 50)
        self.command = self.node.create_publisher(Float64MultiArray, 'valve_command', 10)
        self.vent = self.node.create_client(Trigger, 'vent')
        self._streaming = None

    def _on_pressure(self, msg):
        self.pressure.append((time.monotonic(), list(msg.data)))

    def _on_diag(self, msg):
        for status in msg.status:
            if status.name == self.diag_name:
                self.diagnostics.append((time.monotonic(), status.level, status.message,
                                         {kv.key: kv.value for kv in status.values}))

    def publish(self, duties):
        self.command.publish(Float64MultiArray(data=[float(d) for d in duties]))

    def stream(self, patterns, rate=50.0):
        """Publish ``patterns`` in turn (each for 0.5 s) at ``rate`` Hz from a thread."""
        stop = threading.Event()

        def run():
            k = 0
            while not stop.is_set():
                self.publish(patterns[int(k / (rate / 2)) % len(patterns)])
                k += 1
                stop.wait(1.0 / rate)

        thread = threading.Thread(target=run, daemon=True)
        thread.start()
        self._streaming = (stop, thread)

    def stop_stream(self):
        if self._streaming:
            stop, thread = self._streaming
            stop.set()
            thread.join(2.0)
            self._streaming = None

    def call_vent(self, timeout=2.0):
        return call(self.vent, Trigger.Request(), timeout)

    def last_diag(self):
        return self.diagnostics[-1] if self.diagnostics else None


class Rig:
    def __init__(self, link, params=(), hardware=None, relay=None):
        self.sim = SimArduino(hardware or HardwareParams(), link=link, seed=3).start()
        self.port = relay.start(link) if relay else link
        namespace = unique_namespace()
        self.bridge = SerialBridgeNode(namespace=namespace, parameter_overrides=[
            Parameter('port', value=self.port), *params])
        self.probe = Probe(namespace)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.bridge)
        self.executor.add_node(self.probe.node)
        self.spinner = Spinner(self.executor)
        self.relay = relay

    def close(self):
        self.probe.stop_stream()
        self.spinner.stop()
        self.bridge.close()
        self.bridge.destroy_node()
        self.probe.node.destroy_node()
        if self.relay:
            self.relay.stop()
        self.sim.stop()


@pytest.fixture
def rig(ros, tmp_path, request):
    params = getattr(request, 'param', ())
    r = Rig(str(tmp_path / 'tty'), params)
    assert autostart(r.bridge)
    yield r
    r.close()


def test_handshake_reports_and_diagnostics(rig):
    assert wait_until(lambda: len(rig.probe.pressure) >= 20, 5.0)
    assert wait_until(lambda: rig.probe.joints, 5.0)
    assert len(rig.probe.pressure[-1][1]) == 4
    assert rig.probe.joints[-1].name == ['encoder_1']
    assert wait_until(lambda: rig.probe.last_diag() and rig.probe.last_diag()[3].get(
        'rtt_median_ms', 'nan') != 'nan', 5.0)
    _, level, message, values = rig.probe.last_diag()
    assert level == DiagnosticStatus.OK, message
    assert values['board'] == 'softarm-sim' and values['protocol'] == '1'
    assert values['state'] == 'connected'
    assert 0.0 < float(values['rtt_median_ms']) < 100.0
    assert any(e['event'] == 'config' for e in rig.sim.events)


@pytest.mark.parametrize('rig', [[Parameter('max_duty', value=[0.5, 1.0, 1.0, 1.0])]],
                         indirect=True, ids=['max_duty'])
def test_commands_clamped_and_applied(rig):
    rig.probe.publish([0.9, 0.3, float('nan'), -1.0])
    assert wait_until(lambda: rig.sim.applied, 5.0)
    np.testing.assert_allclose(rig.sim.duties, [0.5, 0.3, 0.0, 0.0], atol=1 / 65535)
    before = len(rig.sim.applied)
    rig.probe.publish([0.1, 0.1, 0.1])  # wrong length: refused by the bridge
    time.sleep(0.3)
    assert len(rig.sim.applied) == before
    assert rig.bridge._rejected_commands == 1


def test_vent_service_and_deactivate(rig):
    rig.probe.publish([0.3] * 4)
    assert wait_until(lambda: rig.sim.duties[0] > 0.29, 5.0)
    response = rig.probe.call_vent()
    assert response.success
    assert wait_until(lambda: not rig.sim.duties.any(), 1.0)
    rig.probe.publish([0.3] * 4)
    assert wait_until(lambda: rig.sim.duties[0] > 0.29, 2.0)
    rig.bridge.trigger_deactivate()
    assert wait_until(lambda: not rig.sim.duties.any(), 1.0)
    rig.probe.publish([0.6] * 4)
    time.sleep(0.3)
    assert not rig.sim.duties.any()
    count = len(rig.probe.pressure)
    time.sleep(0.3)
    assert len(rig.probe.pressure) <= count + 2  # publishers deactivated (in-flight only)
    assert not rig.sim.watchdog_tripped  # heartbeats keep the link alive while inactive


def test_link_dies_then_comes_back(rig):
    probe, sim = rig.probe, rig.sim
    probe.stream(PATTERNS[:1])
    assert wait_until(lambda: sim.duties.any() and len(probe.pressure) > 10, 5.0)
    t_dead = time.monotonic()
    sim.disconnect()
    # board side: vents within 250 ms of the last valid frame
    assert wait_until(lambda: sim.watchdog_tripped, 2.0)
    vent = [e for e in sim.events if e['event'] == 'vent'][-1]
    assert vent['reason'] == 'watchdog'
    assert vent['since_last_frame'] <= VENT_BOUND
    assert vent['mono'] - t_dead <= VENT_BOUND
    assert not sim.duties.any()
    # host side: ERROR within 500 ms
    assert wait_until(lambda: any(t > t_dead and level == DiagnosticStatus.ERROR
                                  for t, level, _, _ in probe.diagnostics), 2.0)
    t_error = min(t for t, level, _, _ in probe.diagnostics
                  if t > t_dead and level == DiagnosticStatus.ERROR)
    assert t_error - t_dead <= ERROR_BOUND
    # keeps running: the vent service answers and diagnostics keep coming
    start = time.monotonic()
    response = probe.call_vent()
    assert not response.success and time.monotonic() - start < 1.0
    n_diag = len(probe.diagnostics)
    assert wait_until(lambda: len(probe.diagnostics) > n_diag + 1, 2.0)
    # the board comes back behind the same path (a new pty): reconnect within 5 s
    t_back = time.monotonic()
    applied_before = len(sim.applied)
    sim.reconnect()
    assert wait_until(lambda: len(sim.applied) > applied_before + 5, RECONNECT_BOUND)
    assert wait_until(lambda: probe.last_diag()[1] != DiagnosticStatus.ERROR
                      and probe.last_diag()[0] > t_back, RECONNECT_BOUND)
    t_reconnected = time.monotonic() - t_back
    assert t_reconnected <= RECONNECT_BOUND
    print(f'\nlink dies: board vented {vent["since_last_frame"] * 1e3:.1f} ms after the last '
          f'frame, bridge ERROR after {(t_error - t_dead) * 1e3:.1f} ms, reconnected in '
          f'{t_reconnected:.2f} s')
    assert int(probe.last_diag()[3]['reconnects']) >= 1
    n = len(probe.pressure)
    assert wait_until(lambda: len(probe.pressure) > n + 10, 2.0)
    np.testing.assert_allclose(sim.duties, PATTERNS[0], atol=1e-4)


@pytest.mark.parametrize('rig', [[Parameter('link_process', value=False)]], indirect=True,
                         ids=['io_thread'])
def test_an_exception_in_the_io_thread_is_error_vent_and_reconnect(rig, monkeypatch):
    """
    A method the serial I/O thread calls raises once while the valves are open.

    The transport in this process (``link_process`` false), so the test can make it raise; in a
    link process the same supervisor runs and its state and counters come over the pipe.

    ERROR on /diagnostics within 0.5 s, the board gets VENT, the link is back within 1 s and
    control resumes. Bounds assume the 2-core machine under the suite's own load (idle: ERROR in ~5
    ms, VENT in ~2 ms, reconnected in ~0.12 s: backoff 0.1 s + one handshake).
    """
    probe, sim = rig.probe, rig.sim
    probe.stream(PATTERNS[:1])
    assert wait_until(lambda: sim.duties.any() and len(probe.pressure) > 10, 5.0)
    transport = rig.bridge._transport
    raised = []
    original = transport._account_report

    def raise_once(report, now):
        if not raised:
            raised.append(time.monotonic())
            raise RuntimeError('injected fault in the I/O thread')
        original(report, now)

    monkeypatch.setattr(transport, '_account_report', raise_once)
    assert wait_until(lambda: raised, 2.0)
    t_raise = raised[0]
    assert wait_until(lambda: any(t > t_raise and level == DiagnosticStatus.ERROR
                                  for t, level, _, _ in probe.diagnostics), 2.0)
    t_error, _, message, values = min(d for d in probe.diagnostics
                                      if d[0] > t_raise and d[1] == DiagnosticStatus.ERROR)
    assert t_error - t_raise <= ERROR_BOUND, t_error - t_raise
    assert 'I/O thread error' in message and 'injected fault' in message, message
    # the bridge's VENT (on a stalled machine the board may have vented on its own first)
    # (the ERROR can reach the probe before the board has read the VENT frame: wait for it,
    # then judge the board's own time of it)

    def host_vents():
        return [e for e in list(sim.events) if e['event'] == 'vent' and e['reason'] == 'host'
                and e['mono'] >= t_raise]

    assert wait_until(host_vents, 2.0), list(sim.events)[-5:]
    assert host_vents()[0]['mono'] - t_raise <= ERROR_BOUND, host_vents()[0]['mono'] - t_raise
    assert wait_until(lambda: transport.connected, 2.0)
    t_back = time.monotonic()
    assert t_back - t_raise <= 1.0, t_back - t_raise
    assert transport.stats.io_exceptions == 1 and transport._thread.is_alive()
    applied = len(sim.applied)
    assert wait_until(lambda: len(sim.applied) > applied + 3 and sim.duties.any(), 2.0)
    n = len(probe.pressure)
    assert wait_until(lambda: len(probe.pressure) > n + 10, 2.0)
    assert wait_until(lambda: probe.last_diag()[1] != DiagnosticStatus.ERROR, 2.0)
    assert probe.last_diag()[3]['io_exceptions'] == '1'
    print(f'\nI/O exception: ERROR after {(t_error - t_raise) * 1e3:.1f} ms, board VENT after '
          f'{(host_vents()[0]["mono"] - t_raise) * 1e3:.1f} ms, reconnected after '
          f'{(t_back - t_raise) * 1e3:.0f} ms')


def test_second_process_cannot_open_the_port(rig):
    assert wait_until(lambda: rig.bridge._transport and rig.bridge._transport.connected, 5.0)
    code = ('import serial, sys\n'
            'try:\n'
            f'    serial.Serial({rig.port!r}, 115200, exclusive=True)\n'
            'except serial.SerialException as exc:\n'
            '    print(exc); sys.exit(3)\n')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=30)
    assert result.returncode == 3, result.stdout + result.stderr


@pytest.mark.parametrize('rig', [[Parameter('heartbeat_period', value=0.02)]], indirect=True,
                         ids=['heartbeat'])
def test_parameters_are_validated_and_limits_read_only(rig):
    result = rig.bridge.set_parameters([Parameter('max_pressure', value=[9e5] * 4)])[0]
    assert not result.successful
    result = rig.bridge.set_parameters([Parameter('heartbeat_period', value=0.15)])[0]
    assert not result.successful and 'watchdog' in result.reason
    assert rig.bridge.set_parameters([Parameter('heartbeat_period', value=0.05)])[0].successful
    assert rig.bridge.get_parameter('max_pressure').value == [120e3] * 4


def test_incompatible_protocol_is_refused(tmp_path):
    sim = SimArduino(link=str(tmp_path / 'tty'), protocol_version=p.PROTOCOL_VERSION + 1)
    sim.start()
    transport = SerialTransport(sim.link, handshake_timeout=1.0).start()
    try:
        assert wait_until(lambda: transport.state == INCOMPATIBLE
                          or 'protocol' in transport.detail, 5.0)
        assert not transport.connected
    finally:
        transport.stop()
        sim.stop()


@pytest.mark.parametrize('sig, group', [(signal.SIGKILL, True), (signal.SIGKILL, False),
                                        (signal.SIGINT, False), (signal.SIGTERM, False)],
                         ids=['SIGKILL-all', 'SIGKILL', 'SIGINT', 'SIGTERM'])
def test_host_dies_board_vents(ros, tmp_path, sig, group):
    """
    A bridge process dies or is stopped while the valves are open.

    SIGKILL of the bridge and its link process (the process group): nothing vents on the host
    side, the board's watchdog must within 250 ms. SIGKILL of the bridge alone: its link process
    sees its pipe close and vents the board. SIGINT, SIGTERM: the bridge shuts down cleanly and
    vents on its way out.
    """
    link = str(tmp_path / 'tty')
    sim = SimArduino(link=link, seed=4).start()
    namespace = unique_namespace()
    proc = subprocess.Popen(
        [os.path.join(os.path.dirname(sys.executable), 'serial_bridge_node'), '--ros-args',
         '-r', f'__ns:={namespace}', '-p', f'port:={link}'],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    probe = Probe(namespace)
    executor = SingleThreadedExecutor()
    executor.add_node(probe.node)
    spinner = Spinner(executor)
    try:
        probe.stream([(0.3, 0.3, 0.3, 0.3)])
        assert wait_until(lambda: sim.duties.any(), 30.0), 'bridge process never drove valves'
        time.sleep(JOIN_SETTLE)
        probe.stop_stream()
        time.sleep(0.1)
        t_signal = time.monotonic()
        if group:
            os.killpg(proc.pid, sig)
        else:
            proc.send_signal(sig)
        assert proc.wait(10) is not None
        assert wait_until(lambda: not sim.duties.any(), 2.0)
        # what the board saw around the signal, for a failure's message: (s after it, event)
        seen = [(round(e['mono'] - t_signal, 4), {k: v for k, v in e.items()
                                                  if k not in ('mono', 'time')})
                for e in list(sim.events) if e['mono'] >= t_signal - 0.5]
        vent = [e for e in sim.events if e['event'] == 'vent' and e['mono'] >= t_signal][0]
        assert vent['mono'] - t_signal <= VENT_BOUND, seen
        if group:
            assert vent['reason'] == 'watchdog', seen
            assert vent['since_last_frame'] <= VENT_BOUND, seen
            print(f'\nhost killed: board vented {vent["since_last_frame"] * 1e3:.1f} ms after '
                  f'the last frame, {(vent["mono"] - t_signal) * 1e3:.1f} ms after SIGKILL')
        else:  # the bridge's own Vent on shutdown, or its link process's when it was killed
            assert vent['reason'] == 'host', seen
    finally:
        probe.stop_stream()
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # the link process, if it outlived the bridge
        except ProcessLookupError:
            pass
        spinner.stop()
        probe.node.destroy_node()
        sim.stop()


def test_profile_gives_the_limits(ros, tmp_path):
    profile = tmp_path / 'robot.yaml'
    profile.write_text('hardware:\n  valves: 2\n  sensors: 2\n  encoders: 0\n'
                       '  max_pressure: [90000.0, 80000.0]\n  max_duty: 0.7\n')
    node = SerialBridgeNode(parameter_overrides=[Parameter('profile', value=str(profile))])
    try:
        assert node.get_parameter('valves').value == 2
        assert node.get_parameter('max_pressure').value == [90000.0, 80000.0]
        assert node.get_parameter('max_duty').value == [0.7, 0.7]
        assert node.get_parameter('joint_names').value == ['encoder_1']
        assert node.describe_parameter('max_pressure').read_only
    finally:
        node.destroy_node()


def _noise_run(ros, tmp_path, duration):
    """
    1 byte in 1,000 corrupted both ways for ``duration`` s while 50 Hz commands stream.

    Wall-clock bounds, for a 2-core machine with nothing else running beside the test (the
    board, relay, bridge and probe share this one process): > 20 commands/s applied and > 80 %
    of the 100 Hz report rate published. The board sends ~100 reports/s plus one per command,
    ~4 % of them are corrupted and dropped, the bridge publishes one per report period.
    Measured with the same rig over 8 s: 82 published/s of 86 reports/s arriving at
    load average 4.2 from other jobs, where the process got 89 % of a core; 58/s at load 5,
    where it got 60 % and the simulated board itself sent only 63 reports/s.
    """
    relay = CorruptingRelay(rate=1e-3, seed=11)
    rig = Rig(str(tmp_path / 'tty'), relay=relay)
    try:
        assert autostart(rig.bridge)
        rig.probe.stream(PATTERNS)
        t0 = time.monotonic()
        time.sleep(duration)
        rig.probe.stop_stream()
        time.sleep(0.2)
        allowed = {quantised(d) for d in PATTERNS}
        applied = [tuple(d) for _, d in rig.sim.applied]
        assert len(applied) > 20 * duration  # most of the 50 Hz commands got through
        # what the board applied is exactly what the bridge sent (never a corrupted frame),
        # and the bridge sent only what was published
        assert set(applied) <= relay.sent_commands, set(applied) - relay.sent_commands
        assert relay.sent_commands <= allowed, relay.sent_commands - allowed
        assert relay.corrupted > 0
        _, _, _, values = rig.probe.last_diag()
        assert int(values['decode_errors']) + int(values['seq_gaps']) > 0
        assert rig.sim.rx_errors > 0 and int(values['board_rx_errors']) > 0
        # the link stayed up: never closed or reopened; an ERROR can only be a transient
        # 'board silent' (> 250 ms without a frame, e.g. the loaded test machine stalled us)
        assert int(values['reconnects']) == 0 and values['state'] == 'connected'
        errors = [m for t, level, m, _ in rig.probe.diagnostics
                  if t > t0 + 0.5 and level == DiagnosticStatus.ERROR]
        assert all(m.startswith('board silent') for m in errors), errors
        # pressure is published once per report period (newest report), not per report
        assert len(rig.probe.pressure) > 0.8 * duration / rig.bridge.get_parameter(
            'report_period').value
        print(f'\nnoise {duration:.0f} s: {relay.corrupted} of {relay.relayed} bytes corrupted, '
              f'{len(applied)} commands applied (all uncorrupted), board dropped '
              f'{rig.sim.rx_errors}, host decoder dropped {values["decode_errors"]}, '
              f'seq gaps {values["seq_gaps"]}')
        return relay, values
    finally:
        rig.close()


def test_noise_one_byte_in_a_thousand(ros, tmp_path):
    _noise_run(ros, tmp_path, duration=8.0)


@pytest.mark.slow
def test_noise_one_byte_in_a_thousand_30s(ros, tmp_path):
    _noise_run(ros, tmp_path, duration=30.0)


def test_pressure_loop_reaches_setpoints_through_noise(ros, tmp_path):
    """
    Closed loop over the noisy link.

    The pressure PI (control/pressure.py, one per chamber) on each published pressure, commands
    back through the bridge to the simulated board. Truth: the setpoints. Tolerance 4 kPa on the 1
    s mean (the controller's documented steady error is < 1.5 kPa, the 10-bit sensor step 0.2 kPa,
    the 30 Hz PWM ripple +-7 kPa).
    """
    setpoints = np.array([60e3, 0.0, 35e3, 0.0])  # [seg1_A, seg1_B, seg2_A, seg2_B]
    relay = CorruptingRelay(rate=1e-3, seed=5)
    rig = Rig(str(tmp_path / 'tty'), relay=relay)
    controller = PressureController(4)
    last = {'t': None}

    def on_pressure(msg):
        now = time.monotonic()
        dt = 0.01 if last['t'] is None else min(max(now - last['t'], 1e-3), 0.05)
        last['t'] = now
        rig.probe.publish(controller.update(setpoints, np.asarray(msg.data), dt))

    try:
        rig.probe.node.create_subscription(Float64MultiArray, 'pressure', on_pressure, 10)
        assert autostart(rig.bridge)
        start, deadline = rig.sim.plant.time, time.monotonic() + 60.0
        while rig.sim.plant.time - start < 4.0 and time.monotonic() < deadline:
            time.sleep(0.05)  # 3 s to settle, 1 s to average, in simulated time
        window = [d for t, d in rig.probe.pressure if t > time.monotonic() - 1.0]
        assert len(window) > 20
        mean = np.mean(window, axis=0)
        print(f'\npressure loop through noise: 1 s means {np.round(mean / 1e3, 2)} kPa for '
              f'setpoints {setpoints / 1e3} kPa')
        np.testing.assert_allclose(mean, setpoints, atol=4e3)
        assert relay.corrupted > 0 and rig.sim.rx_errors + rig.bridge._transport.stats.\
            decode_errors > 0
    finally:
        rig.close()
