"""
3-D tip inverse kinematics.

The three-chamber Timoshenko segment (paper 001) and the four-muscle extensor arm (paper 003), by
bounded least squares.

Both robots are driven by non-negative gauge pressures, each in ``[0, max_pressure]``. The
solver works, as :func:`softarm_ros.ik.tip.solve_tip_ik` does, on the scaled variables
``u = p / max_pressure`` in ``[0, 1]`` with scipy's bounded trust-region least squares
(``least_squares(method='trf')``); residuals are tip position errors as fractions of the robot's
length. The Timoshenko segment has no analytic tip Jacobian, so its Jacobian is a forward
difference in ``u`` (step :data:`FD_STEP`, taken inward at a bound so the model is never
asked for a pressure outside its range), 3 extra forward solves per Jacobian -- cheap, one
forward solve of the single-element paper model is ~15 us. The extensor arm's Jacobian is
analytic (below).

* **Segment** (3 pressures -> 3 tip coordinates): square, no redundancy; the tip error alone is
  minimised.
* **Extensor arm** ([central, m1, m2, m3] -> 3 tip coordinates): one redundant direction (and
  more where a muscle sits in eq. 12's dead band below ``onset_pressure`` or in saturation), so
  the solution asked for is the **least-pressure** one: minimise ``|u|^2`` (the Euclidean norm
  of the scaled pressures) subject to the tip within ``tolerance`` of the target. Why the
  norm: it spreads pressure over the muscles rather than driving one to its limit, and it is
  smooth, so a least-squares solver handles it. The model's tip Jacobian is analytic here
  (:meth:`ExtensorArm.tip_jacobian`). Two passes per start, both scipy trf in the bounds:

  1. *KKT pass* (fast): solve the square system ``[e(u) / L; n(u) . u] = 0`` -- the tip on the
     target and ``|u|`` stationary along the solution curve (``n`` the unit null vector of the
     tip Jacobian; the last row's derivative by forward differences of the analytic
     Jacobian). A stationary point is then probed along the curve (:func:`_lower_neighbour`)
     since it may be a maximum (two muscles splitting a length change equally).
  2. *Penalty pass* (robust, slower), when the KKT pass ends on a bound, misses, or was not a
     minimum: least squares on ``[e / L, mu u]``, ``mu = REGULARISATION`` (1e-3). Its tip miss
     is about ``L mu^2 |u| / sigma`` (~2 um measured, ``sigma`` the smallest singular value of
     the scaled tip Jacobian), below the default 10 um tolerance; should it exceed the
     tolerance, a tip-only pass follows.

  Why not a constrained minimiser (SLSQP): the same solver, bounds, warm start and deadline
  semantics as the planar IK. The least-norm claim is local: a cold solve tries every cold
  start and keeps the reached point of least ``|u|``; a warm solve follows the warm start's
  branch. Measured (test/test_ik3d.py): about 1 in 100 random targets ends at a larger ``|p|``
  than the pressures that generated it, or is not found, when a muscle is needed just above
  eq. 12's onset, where the bending's derivative vanishes.

Deadline semantics are those of :func:`~softarm_ros.ik.tip.solve_tip_ik`: wall seconds
(``time.monotonic``), checked before each forward solve after the first, so one forward solve
may overrun it; the best point found is returned with ``success=False``. Results are
:class:`~softarm_ros.ik.tip.IkResult` with ``tip = (x, y, z)`` [m], ``heading_error = 0`` and
``angles = None``; ``iterations`` counts forward solves (Jacobian columns included).
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy.optimize import least_squares
from softarm_ros.ik.tip import _finite_vector, DEFAULT_TOLERANCE, IkResult
from softarm_ros.models.extensor_arm import ExtensorArm
from softarm_ros.models.timoshenko import TimoshenkoSegment

FD_STEP = 1e-6  # forward-difference step in u = p / max_pressure
REGULARISATION = 1e-3  # mu of the least-pressure penalty (extensor arm), see the module doc
# Termination of the least-pressure pass: gtol bounds the scaled gradient J^T r, whose redundant
# part is mu^2 (u - u*): 1e-10 leaves u within ~1e-4 (50 Pa at 500 kPa) of the penalty optimum.
LEAST_PRESSURE_TOL = {'xtol': 1e-10, 'ftol': 1e-12, 'gtol': 1e-10}
# The penalty pass stops with the tip within a tenth of the tolerance (the penalty's own miss,
# ~2 um measured, rules out the tip-only passes' polish to 1 %) once |n . u| is below this:
# u is then about 1e-3 from the least-norm point on the solution curve, |u| within ~1e-6 of it.
STATIONARY = 1e-3
KKT_ITERATIONS = 12  # function evaluations of the KKT pass before the penalty pass takes over
PROBE_STEP = 0.02  # u step along the solution set when checking a stationary point
NEWTON_STEPS = 3  # Newton steps applied to a warm start before the solve (_newton_refine)
KKT_STEP = 1e-7  # forward-difference step in u of the null-vector row of the KKT Jacobian
_POLISH = 0.01  # stop once the miss is this fraction of the tolerance (as tip.py)
# Cold starts (fractions of max_pressure per chamber), tried in order until one converges.
SEGMENT_COLD_STARTS = ((0.3, 0.3, 0.3), (0.6, 0.1, 0.1), (0.1, 0.6, 0.1), (0.1, 0.1, 0.6),
                       (0.05, 0.05, 0.05), (0.9, 0.9, 0.9))
EXTENSOR_COLD_STARTS = ((0.3, 0.5, 0.5, 0.5), (0.1, 0.7, 0.3, 0.3), (0.1, 0.3, 0.7, 0.3),
                        (0.1, 0.3, 0.3, 0.7), (0.8, 0.9, 0.9, 0.9))


class _OutOfTime(Exception):
    """Raised inside the least-squares callbacks once the deadline has passed."""


class _Reached(Exception):
    """Raised once the tip is well within tolerance (tip-only passes), to stop polishing."""

    def __init__(self, u):
        super().__init__()
        self.u = u


class _Problem:
    """
    One request: forward solves with a cache, their count and the deadline.

    ``forward(p)`` returns the tip (3,) [m] for pressures p [Pa]; ``scale`` [m] turns tip
    errors into dimensionless residuals.
    """

    def __init__(self, forward, goal: np.ndarray, bound: np.ndarray, scale: float,
                 tolerance: float, deadline_at: float | None, analytic=None) -> None:
        self.forward, self.goal, self.bound, self.scale = forward, goal, bound, scale
        self.analytic = analytic  # p -> (tip (3,), d tip / d p (3, n)), or None
        self.tolerance = tolerance
        self.deadline_at = deadline_at
        self.evaluations = 0
        self.cache: dict[bytes, np.ndarray] = {}
        self.last_u = None

    def _tick(self, u: np.ndarray, check_deadline: bool) -> None:
        if (check_deadline and self.deadline_at is not None and self.evaluations
                and time.monotonic() > self.deadline_at):
            raise _OutOfTime
        self.evaluations += 1
        self.last_u = np.array(u)
        if len(self.cache) > 64:
            self.cache.clear()

    def tip(self, u: np.ndarray, check_deadline: bool = True) -> np.ndarray:
        key = u.tobytes()
        tip = self.cache.get(key)
        if tip is None:
            self._tick(u, check_deadline)
            tip = np.asarray(self.forward(u * self.bound), dtype=float)
            self.cache[key] = tip
        return tip

    def tip_and_jacobian(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(tip error (3,) / scale, its analytic Jacobian in u (3, n)) -- one forward solve."""
        key = b'J' + u.tobytes()
        hit = self.cache.get(key)
        if hit is None:
            self._tick(u, True)
            tip, jac = self.analytic(u * self.bound)
            hit = ((np.asarray(tip) - self.goal) / self.scale,
                   jac * self.bound[None, :] / self.scale)
            self.cache[key] = hit
            self.cache[u.tobytes()] = np.asarray(tip, dtype=float)
        return hit

    # -- the least-norm condition as an equation (extensor arm, analytic Jacobian) --------
    def kkt_residual(self, u: np.ndarray) -> np.ndarray:
        """
        [tip error / scale (3); n(u) . u].

        Zero at a point of the solution set where |u| is stationary along it (n: unit null vector
        of the tip Jacobian).
        """
        err, jac = self.tip_and_jacobian(u)
        slope = float(_null_vector(jac) @ u)
        if (float(np.linalg.norm(err)) * self.scale <= _POLISH * self.tolerance
                and abs(slope) <= STATIONARY):
            raise _Reached(np.array(u))
        return np.append(err, slope)

    def kkt_jacobian(self, u: np.ndarray) -> np.ndarray:
        _, jac = self.tip_and_jacobian(u)
        base = float(_null_vector(jac) @ u)
        row = np.empty(u.size)
        for i in range(u.size):
            step = KKT_STEP if u[i] + KKT_STEP <= 1.0 else -KKT_STEP
            v = np.array(u)
            v[i] += step
            row[i] = (float(_null_vector(self.tip_and_jacobian(v)[1]) @ v) - base) / step
        return np.vstack([jac, row])

    def error(self, u: np.ndarray, check_deadline: bool = True) -> np.ndarray:
        """Return the tip error, shape (3,), as a fraction of ``scale``."""
        return (self.tip(u, check_deadline) - self.goal) / self.scale

    def error_jacobian(self, u: np.ndarray) -> np.ndarray:
        """(3, n) forward differences of :meth:`error`, each step taken inward at a bound."""
        base = self.error(u)
        jac = np.empty((3, u.size))
        for i in range(u.size):
            step = FD_STEP if u[i] + FD_STEP <= 1.0 else -FD_STEP
            v = np.array(u)
            v[i] += step
            jac[:, i] = (self.error(v) - base) / step
        return jac

    # -- residuals for scipy -------------------------------------------------------------
    def tip_residual(self, u: np.ndarray) -> np.ndarray:
        r = self.error(u)
        if float(np.linalg.norm(r)) * self.scale <= _POLISH * self.tolerance:
            raise _Reached(np.array(u))
        return r

    def tip_jacobian(self, u: np.ndarray) -> np.ndarray:
        return self.error_jacobian(u)

    def least_pressure_residual(self, u: np.ndarray) -> np.ndarray:
        return np.concatenate([self.error(u), REGULARISATION * u])

    def least_pressure_jacobian(self, u: np.ndarray) -> np.ndarray:
        jac = self.error_jacobian(u)
        if (float(np.linalg.norm(self.error(u))) * self.scale <= 0.1 * self.tolerance
                and _least_norm_stationary(jac, u)):
            raise _Reached(np.array(u))
        return np.vstack([jac, REGULARISATION * np.eye(u.size)])

    def miss(self, u: np.ndarray) -> float:
        """Tip position error [m] at ``u`` (the answer is owed even past the deadline)."""
        return float(np.linalg.norm(self.tip(u, check_deadline=False) - self.goal))


