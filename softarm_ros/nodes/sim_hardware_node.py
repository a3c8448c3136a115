"""
sim_hardware_node: the simulated bench on the same topics as serial_bridge_node.

Consumes ``valve_command`` (duty 0..1 per valve), integrates the plants of
:mod:`softarm_ros.sim` in fixed steps of ``1 / rate`` simulated seconds, and publishes
``pressure`` (measured Pa per chamber) and ``joint_states`` (stamped with simulated time) with
sensor noise; offers the ``vent`` service. Swapping it for the serial bridge changes nothing
else. Physics lives in ``softarm_ros.sim``; this node only wires it.

Time: free-running, a wall timer of period ``1 / (rate · time_scale)`` advances the simulation
by one step, so ``time_scale`` > 1 runs faster than real time. With ``lockstep`` the simulation
advances only once a ``valve_command`` has answered the last ``pressure`` (or after
``lockstep_timeout`` wall seconds), which makes closed loops deterministic in simulated time
whatever the machine load. Lockstep is event-driven: the answering command triggers the next
step itself (delayed by a pacing timer only when it comes sooner than ``time_scale`` allows),
so no timer polls at ``rate · time_scale`` and floods the executor (at 30 Hz × 50 such a poll
starved the controllers' callbacks under the MultiThreadedExecutor).
``/clock`` carries the simulated time; ``sim/tip_truth`` the true tip (simulation only: the
ground truth a motion-capture system would give). The simulated robot is the profile's
``truth`` (softarm_ros/sim/truth.py: stiffness, dead load and base offset may differ from the
model's); with that section, ``tip_measurement`` (PointStamped, stamped with the capture time)
carries what a simulated tracker sees of the true tip: noisy, late, sampled, sometimes lost --
the input of ``ik_node``'s closed loop.

Safety as in the firmware: a chamber above ``max_pressure`` is vented by forcing its valve to
the venting state; every valve vents until the first valve command arrives, and no valve
command for ``watchdog`` wall seconds after that vents everything.
"""

from __future__ import annotations

import time

from geometry_msgs.msg import PointStamped, PoseStamped
import numpy as np
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from softarm_ros.hardware.board import hardware_limits
from softarm_ros.nodes.base import BASE_FRAME, SoftarmNode
from softarm_ros.nodes.diagnostics import ERROR, OK, WARN
from softarm_ros.nodes.messages import sim_time_msg, yaw_quaternion
from softarm_ros.nodes.params import Param
from softarm_ros.nodes.qos import COMMAND_QOS, SENSOR_QOS
from softarm_ros.nodes.runtime import run_node
from softarm_ros.sim.bench import build_bench
from softarm_ros.sim.truth import SimulatedTracker, truth_params
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

DIAGNOSTIC_PERIOD = 1.0  # s, wall
SILENCE_CHECKS = 4  # lockstep: silence checks per lockstep_timeout
# s, wall: lockstep, before the first valve_command ever, the wait for an answer. The first
# readings go out while the controller is still being discovered and are lost; waiting the full
# lockstep_timeout for each (2 s in the tests) kept a freshly started stack idle for 4-5 s.
FIRST_COMMAND_WAIT = 0.1


