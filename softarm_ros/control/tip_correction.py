"""
Task-space integral correction of tip goals from an external tip measurement (pure numpy).

Issue 16, closed loop: the IK reaches a goal in the *model's* world; a tracker (camera,
motion capture) measures where the real tip is. :class:`TipCorrector` keeps a correction
``c`` [m] that is added to the goal handed to the IK, so that the *measured* tip converges on
the goal despite a model error (stiffness, dead load, base offset). :class:`CorrectedGoal`
is the bookkeeping ``ik_node`` wraps around it (topic ``tip_measurement``, re-solves,
staleness).

Law (per accepted measurement ``m`` at time ``t``, goal ``g``)::

    c <- clip_norm(c + gain * dt * (g - m - pending), max_correction)

with ``dt`` the time since the previous accepted measurement, capped at :data:`MAX_STEP_TIME`, and
``pending = y_cmd - y_pred``: the tip move the *model* says is still to come -- ``y_cmd`` the
model's tip with the setpoint in force, ``y_pred`` the model's tip through the actuators' step
response (second order, with their overshoot: :class:`CorrectedGoal`) when ``m`` was captured.
Without ``pending`` the integrator would take the actuators' own lag for a model error and
overshoot (a loop with a lag and an integral gain high enough to settle in seconds rings); with
it only the error that stays once the actuators are there is integrated: a Smith predictor.
At rest (``pending`` = 0) the law is the plain task-space integral of the tip error, so a
constant model error (stiffness, dead load, base offset) is removed exactly, whatever the
actuator model's error. For a robot the
model gets right up to a gain ``s`` (true move = ``s`` x model move) the error decays like
``exp(-s * gain * t)`` once the arm has arrived (``robustness_filter`` 0).

* **Robustness filter** (the filtered Smith predictor: J. E. Normey-Rico and E. F. Camacho,
  "Robust tuning of dead-time compensators for processes with an integrator and long
  dead-time", IEEE Trans. Automatic Control, 1999): written with the model's tip ``y_cmd``
  for the setpoint in force, taken as ``g + c``, the law is
  ``c' = gain * (-c - d)`` with ``d = m - (y_cmd - pending)``, the measured tip's departure from
  the predicted one: the model error. Where the actuator model is wrong (its overshoot, a
  flow-limited fill) ``d`` carries the misfit at the arm's ~1 Hz resonance, and the loop rang
  there (lockstep, model exact: 0.3 mm of wander after the goals' big moves). ``d`` is
  low-passed with the time constant ``robustness_filter`` [s] before it is integrated; a
  constant model error still passes whole, so it is still removed exactly.

* **Settling gate**: after a new goal, nothing is integrated until ``|pending|`` has come
  within ``settle_distance`` *and* the measured tip is at rest (the last ``rest_window`` s of
  measurements within ``rest_spread`` of their mean): the lag model is right for small moves,
  not for a flow-limited fill, and its prediction can say "arrived" while a big move still
  swings -- integrated, that swing became a correction of 5-7 mm with the model exact. The gate
  then stays open for the goal: the correction's own steps are small.
* **Anti-windup**: when the caller reports that the last corrected target could not be met
  (``saturated=True``: the IK hit the pressure limits or refused the target), ``c`` is only
  allowed to shrink (conditional integration), and ``|c|`` is always bounded by
  ``max_correction``.
* **Staleness**: with no accepted measurement for ``stale_after`` seconds, :meth:`stale` is
  True; ``c`` is held (not reset, not integrated) so the commanded target does not jump.
* **Outliers**: a measurement farther than ``outlier_distance`` from the last accepted one is
  rejected (counted) unless ``reseat_after`` such rejections in a row agree with one another
  (a real jump, e.g. the tracker re-acquired the tip), then it is accepted as the new
  reference without integrating the jump.
"""

from __future__ import annotations

import cmath
from collections import deque
from dataclasses import dataclass
import math

import numpy as np

