"""
serial_bridge_node: the ROS side of the valve board (lifecycle node).

Topics and services (relative to the namespace, default ``/softarm``):

* ``valve_command`` (std_msgs/Float64MultiArray, in): duty 0..1 per valve, clamped to the
  read-only ``max_duty`` (NaN -> 0, the venting state) and forwarded to the board;
* ``pressure`` (std_msgs/Float64MultiArray, out): measured gauge pressure per chamber [Pa];
* ``joint_states`` (sensor_msgs/JointState, out): encoder angles [rad] (``joint_names``);
  both published from the serial I/O thread, one plausible report per ``report_period``
  (:class:`ReportPacer`): on arrival when it is due, else at its slot. The board also answers
  every host frame with a report; forwarding each one would make an event-driven controller
  ping-pong with the link at its round-trip rate (150–300 Hz) while it integrates with the
  ``1 / report_period`` step it was configured for. Slots that follow the reports keep the
  rate where an independent timer at the report rate aliases with the report stream (ticks
  that find no new report, reports overwritten before a tick);
* ``/diagnostics`` (diagnostic_msgs/DiagnosticArray): link state, CRC errors, sequence gaps,
  round-trip time, board faults, implausible reports, I/O-thread exceptions; ERROR while the
  link is down or silent and while the board's data is persistently implausible;
* ``vent`` (std_srvs/Trigger): every valve to the venting state now.

Plausibility (:mod:`softarm_ros.hardware.plausibility`): a report whose pressure or encoder
count differs from the board's HELLO, or with a pressure outside ``[-10 %, 110 %]`` of
``pressure_full_scale``, or an encoder angle beyond ``±max_encoder_angle``, is never
published; it is counted (``implausible_reports``). Three in a row: ERROR (naming the field),
the board is vented and ``valve_command`` is not forwarded until a plausible report arrives.

Lifecycle (ros2_control style): configure opens the port and waits for the board's HELLO
(with the protocol version check), activate sends the board configuration (PWM frequency,
watchdog, per-chamber ``max_pressure``) and starts forwarding commands, deactivate vents,
cleanup and shutdown vent and close. With ``autostart`` (default) the node configures and
activates itself. The link logic lives in :mod:`softarm_ros.hardware.transport`, run in a child
process without ROS (:mod:`softarm_ros.hardware.link_process`, parameter ``link_process``) that
also sends the heartbeats, so a publish that DDS holds with the interpreter lock cannot starve
the board's watchdog.
"""

from __future__ import annotations

import math
import threading
import time

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
import numpy as np
from rclpy._rclpy_pybind11 import InvalidHandle, RCLError
from rclpy.lifecycle import State, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from softarm_ros.hardware import protocol as p
from softarm_ros.hardware.board import HardwareParams
from softarm_ros.hardware.link_process import LinkProcess
from softarm_ros.hardware.pacing import ReportPacer
from softarm_ros.hardware.plausibility import (
    DEFAULT_MAX_ENCODER_ANGLE,
    PlausibilityMonitor,
    ReportLimits,
)
from softarm_ros.hardware.transport import CONNECTED, DISCONNECTED, SerialTransport
from softarm_ros.nodes.base import SoftarmLifecycleNode
from softarm_ros.nodes.diagnostics import ERROR, OK, WARN
from softarm_ros.nodes.params import float_list, Param
from softarm_ros.nodes.qos import COMMAND_QOS, STATE_QOS
from softarm_ros.nodes.runtime import run_node
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

NODE_NAME = 'serial_bridge'
HOUSEKEEPING_PERIOD = 0.01  # s: executor liveness, silence and diagnostics checks
LEASE_RENEWAL = 0.02  # s between lease renewals sent to the link process
RTT_WINDOW = 200  # round trips in the diagnostics' median / p99
PERIOD_MEAN_FIRMWARE = (1, 1, 0)  # first firmware whose reports are PWM-period means


