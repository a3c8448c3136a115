"""
One conformance suite, two boards: the Python simulated Arduino and the firmware under simavr.

The firmware we ask labs to flash is held to the same protocol, PWM, sensor, watchdog
and fault tests as the simulated board (test/boards.py has the two adapters). Every test
runs for ``python``, ``uno-simavr`` (ATmega328P) and ``mega-simavr`` (ATmega2560). On the
simavr boards PWM and latencies come from the valve-pin edges the harness records on the
firmware's CPU clock; on the Python board from its applied state and events. Every wait has a
timeout.
"""

from boards import board, firmware_build, wait_until  # noqa: F401  (fixtures by import)
import numpy as np
import pytest
from softarm_ros.hardware import protocol as p
from softarm_ros.hardware.host import Host

pytestmark = [pytest.mark.hardware, pytest.mark.firmware]

PWM_REL_TOL = 0.02  # acceptance: frequency within 2 % of configured, duty within 2 % of command
VENT_BOUND = 0.25  # s, acceptance: vent within 250 ms of the last valid frame
DUTIES = (0.25, 0.5, 0.1, 0.75)
RIPPLE_BOUND = 2e3  # Pa peak to peak of the reported mean (raw samples: ~10 kPa)
LIMITS = (200e3,) * 4  # Pa: over-pressure venting out of the way of the PWM and watchdog tests


@pytest.fixture
def host(board):  # noqa: F811
    h = Host(board.link)
    yield h
    h.close()


def configure(target, host, pwm_frequency=30.0):
    """Send a Config (PWM frequency, chamber limits LIMITS) and wait until it is applied."""
    host.send(p.Config(pwm_frequency=pwm_frequency, max_pressure=LIMITS))
    applied = host.wait_for(p.ConfigReport, timeout=3.0)
    assert applied.pwm_frequency == pwm_frequency and applied.max_pressure == LIMITS
    target.pwm_frequency = pwm_frequency


def test_hello_handshake(board, host):  # noqa: F811
    host.send(p.HelloRequest())
    hello = host.wait_for(p.Hello, timeout=3.0)
    assert hello.protocol_version == p.PROTOCOL_VERSION
    assert (hello.n_valves, hello.n_sensors, hello.n_encoders) == (4, 4, 1)
    assert hello.pwm_frequency == 30.0 and hello.watchdog_ms == 200
    assert hello.name == board.name
    assert hello.firmware_version == (1, 1, 0)


@pytest.mark.parametrize('pwm_frequency', [30.0, 10.0])
def test_valve_duties_applied(board, host, pwm_frequency):  # noqa: F811
    """PWM frequency within 2 % of the configured one and duty within 2 % of the command."""
    configure(board, host, pwm_frequency)
    host.keep_alive(0.2, lambda: p.ValveCommand(duties=DUTIES))
    start = board.now()
    host.keep_alive(1.2, lambda: p.ValveCommand(duties=DUTIES))
    for valve, duty in enumerate(DUTIES):
        frequency, measured = board.pwm(valve, start)
        np.testing.assert_allclose(frequency, pwm_frequency, rtol=PWM_REL_TOL)
        np.testing.assert_allclose(measured, duty, rtol=PWM_REL_TOL)
    reports = [m for m in host.received if isinstance(m, p.SensorReport)]
    assert reports[-1].flags & p.FLAG_CONFIGURED and not reports[-1].flags & p.FLAG_WATCHDOG


def test_sensor_values_reported(board, host):  # noqa: F811
    """
    Reported pressures against each board's plant truth (board.expected_pressure).

    PneumaticPlant.steady_pressure for the Python board, d * P_supply for the harness's first-order
    chambers; a venting chamber reads about zero.
    """
    duties = (0.3, 0.0, 0.6, 0.0)
    host.keep_alive(2.5, lambda: p.ValveCommand(duties=duties))
    reports = [m for m in host.received if isinstance(m, p.SensorReport)][-60:]
    assert len(reports) == 60
    measured = np.mean([r.pressures for r in reports], axis=0)
    np.testing.assert_allclose(measured, board.expected_pressure(duties),
                               atol=board.pressure_atol)
    assert measured[1] < 1e3 and measured[3] < 1e3
    times = [r.board_time_us for r in reports]
    assert all(np.diff(times) > 0)  # the board clock runs forward