def _null_vector(jac: np.ndarray) -> np.ndarray:
    """
    Return the unit null vector of a (3, 4) Jacobian.

    Its signed 3x3 minors (the generalised cross product), which vary smoothly with the Jacobian
    (an SVD's sign may flip).
    """
    (a0, a1, a2, a3), (b0, b1, b2, b3), (c0, c1, c2, c3) = jac.tolist()

    def det(i, j, k):  # columns i, j, k of the rows a, b, c
        a, b, c = (a0, a1, a2, a3), (b0, b1, b2, b3), (c0, c1, c2, c3)
        return (a[i] * (b[j] * c[k] - b[k] * c[j]) - a[j] * (b[i] * c[k] - b[k] * c[i])
                + a[k] * (b[i] * c[j] - b[j] * c[i]))

    minors = (det(1, 2, 3), -det(0, 2, 3), det(0, 1, 3), -det(0, 1, 2))
    norm = math.sqrt(sum(m * m for m in minors))
    return np.array(minors) / norm if norm > 0.0 else np.array(minors)


def _least_norm_stationary(jac: np.ndarray, u: np.ndarray) -> bool:
    """
    Return True when ``|u|`` cannot fall to first order along the solution set.

    The derivative of ``|u|^2 / 2`` along the null direction ``n`` of the tip Jacobian, ``n . u``,
    is below :data:`STATIONARY`, or the direction that would lower it leaves the bounds.
    """
    n = np.linalg.svd(jac)[2][-1]
    slope = float(n @ u)
    if abs(slope) <= STATIONARY:
        return True
    move = -math.copysign(1.0, slope) * n  # the feasible descent direction, if inside bounds
    blocked = ((u <= 0.0) & (move < -1e-9)) | ((u >= 1.0) & (move > 1e-9))
    return bool(np.any(blocked))