class SerialBridgeNode(SoftarmLifecycleNode):
    """Lifecycle node bridging ``valve_command``/``pressure``/``joint_states`` to the board."""

    def default_profile(self) -> str:
        return ''  # no profile: the board's defaults (HardwareParams)

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.params = self.declare(self._parameter_list(self.profile.section(HardwareParams)))
        self._check_limits()
        self._diag_lock = threading.Lock()  # diagnostics go out from two threads
        self._transport: SerialTransport | LinkProcess | None = None
        self._active = False
        self._hello: p.Hello | None = None
        self._config_sent: p.Config | None = None
        self._config_ok: bool | None = None
        self._last_report: p.SensorReport | None = None
        self._last_fault: p.Fault | None = None
        self._faults = 0
        self._rejected_commands = 0
        self._held_commands = 0  # valve_command not forwarded while the data is implausible
        self._autostarting = False
        self._plausibility: PlausibilityMonitor | None = None  # from the first HELLO
        self._data_fault = False  # persistent implausible reports: vented, commands held
        self._io_exceptions_logged = 0
        self._pacer = ReportPacer(self.get_parameter('report_period').value)
        self.last_command: list[float] | None = None  # duties last forwarded to the board
        self._last_tx = 0.0
        # Heartbeats go out from the link process (link_process false: the serial I/O thread),
        # so a busy executor (a loaded machine, the interpreter lock held by a long solve or a
        # publish elsewhere) cannot starve the board's watchdog; but only while the executor
        # has run this node's housekeeping within executor_lease, so a stuck executor still
        # lets the board vent.
        self._executor_alive: float | None = None  # last housekeeping tick; None: not yet
        self._lease_sent = 0.0  # last renewal sent to the link process
        self._last_diag = 0.0
        self._last_level = None
        self._diag_dirty = True
        self._reported_errors = (0, 0, 0, 0, 0)
        self._pressure_pub = None
        self._joint_pub = None
        self._vent_srv = self.create_service(Trigger, 'vent', self._on_vent)
        self._command_sub = self.create_subscription(
            Float64MultiArray, 'valve_command', self._on_command, COMMAND_QOS)
        self._timer = self.create_timer(HOUSEKEEPING_PERIOD, self._housekeeping)

    # --- parameters ----------------------------------------------------------------------------

    def _parameter_list(self, hw: HardwareParams) -> list[Param]:
        """Return the bridge's parameters; the board's come from the profile's hardware section."""
        def board(name, **kw):
            return Param.of(name, HardwareParams, name, getattr(hw, name), read_only=True, **kw)

        return [
            Param('port', '/dev/ttyACM0', 'serial device or symlink (e.g. '
                  '/dev/serial/by-id/...)', read_only=True),
            Param('serial_number', '', 'USB serial number to find the board by (overrides '
                  'port)', read_only=True),
            Param('baud', hw.baud, 'serial bit rate [bit/s]', 1200, 2_000_000, read_only=True),
            board('valves', description='valves the board must have'),
            Param('max_duty', [float(hw.max_duty)] * hw.valves, 'safety limit: largest duty '
                  'per valve (0..1), one value or one per valve', read_only=True,
                  check=_duty_list),
            Param('max_pressure', [float(v) for v in hw.max_pressure], 'safety limit sent to '
                  'the board: a chamber vents above this [Pa] (one per sensor)', read_only=True,
                  check=float_list('max_pressure')),
            board('pwm_frequency'),
            board('watchdog'),
            board('report_period', description='board report period when idle, and the '
                  'period pressure and joint_states are published at [s]'),
            board('pressure_full_scale', description='pressure sensor full scale [Pa]; reports '
                  'outside -10 %..110 % of it are not published'),
            Param('max_encoder_angle', DEFAULT_MAX_ENCODER_ANGLE, 'largest plausible |encoder '
                  'angle| [rad]; reports beyond it are not published', 1e-3, 1e6,
                  read_only=True),
            Param('executor_lease', 0.5, 'heartbeats stop (and the board vents on its '
                  'watchdog) when the executor has not run this node for this long [s]',
                  0.05, 5.0),
            Param('heartbeat_period', 0.05, 'heartbeat when nothing was sent for this long '
                  '[s], at most half the watchdog', 0.005, 2.0,
                  check=lambda v: None if v <= hw.watchdog / 2.0 else
                  f'heartbeat_period must be <= watchdog/2 = {hw.watchdog / 2.0} s'),
            Param('link_timeout', 0.25, 'no board frame for this long -> diagnostics ERROR '
                  '[s]', 0.01, 10.0),
            Param('connect_timeout', 5.0, 'configure waits this long for the board HELLO [s]',
                  0.1, 60.0),
            Param('diagnostic_period', 0.5, 'period of /diagnostics [s]', 0.05, 10.0),
            Param('joint_names', ['encoder_1', 'encoder_2'][:max(hw.encoders, 1)],
                  'joint_states names, one per encoder', check=_names),
            board('encoder_counts_per_revolution'),
            Param('autostart', True, 'configure and activate at startup', read_only=True),
            Param('link_process', True, 'run the serial link and its heartbeats in a child '
                  'process without ROS, so a publish held with the interpreter lock cannot '
                  "starve the board's watchdog (false: an I/O thread in this process)",
                  read_only=True),
        ]

    def _check_limits(self) -> None:
        valves = self.get_parameter('valves').value
        max_duty = list(self.get_parameter('max_duty').value)
        if len(max_duty) not in (1, valves):
            raise ValueError(f'max_duty needs 1 or {valves} values in 0..1, got {max_duty}')
        self._max_duty = np.broadcast_to(np.asarray(max_duty, float), (valves,)).copy()

    def _hardware_config(self) -> p.Config:
        return p.Config(pwm_frequency=self.get_parameter('pwm_frequency').value,
                        watchdog_ms=int(round(self.get_parameter('watchdog').value * 1000)),
                        report_period_ms=int(round(self.get_parameter('report_period').value
                                                   * 1000)),
                        max_pressure=tuple(float(round(v)) for v in
                                           self.get_parameter('max_pressure').value))

    # --- lifecycle -----------------------------------------------------------------------------

    def on_configure(self, state: State) -> TransitionCallbackReturn:
        """Open the port and wait for the board's HELLO."""
        self._pressure_pub = self.create_lifecycle_publisher(Float64MultiArray, 'pressure',
                                                             STATE_QOS)
        self._joint_pub = self.create_lifecycle_publisher(JointState, 'joint_states', STATE_QOS)
        link = {'port': self.get_parameter('port').value,
                'baud': self.get_parameter('baud').value,
                'serial_number': self.get_parameter('serial_number').value,
                'on_message': self._on_board_message, 'on_state': self._on_link_state,
                'on_tick': self._on_io_tick}
        if self.get_parameter('link_process').value:
            transport = LinkProcess(**link,
                                    heartbeat_period=self.get_parameter('heartbeat_period').value,
                                    executor_lease=self.get_parameter('executor_lease').value)
        else:
            transport = SerialTransport(**link)
        self._transport = transport.start()
        timeout = self.get_parameter('connect_timeout').value
        self.startup_error = ''
        if not transport.wait_connected(timeout):
            return self._refuse_configure(f'no board on {transport.port} within {timeout} s: '
                                          f'{transport.detail}')
        hello = transport.hello
        valves = self.get_parameter('valves').value
        if hello.n_valves != valves:
            return self._refuse_configure(f'board {hello.name} has {hello.n_valves} valves, '
                                          f'parameter valves = {valves}')
        self.get_logger().info(f'board {hello.name} firmware '
                               f'{".".join(map(str, hello.firmware_version))} protocol '
                               f'{hello.protocol_version}: {hello.n_valves} valves, '
                               f'{hello.n_sensors} sensors, {hello.pwm_frequency:g} Hz PWM')
        if tuple(hello.firmware_version) < PERIOD_MEAN_FIRMWARE:
            self.get_logger().warning(
                f'firmware {".".join(map(str, hello.firmware_version))} reports single ADC '
                'samples that carry the PWM ripple (period means since 1.1): reflash the board '
                'or give pressure_controller_node a filter_time_constant')
        return TransitionCallbackReturn.SUCCESS

    def _refuse_configure(self, reason: str) -> TransitionCallbackReturn:
        """
        Fail the configure step: close the port and keep ``reason``.

        Configure failed: close the port, keep ``reason`` in :attr:`startup_error` and log it,
        unless :meth:`autostart` is configuring the node (its caller reports the reason, once, as
        its own refusal).
        """
        self.startup_error = reason
        if not self._autostarting:
            self.get_logger().error(reason)
        transport, self._transport = self._transport, None
        if transport is not None:
            transport.stop()
        self._destroy_publishers()
        return TransitionCallbackReturn.FAILURE

    def on_activate(self, state: State) -> TransitionCallbackReturn:
        """
        Send the board configuration and start forwarding commands.

        The board stays vented until the first command: command = measured state = vented.
        """
        self._send_config()
        self._active = True
        self._diag_dirty = True
        return super().on_activate(state)

    def on_deactivate(self, state: State) -> TransitionCallbackReturn:
        """Vent and stop forwarding."""
        self._active = False
        self.vent()
        self._diag_dirty = True
        return super().on_deactivate(state)

    def on_cleanup(self, state: State) -> TransitionCallbackReturn:
        """Vent and close the port."""
        self.close()
        self._destroy_publishers()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: State) -> TransitionCallbackReturn:
        """Vent and close the port."""
        self.close()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: State) -> TransitionCallbackReturn:
        """Vent and close; the node can be configured again."""
        self.close()
        return TransitionCallbackReturn.SUCCESS

    def destroy_node(self) -> None:
        """Vent and close the port (stopping the I/O thread that publishes), then destroy."""
        self.close()
        super().destroy_node()

    def _destroy_publishers(self) -> None:
        for pub in (self._pressure_pub, self._joint_pub):
            if pub is not None:
                self.destroy_lifecycle_publisher(pub)
        self._pressure_pub = self._joint_pub = None

    def vent(self) -> bool:
        """Every valve to the venting state now; True if the board was told."""
        transport = self._transport
        if transport is None or not transport.connected:
            return False
        sent = transport.send(p.Vent())
        self._last_tx = time.monotonic()
        return sent

    def close(self) -> None:
        """Vent (if the link is up) and close the port. Safe to call more than once."""
        self._active = False
        transport, self._transport = self._transport, None
        if transport is not None:
            if transport.connected:
                transport.send(p.Vent())
            transport.stop()

    # --- host -> board -------------------------------------------------------------------------

    def _send_config(self) -> None:
        transport = self._transport
        if transport is None:
            return
        config = self._hardware_config()
        self._config_sent, self._config_ok = config, None
        transport.send(config)
        self._last_tx = time.monotonic()

    def _on_command(self, msg: Float64MultiArray) -> None:
        transport = self._transport
        if not self._active or transport is None or not transport.connected:
            return
        if self._data_fault:  # the board was vented on implausible data: keep it vented
            self._held_commands += 1
            return
        duties = np.asarray(msg.data, dtype=float)
        if duties.shape != self._max_duty.shape:
            self._rejected_commands += 1
            self.get_logger().warning(
                f'valve_command has {duties.size} values, the board has '
                f'{self._max_duty.size} valves; ignored', throttle_duration_sec=1.0)
            return
        duties = np.clip(np.nan_to_num(duties, nan=0.0, posinf=0.0, neginf=0.0), 0.0,
                         self._max_duty)
        transport.send(p.ValveCommand(duties=tuple(duties)))
        self.last_command = duties.tolist()
        self._last_tx = time.monotonic()

    def _on_vent(self, request, response):
        response.success = self.vent()
        response.message = 'vented' if response.success else 'no link to the board'
        return response

    # --- board -> host (I/O thread) ------------------------------------------------------------

    def _on_link_state(self, state: str, detail: str) -> None:
        self._diag_dirty = True
        transport = self._transport
        if transport is not None and transport.stats.io_exceptions > self._io_exceptions_logged:
            self._io_exceptions_logged = transport.stats.io_exceptions
            self.get_logger().error(f'serial I/O thread: {transport.last_exception}; '
                                    f'{detail}\n{transport.last_traceback}')
        if state == DISCONNECTED:
            self._publish_status_now()  # the executor may be busy: say it from here

    def _on_board_message(self, message, t: float) -> None:
        if isinstance(message, p.SensorReport):
            self._on_report(message, t)
        elif isinstance(message, p.Hello):
            self._hello = message
            self._expect_board(message)
            if self._active:  # the board rebooted or the link was reopened: configure again
                self.get_logger().warning(f'board {message.name} (re)connected (reset cause '
                                          f'0x{message.reset_cause:02x}): configuring it')
                self._send_config()
        elif isinstance(message, p.ConfigReport):
            sent = self._config_sent
            self._config_ok = sent is not None and (
                p.encode(p.Config(**_config_fields(message)))
                == p.encode(p.Config(**_config_fields(sent))))
            if not self._config_ok:
                self.get_logger().error(f'board applied {message}, asked for {sent}')
            self._diag_dirty = True
        elif isinstance(message, p.Fault):
            self._faults += 1
            self._last_fault = message
            if message.code == p.FAULT_CONFIG_REJECTED:
                self._config_ok = False
            self.get_logger().warning(f'board fault: {message.description} channel '
                                      f'{message.channel} value {message.value}',
                                      throttle_duration_sec=1.0)
            self._diag_dirty = True

    def _expect_board(self, hello: p.Hello) -> None:
        """Set what this board's reports must look like (its counts, our sensors' range)."""
        limits = ReportLimits.for_board(
            hello.n_sensors, hello.n_encoders, self.get_parameter('pressure_full_scale').value,
            self.get_parameter('max_encoder_angle').value,
            self.get_parameter('encoder_counts_per_revolution').value)
        if self._plausibility is None:
            self._plausibility = PlausibilityMonitor(limits)
        else:  # counters run on over reconnects
            self._plausibility.limits = limits

    def _on_report(self, report: p.SensorReport, t: float) -> None:
        """Publish a plausible report (throttled); an implausible one is counted."""
        monitor = self._plausibility
        problem = monitor.check(report.pressures, report.encoder_counts)
        if problem is not None:
            self._on_implausible(problem)
            return
        if self._data_fault:
            self._data_fault = False
            self._diag_dirty = True
            self.get_logger().info('board reports plausible again: forwarding valve_command')
        self._last_report = report
        if self._active:
            report = self._pacer.offer(report, t)
            if report is not None:
                self._publish_report(report)

    def _on_io_tick(self, t: float) -> float | None:
        """
        I/O thread, every pass.

        Publish a held report whose slot has come; say when the next one is due.
        """
        report = self._pacer.due(t)
        if report is not None and self._active:
            self._publish_report(report)
        heartbeat_due = self._heartbeat_from_io(t)
        deadline = self._pacer.deadline
        return heartbeat_due if deadline is None else min(deadline, heartbeat_due)

    def _heartbeat_from_io(self, t: float) -> float:
        """
        Send a heartbeat from the I/O thread when one is due.

        I/O thread: a heartbeat when nothing went out for ``heartbeat_period`` and the executor is
        alive (or has not spun yet: start-up); return when the next is due. A link process sends
        its own (:mod:`softarm_ros.hardware.link_process`): nothing to do here.
        """
        transport = self._transport
        if isinstance(transport, LinkProcess):
            return math.inf
        period = self.get_parameter('heartbeat_period').value
        alive = self._executor_alive
        lease_ok = alive is None or t - alive <= self.get_parameter('executor_lease').value
        if t - self._last_tx >= period and lease_ok and transport is not None:
            if transport.send(p.Heartbeat()):
                self._last_tx = t
        return self._last_tx + period

    def _on_implausible(self, problem: str) -> None:
        """Drop the report; on the third in a row vent the board and hold the commands."""
        monitor = self._plausibility
        self.get_logger().warning(f'implausible board report not published: {problem}',
                                  throttle_duration_sec=1.0)
        self._diag_dirty = True
        if monitor.persistent and not self._data_fault:
            self._data_fault = True
            self.get_logger().error(f'{monitor.consecutive} implausible board reports in a '
                                    f'row ({problem}): venting the board, holding '
                                    'valve_command until the reports are plausible')
            if self.vent():
                self.last_command = [0.0] * len(self._max_duty)
            self._publish_status_now()

    def _publish_report(self, report: p.SensorReport) -> None:
        stamp = self.get_clock().now().to_msg()
        pressure = Float64MultiArray()
        pressure.data = [float(v) for v in report.pressures]
        pub = self._pressure_pub
        if pub is not None:
            pub.publish(pressure)
        if report.encoder_counts and self._joint_pub is not None:
            cpr = self.get_parameter('encoder_counts_per_revolution').value
            joint = JointState()
            joint.header.stamp = stamp
            names = list(self.get_parameter('joint_names').value)
            joint.name = names[:len(report.encoder_counts)]
            joint.position = [c * 2.0 * math.pi / cpr
                              for c in report.encoder_counts][:len(joint.name)]
            self._joint_pub.publish(joint)

    # --- housekeeping --------------------------------------------------------------------------

    def _housekeeping(self) -> None:
        now = time.monotonic()
        self._executor_alive = now  # renews the I/O thread's heartbeat lease
        transport = self._transport
        if isinstance(transport, LinkProcess) and now - self._lease_sent >= LEASE_RENEWAL:
            self._lease_sent = now  # ... or the link process's
            transport.renew_lease(now, self.get_parameter('heartbeat_period').value,
                                  self.get_parameter('executor_lease').value)
        level, _ = self._link_level(now)
        if (level != self._last_level or self._diag_dirty
                or now - self._last_diag >= self.get_parameter('diagnostic_period').value):
            self._publish_status()

    def _publish_status(self) -> None:
        """Publish the current link status on /diagnostics (from any thread)."""
        with self._diag_lock:
            now = time.monotonic()
            level, message = self._link_level(now)
            self._publish_diagnostics(level, message, now)

    def _publish_status_now(self) -> None:
        """
        Publish the status from the I/O thread unless the node is torn down.

        :meth:`_publish_status` from the I/O thread, unless the node is being torn down (its
        context shut down or its publisher destroyed).
        """
        if not self.context.ok():
            return
        try:
            self._publish_status()
        except (InvalidHandle, RCLError):
            pass  # destroyed while we were about to say it; nobody is left to hear it

    def _link_level(self, now: float) -> tuple[bytes, str]:
        transport = self._transport
        if transport is None:
            return ERROR, 'not configured'
        if transport.state != CONNECTED:
            return ERROR, f'link {transport.state}: {transport.detail}'
        silent = now - transport.last_rx
        if silent > self.get_parameter('link_timeout').value:
            return ERROR, f'board silent for {silent:.3f} s'
        if self._config_ok is False:
            return ERROR, 'board rejected or misapplied the configuration'
        monitor = self._plausibility
        if self._data_fault:
            return ERROR, (f'implausible board reports, valves vented: '
                           f'{monitor.consecutive} in a row, latest: {monitor.last_problem}')
        report = self._last_report
        if report is not None and report.flags & p.FLAG_OVERPRESSURE:
            return WARN, f'over-pressure venting (chambers mask 0x{report.overpressure_mask:02x})'
        if report is not None and self._active and report.flags & p.FLAG_WATCHDOG:
            return WARN, 'board watchdog tripped: valves venting'
        errors = self._error_counts()
        if errors[3] != self._reported_errors[3]:
            return WARN, f'implausible reports dropped: {monitor.last_problem}'
        if errors[4] != self._reported_errors[4]:
            return WARN, f'serial I/O thread recovered from {transport.last_exception}'
        if errors != self._reported_errors:
            return WARN, 'link errors since the last report'
        return OK, 'link up' if self._active else 'link up, inactive (valves vented)'

    def _error_counts(self) -> tuple[int, int, int, int, int]:
        """(decode errors, seq gaps, board rx errors, implausible reports, I/O exceptions)."""
        transport = self._transport
        stats = transport.stats if transport is not None else None
        monitor = self._plausibility
        return (stats.decode_errors if stats else 0, stats.seq_gaps if stats else 0,
                stats.board_rx_errors if stats else 0,
                monitor.implausible if monitor else 0, stats.io_exceptions if stats else 0)

    def link_stats(self) -> dict[str, int]:
        """
        Return the link's counters (frames, dropped frames, gaps, reconnects); {} without a link.

        ``decode_errors``: board frames the host dropped (bad COBS/CRC/length); ``seq_gaps``:
        board frames missing by sequence number; ``board_rx_errors`` / ``board_rx_gaps``: the
        same for host frames, as the board last reported them.
        """
        transport = self._transport
        if transport is None:
            return {}
        stats = transport.stats
        monitor = self._plausibility
        return {'frames_rx': stats.frames_rx, 'frames_tx': stats.frames_tx,
                'crc_errors': stats.error_counts['crc'], 'decode_errors': stats.decode_errors,
                'seq_gaps': stats.seq_gaps, 'board_rx_errors': stats.board_rx_errors,
                'board_rx_gaps': stats.board_rx_gaps, 'reconnects': stats.reconnects,
                'write_failures': stats.write_failures, 'io_exceptions': stats.io_exceptions,
                'link_events_dropped': stats.events_dropped,
                'implausible_reports': monitor.implausible if monitor else 0}

    def _publish_diagnostics(self, level: bytes, message: str, now: float) -> None:
        transport = self._transport
        status = DiagnosticStatus(level=level, message=message,
                                  name=f'{self.get_fully_qualified_name()}: serial link')
        values = {'active': self._active, 'faults': self._faults,
                  'rejected_commands': self._rejected_commands,
                  'held_commands': self._held_commands, 'implausible_reports': 0}
        if transport is not None:
            stats = transport.stats
            rtt = np.asarray(list(stats.rtt)[-RTT_WINDOW:])
            values.update({'port': transport.port, 'device': transport.device or '',
                           'state': transport.state})
            values.update(self.link_stats())
            values.update({
                'rtt_median_ms': float(np.median(rtt) * 1e3) if rtt.size else float('nan'),
                'rtt_p99_ms': float(np.percentile(rtt, 99) * 1e3) if rtt.size else float('nan'),
            })
            if transport.last_exception:
                values['last_io_exception'] = transport.last_exception
            hello = transport.hello
            if hello is not None:
                status.hardware_id = f'{hello.name}@{transport.device}'
                values.update({'board': hello.name, 'protocol': hello.protocol_version,
                               'firmware': '.'.join(map(str, hello.firmware_version))})
        report = self._last_report
        if report is not None:
            values.update({'board_flags': report.flags,
                           'overpressure_mask': report.overpressure_mask})
        if self._last_fault is not None:
            values['last_fault'] = self._last_fault.description
        if self._plausibility is not None and self._plausibility.last_problem:
            values['last_implausible'] = self._plausibility.last_problem
        self._reported_errors = self._error_counts()
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        self.diagnostics.publish_status(status)
        self._last_diag, self._last_level, self._diag_dirty = now, level, False


def _duty_list(value) -> str | None:
    values = list(value)
    if not values or not all(isinstance(v, float) and 0.0 <= v <= 1.0 for v in values):
        return f'max_duty must be values in 0..1, got {values}'
    return None


def _names(value) -> str | None:
    if not all(isinstance(n, str) and n for n in value):
        return 'joint_names must be non-empty strings'
    return None


def _config_fields(config: p.Config) -> dict:
    return {k: v for k, v in p.message_fields(config).items() if k != 'seq'}


def autostart(node: SerialBridgeNode) -> bool:
    """
    Configure and activate ``node``.

    True if it ends up active (see :meth:`SoftarmLifecycleNode.autostart`).
    """
    return node.autostart()


NODE = SerialBridgeNode  # what `softarm bringup` instantiates


def main(args=None) -> int:
    """
    Console script ``serial_bridge_node`` (ros2 run softarm_ros serial_bridge_node).

    Runs until SIGINT or SIGTERM, then vents the board, closes the port and returns 0. A
    refusal is one line on stderr and exit status 1: a bad argument, profile or parameter, or
    with ``autostart`` a board that cannot be configured (missing, its port held by another
    process, the wrong valve count).
    """
    return run_node(SerialBridgeNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