def test_reported_pressure_is_the_pwm_period_mean(board, host):  # noqa: F811
    """
    Reported pressure is the PWM period mean.

    A held duty of 0.5 at 30 Hz ripples the chamber by about 10 kPa peak to peak on both plants
    (harness: P (1 - e^(-T/2tau))^2 / (1 - e^(-T/tau)) = 11 kPa for 200 kPa, tau 150 ms, T 33 ms);
    the reports, means over the last complete PWM period, must not show it. Truth: a ripple-free
    mean varies only by sensor noise and ADC counts (202 Pa each).
    """
    configure(board, host)
    duties = (0.5, 0.0, 0.0, 0.0)
    host.keep_alive(2.5, lambda: p.ValveCommand(duties=duties))
    reports = [m for m in host.received if isinstance(m, p.SensorReport)][-60:]
    assert len(reports) == 60
    chamber = np.array([r.pressures[0] for r in reports])
    assert np.ptp(chamber) < RIPPLE_BOUND, np.ptp(chamber)
    np.testing.assert_allclose(chamber.mean(), board.expected_pressure(duties)[0],
                               atol=board.pressure_atol)


def test_vents_within_bound_of_last_valid_frame(board, host):  # noqa: F811
    configure(board, host)
    host.keep_alive(0.5, lambda: p.ValveCommand(duties=(0.8,) * 4))
    assert not board.venting()
    assert wait_until(board.venting, timeout=2.0)
    latency = board.vent_latency()
    assert 0.2 <= latency <= VENT_BOUND
    fault = host.wait_for(p.Fault, where=lambda f: f.code == p.FAULT_WATCHDOG)
    assert 200 <= fault.value <= 250  # ms of silence the board counted
    report = host.wait_for(p.SensorReport, where=lambda r: r.flags & p.FLAG_WATCHDOG)
    assert report.flags & p.FLAG_WATCHDOG


def test_corrupted_frames_dropped_and_counted(board, host):  # noqa: F811
    host.send(p.Heartbeat())
    first_bad, n_bad = host.seq, 5
    for k in range(n_bad):
        wire = bytearray(p.encode(p.ValveCommand(duties=(0.9,) * 4), seq=first_bad + k))
        wire[3] ^= 0x10  # one bit flipped inside a duty: CRC-16 detects every single-bit error
        assert 0 not in wire[:-1]
        host.serial.write(bytes(wire))
    host.seq = first_bad + n_bad
    host.send(p.Heartbeat())
    last = host.seq - 1
    report = host.wait_for(p.SensorReport, timeout=3.0, where=lambda r: r.ack_seq == last)
    assert report.rx_errors == n_bad
    assert report.rx_gaps == n_bad  # their sequence numbers never arrived intact
    host.keep_alive(0.2)
    assert board.venting()  # no corrupted command was applied


def test_hung_loop_reset_by_avr_watchdog(board, host):  # noqa: F811
    """
    TestFault(mode=2) hangs the main loop.

    The AVR watchdog resets the board, the valves vent, the board says HELLO with the watchdog
    reset cause, and it does not reset again.
    """
    configure(board, host)
    host.send(p.TestFault(mode=1))
    assert host.wait_for(p.Fault, timeout=3.0).code == p.FAULT_TEST
    host.keep_alive(0.3, lambda: p.ValveCommand(duties=(0.5,) * 4))
    assert not board.venting()
    host.send(p.TestFault(mode=2))
    hello = host.wait_for(p.Hello, timeout=3.0)
    assert hello.reset_cause & 0x08
    assert host.wait_for(p.Fault).code == p.FAULT_HW_WATCHDOG_RESET
    assert wait_until(board.venting, timeout=1.0)
    host.keep_alive(1.0)  # four AVR watchdog periods: a reset loop would show here
    assert board.watchdog_resets() == 1
    assert board.venting()  # commands were lost with the reset; nothing re-energised
    host.send(p.HelloRequest())
    assert host.wait_for(p.Hello, timeout=3.0).name == board.name


def test_overpressure_vents_that_chamber_only(board, host):  # noqa: F811
    """
    Full duty drives chamber 0 towards the 138 kPa supply, above a 60 kPa limit.

    It vents (FAULT_OVERPRESSURE, mask bit 0) and stays near the limit, while valve 1 keeps its
    PWM.
    """
    host.send(p.Config(max_pressure=(60e3, 200e3, 200e3, 200e3)))
    host.wait_for(p.ConfigReport, timeout=3.0)
    host.keep_alive(0.5, lambda: p.ValveCommand(duties=(1.0, 0.2, 0.0, 0.0)))
    start = board.now()
    host.keep_alive(1.0, lambda: p.ValveCommand(duties=(1.0, 0.2, 0.0, 0.0)))
    faults = [m for m in host.received if isinstance(m, p.Fault)
              and m.code == p.FAULT_OVERPRESSURE]
    assert faults and all(f.channel == 0 and f.value > 60e3 for f in faults)
    reports = [m for m in host.received if isinstance(m, p.SensorReport)][-80:]
    assert max(r.pressures[0] for r in reports) < 60e3 + 10e3  # vented at the limit
    assert any(r.overpressure_mask == 1 for r in reports)
    assert all(r.overpressure_mask & 0b1110 == 0 for r in reports)
    _, duty = board.pwm(1, start)
    np.testing.assert_allclose(duty, 0.2, rtol=PWM_REL_TOL)


