"""
pressure_controller_node: per-chamber pressure loop, ``pressure_setpoint`` → ``valve_command``.

Event-driven: every measured ``pressure`` message produces one ``valve_command`` (duty 0..1 per
valve) from the velocity-form PI :class:`softarm_ros.control.pressure.PressureController`, with
``dt = 1 / sensor_rate`` (the board's sampling period), so the loop runs at the sensor rate in
real and in simulated time alike. Setpoints are clipped to ``0..max_pressure`` (a read-only
safety limit; a clipped setpoint is reported in diagnostics); duties never exceed ``max_duty``
(read-only). Before the first setpoint, whenever the measured pressure goes silent for
``sensor_timeout``, and on a reading that is not finite, has the wrong length or lies outside
the sensor's range (-10 %..110 % of the profile's ``hardware.pressure_full_scale``), every
valve vents and the status is ERROR until good readings come. On shutdown the node publishes an
all-vent command.
"""

from __future__ import annotations

import numpy as np
from softarm_ros.control.filters import FirstOrderLowPass
from softarm_ros.control.pressure import PressureController, PressureControllerParams
from softarm_ros.hardware.board import hardware_limits
from softarm_ros.nodes.base import sensor_timeout_param, ValveCommandingNode
from softarm_ros.nodes.diagnostics import OK, WARN
from softarm_ros.nodes.params import Param
from softarm_ros.nodes.qos import COMMAND_QOS, SENSOR_QOS
from softarm_ros.nodes.runtime import run_node
from softarm_ros.sim.bench import pneumatic_params
from std_msgs.msg import Float64MultiArray

DIAGNOSTIC_PERIOD = 1.0  # s


class PressureControllerNode(ValveCommandingNode):
    """Closes the chamber pressure loops."""

    def __init__(self, **kwargs) -> None:
        super().__init__('pressure_controller_node', **kwargs)
        limits = hardware_limits(self.profile)
        valves = int(limits.get('valves', 4))
        supply = pneumatic_params(self.profile).supply_pressure
        gains = self.profile.section(PressureControllerParams)
        self._pressure_full_scale = limits['pressure_full_scale']
        self.params = self.declare([
            Param('n_chambers', valves, 'number of chambers / valves', 1, 64,
                  read_only=True),
            Param.of('kp', PressureControllerParams, 'proportional_gain',
                     gains.proportional_gain),
            Param.of('ki', PressureControllerParams, 'integral_gain', gains.integral_gain),
            Param.of('vent_below', PressureControllerParams, 'vent_below', gains.vent_below),
            Param('supply_pressure', float(supply), 'supply pressure [Pa gauge] (reported in '
                  'diagnostics; setpoints above it saturate)', 1.0, 1e6, read_only=True),
            Param('sensor_rate', limits['sensor_rate'], 'rate of the pressure readings [Hz]; '
                  'the controller period is its inverse', 1.0, 1000.0),
            Param('filter_time_constant', 0.0, 'first-order low-pass of the readings before '
                  'the PI [s] (0: off; for boards that report single, rippling samples)',
                  0.0, 1.0, read_only=True),
            sensor_timeout_param(),
            Param('max_pressure', limits['max_pressure'], 'highest setpoint accepted per '
                  'chamber [Pa gauge] (safety limit)', 0.0, 1e6, read_only=True),
            Param('max_duty', limits['max_duty'], 'highest duty ever commanded (safety limit)',
                  0.0, 1.0, read_only=True),
        ])
        self.n = self.params['n_chambers']
        self.controller = PressureController(self.n, self._pi_params())
        self.filter = FirstOrderLowPass(self.params['filter_time_constant'], self.n)
        self.setpoint = np.zeros(self.n)
        self.last_duty = np.zeros(self.n)
        self.create_command_publisher()
        self.watch_sensor()
        self.create_subscription(Float64MultiArray, 'pressure_setpoint', self.on_setpoint,
                                 COMMAND_QOS)
        self.create_subscription(Float64MultiArray, 'pressure', self.on_pressure, SENSOR_QOS)
        self.create_timer(DIAGNOSTIC_PERIOD, self.on_diagnostic_timer)
        self.diagnostics.update(OK, 'waiting for pressure readings')

    def _pi_params(self) -> PressureControllerParams:
        p = self.params
        return PressureControllerParams(proportional_gain=p['kp'], integral_gain=p['ki'],
                                        vent_below=p['vent_below']).on_board(
            p['max_duty'], self._pressure_full_scale)

    def on_parameters_changed(self, changes: dict) -> None:
        """Apply new gains at the next reading; the controller state is kept."""
        self.params.update(changes)
        self.controller.params = self._pi_params()

    def on_setpoint(self, msg: Float64MultiArray) -> None:
        """Take new per-chamber setpoints [Pa]; wrong length or non-finite is refused."""
        values = np.asarray(msg.data, dtype=float)
        if values.shape != (self.n,) or not np.all(np.isfinite(values)):
            self.diagnostics.count('rejected_setpoints')
            self.diagnostics.report(WARN, f'pressure_setpoint refused: need {self.n} finite '
                                    f'values, got {values.tolist()}')
            return
        clipped = np.clip(values, 0.0, self.params['max_pressure'])
        if not np.array_equal(clipped, values):
            self.diagnostics.count('clipped_setpoints')
            self.diagnostics.report(WARN, 'pressure_setpoint clipped to 0..max_pressure',
                                    requested=values.tolist())
        self.setpoint = clipped

    def on_pressure(self, msg: Float64MultiArray) -> None:
        """One control step per reading: publish the duties (all-vent on a bad reading)."""
        values = np.asarray(msg.data, dtype=float)
        problem = self.controller.measurement_problem(values)
        if problem is not None:
            self.reject_reading(problem)
            return
        self.note_reading()
        if self.stopped:
            self.publish_duty(np.zeros(self.n))
            return
        dt = 1.0 / self.params['sensor_rate']
        duty = self.controller.update(self.setpoint, self.filter.update(values, dt), dt)
        self.publish_duty(duty)

    def on_diagnostic_timer(self) -> None:
        """Publish the status (ERROR while the readings are stale or bad)."""
        level, message = self.sensor_status() or (OK, 'control')
        self.diagnostics.update(level, message, setpoint=self.setpoint.tolist(),
                                duty=self.last_duty.tolist())
        self.diagnostics.publish()

    def on_sensor_lost(self) -> None:
        """Handle readings stale or bad: the loop restarts from venting when good ones return."""
        self.controller.reset()
        self.filter.reset()

    def on_vent(self) -> None:
        """Stop for good (:meth:`vent`): forget the setpoints and the integrators."""
        self.setpoint = np.zeros(self.n)
        self.controller.reset()


NODE = PressureControllerNode  # what `softarm bringup` instantiates


def main(args=None) -> int:
    """Entry point of ``pressure_controller_node``."""
    return run_node(PressureControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