MAX_STEP_TIME = 0.05  # s: the longest dt one measurement integrates (3 samples at 60 Hz)
# m: a solved correction whose model tip misses its target by more than this is taken back to
# what it reached (achieved()): a bound, the trust region, or the damped step falling short
# where the model's tip hardly moves (left, the integral winds up along that direction).
BACK_CALCULATE = 1e-5
ERROR_SMOOTHING = 0.1  # s: time constant of the error whose size schedules the gain
# s: the robustness filter of the planar arm (module doc), whose tip rings at ~1 Hz after a move
# (lockstep, model exact: worst mean error 0.32 -> 0.16 mm). The 3-D robots' simulated tips follow
# their chambers with a first-order lag and do not ring; there a filter only slows the loop
# (the 15 % stiffer extensor arm's first goal: over 3 s with 0.3 s), so theirs is 0.
ARM_ROBUSTNESS_FILTER = 0.3


def robustness_filter_for(section: str) -> float:
    """Return the default robustness filter [s] of a tip-goal model's profile section."""
    return ARM_ROBUSTNESS_FILTER if section == 'arm' else 0.0


@dataclass(frozen=True)
class TipCorrectionParams:
    """
    The corrector's settings.

    gain [1/s]: integral gain for an error of ``fine_band`` [m] or more; fine_gain [1/s]: the
    gain as the error goes to zero (linear between); max_correction [m].

    stale_after [s]; outlier_distance [m]; reseat_after: consecutive mutually consistent outliers
    taken as a real jump; robustness_filter [s]: time constant of the model-error estimate's
    low-pass (module doc; 0: none, the plain law).
    """

    gain: float = 10.0
    fine_gain: float = 4.0
    fine_band: float = 5e-4
    max_correction: float = 0.01
    stale_after: float = 0.5
    outlier_distance: float = 0.005
    reseat_after: int = 5
    robustness_filter: float = 0.0

    def __post_init__(self) -> None:
        for name in ('gain', 'fine_gain', 'fine_band', 'max_correction', 'stale_after',
                     'outlier_distance'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f'{name} must be a finite number > 0, got {value!r}')
        if int(self.reseat_after) < 1:
            raise ValueError(f'reseat_after must be >= 1, got {self.reseat_after!r}')
        if not (isinstance(self.robustness_filter, (int, float)) and
                math.isfinite(self.robustness_filter) and self.robustness_filter >= 0):
            raise ValueError('robustness_filter must be a finite number >= 0, got '
                             f'{self.robustness_filter!r}')


