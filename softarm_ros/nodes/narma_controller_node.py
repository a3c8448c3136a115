"""
narma_controller_node: extensor muscle length control by NARMA-L2 (paper 003).

``setpoint`` (std_msgs/Float64, length [m]) + ``joint_states`` (the muscle length, e.g. the
ultrasonic sensor's ``extensor_length``) → ``valve_command`` (one duty). The law is
:class:`softarm_ros.control.narma_l2.NarmaL2Controller`, u(k) = (r − f) / g from a trained
``.npz`` (parameter ``model``; empty: the shipped 30 cm model), valid only at the sample time
it was identified at (10 Hz for the shipped model).

Loop timing: with ``rate`` > 0 a timer runs the controller at that rate on the latest reading
(default: 1 / the model's sample time); with ``rate`` = 0 each ``joint_states`` message at least
0.75 sample times after the previous update triggers one update, ``dt`` from the stamps
(deterministic with the lockstep simulator). Setpoints outside ``[min_length, max_length]``
(read-only) or non-finite are refused with a diagnostic; ``max_duty`` (read-only, 0.98 as in
the paper) caps the duty. Before the first reading, on shutdown, while the newest reading is
older than ``sensor_timeout`` and after a non-finite one, the valve vents (ERROR until fresh
readings come).
"""

from __future__ import annotations

import math

import numpy as np
from sensor_msgs.msg import JointState
from softarm_ros.nodes.base import sensor_timeout_param, ValveCommandingNode
from softarm_ros.nodes.diagnostics import OK, WARN
from softarm_ros.nodes.messages import stamp_seconds
from softarm_ros.nodes.params import Param
from softarm_ros.nodes.qos import COMMAND_QOS, SENSOR_QOS
from softarm_ros.nodes.runtime import run_node
from std_msgs.msg import Float64

DIAGNOSTIC_PERIOD = 1.0  # s
EVENT_MIN_FRACTION = 0.75  # event mode: update once dt >= this fraction of the sample time