def _check_request(target, bound, n: int, tolerance, deadline, max_pressure,
                   model_limit: float | None):
    goal = _finite_vector(target, 'target', 3)
    bound = _finite_vector(bound, 'max_pressure')
    if bound.size == 1:
        bound = np.full(n, bound[0])
    if bound.size != n or np.any(bound <= 0):
        raise ValueError(f'max_pressure must be > 0, one value or {n}, got {max_pressure!r}')
    if model_limit is not None and np.any(bound > model_limit):
        raise ValueError(f'max_pressure {max_pressure!r} exceeds the model range '
                         f'(0..{model_limit:g} Pa)')
    if not (isinstance(tolerance, (int, float)) and math.isfinite(tolerance) and tolerance > 0):
        raise ValueError(f'tolerance must be a finite number > 0, got {tolerance!r}')
    if deadline is not None and not (isinstance(deadline, (int, float))
                                     and math.isfinite(deadline) and deadline > 0):
        raise ValueError(f'deadline must be a finite number of seconds > 0, got {deadline!r}')
    return goal, bound


def _starts(warm_start, bound: np.ndarray, cold) -> list[np.ndarray]:
    starts = []
    if isinstance(warm_start, IkResult):
        warm_start = warm_start.pressures
    if warm_start is not None:
        starts.append(np.clip(_finite_vector(warm_start, 'warm_start', bound.size) / bound,
                              0.0, 1.0))
    return starts + [np.asarray(c, dtype=float) for c in cold]