class TipCorrector:
    """Integral correction of ``dimensions``-D tip goals (see the module doc)."""

    def __init__(self, dimensions: int, params: TipCorrectionParams | None = None) -> None:
        if dimensions not in (2, 3):
            raise ValueError(f'dimensions must be 2 or 3, got {dimensions!r}')
        self.dimensions = dimensions
        self.params = params or TipCorrectionParams()
        self.correction = np.zeros(dimensions)
        self.last_accepted: np.ndarray | None = None
        self.last_time: float | None = None
        self.rejected = 0  # outliers rejected, in total
        self._rejections: list[np.ndarray] = []  # consecutive rejections, for a re-seat
        self._smoothed = np.zeros(dimensions)  # [m] the integrated error, low-passed
        self._model_error: np.ndarray | None = None  # [m] d of the module doc, low-passed

    def reset(self) -> None:
        """Forget the correction (a new goal): zero, and the gain back to ``fine_gain``."""
        self.correction = np.zeros(self.dimensions)
        self._smoothed = np.zeros(self.dimensions)
        self._model_error = None

    def target(self, goal) -> np.ndarray:
        """Return the target to hand to the IK for ``goal`` [m]: goal + correction."""
        return self._vector(goal, 'goal') + self.correction

    def stale(self, now: float) -> bool:
        """Return True when no measurement was accepted within ``stale_after`` s of ``now`` [s]."""
        return self.last_time is None or now - self.last_time > self.params.stale_after

    def update(self, goal, measured, now: float, saturated: bool = False, pending=None,
               integrate: bool = True, commanded=None) -> bool:
        """
        Take one tip measurement [m] at time ``now`` [s]; True if it was accepted.

        saturated: the last corrected target could not be met by the IK (anti-windup);
        pending: the model's tip move still to come [m] (see the module doc; ``None``: none);
        integrate: False to take the measurement as the new reference only (the gate);
        commanded: the model's tip for the setpoint in force [m] (the robustness filter's
        model error; ``None``: taken as goal + correction).
        """
        g = self._vector(goal, 'goal')
        m = self._vector(measured, 'measured')
        p = self.params
        if self.last_accepted is not None and \
                float(np.linalg.norm(m - self.last_accepted)) > p.outlier_distance:
            if self._rejections and float(np.linalg.norm(m - self._rejections[-1])) > \
                    p.outlier_distance:
                self._rejections = []
            self._rejections.append(m)
            if len(self._rejections) < p.reseat_after:
                self.rejected += 1
                return False
            # A consistent jump: the new reference, no integration across it.
            self._rejections = []
            self.last_accepted, self.last_time = m, float(now)
            return True
        self._rejections = []
        if self.last_time is not None and integrate:
            # A gap (dropouts, a silent tracker) is not integrated as one long step: the error
            # seen now has not lasted through it, and one step of gain * gap would jump.
            dt = min(max(float(now) - self.last_time, 0.0), p.stale_after, MAX_STEP_TIME)
            error = g - m if pending is None else g - m - self._vector(pending, 'pending')
            if p.robustness_filter > 0:
                # The robustness filter (module doc): error = -c - d, with d low-passed; the
                # first integrated sample starts the filter (the gate just opened). d against
                # the model's tip for the setpoint in force when the caller knows it: g + c
                # runs ahead of it by the correction integrated since the last re-solve (up to
                # resolve_step) and by the solve's latency, which d would take for model error.
                y_cmd = g + self.correction if commanded is None else \
                    self._vector(commanded, 'commanded')
                model_error = m - y_cmd + (0.0 if pending is None else
                                           self._vector(pending, 'pending'))
                if self._model_error is None:
                    self._model_error = model_error
                else:
                    self._model_error = self._model_error + dt / (p.robustness_filter + dt) * (
                        model_error - self._model_error)
                error = -self.correction - self._model_error
            # Gain scheduled on the error's size: ``gain`` for a miss, ``fine_gain`` near the
            # goal, where the full gain would integrate the tracker's noise into a wander of
            # the tip (0.3 mm noise at 60 Hz: ~0.1 mm rms per axis at 10/s, ~0.05 at 2/s).
            self._smoothed += dt / (ERROR_SMOOTHING + dt) * (error - self._smoothed)
            share = min(1.0, float(np.linalg.norm(self._smoothed)) / p.fine_band)
            step = (p.fine_gain + (p.gain - p.fine_gain) * share) * dt * error
            new = self.correction + step
            if saturated and float(np.linalg.norm(new)) > float(np.linalg.norm(self.correction)):
                new = self.correction  # conditional integration: do not wind up
            norm = float(np.linalg.norm(new))
            if norm > p.max_correction:
                new = new * (p.max_correction / norm)
            self.correction = new
        self.last_accepted, self.last_time = m, float(now)
        return True

    def _vector(self, value, name: str) -> np.ndarray:
        v = np.asarray(value, dtype=float).reshape(-1)[:self.dimensions]
        if v.size != self.dimensions or not np.all(np.isfinite(v)):
            raise ValueError(f'{name} must be {self.dimensions} finite numbers, got {value!r}')
        return v


