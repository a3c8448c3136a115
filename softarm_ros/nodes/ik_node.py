"""
ik_node: ``tip_goal`` (PointStamped, frame ``softarm_base``) → ``pressure_setpoint`` [Pa].

The robot is the profile's tip-goal model (:func:`softarm_ros.sim.bench.tip_goal_setup`): the
planar arm (section ``arm``, paper 000), the Timoshenko segment (``timoshenko``, paper 001) or
the extensor arm (``extensor_arm``, paper 003, least-pressure solution). Each goal is validated
on arrival, before anything is solved: every coordinate finite, the frame the node expects,
for the planar arm in its plane (``|z| <= plane_tolerance``), and inside the configured
workspace box ``[x_min, x_max, y_min, y_max]`` (planar) or ``[x_min, x_max, y_min, y_max,
z_min, z_max]`` (3-D robots; default: a box around the model's reach). An accepted goal goes to the
``ik-solver`` thread through a one-goal mailbox, and that thread hands it to the solver, which
runs in a process of its own (:class:`softarm_ros.ik.process.SolverProcess`: a hard solve never
takes the interpreter lock from the nodes beside this one): a goal that arrives while another
waits replaces it (counted as ``superseded_goals``), so a flood of goals costs one solve at a
time and the newest goal is always the next one solved. The solver
(:class:`softarm_ros.ik.GoalSolver`) finds the signed segment pressures under the modelled dead
load ``tip_force``, warm-started from the last solution, within ``±max_pressure`` (read-only)
and within ``deadline`` wall seconds, so the answer comes on time on a busy machine too (for
the 3-D robots: the chamber pressures in ``0..max_pressure``, no dead load modelled). Only a
converged solution whose predicted tip is within ``tolerance`` of the goal is published (a
solve the deadline stopped within it too), as per-chamber setpoints in the order the profile's
pressure controller takes them:
``[seg1_A, seg1_B, seg2_A, seg2_B]`` for the planar arm (the chamber on the other side vents),
``[chamber_1, chamber_2, chamber_3]`` for the segment, ``[central, m1, m2, m3]`` for the
extensor arm. A rejected goal or
a failed solve publishes nothing and is reported on ``/diagnostics`` (WARN for a rejected goal,
ERROR for an unreachable one or one not solved by the deadline), so the arm keeps its last safe
setpoint. The executor thread never solves: the node answers its topics and parameters while
a solve runs.

Closed loop (``closed_loop``, issue 16): ``tip_measurement`` corrects the goal handed to the
solver (:class:`softarm_ros.control.tip_correction.CorrectedGoal`), and for the planar arm
(``adapt_model``) each goal that settled leaves a sample -- the pressures in force and the
measured tip -- from which the solver process fits the model's stiffness and dead-load scales
(:mod:`softarm_ros.ik.scale_fit`) before the next goal is solved with them (``model_scales`` on
``/diagnostics``).
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time

from geometry_msgs.msg import PointStamped
from softarm_ros.control.tip_correction import (
    BACK_CALCULATE,
    CorrectedGoal,
    robustness_filter_for,
    TipCorrectionParams,
)
from softarm_ros.ik.goal import DEFAULT_DEADLINE, validate_goal
from softarm_ros.ik.process import SOLVER_NICE, SolverDied, SolverProcess, SolverSettings
from softarm_ros.ik.scale_fit import MAX_SAMPLES
from softarm_ros.nodes.base import BASE_FRAME, SoftarmNode
from softarm_ros.nodes.diagnostics import ERROR, OK, WARN
from softarm_ros.nodes.params import float_list, Param
from softarm_ros.nodes.qos import COMMAND_QOS, SENSOR_QOS
from softarm_ros.nodes.runtime import run_node
from softarm_ros.sim.bench import tip_goal_setup
from std_msgs.msg import Float64MultiArray

__all__ = ['IkNode', 'validate_goal', 'main']

DIAGNOSTIC_PERIOD = 1.0  # s
DEFAULT_WORKSPACE = [-0.02, 0.16, -0.16, 0.16]  # m, [x_min, x_max, y_min, y_max] (planar arm)
REJECT_REPORT_INTERVAL = 0.05  # s: rejected goals faster than this are counted, not each sent
LOG_THROTTLE = 1.0  # s between repeated warnings of one kind
TRACKER_CHECK_PERIOD = 0.1  # s between checks that tip_measurement is still coming


class _GoalMailbox:
    """
    One-slot mailbox between the executor (puts) and the solver thread (takes).

    Items are ``(kind, goal, target)``: kind ``'goal'`` (a new goal; replaces whatever waits)
    or ``'correction'`` (the closed loop's new target for the goal in force; never replaces a
    waiting goal).
    """

    def __init__(self) -> None:
        self._ready = threading.Condition()
        self._goal = None
        self._closed = False

    def put(self, goal) -> bool:
        """Leave ``goal`` for the solver; True if it replaced a goal not yet taken."""
        with self._ready:
            replaced = self._goal is not None and self._goal[0] == 'goal'
            if goal[0] == 'correction' and replaced:
                return False  # a new goal waits: it comes first, corrected when solved
            self._goal = goal
            self._ready.notify()
        return replaced and goal[0] == 'goal'

    def take(self):
        """Return the newest goal, waiting for one; ``None`` once closed."""
        with self._ready:
            while self._goal is None and not self._closed:
                self._ready.wait()
            goal, self._goal = self._goal, None
            return None if self._closed else goal

    def close(self) -> None:
        with self._ready:
            self._closed = True
            self._ready.notify_all()


class IkNode(SoftarmNode):
    """Validates tip goals and turns them into safe chamber pressure setpoints."""

    def __init__(self, **kwargs) -> None:
        super().__init__('ik_node', **kwargs)
        setup = tip_goal_setup(self.profile)
        self.dimensions = setup.dimensions
        dead_load, max_pressure = setup.tip_force, setup.max_pressure
        box = 'y_min, y_max]' if self.dimensions == 2 else 'y_min, y_max, z_min, z_max]'
        self.params = self.declare([
            Param('frame_id', BASE_FRAME, 'frame the goals must be given in'),
            Param('workspace', list(setup.workspace or DEFAULT_WORKSPACE), 'accepted goal box '
                  f'[x_min, x_max, {box} in the base frame [m]',
                  check=_workspace_check(2 * self.dimensions)),
            Param('plane_tolerance', 1e-3, 'largest |z| of a goal [m] (planar arm; unused for '
                  'the 3-D robots)', 0.0, 1.0),
            Param('tolerance', 1e-3, 'largest predicted tip error of a published solution [m]',
                  1e-6, 0.05),
            Param('ik_tolerance', 1e-5, 'tip error the solver aims for [m]', 1e-7, 0.01),
            Param('deadline', DEFAULT_DEADLINE, 'wall time one solve may take [s]; a goal '
                  'not within tolerance by then is reported unreachable', 0.01, 10.0),
            Param('tip_force', list(dead_load), 'modelled dead load (Fx, Fy) in the base '
                  'frame [N] (planar arm; unused for the 3-D robots)',
                  check=float_list('tip_force', 2)),
            Param('max_pressure', max_pressure, 'largest |signed segment pressure| (planar arm) '
                  'or chamber pressure (3-D robots) the solver may use [Pa] (safety limit)',
                  0.0, 1e6, read_only=True),
            Param('closed_loop', False, 'correct goals from tip_measurement while it comes '
                  '(integral action in task space, docs/models.md "Closed-loop tip control"; '
                  'off by default: a tracker is an opt-in)'),
            Param('adapt_model', True, "closed loop, planar arm: fit the model's stiffness "
                  'and dead-load scales to the tips the goals settled at, and solve the next '
                  'goals with them', read_only=True),
            Param('robustness_filter', robustness_filter_for(setup.section), 'time constant '
                  "of the low-pass on the closed loop's model-error estimate (filtered Smith "
                  'predictor; 0: none; the planar arm 0.3, the 3-D robots 0) [s]', 0.0, 5.0,
                  read_only=True),
            Param('correction_gain', TipCorrectionParams.gain, 'integral gain of the tip '
                  'correction for an error of fine_band or more [1/s]', 0.01, 50.0,
                  read_only=True),
            Param('fine_gain', TipCorrectionParams.fine_gain, 'integral gain as the error goes '
                  "to zero (less of the tracker's noise integrated) [1/s]", 0.01, 50.0,
                  read_only=True),
            Param('fine_band', TipCorrectionParams.fine_band, 'error below which the gain '
                  'falls toward fine_gain [m]', 1e-5, 0.05, read_only=True),
            Param('max_correction', 0.06, 'largest correction of a goal [m]', 0.0, 0.5,
                  read_only=True),
            Param('settle_distance', CorrectedGoal.SETTLE_DISTANCE, 'after a new goal, nothing '
                  'is integrated until the model says the tip has less than this move still '
                  'to make [m]', 1e-4, 0.05, read_only=True),
            Param('rest_window', CorrectedGoal.REST_WINDOW, 'after a new goal, nothing is '
                  'integrated until the tip_measurements of this last stretch lie within '
                  'rest_spread (the tip has stopped) [s]', 0.05, 2.0, read_only=True),
            Param('rest_spread', CorrectedGoal.REST_SPREAD, 'largest distance of those '
                  'measurements from their mean at rest [m]', 1e-4, 0.05, read_only=True),
            Param('tracker_latency', CorrectedGoal.DELAY, 'age of a tip measurement when it '
                  'arrives [s]', 0.0, 1.0, read_only=True),
            Param('actuator_time_constant', CorrectedGoal.TIME_CONSTANT, 'time scale of the '
                  'tip following a new setpoint (pressure loop + elastomer), for the predicted '
                  'move still to come: 1 / natural frequency, or the lag when '
                  'actuator_damping is 0 [s]', 0.01, 5.0, read_only=True),
            Param('actuator_damping', CorrectedGoal.DAMPING, "damping ratio of the tip's "
                  'step response (second order); 0: a first-order lag', 0.0, 5.0,
                  read_only=True),
            Param('measurement_timeout', TipCorrectionParams.stale_after, 'tip_measurement '
                  'silent this long: open loop, the correction held [s]', 0.05, 10.0,
                  read_only=True),
            Param('outlier_distance', TipCorrectionParams.outlier_distance, 'a measurement '
                  'this far from the last accepted one is an outlier [m]', 1e-4, 0.1,
                  read_only=True),
        ])
        self.solver = SolverProcess(setup.model, SolverSettings(
            tuple(self.params['tip_force']), self.params['max_pressure'],
            self.params['tolerance'], self.params['ik_tolerance'], self.params['deadline']))
        refused = self.solver.priority_refused
        self.diagnostics.set_values(solver_nice=SOLVER_NICE if refused is None else
                                    f'0 ({refused})')
        self.warm_start = None  # signed segment pressures [Pa] of the last accepted solution
        self.last_setpoint: list[float] | None = None
        self._last_reject_report = -math.inf
        self.setpoint_pub = self.create_publisher(Float64MultiArray, 'pressure_setpoint',
                                                  COMMAND_QOS)
        self.create_subscription(PointStamped, 'tip_goal', self.on_goal, COMMAND_QOS)
        self.create_timer(DIAGNOSTIC_PERIOD, self.diagnostics.publish)
        self.diagnostics.update(OK, 'waiting for a tip goal')
        self.feedback = CorrectedGoal(self.dimensions, TipCorrectionParams(
            gain=self.params['correction_gain'], fine_gain=self.params['fine_gain'],
            fine_band=self.params['fine_band'],
            max_correction=max(self.params['max_correction'], 1e-9),
            stale_after=self.params['measurement_timeout'],
            outlier_distance=self.params['outlier_distance'],
            robustness_filter=self.params['robustness_filter']),
            timeout=self.params['measurement_timeout'],
            settle_distance=self.params['settle_distance'],
            delay=self.params['tracker_latency'],
            time_constant=self.params['actuator_time_constant'],
            damping=self.params['actuator_damping'],
            rest_window=self.params['rest_window'], rest_spread=self.params['rest_spread'])
        self._feedback_lock = threading.Lock()
        self._scale_samples: list = []  # (segment pressures [Pa], settled tip [m]), newest last
        self._scale_fit = None  # the last ScaleFit
        self._tracking = 'no tip_measurement yet'  # closed-loop state on /diagnostics
        self.create_subscription(PointStamped, 'tip_measurement', self.on_tip_measurement,
                                 SENSOR_QOS)
        self.create_timer(TRACKER_CHECK_PERIOD, self._check_tracker)
        self.diagnostics.set_values(closed_loop=self._tracking)
        self._mailbox = _GoalMailbox()
        self._worker = threading.Thread(target=self._solve_goals, name='ik-solver', daemon=True)
        self._worker.start()

    def on_parameters_changed(self, changes: dict) -> None:
        """
        Accept new frame/workspace/tolerance/load/deadline values (validated already).

        The solver takes them from its next goal on. ``closed_loop`` switched off also forgets
        the model's fitted scales: the open loop is the profile's model, as a user comparing
        the two expects.
        """
        self.params.update(changes)
        self.solver.settings = dataclasses.replace(
            self.solver.settings, tip_force=tuple(self.params['tip_force']),
            tolerance=self.params['tolerance'], ik_tolerance=self.params['ik_tolerance'],
            deadline=self.params['deadline'])
        if changes.get('closed_loop') is False and self._scale_fit is not None:
            self._scale_samples, self._scale_fit = [], None
            self.solver.settings = dataclasses.replace(self.solver.settings,
                                                       stiffness_scale=1.0, load_scale=1.0)
            self.diagnostics.set_values(model_scales=[1.0, 1.0], model_fit_samples=0)
            self.get_logger().info("closed loop off: the model's fitted scales forgotten")

    def on_goal(self, msg: PointStamped) -> None:
        """Validate and hand to the solver thread -- or report why not. Never solves."""
        p = msg.point
        goal = (p.x, p.y, p.z)
        problem = validate_goal(p, msg.header.frame_id, self.params['frame_id'],
                                self.params['workspace'],
                                self.params['plane_tolerance'] if self.dimensions == 2 else None)
        if problem:
            self.diagnostics.count('rejected_goals')
            now = time.monotonic()
            if now - self._last_reject_report >= REJECT_REPORT_INTERVAL:
                self._last_reject_report = now
                self.diagnostics.report(WARN, f'goal rejected: {problem}', last_goal=list(goal))
            else:
                self.diagnostics.update(WARN, f'goal rejected: {problem}', last_goal=list(goal))
            self.get_logger().warning(f'goal rejected: {problem}',
                                      throttle_duration_sec=LOG_THROTTLE)
            return
        if self._mailbox.put(('goal', goal, goal)):
            self.diagnostics.count('superseded_goals')

    # -- closed loop ---------------------------------------------------------------------
    def on_tip_measurement(self, msg: PointStamped) -> None:
        """Take a tracker's tip measurement; post a corrected target when one is due."""
        p = msg.point
        point = (p.x, p.y, p.z)[:self.dimensions]
        if msg.header.frame_id != self.params['frame_id'] or \
                not all(math.isfinite(c) for c in point):
            self.diagnostics.count('bad_measurements')
            return
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        if stamp == 0.0:  # an unstamped tracker: its arrival time
            stamp = self.get_clock().now().nanoseconds * 1e-9
        if not self.params['closed_loop']:
            return
        with self._feedback_lock:
            rejected = self.feedback.corrector.rejected
            target = self.feedback.measure(point, stamp, self._loop_clock())
            outlier = self.feedback.corrector.rejected > rejected
        if outlier:
            self.diagnostics.count('outlier_measurements')
        self._set_tracking('closed loop')
        if target is not None:
            goal = tuple(self.feedback.goal.tolist())
            self._mailbox.put(('correction', goal, tuple(target.tolist())))

    def _loop_clock(self) -> float:
        """
        Return the closed loop's clock [s] (its predictions, staleness and settled tips).

        ROS time under ``use_sim_time`` (a simulation's ``/clock``: in lockstep the arm moves
        in simulated time, which the wall clock does not follow), else the monotonic clock.
        """
        if self.get_parameter('use_sim_time').value:
            return self.get_clock().now().nanoseconds * 1e-9
        return time.monotonic()

    def _check_tracker(self) -> None:
        """Fall back to open loop, with WARN, when the tracker falls silent."""
        if not self.params['closed_loop']:
            self._set_tracking('off')
        elif self.feedback.last_wall is not None and self.feedback.stale(self._loop_clock()):
            self._set_tracking('stale')

    def _set_tracking(self, state: str) -> None:
        if state == self._tracking:
            return
        self._tracking = state
        correction = [round(float(c), 6) for c in self.feedback.correction]
        self.diagnostics.set_values(closed_loop=state, correction=correction)
        if state == 'stale':
            message = (f'tip_measurement silent for {self.params["measurement_timeout"]:g} s: '
                       f'open loop, correction {correction} m held')
            self.diagnostics.report(WARN, message)
            self.get_logger().warning(message)
        elif state == 'closed loop':
            self.diagnostics.report(OK, 'closed loop: correcting goals from tip_measurement')
            self.get_logger().info('tip_measurement: closed loop')

    def _solve_goals(self) -> None:
        """Run the ``ik-solver`` thread: solve the newest goal, publish or report, repeat."""
        while (request := self._mailbox.take()) is not None:
            kind, goal, target = request
            try:
                if kind == 'correction':
                    self._correct(goal, target)
                else:
                    self._solve(goal)
            except Exception as exc:  # noqa: BLE001 - a bug must not end the solver thread
                if not self.context.ok():
                    return  # shutting down: the publishers are gone
                self.diagnostics.count('solver_errors')
                self.diagnostics.report(ERROR, f'solver failed: {exc!r}', last_goal=list(goal))
                self.get_logger().error(f'solver failed on goal {goal}: {exc!r}')

    def _correct(self, goal, target) -> None:
        """Solve the closed loop's new target for the goal in force; publish if it is met."""
        try:
            outcome = self.solver.solve(target[:self.dimensions], best_effort=True, local=True)
        except SolverDied:
            self.diagnostics.count('solver_restarts')
            return
        with self._feedback_lock:
            if self.feedback.goal is None or tuple(self.feedback.goal.tolist()) != \
                    tuple(goal[:self.dimensions]):
                return  # a new goal took over meanwhile
            if outcome.setpoint is None:
                self.feedback.unmet()  # no converged solution: the correction may only shrink
                self.diagnostics.count('unmet_corrections')
                return
            tip = outcome.result.tip[:self.dimensions]
            self.feedback.commanded(goal[:self.dimensions], target[:self.dimensions], tip,
                                    self._loop_clock())
            if outcome.result.error > BACK_CALCULATE:
                # Not all of the target met (a pressure bound, the trust region, a damped step
                # short of it): the correction becomes what the model reached (anti-windup).
                self.feedback.achieved(tip)
                if outcome.result.error > self.params['tolerance']:
                    self.diagnostics.count('saturated_corrections')
        self.warm_start = outcome.result.pressures
        self.last_setpoint = outcome.setpoint
        self.setpoint_pub.publish(Float64MultiArray(data=outcome.setpoint))
        self.diagnostics.count('corrections')
        self.diagnostics.set_values(correction=[round(float(c), 6)
                                                for c in self.feedback.correction])

    def _fit_model_scales(self) -> None:
        """
        Learn from the goal that is ending: its settled tip and pressures refit the model.

        Closed loop, planar arm, ``adapt_model``; nothing when the last goal had not settled
        (still moving, tracker stale) or its pressures are those of the last sample already.
        """
        if not (self.params['closed_loop'] and self.params['adapt_model'] and
                self.dimensions == 2) or self.warm_start is None:
            return
        with self._feedback_lock:
            settled = self.feedback.settled_tip(self._loop_clock())
        pressures = [float(p) for p in self.warm_start]
        if settled is None or (self._scale_samples and self._scale_samples[-1][0] == pressures):
            return
        samples = (self._scale_samples + [(pressures, settled.tolist())])[-MAX_SAMPLES:]
        try:
            fit = self.solver.fit(samples, self._scale_fit)
        except (SolverDied, RuntimeError) as exc:
            if isinstance(exc, SolverDied):
                self.diagnostics.count('solver_restarts')
            self.diagnostics.report(WARN, f'model scale fit failed: {exc}')
            self.get_logger().warning(f'model scale fit failed: {exc}')
            return
        if not self.params['closed_loop']:
            return  # switched off while the fit ran: the profile's model stays
        self._scale_samples, self._scale_fit = samples, fit
        self.solver.settings = dataclasses.replace(
            self.solver.settings, stiffness_scale=fit.stiffness, load_scale=fit.load)
        self.diagnostics.count('model_fits')
        self.diagnostics.set_values(model_scales=[round(fit.stiffness, 4), round(fit.load, 4)],
                                    model_fit_residual=round(fit.residual, 6),
                                    model_fit_samples=fit.samples)
        self.get_logger().info(f'model refitted to {fit.samples} settled goal(s): stiffness x '
                               f'{fit.stiffness:.4f}, dead load x {fit.load:.4f} (largest misfit '
                               f'{fit.residual * 1e3:.2f} mm)')

    def _solve(self, goal) -> None:
        """Solve a new goal as it is (its correction starts from zero); publish or report."""
        self._fit_model_scales()  # the goal that is ending settled: learn from it first
        started = time.monotonic()
        try:
            # Closed loop: solved without the warm start, so the bending branch a new goal
            # starts on does not depend on where the last goal's correction left the arm.
            outcome = self.solver.solve(goal[:self.dimensions], fresh=self.params['closed_loop'])
        except SolverDied as exc:
            self.diagnostics.count('solver_restarts')
            self.diagnostics.report(ERROR, f'goal not solved: {exc}', last_goal=list(goal))
            self.get_logger().error(f'goal {goal} not solved: {exc}')
            return
        result = outcome.result
        solve_time = time.monotonic() - started
        if outcome.setpoint is None:
            self.diagnostics.count('unreachable_goals')
            self.diagnostics.report(ERROR, f'goal unreachable: {outcome.reason}',
                                    last_goal=list(goal), ik_error=float(result.error),
                                    iterations=int(result.iterations), solve_time=solve_time,
                                    deadline_stopped=bool(result.deadline_stopped))
            self.get_logger().warning(f'goal {goal} unreachable: {outcome.reason}',
                                      throttle_duration_sec=LOG_THROTTLE)
            return
        self.warm_start = result.pressures
        self.last_setpoint = outcome.setpoint
        with self._feedback_lock:
            self.feedback.commanded(goal[:self.dimensions], goal[:self.dimensions],
                                    result.tip[:self.dimensions], self._loop_clock())
        self.setpoint_pub.publish(Float64MultiArray(data=outcome.setpoint))
        self.diagnostics.count('goals_accepted')
        self.diagnostics.report(OK, 'goal accepted', last_goal=list(goal),
                                ik_error=float(result.error), iterations=int(result.iterations),
                                solve_time=solve_time,
                                deadline_stopped=bool(result.deadline_stopped),
                                **{'segment_pressures' if self.dimensions == 2
                                   else 'chamber_pressures': result.pressures.tolist()})

    def destroy_node(self) -> None:
        """Stop the solver thread and process (the solve in hand finishes: one deadline)."""
        self._mailbox.close()
        self._worker.join(timeout=self.params['deadline'] + 3.0)
        self.solver.close()
        super().destroy_node()


def _workspace_check(size: int):
    """Return the check of a workspace box of ``size`` numbers (4 planar, 6 in 3-D)."""
    names = ['x_min', 'x_max', 'y_min', 'y_max', 'z_min', 'z_max'][:size]

    def check(value) -> str | None:
        values = list(value)
        if len(values) != size or not all(isinstance(v, float) and math.isfinite(v)
                                          for v in values):
            return f'workspace must be {size} finite numbers [{", ".join(names)}]'
        if not all(values[i] < values[i + 1] for i in range(0, size, 2)):
            return 'workspace needs ' + ' and '.join(
                f'{names[i]} < {names[i + 1]}' for i in range(0, size, 2))
        return None

    return check


NODE = IkNode  # what `softarm bringup` instantiates


def main(args=None) -> int:
    """Entry point of ``ik_node``."""
    return run_node(IkNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