_LSQ = {'method': 'trf', 'x_scale': 1.0, 'bounds': (0.0, 1.0)}


def _lower_neighbour(problem: _Problem, u: np.ndarray, step: float = PROBE_STEP):
    """
    Return a point of the solution set near ``u`` with a smaller |u|, or ``None``.

    The KKT pass finds points where |u| is stationary along the solution set; some are maxima
    or saddles (e.g. two muscles splitting a length change equally, where one alone needs less
    norm). Probe: step ``step`` each way along the null vector, return to the solution set by
    two least-norm Newton steps, and compare |u|.
    """
    _, jac = problem.tip_and_jacobian(u)
    n = _null_vector(jac)
    for sign in (1.0, -1.0):
        v = np.clip(u + sign * step * n, 0.0, 1.0)
        for _ in range(2):
            err, jv = problem.tip_and_jacobian(v)
            v = np.clip(v - np.linalg.pinv(jv) @ err, 0.0, 1.0)
        if problem.miss(v) <= problem.tolerance and float(v @ v) < float(u @ u) - 1e-9:
            return v
    return None


def _newton_refine(problem: _Problem, u: np.ndarray, steps: int = NEWTON_STEPS) -> np.ndarray:
    """
    Return a warm start moved onto the new target by up to ``steps`` Newton steps.

    The steps are clipped into the bounds, each kept only if it lowers the tip error (or leaves
    it below a tenth of the tolerance): for a target near the previous one the trust-region
    solve then starts, and often stops at its first evaluation, on the target.

    Tip-only problems take the least-norm step ``-J^+ e``. The least-pressure problem takes
    the step to the least-norm point of the linearised solution set, ``v = u - (n . u) n -
    J^+ e`` (n the null vector of J): Gauss-Newton for min |v|^2 subject to J (v - u) = -e.
    """
    err = problem.error(u)
    for _ in range(steps):
        miss = float(np.linalg.norm(err)) * problem.scale
        if problem.analytic is not None:
            jac = problem.tip_and_jacobian(u)[1]
            n = _null_vector(jac)
            if miss <= _POLISH * problem.tolerance and abs(float(n @ u)) <= STATIONARY:
                break
            v = u - float(n @ u) * n - np.linalg.pinv(jac) @ err
        else:
            if miss <= _POLISH * problem.tolerance:
                break
            v = u - np.linalg.pinv(problem.error_jacobian(u)) @ err
        v = np.clip(v, 0.0, 1.0)
        new = problem.error(v)
        new_miss = float(np.linalg.norm(new)) * problem.scale
        if new_miss >= miss and new_miss > 0.1 * problem.tolerance:
            break
        u, err = v, new
    return u