class SimHardwareNode(SoftarmNode):
    """The simulated valve board, chambers, arm and sensors."""

    def __init__(self, **kwargs) -> None:
        super().__init__('sim_hardware_node', **kwargs)
        limits = hardware_limits(self.profile)
        truth = truth_params(self.profile)
        self.params = self.declare([
            Param('rate', limits['sensor_rate'], 'simulation step and publication rate '
                  '[Hz of simulated time]',
                  1.0, 1000.0, read_only=True),
            Param('time_scale', 1.0, 'simulated seconds per wall second (> 1: faster than '
                  'real time)', 0.01, 1000.0),
            Param('lockstep', False, 'advance only after a valve_command answered the last '
                  'pressure (deterministic closed loops in simulated time)'),
            Param('lockstep_timeout', 0.5, 'wall seconds to wait for a valve_command in '
                  f'lockstep before advancing anyway (at most {FIRST_COMMAND_WAIT:g} s until the '
                  'first command) [s]', 0.001, 10.0),
            Param('seed', 0, 'seed of the chamber spread and the sensor noise', 0, 2**31 - 1,
                  read_only=True),
            Param('max_pressure', limits['max_pressure'], 'over-pressure limit per chamber: '
                  'above it the chamber vents [Pa gauge] (safety limit)', 0.0, 1e6,
                  read_only=True),
            Param('watchdog', limits['watchdog'], 'no valve_command for this long vents '
                  'every valve [s, wall]', 0.01, 60.0, read_only=True),
            Param('frame_id', BASE_FRAME, 'base frame of joint_states and sim/tip_truth',
                  read_only=True),
            Param('clock_topic', '/clock', 'topic of the simulated clock (relative: under the '
                  'namespace, for a second simulated robot in the same graph)', read_only=True),
            Param('tracker', truth is not None and truth.tracker_rate > 0,
                  "publish tip_measurement from the simulated tip tracker (the profile's "
                  'truth section sets its rate, noise, latency and dropouts)'),
        ])
        self.bench = build_bench(self.profile, seed=self.params['seed'])
        # The simulated tracker: the true tip as a camera would measure it (the arm, and the
        # Timoshenko segment and the extensor arm with a truth section: the other benches have
        # no true tip).
        self.tracker = SimulatedTracker(truth or truth_params({'truth': {}}),
                                        seed=self.params['seed'])
        self.n_valves = self.bench.n_valves
        self._duty = np.zeros(self.n_valves)
        self.last_command: list[float] | None = None
        self._answered = True  # lockstep: the last reading has been answered by a command
        self._waiting_since = time.monotonic()
        self._next_step_wall = time.monotonic()  # lockstep: earliest wall time of the next step
        # Like the board (hardware/board_rules.py): no host yet, so the valves vent until the
        # first command arrives, and only a silence after that trips the watchdog.
        self._last_command_wall: float | None = None
        self._watchdog_tripped = False

        self.pressure_pub = self.create_publisher(Float64MultiArray, 'pressure', SENSOR_QOS)
        self.joint_pub = self.create_publisher(JointState, 'joint_states', SENSOR_QOS)
        self.truth_pub = self.create_publisher(PoseStamped, 'sim/tip_truth', SENSOR_QOS)
        self.tracker_pub = self.create_publisher(PointStamped, 'tip_measurement', SENSOR_QOS)
        self.clock_pub = self.create_publisher(Clock, self.params['clock_topic'], SENSOR_QOS)
        self.create_subscription(Float64MultiArray, 'valve_command', self.on_valve_command,
                                 COMMAND_QOS)
        self.create_service(Trigger, 'vent', self.on_vent)
        self._timers: list = []
        self._silence = None  # lockstep: the silent-controller check, one of _timers
        self._pace_timer = None
        self._start_timer()
        self.create_timer(DIAGNOSTIC_PERIOD, self.publish_diagnostics)
        self.diagnostics.update(OK, 'simulating', valves=self.n_valves,
                                robot=self.bench.robot)

    # -- parameters ---------------------------------------------------------------------
    def on_parameters_changed(self, changes: dict) -> None:
        """Apply a new ``time_scale`` / ``lockstep`` (validated already)."""
        self.params.update(changes)
        if {'time_scale', 'lockstep', 'lockstep_timeout'} & set(changes):
            self._start_timer()

    @property
    def step_period(self) -> float:
        """Wall seconds per simulation step at ``time_scale`` [s]."""
        return 1.0 / (self.params['rate'] * self.params['time_scale'])

    def _start_timer(self) -> None:
        """Free-running: one step per timer tick. Lockstep: pacing + timeout timers only."""
        for timer in self._timers:
            self.destroy_timer(timer)
        self._pace_timer = self._silence = None
        if not self.params['lockstep']:
            self._timers = [self.create_timer(self.step_period, self.on_step)]
            return
        # The pacing timer starts armed: its first tick takes the first step (nobody has a
        # reading to answer yet); afterwards it is re-armed only for a command that came early.
        self._pace_timer = self.create_timer(self.step_period, self._on_pace)
        # The silence check runs four times per timeout so that a silent controller costs
        # 1-1.25 timeouts per step (checking once per timeout, jitter made it up to 2).
        self._timers = [self._pace_timer]
        self._restart_silence_check()

    def _restart_silence_check(self) -> None:
        """Lockstep: (re-)create the silent-controller check for the wait now in force."""
        if self._silence is not None:
            self._timers.remove(self._silence)
            self.destroy_timer(self._silence)
        self._silence = self.create_timer(self._answer_wait() / SILENCE_CHECKS,
                                          self._on_silence)
        self._timers.append(self._silence)

    # -- inputs -------------------------------------------------------------------------
    def on_valve_command(self, msg: Float64MultiArray) -> None:
        """Apply a duty vector (0..1 per valve); a wrong length or NaN is refused (vents)."""
        duty = np.asarray(msg.data, dtype=float)
        if duty.shape != (self.n_valves,):
            self.diagnostics.count('bad_commands')
            self.diagnostics.report(WARN, f'valve_command needs {self.n_valves} values, got '
                                    f'{duty.size}; ignored')
            return
        if not np.all(np.isfinite(duty)):
            self.diagnostics.count('bad_commands')
            duty = np.zeros(self.n_valves)  # a non-finite command is a fault: vent
        self._duty = np.clip(duty, 0.0, 1.0)
        self.last_command = self._duty.tolist()
        first = self._last_command_wall is None
        self._last_command_wall = time.monotonic()
        self._watchdog_tripped = False
        if first and self.params['lockstep']:  # the full lockstep_timeout from now on
            self._restart_silence_check()
        if self.params['lockstep'] and not self._answered:
            self._answered = True
            self._step_when_due()

    def on_vent(self, request: Trigger.Request, response: Trigger.Response):
        """``vent`` service: every valve to the venting state now."""
        self._duty = np.zeros(self.n_valves)
        self.bench.vent()
        response.success = True
        response.message = f'vented {self.n_valves} valves'
        self.diagnostics.report(WARN, 'vented on request')
        return response

    # -- simulation step ----------------------------------------------------------------
    def _step_when_due(self) -> None:
        """Lockstep: step now, or arm the pacing timer if ``time_scale`` says it is too soon."""
        if time.monotonic() >= self._next_step_wall:
            self.on_step()
        elif self._pace_timer is not None:
            self._pace_timer.reset()

    def _on_pace(self) -> None:
        """Lockstep pacing tick (one-shot): take the step an early command asked for."""
        self._pace_timer.cancel()
        if self._answered:
            self.on_step()

    def _answer_wait(self) -> float:
        """Lockstep: wall seconds to wait for an answer (shorter before any command) [s]."""
        if self._last_command_wall is None:
            return min(self.params['lockstep_timeout'], FIRST_COMMAND_WAIT)
        return self.params['lockstep_timeout']

    def _on_silence(self) -> None:
        """Lockstep: no command answered within ``lockstep_timeout``: advance anyway."""
        if not self._answered and \
                time.monotonic() - self._waiting_since >= self._answer_wait():
            if self._last_command_wall is not None:  # before any command: nobody to wait for
                self.diagnostics.count('lockstep_timeouts')
            self._answered = True
            self.on_step()

    def on_step(self) -> None:
        """Advance one step and publish the readings."""
        now = time.monotonic()
        if self._last_command_wall is None:
            self._duty = np.zeros(self.n_valves)  # no host yet: vented
        elif now - self._last_command_wall > self.params['watchdog']:
            if not self._watchdog_tripped:
                self.diagnostics.report(ERROR, 'watchdog: no valve_command, venting')
            self._watchdog_tripped = True
            self._duty = np.zeros(self.n_valves)
        duty = self._duty.copy()
        over = self.bench.true_pressure > self.params['max_pressure']
        if np.any(over):
            duty[over] = 0.0  # firmware rule: an over-pressure chamber vents
            self.diagnostics.count('over_pressure_vents')
        before = self.bench.time
        reading = self.bench.step(duty, 1.0 / self.params['rate'])
        self.publish_reading(reading)
        self._track(before, reading)
        self._answered = False
        self._waiting_since = time.monotonic()
        self._next_step_wall = now + self.step_period

    def publish_reading(self, reading) -> None:
        """Publish ``pressure``, ``joint_states``, ``/clock`` and the true tip."""
        stamp = sim_time_msg(reading.time)
        self.clock_pub.publish(Clock(clock=stamp))
        self.pressure_pub.publish(Float64MultiArray(data=[float(v) for v in reading.pressure]))
        joints = JointState()
        joints.header.stamp = stamp
        joints.header.frame_id = self.params['frame_id']
        joints.name = list(reading.joint_names)
        joints.position = [float(v) for v in reading.joint_positions]
        self.joint_pub.publish(joints)
        if reading.tip is not None:
            truth = PoseStamped()
            truth.header.stamp = stamp
            truth.header.frame_id = self.params['frame_id']
            truth.pose.position.x, truth.pose.position.y = reading.tip[0], reading.tip[1]
            truth.pose.position.z = reading.tip[2] if len(reading.tip) > 3 else 0.0
            truth.pose.orientation = yaw_quaternion(reading.tip[-1])
            self.truth_pub.publish(truth)

    def _track(self, before: float, reading) -> None:
        """Sample the true tip over the step just taken; publish what the tracker delivers."""
        if not self.params['tracker'] or reading.tip is None:
            return
        # The tip's position: (x, y) of the planar arm's (x, y, heading), (x, y, z) in 3-D.
        self.tracker.advance(before, reading.time, reading.tip[:-1])
        for sampled, point in self.tracker.due(reading.time):
            msg = PointStamped()
            msg.header.stamp = sim_time_msg(sampled)  # capture time, as a tracker stamps it
            msg.header.frame_id = self.params['frame_id']
            msg.point.x, msg.point.y = float(point[0]), float(point[1])
            msg.point.z = float(point[2]) if len(point) > 2 else 0.0
            self.tracker_pub.publish(msg)

    def publish_diagnostics(self) -> None:
        """Periodic status: simulated time, duties, pressures."""
        level = ERROR if self._watchdog_tripped else OK
        message = 'watchdog tripped: vented' if self._watchdog_tripped else 'simulating'
        self.diagnostics.update(level, message, sim_time=self.bench.time,
                                duty=self._duty.tolist(),
                                pressure=self.bench.true_pressure.tolist())
        self.diagnostics.publish()

    def destroy_node(self) -> None:
        """Vent on the way out (the plant is left with every valve venting)."""
        self.bench.vent()
        self.get_logger().info(
            f'shutting down: last valve_command seen {self.last_command}; valves vented')
        super().destroy_node()


NODE = SimHardwareNode  # what `softarm bringup` instantiates


def main(args=None) -> int:
    """Entry point of ``sim_hardware_node`` (console script and ``ros2 run``)."""
    return run_node(SimHardwareNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