class NarmaControllerNode(ValveCommandingNode):
    """NARMA-L2 length control of one extensor muscle."""

    def default_profile(self) -> str:
        return 'extensor_muscle'

    def __init__(self, **kwargs) -> None:
        super().__init__('narma_controller_node', **kwargs)
        from softarm_ros.control.narma_l2 import NarmaConfig, NarmaL2Model, shipped_model_path
        from softarm_ros.hardware.board import hardware_limits
        from softarm_ros.models.extensor_muscle import ExtensorMuscle
        from softarm_ros.sim.extensor import extensor_pneumatic_params
        from softarm_ros.sim.pneumatics import pneumatics_from_profile

        muscle = ExtensorMuscle.from_dict(self.section('extensor', {}), self.profile.path)
        narma = self.profile.section(NarmaConfig)
        # The supply the muscle's valve sees: the profile's, over the extensor's own defaults.
        supply = pneumatics_from_profile(self.profile,
                                         base=extensor_pneumatic_params()).supply_pressure
        top = min(supply, hardware_limits(self.profile)['max_pressure'])  # highest pressure
        self.params = self.declare([
            Param('model', '', 'NARMA-L2 model .npz (empty: the shipped 30 cm model)',
                  read_only=True),
            Param('rate', 0.0, 'timer loop rate [Hz] (0: 1 / the model sample time)',
                  0.0, 100.0, read_only=True),
            Param('event_mode', False, 'update on joint_states stamps instead of a timer',
                  read_only=True),
            Param('joint_name', 'extensor_length', 'joint_states entry with the muscle length '
                  '(empty: the first)'),
            Param('min_length', float(muscle.free_length(0.0)), 'shortest setpoint accepted '
                  '[m] (safety limit)', 0.0, 5.0, read_only=True),
            Param('max_length', float(muscle.free_length(top)), 'longest setpoint accepted '
                  '[m] (safety limit)', 0.0, 5.0, read_only=True),
            Param.of('max_duty', NarmaConfig, 'duty_max', narma.duty_max, read_only=True,
                     description='highest duty commanded [0..1]: the top of the duty range '
                     'the model was identified on (safety limit; paper 003: 98 %)'),
            sensor_timeout_param(),
        ])
        from softarm_ros.control.narma_l2 import NarmaL2Controller

        path = self.params['model'] or shipped_model_path()
        self.controller = NarmaL2Controller(NarmaL2Model.load(path),
                                            duty_limits=(0.0, self.params['max_duty']))
        self.sample_time = self.controller.sample_time
        self.setpoint: float | None = None
        self.length: float | None = None
        self._last_update_stamp: float | None = None
        self.last_duty = np.zeros(1)
        self.create_command_publisher()
        self.watch_sensor()
        self.create_subscription(Float64, 'setpoint', self.on_setpoint, COMMAND_QOS)
        self.create_subscription(JointState, 'joint_states', self.on_joint_states, SENSOR_QOS)
        if not self.params['event_mode']:
            rate = self.params['rate'] or 1.0 / self.sample_time
            self.create_timer(1.0 / rate, lambda: self.on_timer(1.0 / rate))
        self.create_timer(DIAGNOSTIC_PERIOD, self.on_diagnostic_timer)
        self.diagnostics.update(OK, 'waiting for joint_states', model=str(path),
                                sample_time=self.sample_time)

    def on_parameters_changed(self, changes: dict) -> None:
        self.params.update(changes)

    def on_setpoint(self, msg: Float64) -> None:
        """Take a new length setpoint [m]; refused unless finite and within the limits."""
        value = float(msg.data)
        low, high = self.params['min_length'], self.params['max_length']
        if not math.isfinite(value) or not low <= value <= high:
            self.diagnostics.count('rejected_setpoints')
            self.diagnostics.report(WARN, f'setpoint {value} m refused (finite, in '
                                    f'[{low:.4g}, {high:.4g}] m)')
            return
        self.setpoint = value

    def on_joint_states(self, msg: JointState) -> None:
        name = self.params['joint_name']
        index = list(msg.name).index(name) if name in msg.name else (0 if not name else None)
        if index is None or index >= len(msg.position) or not math.isfinite(
                msg.position[index]):
            self.reject_reading(f'joint_states has no finite {name or "first"} position')
            return
        self.length = float(msg.position[index])
        self.note_reading()
        if self.params['event_mode']:
            stamp = stamp_seconds(msg.header.stamp)
            if self._last_update_stamp is None:
                self._last_update_stamp = stamp
                return
            dt = stamp - self._last_update_stamp
            if dt >= EVENT_MIN_FRACTION * self.sample_time:
                self._last_update_stamp = stamp
                self.control(dt)

    def on_timer(self, dt: float) -> None:
        if self.length is not None:
            self.control(dt)

    def control(self, dt: float) -> None:
        """One NARMA-L2 step (vent while there is no setpoint yet or after vent())."""
        if self.stopped or self.setpoint is None or not self.reading_is_fresh():
            self.publish_duty(0.0)
            return
        try:
            duty = self.controller.update(self.setpoint, self.length, dt)
        except ValueError as exc:  # dt far from the model's sample time
            self.diagnostics.count('skipped_updates')
            self.diagnostics.update(WARN, f'update skipped: {exc}')
            return
        self.publish_duty(duty)

    def on_sensor_lost(self) -> None:
        """Handle readings stale or bad: the NARMA-L2 history restarts when they return."""
        self.controller.reset()

    def on_diagnostic_timer(self) -> None:
        level, message = self.sensor_status() or (
            (WARN, 'waiting for length readings') if self.length is None else (OK, 'control'))
        self.diagnostics.update(level, message, setpoint=self.setpoint, length=self.length,
                                duty=float(self.last_duty[0]))
        self.diagnostics.publish()


NODE = NarmaControllerNode  # what `softarm bringup` instantiates


def main(args=None) -> int:
    """Entry point of ``narma_controller_node``."""
    return run_node(NarmaControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
