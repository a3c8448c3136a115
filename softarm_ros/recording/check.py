"""
``replay --check``: re-run a bag's recorded inputs and compare.

``replay --check``: re-run shape_node's model and ik_node's solver on a bag's recorded inputs and
compare with its recorded outputs -- a regression test from any lab session.

Shape. shape_node publishes, at its own rate, the shape predicted from the latest
``pressure`` reading it received; the reading it used is not named in the message. For each
recorded ``tip_pose`` the check therefore takes the valid readings recorded up to
:data:`WINDOW` s before it and :data:`LOOKAHEAD` s after it (the newest before it first, then the
late ones, then back in time), runs the same predictor
(:func:`softarm_ros.models.predictors.predictor_for`, with the profile and shape_node
parameters stored in the bag), and accepts the first whose tip is within ``tolerance`` [m] of
the recorded one. A tip no candidate reproduces is a mismatch, reported with its time. The arm
predictor warm-starts from the previous shape as shape_node does; the result is the same to
the solver's 1e-10 rad, far below the default 1e-9 m.

IK. Goals (``tip_goal``) are validated and solved in recorded order with ik_node's rules and
parameters, warm-started from the last accepted solution; an accepted goal must be followed
(before the next goal) by a recorded ``pressure_setpoint`` equal within
``pressure_tolerance`` [Pa], a refused one by none. A goal whose live solve ik_node's deadline
stopped (its ``/diagnostics`` report says ``deadline_stopped``) got an answer that depended on
the machine's load: its recorded setpoint is judged by the acceptance rule instead (the model's
tip within ik_node's tolerance of the goal) and becomes the warm start, a refusal is no
mismatch; such goals are counted (``deadline_goals``). Once a ``tip_measurement`` is recorded
(and ik_node's ``closed_loop`` was not off), the setpoints depend on the tracker through the
closed loop's correction: those goals are counted (``closed_loop_goals``), not compared.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
import json
import math
from typing import Any, Mapping

import numpy as np
from softarm_ros.recording.bag import BagReader

# s: how old a reading shape_node used may be. Its timer and its pressure callback share the
# stack's planning thread; while an IK solve holds that thread (the first goal imports the
# solver: 1.4 s), readings queue up and the next ticks still predict from the last one taken.
WINDOW = 2.0
# s: a reading recorded up to this long after a tip may still be the one it was computed from
# (shape_node got it first; the recorder's thread was waiting for the interpreter lock)
LOOKAHEAD = 0.05
TOLERANCE = 1e-9  # m, recomputed vs recorded tip position
PRESSURE_TOLERANCE = 1e-3  # Pa, recomputed vs recorded IK setpoint


@dataclass
class Mismatch:
    """
    One output the recorded inputs do not reproduce.

    kind: 'shape' or 'ik'; time: s since the bag's start (log time); stamp: the output's
    header stamp or None [s]; detail: what differed (recorded, recomputed, difference, input).
    """

    kind: str
    time: float
    stamp: float | None
    message: str
    detail: dict = field(default_factory=dict)


@dataclass
class CheckReport:
    """Counts and mismatches of a check (times in s since the bag's start)."""

    tips: int = 0
    tips_checked: int = 0
    largest_tip_difference: float = 0.0
    goals: int = 0
    closed_loop_goals: int = 0  # goals after the first tip_measurement: not compared
    deadline_goals: int = 0  # goals whose live solve the deadline stopped: judged by their tip
    setpoints: int = 0
    mismatches: list = field(default_factory=list)
    matched_inputs: list = field(default_factory=list)  # per checked tip: (tip idx, pressure idx)
    model: str = ''

    @property
    def ok(self) -> bool:
        return not self.mismatches


def _stamp(header) -> float:
    return float(header.stamp.sec) + float(header.stamp.nanosec) * 1e-9


def bag_profile(reader: BagReader, config: str | None = None) -> tuple[dict, dict]:
    """(profile, node parameters) a bag was made with; ``config`` overrides the profile."""
    from softarm_ros.profile import load_profile
    import yaml

    meta = reader.softarm_metadata()
    nodes = json.loads(meta['nodes']) if meta.get('nodes') else {}
    if config:
        return load_profile(config), nodes
    if meta.get('profile_yaml'):
        profile = yaml.safe_load(meta['profile_yaml'])
        profile['_path'] = meta.get('profile', '')
        return profile, nodes
    raise ValueError(f'{reader.path}: the bag names no profile (recorded without --profile); '
                     'pass --config PROFILE')


def shape_predictor(profile: Mapping[str, Any], params: Mapping[str, Any]):
    """shape_node's ``(model, chambers, predict)`` for these parameters (its defaults else)."""
    from softarm_ros.models.predictors import predictor_for

    tip_force = params.get('tip_force')
    if tip_force is None:
        tip_force = [0.0, 0.0]
        if 'arm' in profile:
            from softarm_ros.sim.bench import arm_operating_point

            tip_force = list(arm_operating_point(profile)[0])
    return predictor_for(profile, params.get('model', ''), tip_force)


def check_bag(path, config: str | None = None, tolerance: float = TOLERANCE,
              pressure_tolerance: float = PRESSURE_TOLERANCE) -> CheckReport:
    """Check every recorded ``tip_pose`` (and IK setpoint) of the bag at ``path``."""
    reader = BagReader(path)
    profile, nodes = bag_profile(reader, config)
    topics = reader.topics()

    def topic(name: str) -> str | None:
        try:
            return reader.find_topic(name)
        except ValueError:
            return None

    pressure_topic, tip_topic = topic('pressure'), topic('tip_pose')
    goal_topic, setpoint_topic = topic('tip_goal'), topic('pressure_setpoint')
    measurement_topic = topic('tip_measurement')
    diagnostics_topic = topic('/diagnostics')
    if pressure_topic is None or tip_topic is None:
        raise ValueError(f'{reader.path}: needs recorded pressure and tip_pose topics, has '
                         f'{sorted(topics)}')
    model, n_chambers, predict = shape_predictor(profile, nodes.get('shape_node', {}))
    report = CheckReport(model=model)
    from softarm_ros.ik.goal import GOAL_MODELS

    ik = _IkReplay(profile, nodes.get('ik_node', {}), pressure_tolerance) \
        if goal_topic and any(name in profile for name in GOAL_MODELS) else None
    wanted = [t for t in (pressure_topic, tip_topic, goal_topic, setpoint_topic,
                          measurement_topic, diagnostics_topic if ik is not None else None) if t]
    recent: deque = deque()
    pending: deque = deque()  # tips waiting for the readings recorded just after them
    start = reader.start_ns  # times count from the bag's first message, whatever its topic
    n_pressure = 0

    def settle(now: float) -> None:
        while pending and (now is None or pending[0][1] + LOOKAHEAD < now):
            msg, t_tip = pending.popleft()
            before = [r for r in recent if t_tip - WINDOW <= r[1] <= t_tip]
            after = [r for r in recent if t_tip < r[1] <= t_tip + LOOKAHEAD]
            # the newest reading before the tip first, then the late ones, then older ones
            _check_tip(report, predict, before[-1:] + after + before[-2::-1], msg, t_tip,
                       tolerance)

    for message in reader.messages(topics=wanted, decode=True):
        t = (message.log_time - start) * 1e-9
        msg = message.decoded
        settle(t)
        while recent and recent[0][1] < t - WINDOW - LOOKAHEAD:
            recent.popleft()
        if message.topic == pressure_topic:
            values = np.asarray(msg.data, dtype=float)
            if values.shape == (n_chambers,) and np.all(np.isfinite(values)):
                recent.append((n_pressure, t, values))
            n_pressure += 1
        elif message.topic == tip_topic:
            pending.append((msg, t))
        elif ik is not None and message.topic == goal_topic:
            ik.goal(report, msg, t)
        elif ik is not None and message.topic == setpoint_topic:
            ik.setpoint(report, msg, t)
        elif ik is not None and message.topic == measurement_topic:
            ik.measured()
        elif ik is not None and message.topic == diagnostics_topic:
            ik.diagnostics(msg)
    settle(None)
    if ik is not None:
        ik.finish(report)
    return report


def _check_tip(report: CheckReport, predict, candidates, msg, t: float,
               tolerance: float) -> None:
    """Accept the first of ``candidates`` (index, time, reading) that reproduces the tip."""
    index = report.tips
    report.tips += 1
    if not candidates:
        return  # recorded before any reading: nothing to recompute from
    recorded = np.array([msg.pose.position.x, msg.pose.position.y, msg.pose.position.z])
    best = None
    tried = []
    state = _warm_state(predict)
    for n, t_in, values in candidates:
        _restore(predict, state)
        try:
            tip = np.asarray(predict(values).tip_position, dtype=float)
        except (ValueError, ArithmeticError):
            continue
        difference = float(np.linalg.norm(tip - recorded))
        tried.append({'index': n, 'time': t_in, 'difference': difference})
        if best is None or difference < best[0]:
            best = (difference, n, t_in, values, tip)
        if difference <= tolerance:
            report.tips_checked += 1
            report.largest_tip_difference = max(report.largest_tip_difference, difference)
            report.matched_inputs.append((index, n))
            return
    stamp = _stamp(msg.header)
    if best is None:
        report.mismatches.append(Mismatch('shape', t, stamp, 'the model failed on every '
                                          'candidate reading'))
        return
    difference, n, t_in, values, tip = best
    times = ', '.join(f'#{c["index"]} t={c["time"]:.3f} s' for c in tried)
    report.mismatches.append(Mismatch(
        'shape', t, stamp,
        f'tip_pose at t={t:.3f} s is reproduced by none of the readings around it ({times}); '
        f'closest {difference:.3g} m off (#{n})',
        {'recorded_tip': recorded.tolist(), 'recomputed_tip': tip.tolist(),
         'difference': difference, 'pressure': values.tolist(), 'pressure_index': n,
         'pressure_time': t_in, 'candidates': tried}))


def _warm_state(predict) -> list:
    """
    Return copies of the warm-start state a predictor keeps (dicts in its closure).

    A candidate reading that shape_node did not use must not become the next solve's warm
    start: restoring the state before each candidate makes the sequence of solves exactly
    shape_node's, so recomputed tips equal the recorded ones to rounding, not just to the
    solver's tolerance.
    """
    cells = getattr(predict, '__closure__', None) or ()
    return [(cell, dict(cell.cell_contents)) for cell in cells
            if isinstance(cell.cell_contents, dict)]


def _restore(predict, state: list) -> None:  # noqa: ARG001 - the cells belong to predict
    for cell, saved in state:
        cell.cell_contents.clear()
        cell.cell_contents.update(saved)


class _IkReplay:
    """
    ik_node's goal handling, replayed: validate, solve warm-started, expect a setpoint.

    Uses what :class:`softarm_ros.nodes.ik_node.IkNode` uses: the same validation function and
    the same :class:`softarm_ros.ik.GoalSolver` (solver call and acceptance rule). A goal is
    judged once the next goal (or the bag's end) comes, with what was recorded in between: its
    setpoint and ik_node's ``/diagnostics`` report on it. When that report says the deadline
    stopped the live solve (``deadline_stopped``; older bags: ``solve_time`` at or past the
    deadline), the live answer depended on the machine's speed, not only on the inputs: a
    recorded setpoint is then judged by the acceptance rule (its model tip within tolerance)
    and becomes the warm start, a refusal is no mismatch; both are counted (``deadline_goals``).
    """

    def __init__(self, profile, params: Mapping[str, Any], pressure_tolerance: float) -> None:
        from softarm_ros.ik import GoalSolver
        from softarm_ros.ik.goal import DEFAULT_DEADLINE
        from softarm_ros.sim.bench import tip_goal_setup

        setup = tip_goal_setup(profile)
        self.dimensions = setup.dimensions
        self.params = {'frame_id': 'softarm_base',
                       'workspace': setup.workspace or [-0.02, 0.16, -0.16, 0.16],
                       'plane_tolerance': 1e-3, 'tolerance': 1e-3, 'ik_tolerance': 1e-5,
                       'tip_force': list(setup.tip_force), 'max_pressure': setup.max_pressure,
                       'deadline': DEFAULT_DEADLINE, **dict(params)}
        # No deadline: the replay judges what the solver can do, not how fast this machine is.
        self.solver = GoalSolver(setup.model, self.params['tip_force'],
                                 self.params['max_pressure'], self.params['tolerance'],
                                 self.params['ik_tolerance'], deadline=None)
        self.pressure_tolerance = pressure_tolerance
        self.pending: _PendingGoal | None = None
        self.closed_loop = False  # a tip_measurement was recorded and closed_loop is on

    def measured(self) -> None:
        """Take a tip_measurement: from now on ik_node corrected its goals (unless off)."""
        self.closed_loop = self.closed_loop or bool(self.params.get('closed_loop', False))

    def goal(self, report: CheckReport, msg, t: float) -> None:
        from softarm_ros.ik import validate_goal

        self.finish(report)
        report.goals += 1
        if self.closed_loop:  # the setpoints follow the tracker: nothing to re-derive
            report.closed_loop_goals += 1
            return
        p = msg.point
        goal = [p.x, p.y, p.z]
        problem = validate_goal(p, msg.header.frame_id, self.params['frame_id'],
                                self.params['workspace'],
                                self.params['plane_tolerance'] if self.dimensions == 2 else None)
        warm_before = self.solver.warm_start
        expected = None
        if not problem:
            setpoint = self.solver.solve((p.x, p.y, p.z)[:self.dimensions]).setpoint
            expected = None if setpoint is None else np.asarray(setpoint)
        self.pending = _PendingGoal(t, goal, _stamp(msg.header), expected, warm_before)

    def setpoint(self, report: CheckReport, msg, t: float) -> None:
        report.setpoints += 1
        if self.pending is None or self.pending.recorded is not None:
            return  # a setpoint not from a goal (published by hand): nothing to compare
        self.pending.recorded = np.asarray(msg.data, dtype=float)
        self.pending.setpoint_time = t

    def diagnostics(self, msg) -> None:
        """Take ik_node's /diagnostics report on the pending goal (the first that names it)."""
        if self.pending is None or self.pending.deadline_stopped is not None:
            return
        for status in msg.status:
            if not status.name.split('/')[-1] == 'ik_node' or \
                    not status.message.startswith(('goal accepted', 'goal unreachable')):
                continue
            values = {kv.key: kv.value for kv in status.values}
            if not _same_goal(values.get('last_goal', ''), self.pending.goal):
                continue
            if 'deadline_stopped' in values:
                self.pending.deadline_stopped = values['deadline_stopped'] == 'True'
            else:
                try:
                    solve_time = float(values.get('solve_time', 'nan'))
                except ValueError:
                    solve_time = math.nan
                self.pending.deadline_stopped = solve_time >= float(self.params['deadline'])
            return

    def finish(self, report: CheckReport) -> None:
        """Judge the pending goal with what was recorded after it (then none is pending)."""
        pending, self.pending = self.pending, None
        if pending is None:
            return
        goal, recorded = pending.goal, pending.recorded
        if pending.deadline_stopped:
            report.deadline_goals += 1
            if recorded is None:  # refused live for the deadline: its warm start stayed
                self.solver.warm_start = pending.warm_before
                return
            problem = self.solver.judge_setpoint(goal, recorded)
            if problem:
                report.mismatches.append(Mismatch(
                    'ik', pending.time, pending.stamp, f'setpoint for goal {goal} at '
                    f't={pending.time:.3f} s (its solve stopped by the deadline) is not '
                    f'acceptable: {problem}', {'goal': goal, 'recorded_setpoint':
                                               recorded.tolist(), 'deadline_stopped': True}))
            return
        expected = pending.expected
        if recorded is None:
            if expected is not None:
                report.mismatches.append(Mismatch(
                    'ik', pending.time, pending.stamp, f'goal {goal} at t={pending.time:.3f} s '
                    'is accepted by the solver now, but no setpoint was recorded after it',
                    {'goal': goal, 'recomputed_setpoint': expected.tolist()}))
            return
        if expected is None:
            report.mismatches.append(Mismatch(
                'ik', pending.time, pending.stamp, f'goal {goal} at t={pending.time:.3f} s is '
                'refused by the solver now, but a setpoint was recorded at '
                f't={pending.setpoint_time:.3f} s',
                {'goal': goal, 'recorded_setpoint': recorded.tolist()}))
            return
        difference = float(np.max(np.abs(recorded - expected))) \
            if recorded.shape == expected.shape else math.inf
        if difference > self.pressure_tolerance:
            report.mismatches.append(Mismatch(
                'ik', pending.time, pending.stamp, f'setpoint for goal {goal} at '
                f't={pending.time:.3f} s differs by {difference:.3g} Pa',
                {'goal': goal, 'recorded_setpoint': recorded.tolist(),
                 'recomputed_setpoint': expected.tolist(), 'difference': difference}))


@dataclass
class _PendingGoal:
    """A replayed goal waiting for what was recorded after it (times in s since the start)."""

    time: float
    goal: list
    stamp: float
    expected: np.ndarray | None  # the replay's setpoint [Pa], None: refused
    warm_before: np.ndarray | None  # the solver's warm start before this goal
    recorded: np.ndarray | None = None  # the recorded setpoint [Pa]
    setpoint_time: float = math.nan
    deadline_stopped: bool | None = None  # ik_node's report; None: none recorded


def _same_goal(text: str, goal) -> bool:
    """Say whether a diagnostics ``last_goal`` value (``[x, y, z]``, 6 digits) is ``goal`` [m]."""
    try:
        values = [float(v) for v in text.strip('[]').split(',')]
    except ValueError:
        return False
    return len(values) == len(goal) and bool(np.allclose(values, goal, rtol=1e-5, atol=1e-9))