@pytest.mark.parametrize('board', ['uno-simavr', 'mega-simavr'], indirect=True)
def test_firmware_pressure_scale(board, host):  # noqa: F811
    """
    The firmware's ADC scaling (firmware only: the Python board has no ADC pins).

    Truth: Pa = counts * 206800 / 1023 with counts = V / 5 V * 1023, to one count (202 Pa).
    """
    for volts in (0.5, 1.25, 2.5):
        board.board.set_sensor_voltage(2, volts)
        board.board.mark()  # stdin is handled in order: the voltage is pinned by now
        host.keep_alive(0.15)  # more than a PWM period: the reported mean holds only V
        host.send(p.Heartbeat())
        seq = host.seq - 1
        report = host.wait_for(p.SensorReport, timeout=3.0,
                               where=lambda r, seq=seq: r.ack_seq == seq)
        np.testing.assert_allclose(report.pressures[2], volts / 5.0 * 206800.0, atol=210.0)
    board.board.release_sensor(2)


@pytest.mark.ros
def test_serial_bridge_handshake_and_commands(board):  # noqa: F811
    """
    Serial bridge handshake and commands.

    serial_bridge_node (real rclpy) completes HELLO with the board, publishes its pressures,
    forwards valve_command (PWM measured on the board) and vents when closed.
    """
    rclpy = pytest.importorskip('rclpy')
    import os
    import time

    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from ros_harness import Spinner
    from softarm_ros.nodes.serial_bridge_node import autostart, SerialBridgeNode
    from test_serial_bridge import Probe

    duties = (0.2, 0.4, 0.1, 0.3)
    # a namespace of our own: no other test's publisher of valve_command can reach our bridge
    namespace = f'/conformance_{os.getpid()}_{board.kind}'
    rclpy.init()
    bridge = SerialBridgeNode(namespace=namespace,
                              parameter_overrides=[Parameter('port', value=board.link)])
    probe = Probe(namespace=namespace)
    executor = SingleThreadedExecutor()
    executor.add_node(bridge)
    executor.add_node(probe.node)
    spinner = Spinner(executor)
    try:
        assert autostart(bridge)
        assert wait_until(lambda: len(probe.pressure) >= 20, 10.0)
        assert len(probe.pressure[-1][1]) == 4

        def ours():  # /diagnostics is global: keep our bridge's statuses (by port)
            return [d for d in probe.diagnostics if d[3].get('port') == board.link]

        assert wait_until(lambda: ours() and ours()[-1][3].get('state') == 'connected', 5.0)
        values = ours()[-1][3]
        assert values['board'] == board.name and values['protocol'] == '1'
        probe.stream([duties])
        assert wait_until(lambda: not board.venting(), 5.0)
        start = board.now()
        time.sleep(1.0)  # 30 PWM periods under the bridge's commands
        for valve, duty in enumerate(duties):
            frequency, measured = board.pwm(valve, start)
            np.testing.assert_allclose(frequency, 30.0, rtol=PWM_REL_TOL)
            np.testing.assert_allclose(measured, duty, rtol=PWM_REL_TOL)
        probe.stop_stream()
        bridge.close()  # vents, then closes the port
        assert wait_until(board.venting, 2.0)
    finally:
        probe.stop_stream()
        spinner.stop()
        bridge.close()
        bridge.destroy_node()
        probe.node.destroy_node()
        rclpy.try_shutdown()


def test_cli_sim_firmware(firmware_build, tmp_path):  # noqa: F811
    """
    ``softarm sim firmware`` runs the Uno build under simavr.

    ``softarm sim firmware`` runs the Uno build under simavr until --duration ends
    (``firmware_build`` only skips this where the tools are missing).
    """
    import subprocess
    import sys

    link = tmp_path / 'cli-tty'
    proc = subprocess.Popen([sys.executable, '-m', 'softarm_ros.cli', 'sim', 'firmware',
                             '--board', 'uno', '--link', str(link), '--duration', '6'],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert wait_until(link.exists, 60.0)
        host = Host(str(link))
        host.send(p.HelloRequest())
        assert host.wait_for(p.Hello, timeout=3.0).name == 'softarm-uno'
        host.close()
    finally:
        out, err = proc.communicate(timeout=90)
    assert proc.returncode == 0, err
    assert 'softarm-uno' in err
    assert not link.exists()