class CorrectedGoal:
    """
    The target to solve for the goal in force, from tip measurements (the closed loop's glue).

    ROS-free bookkeeping around a :class:`TipCorrector` for a node: a new goal is solved as it
    is (its correction starts from zero); :meth:`commanded` records each published solution
    (the goal in force and where the model puts the tip with it); :meth:`measure` takes a tip
    measurement and returns a new target to solve when the correction moved it by
    ``resolve_step`` [m] or more, at most once per ``resolve_period`` [s of measurement time]
    (bounded solver work); :meth:`stale` says the tracker fell silent for ``timeout`` s (the
    correction is then held); :meth:`settled_tip` gives the tip a settled goal leaves (the
    sample of the model's scale fit, :mod:`softarm_ros.ik.scale_fit`).

    The pending move (module doc) is predicted, not measured: the model's tip follows the
    commanded one as the actuators' step response does (the pressure loop and the elastomer
    together): second order with natural frequency ``1 / time_constant`` [rad/s] and damping
    ratio ``damping`` (0: a first-order lag of ``time_constant`` [s]), and a measurement is
    compared with the prediction ``delay`` [s] before it arrived (the tracker's latency).
    Measured pressures were tried and rejected: through the
    Jacobian, their noise and PWM ripple amount to 0.3--1 mm of tip, with a bias, on the demo
    arm (docs/models.md "Closed-loop tip control"). ``settle_distance`` [m], ``rest_window``
    [s] and ``rest_spread`` [m]: the gate (module doc). Times ``wall`` are the receiver's clock
    [s].
    """

    SETTLE_DISTANCE = 2e-3  # m, the gate's default
    DELAY = 0.03  # s, the tracker's latency by default (the simulated tracker's)
    # The actuators' step response by default: second order, natural frequency 1/TIME_CONSTANT
    # = 6.7 rad/s, damping ratio DAMPING (fitted to the demo arm's open-loop steps in
    # lockstep: 22 % overshoot at 0.5 s, rms misfit 0.03 of the step; test_tip_loop.py).
    TIME_CONSTANT = 0.15  # s
    DAMPING = 0.43
    # The gate's rest test: the measurements of the last REST_WINDOW s all within REST_SPREAD
    # of their mean (the tracker's 0.3 mm noise spreads 12-18 samples by ~1 mm; a 1 Hz swing
    # of 5 mm amplitude by 2 mm or more over 0.3 s, even at its turning point).
    REST_WINDOW = 0.3  # s
    REST_SPREAD = 2e-3  # m
    # The settled tip a goal leaves (settled_tip(), the model's scale fit): the accepted
    # measurements of the last SETTLED_WINDOW s averaged (30 at 60 Hz: the tracker's 0.3 mm
    # noise to 0.05 mm per axis).
    SETTLED_WINDOW = 0.5  # s

    def __init__(self, dimensions: int, params: TipCorrectionParams | None = None,
                 resolve_step: float = 1e-4, resolve_period: float = 0.05,
                 timeout: float = 0.5, settle_distance: float = SETTLE_DISTANCE,
                 delay: float = DELAY, time_constant: float = TIME_CONSTANT,
                 damping: float = DAMPING, rest_window: float = REST_WINDOW,
                 rest_spread: float = REST_SPREAD) -> None:
        for name, value in (('resolve_step', resolve_step), ('timeout', timeout),
                            ('settle_distance', settle_distance),
                            ('time_constant', time_constant), ('rest_window', rest_window),
                            ('rest_spread', rest_spread)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f'{name} must be a finite number > 0, got {value!r}')
        for name, value in (('resolve_period', resolve_period), ('delay', delay)):
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f'{name} must be a finite number >= 0, got {value!r}')
        self.corrector = TipCorrector(dimensions, params)
        self.dimensions = dimensions
        self.resolve_step = float(resolve_step)
        self.resolve_period = float(resolve_period)
        self.timeout = float(timeout)
        self.settle_distance = float(settle_distance)
        self.delay = float(delay)
        self.time_constant = float(time_constant)
        if not (math.isfinite(damping) and damping >= 0):
            raise ValueError(f'damping must be a finite number >= 0, got {damping!r}')
        self.damping = float(damping)  # 0: a first-order lag
        self._velocity = np.zeros(dimensions)  # [m/s] of the predicted tip (second order)
        self.goal: np.ndarray | None = None
        self.saturated = False
        self.measurements = 0
        self.settling = False  # the gate is closed: a new goal's move is on its way
        self.pending = np.zeros(dimensions)  # [m] at the last measurement
        self.last_wall: float | None = None  # receiver time [s] of the last measurement
        self._posted: np.ndarray | None = None
        self._posted_at = -math.inf
        self._commanded: np.ndarray | None = None  # model tip [m] of the setpoint in force
        self._predicted: np.ndarray | None = None  # model tip [m] through the actuator lag
        self._predicted_wall: float | None = None  # receiver time [s] of _predicted
        self._seen: np.ndarray | None = None  # the tip measured before the first goal [m]
        self._solved: np.ndarray | None = None  # model tip [m] of the last published setpoint
        self.rest_window = float(rest_window)
        self.rest_spread = float(rest_spread)
        self._recent: deque = deque()  # (stamp [s], point [m]) over the last rest_window
        self._accepted: deque = deque()  # (stamp [s], point [m]) over SETTLED_WINDOW

    @property
    def correction(self) -> np.ndarray:
        """Return the correction [m] added to goals."""
        return self.corrector.correction

    def commanded(self, goal, target, tip, wall: float) -> None:
        """
        Record a published solution: ``goal`` in force, solved at ``target`` [m], at ``wall`` [s].

        tip: where the model puts the tip with the new setpoint [m] (``target`` when it was met).
        """
        self._advance(float(wall))
        goal = self.corrector._vector(goal, 'goal')
        if self.goal is None or not np.array_equal(goal, self.goal):
            # A new goal: its move is not a model error (the gate), and the last goal's
            # correction is not this one's -- carried over, it put the demo's far goals at a
            # fold of the model's reachable set (docs/models.md "Closed-loop tip control").
            self.settling = True
            self.reset()
            self._accepted.clear()  # the last goal's tip is not this one's
        self.goal = goal
        self.saturated = False
        self._posted = self.corrector._vector(target, 'target')
        tip = self.corrector._vector(tip, 'tip')
        if self._predicted is None and self._seen is not None:
            # The first command: the arm starts where it was seen. Not seen yet: the prediction
            # starts at the first measurement (measure()); starting it at the commanded tip
            # would open the gate at once and integrate the whole first move as model error
            # (lockstep, truth = model: a 13 mm correction 0.2 s into the first goal).
            self._predicted = self._seen.copy()
            self._predicted_wall = float(wall)
        self._commanded = tip
        self._solved = tip.copy()  # the model's tip with the setpoint actually published

    def reset(self) -> None:
        """Forget the correction."""
        self.corrector.reset()

    def achieved(self, tip) -> None:
        """
        Take back the part of the correction the actuators cannot follow (anti-windup).

        Back-calculation: the corrected target was out of reach and ``tip`` [m] is where the
        model's nearest solution puts the tip; the correction becomes ``tip - goal``, so it
        never runs beyond what the actuators can do.
        """
        if self.goal is None:
            return
        c = self.corrector._vector(tip, 'tip') - self.goal
        norm = float(np.linalg.norm(c))
        limit = self.corrector.params.max_correction
        self.corrector.correction = c * (limit / norm) if norm > limit else c
        self._posted = self.goal + self.corrector.correction

    def unmet(self) -> None:
        """
        Record that the last corrected target could not be solved (anti-windup).

        The setpoint in force stays: so does the prediction's commanded tip.
        """
        self.saturated = True
        if self._solved is not None:
            self._commanded = self._solved.copy()

    def measure(self, point, stamp: float, wall: float) -> np.ndarray | None:
        """
        Take a tip measurement [m] captured at ``stamp`` [s], received at ``wall`` [s].

        Returns the new target to solve, or ``None`` (no goal yet, an outlier, the gate
        closed, or no re-solve due).
        """
        self.measurements += 1
        self.last_wall = float(wall)
        if self.goal is None or self._commanded is None:
            self._seen = self.corrector._vector(point, 'measured')  # where the first move starts
            return None
        if self._predicted is None:  # commanded before any measurement: the arm is here
            self._predicted = self.corrector._vector(point, 'measured')
            self._predicted_wall = float(wall) - self.delay
        # The model's tip when the measurement was captured, through the actuator lag.
        self._advance(float(wall))
        self.pending = self._commanded - self._predicted_at(float(wall) - self.delay)
        self._recent.append((float(stamp), self.corrector._vector(point, 'measured')))
        while self._recent and self._recent[0][0] < float(stamp) - self.rest_window:
            self._recent.popleft()
        # Latched open: once the move of a new goal is within settle_distance and the tip is at
        # rest, the correction's own steps are left to the predictor (gating them too would cap
        # its rate).
        self.settling = self.settling and (
            float(np.linalg.norm(self.pending)) > self.settle_distance or not self._at_rest())
        if not self.corrector.update(self.goal, point, stamp, saturated=self.saturated,
                                     pending=self.pending, integrate=not self.settling,
                                     commanded=self._commanded):
            return None
        self._accepted.append((float(stamp), self.corrector.last_accepted))
        while self._accepted and self._accepted[0][0] < float(stamp) - self.SETTLED_WINDOW:
            self._accepted.popleft()
        if self.settling:
            return None
        target = self.corrector.target(self.goal)
        if self._posted is not None and \
                float(np.linalg.norm(target - self._posted)) < self.resolve_step:
            return None
        if float(stamp) - self._posted_at < self.resolve_period:
            return None
        self._posted, self._posted_at = target, float(stamp)
        # The model will put the tip at the target (commanded() says otherwise if it cannot):
        # predicted from now, so the solve's own time is not integrated as more error.
        self._commanded = target.copy()
        return target

    def settled_tip(self, wall: float) -> np.ndarray | None:
        """
        Return the measured tip [m] the goal in force has settled at, or ``None``.

        The mean of the accepted measurements of the last :data:`SETTLED_WINDOW` s, when the
        gate has opened (the goal's move is over), the tip is at rest (the gate's rest test)
        and the tracker is not stale at ``wall`` [s]; ``None`` otherwise (no goal, still
        moving, too few measurements).
        """
        if self.goal is None or self.settling or self.stale(wall) or not self._at_rest():
            return None
        if not self._accepted or \
                self._accepted[-1][0] - self._accepted[0][0] < 0.8 * self.SETTLED_WINDOW:
            return None
        return np.mean([p for _, p in self._accepted], axis=0)

    def _at_rest(self) -> bool:
        """Return True when the last ``rest_window`` s of measurements lie in ``rest_spread``."""
        # 80 % of the window seen: a tracker that drops a few samples still counts, one that has
        # only just started does not.
        if not self._recent or self._recent[-1][0] - self._recent[0][0] < 0.8 * self.rest_window:
            return False
        points = np.array([p for _, p in self._recent])
        return float(np.linalg.norm(points - points.mean(axis=0), axis=1).max()) <= \
            self.rest_spread

    def stale(self, wall: float) -> bool:
        """Return True when no measurement came within ``timeout`` of ``wall`` [s]."""
        return self.last_wall is None or float(wall) - self.last_wall > self.timeout

    def _advance(self, wall: float) -> None:
        """Move the predicted model tip on to ``wall`` [s] (the actuator model)."""
        if self._predicted is not None and self._predicted_wall is not None and \
                wall > self._predicted_wall:
            self._predicted, self._velocity = self._propagate(wall - self._predicted_wall)
            self._predicted_wall = wall

    def _predicted_at(self, wall: float) -> np.ndarray:
        """Return the predicted model tip at an earlier ``wall`` [s] (back along the model)."""
        back = max(self._predicted_wall - wall, 0.0)
        return self._propagate(-back)[0]

    def _propagate(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """
        Return (tip [m], velocity [m/s]) of the prediction ``dt`` [s] on (or back, dt < 0).

        With the commanded tip ``c`` held. Second order: x'' = w^2 (c - x) - 2 zeta w x',
        w = 1 / T, zeta = ``damping``, solved exactly (the transition matrix of the error's
        state equation, :func:`_oscillator_transition`). ``damping`` 0: the first-order lag
        x(t) = c - (c - x0) exp(-t / T).
        """
        error = self._predicted - self._commanded
        if self.damping == 0.0:
            return self._commanded + error * math.exp(-dt / self.time_constant), self._velocity
        phi = _oscillator_transition(1.0 / self.time_constant, self.damping, dt)
        return (self._commanded + phi[0][0] * error + phi[0][1] * self._velocity,
                phi[1][0] * error + phi[1][1] * self._velocity)


def _oscillator_transition(w: float, zeta: float, t: float) -> tuple:
    """
    Return exp(M t) for M = [[0, 1], [-w^2, -2 zeta w]] (a damped oscillator's error state).

    Closed form (Sylvester's formula on M's eigenvalues r1, r2; complex when zeta < 1, one
    repeated root at zeta = 1), in pure Python: called on the valve path's neighbour thread
    once per solve, where a matrix library's call (and its thread pool) cost the stack's
    flood margin.
    """
    root = cmath.sqrt(zeta * zeta - 1.0) * w
    r1, r2 = -zeta * w + root, -zeta * w - root
    m = ((0.0, 1.0), (-w * w, -2.0 * zeta * w))
    if abs(r1 - r2) <= 1e-9 * w:  # repeated root: exp(r t) (I + (M - r I) t)
        r = r1.real
        e = math.exp(r * t)
        return ((e * (1.0 + (m[0][0] - r) * t), e * m[0][1] * t),
                (e * m[1][0] * t, e * (1.0 + (m[1][1] - r) * t)))
    e1, e2 = cmath.exp(r1 * t), cmath.exp(r2 * t)

    def entry(i: int, j: int) -> float:
        eye = 1.0 if i == j else 0.0
        return ((e1 * (m[i][j] - r2 * eye) - e2 * (m[i][j] - r1 * eye)) / (r1 - r2)).real

    return ((entry(0, 0), entry(0, 1)), (entry(1, 0), entry(1, 1)))