def _better(best, problem: _Problem, u: np.ndarray):
    """
    (error [m], u, reached) of the better of ``best`` and ``u``.

    A reached point beats one that is not; of two reached points the one of smaller |u|; else the
    smaller error.
    """
    u = np.clip(u, 0.0, 1.0)
    err = problem.miss(u)
    reached = err <= problem.tolerance
    if best is None or (reached and not best[2]):
        return (err, u, reached)
    if reached and best[2]:
        return (err, u, reached) if float(u @ u) < float(best[1] @ best[1]) else best
    if not best[2] and err < best[0]:
        return (err, u, reached)
    return best


def _run(problem: _Problem, starts, max_evaluations: int, least_pressure: bool,
         deadline: float | None, every_start: bool = False, warm: bool = False) -> IkResult:
    """
    Try ``starts`` in order.

    Stop at the first that reaches the target, or, with ``every_start``, try them all and keep the
    reached point of least |u| (once one start has reached the target, the others get the KKT pass
    only, not the slow penalty pass).
    """
    best = None
    out_of_time = False
    for index, u0 in enumerate(starts):
        if problem.evaluations >= max_evaluations:
            break
        if index == 0 and warm:
            try:
                u0 = _newton_refine(problem, u0)
            except _OutOfTime:
                out_of_time = True
                best = _better(best, problem, problem.last_u)
                break
        u = u0
        if least_pressure and problem.analytic is not None:
            try:
                fit = least_squares(problem.kkt_residual, u0, jac=problem.kkt_jacobian,
                                    xtol=1e-12, ftol=1e-12, gtol=1e-12,
                                    max_nfev=KKT_ITERATIONS, **_LSQ)
                u = np.clip(fit.x, 0.0, 1.0)
            except _Reached as done:
                u = done.u
            except _OutOfTime:
                out_of_time = True
                u = problem.last_u
            lower = None
            # A warm start's branch was probed when it was found; cold starts are probed.
            if not (index == 0 and warm) and not out_of_time and \
                    problem.miss(u) <= problem.tolerance and \
                    _least_norm_stationary(problem.tip_and_jacobian(u)[1], u):
                try:
                    lower = _lower_neighbour(problem, u)
                except _OutOfTime:
                    out_of_time = True
            if not out_of_time and lower is not None:
                u = lower  # a stationary point that is not a minimum: descend from there
            elif not out_of_time and problem.miss(u) <= problem.tolerance and \
                    _least_norm_stationary(problem.tip_and_jacobian(u)[1], u):
                best = _better(best, problem, u)
                if every_start:
                    continue
                break
            if every_start and best is not None and best[2]:
                continue  # a reached point exists: further starts only get the fast pass
        try:
            if least_pressure and not out_of_time:
                fit = least_squares(problem.least_pressure_residual, u0,
                                    jac=problem.least_pressure_jacobian, **LEAST_PRESSURE_TOL,
                                    max_nfev=max(1, (max_evaluations - problem.evaluations)
                                                 // (u0.size + 1)), **_LSQ)
                u = np.clip(fit.x, 0.0, 1.0)
        except _Reached as done:
            u = done.u
        except _OutOfTime:
            out_of_time = True
            u = problem.last_u
        try:
            if not out_of_time and problem.miss(u) > problem.tolerance:
                try:
                    fit = least_squares(problem.tip_residual, u, jac=problem.tip_jacobian,
                                        xtol=1e-15, ftol=1e-15, gtol=1e-15,
                                        max_nfev=max(1, (max_evaluations - problem.evaluations)
                                                     // (u0.size + 1)), **_LSQ)
                    u = fit.x
                except _Reached as done:
                    u = done.u
        except _OutOfTime:
            out_of_time = True
            u = problem.last_u
        best = _better(best, problem, u)
        if (best[2] and not every_start) or out_of_time:
            break
    err, u, reached = best
    tip = problem.tip(u, check_deadline=False)
    miss = f'best tip misses by {err:.3g} m'
    if reached:
        reason = 'reached'
    elif out_of_time:
        reason = (f'not reached within the {deadline:.3g} s deadline '
                  f'({problem.evaluations} forward solves): {miss}')
    else:
        reason = f'unreachable within 0 <= p <= max_pressure: {miss}'
    return IkResult(pressures=u * problem.bound, tip=tuple(float(v) for v in tip), error=err,
                    heading_error=0.0, success=bool(reached), iterations=problem.evaluations,
                    reason=reason, angles=None, timed_out=bool(out_of_time and not reached),
                    deadline_stopped=out_of_time)


def solve_segment_ik(model: TimoshenkoSegment, target, max_pressure=None, warm_start=None,
                     tolerance: float = DEFAULT_TOLERANCE, deadline: float | None = None,
                     max_evaluations: int = 400, tip_force=None) -> IkResult:
    """
    Solve for the chamber pressures that put the Timoshenko segment's tip at ``target``.

    Chamber pressures [Pa] ``[chamber_1, chamber_2, chamber_3]`` that put the Timoshenko
    segment's tip at ``target`` (x, y, z) [m] in the base frame.

    max_pressure: upper bound [Pa] per chamber, scalar or 3 (default and ceiling: the model's
    ``max_pressure``); warm_start: (3,) pressures [Pa] or a previous :class:`IkResult`;
    tolerance [m]: what counts as reached; deadline: wall seconds (as
    :func:`~softarm_ros.ik.tip.solve_tip_ik`) or ``None``;
    max_evaluations: forward solves allowed; tip_force: dead tip load (3,) [N] in the base
    frame included in the model, or ``None``. The model's default element count is used.

    Never raises for a well-formed request: an unreachable target, or one not reached by the
    deadline, gives ``success=False`` with the best pressures found and the remaining error.
    Raises ``ValueError`` for NaN/inf, wrongly sized inputs or a bound outside the model range.
    """
    started = time.monotonic()
    if not isinstance(model, TimoshenkoSegment):
        raise ValueError(f'model must be a TimoshenkoSegment, got {type(model).__name__}')
    bound = model.max_pressure if max_pressure is None else max_pressure
    goal, bound = _check_request(target, bound, 3, tolerance, deadline, max_pressure,
                                 model.max_pressure)
    force = None if tip_force is None else _finite_vector(tip_force, 'tip_force', 3)

    def forward(p):
        return model.tip_pose(p, tip_force=force).tip

    problem = _Problem(forward, goal, bound, model.length, float(tolerance),
                       None if deadline is None else started + deadline)
    return _run(problem, _starts(warm_start, bound, SEGMENT_COLD_STARTS), max_evaluations,
                least_pressure=False, deadline=deadline, warm=warm_start is not None)


def solve_extensor_arm_ik(model: ExtensorArm, target, max_pressure=None, warm_start=None,
                          tolerance: float = DEFAULT_TOLERANCE, deadline: float | None = None,
                          max_evaluations: int = 400, load: float = 0.0) -> IkResult:
    """
    Solve for the least muscle pressures that put the extensor arm's tip at ``target``.

    Least-pressure muscle pressures [Pa] ``[central, m1, m2, m3]`` that put the extensor arm's
    tip at ``target`` (x, y, z) [m] in the base frame (formulation: module doc).

    max_pressure: upper bound [Pa] per muscle, scalar or 4 (default: the model's
    ``saturation_pressure``, above which eq. 12 bends no further); load: payload [kg] at the
    tip (eq. 12 and section 6); the other arguments as :func:`solve_segment_ik`.
    """
    started = time.monotonic()
    if not isinstance(model, ExtensorArm):
        raise ValueError(f'model must be an ExtensorArm, got {type(model).__name__}')
    bound = model.saturation_pressure if max_pressure is None else max_pressure
    goal, bound = _check_request(target, bound, 4, tolerance, deadline, max_pressure, None)
    payload = float(_finite_vector(load, 'load', 1)[0])
    model._bending_params(payload)  # raises ValueError outside eq. 12's load range

    def forward(p):
        return model.tip_position(p, payload)

    def analytic(p):
        return model.tip_jacobian(p, payload)

    problem = _Problem(forward, goal, bound, model.muscle.rest_length, float(tolerance),
                       None if deadline is None else started + deadline, analytic)
    return _run(problem, _starts(warm_start, bound, EXTENSOR_COLD_STARTS), max_evaluations,
                least_pressure=True, deadline=deadline, every_start=warm_start is None,
                warm=warm_start is not None)
