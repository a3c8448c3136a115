"""
Tip inverse kinematics of a planar arm (paper 000, Sec. II-D) by bounded least squares.

The paper minimises the tip position (and orientation) error over the pressures with MATLAB's
active-set constrained minimiser, the pressures bounded by what the actuators withstand, one
signed pressure per segment. Here: scipy's bounded trust-region least squares
(``least_squares(method='trf')``) on the scaled variables ``u = p / max_pressure`` in [-1, 1],
with the analytic tip Jacobian of the exact model (implicit function theorem), and the dead load
(e.g. gravity) inside the forward model, so no frame-conversion loop is needed.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import time

import numpy as np
from scipy.optimize import least_squares
from softarm_ros.models.discretized import PAPER_AREA_PRESSURES, PlanarArm

DEFAULT_MAX_PRESSURE = PAPER_AREA_PRESSURES[-1]  # Pa, 9 psi: top of the paper's area table
DEFAULT_TOLERANCE = 1e-5  # m, tip position error counted as reached (10 um)
DEFAULT_HEADING_TOLERANCE = 1e-3  # rad
# Stop as soon as the miss is this fraction of the tolerance (no polishing beyond).
_POLISH = 0.01
# Cold starts tried in order (fractions of max_pressure per segment) until one converges.
_COLD_STARTS = (0.0, 0.5, -0.5, 0.9, -0.9)
# Least-squares termination. A reachable target ends on _Reached long before these; they end
# the search for an unreachable one once it stops moving (1e-15 let it polish a non-zero
# minimum until the deadline: ~60 forward solves per start instead of ~10, measured).
_LSQ_TOL = {'xtol': 1e-10, 'ftol': 1e-10, 'gtol': 1e-10}


class _Reached(Exception):
    """
    Raised once the target is met well within tolerance.

    Raised inside the least-squares callbacks once the target is met well within tolerance, to stop
    scipy from polishing a zero-residual solution further.
    """

    def __init__(self, u):
        super().__init__()
        self.u = u


@dataclass(frozen=True)
class IkResult:
    """
    Outcome of :func:`solve_tip_ik`.

    pressures: (S,) signed pressures [Pa], the best found (within the bounds even on failure);
    tip: (x [m], y [m], heading [rad]) the model reaches with them; error: remaining tip
    position error [m]; heading_error [rad] (0 if no heading was asked); success: the target
    was reached within tolerance; iterations: forward solves used; reason: why it stopped;
    angles: (N,) element angles [rad] of the arm at ``pressures`` (pass the whole result as
    the next ``warm_start`` to also reuse the shape); converged: the forward model converged
    at ``pressures`` (so ``tip`` and ``error`` are the model's); timed_out: the deadline ended
    the search short of the target (``pressures`` is where it was, not a minimum of the error);
    deadline_stopped: the deadline ended the search, reached or not -- the result may then
    differ from an unhurried solve's (``replay --check`` compares such a goal by its tip).
    """

    pressures: np.ndarray
    tip: tuple
    error: float
    heading_error: float
    success: bool
    iterations: int
    reason: str
    angles: np.ndarray = None
    converged: bool = True
    timed_out: bool = False
    deadline_stopped: bool = False


def _finite_vector(value, name: str, length: int | None = None) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ValueError(f'{name} must be numbers, got {value!r}') from exc
    if length is not None and v.size != length:
        raise ValueError(f'{name} must have {length} values, got {v.size}')
    if not np.all(np.isfinite(v)):
        raise ValueError(f'{name} must be finite, got {value!r}')
    return v


class _OutOfTime(Exception):
    """Raised inside the least-squares callbacks once the solve's deadline has passed."""


class _TipProblem:
    """
    One tip-IK request as a least-squares problem in the scaled pressures ``u = p / bound``.

    Holds what the scipy callbacks share: the last forward solve (its shape seeds the next one
    through the first-order predictor, angles + dangles/dp * dp), the count of forward solves
    and the deadline. Residuals are tip errors as fractions of the arm length, plus the heading
    error [rad] when a heading is asked.
    """

    def __init__(self, arm: PlanarArm, goal: np.ndarray, force: np.ndarray, bound: np.ndarray,
                 heading: float | None, tolerance: float, heading_tolerance: float,
                 warm_angles, deadline_at: float | None) -> None:
        self.arm, self.goal, self.force, self.bound = arm, goal, force, bound
        self.heading, self.tolerance, self.heading_tolerance = heading, tolerance, \
            heading_tolerance
        self.scale = arm.length
        self.warm_angles = warm_angles
        self.deadline_at = deadline_at
        self.evaluations = 0
        self.damping = 0.0  # weight of |u - u_anchor| beside the tip error (0: none)
        self.u_anchor: np.ndarray | None = None
        self._key = None
        self._solution = None  # TipJacobian at self._key
        self._anchor = None  # (pressures [Pa], TipJacobian) of the last converged forward solve
        self.last_u = None

    def evaluate(self, u: np.ndarray, check_deadline: bool = True):
        """Return the forward solve and its tip Jacobian at ``u`` (cached for the last ``u``)."""
        key = u.tobytes()
        if key != self._key:
            if (check_deadline and self.deadline_at is not None and self.evaluations
                    and time.monotonic() > self.deadline_at):
                raise _OutOfTime
            self.evaluations += 1
            pressures = u * self.bound
            if self._anchor is not None:  # first-order predictor of the shape (IFT sensitivity)
                anchor_p, anchor = self._anchor
                guess = anchor.shape.angles + anchor.angle_jacobian @ (pressures - anchor_p)
            else:
                guess = self.warm_angles  # the shape of the previous solution, or None
            tj = self.arm.tip_jacobian(pressures, self.force, initial_angles=guess)
            if tj.shape.success:
                self._anchor = (pressures, tj)
            self._key, self._solution, self.last_u = key, tj, np.array(u)
        return self._solution

    def _heading_miss(self, tj) -> float:
        return _wrap(tj.tip[2] - self.heading) if self.heading is not None else 0.0

    def residual(self, u: np.ndarray) -> np.ndarray:
        tj = self.evaluate(u)
        r = (tj.tip[:2] - self.goal) / self.scale
        heading_miss = self._heading_miss(tj)
        if (tj.shape.success and np.hypot(*r) * self.scale <= _POLISH * self.tolerance
                and abs(heading_miss) <= _POLISH * self.heading_tolerance):
            raise _Reached(np.array(u))
        r = np.append(r, heading_miss) if self.heading is not None else r
        if self.damping:
            r = np.concatenate([r, self.damping * (u - self.u_anchor)])
        return r

    def jacobian(self, u: np.ndarray) -> np.ndarray:
        jac = self.evaluate(u).jacobian * self.bound[None, :]
        rows = jac[:2] / self.scale
        rows = np.vstack([rows, jac[2:3]]) if self.heading is not None else rows
        if self.damping:
            rows = np.vstack([rows, self.damping * np.eye(u.size)])
        return rows

    def errors(self, u: np.ndarray) -> tuple[float, float, object]:
        """(tip position error [m], heading error [rad], TipJacobian) at ``u``."""
        tj = self.evaluate(u, check_deadline=False)  # the answer is owed even past the deadline
        return float(np.hypot(*(tj.tip[:2] - self.goal))), abs(self._heading_miss(tj)), tj


def solve_tip_ik(arm: PlanarArm, target, tip_force=(0.0, 0.0),
                 max_pressure=DEFAULT_MAX_PRESSURE, warm_start=None, heading=None,
                 tolerance: float = DEFAULT_TOLERANCE,
                 heading_tolerance: float = DEFAULT_HEADING_TOLERANCE,
                 max_evaluations: int = 200, deadline: float | None = None,
                 cold_starts: bool = True, damping: float = 0.0,
                 trust_region: float | None = None) -> IkResult:
    """
    Signed pressures [Pa] that put the arm's tip at ``target``.

    arm: the model; target: (x, y) [m] in the base frame; tip_force: dead load (Fx, Fy) [N]
    in the base frame included in the model (gravity compensation; (0, 0) ignores it);
    max_pressure: bound on |p| [Pa], scalar or one per segment; warm_start: (S,) pressures
    [Pa] to start from (e.g. the previous goal's solution), clipped into the bounds, or the
    previous :class:`IkResult` itself (then its arm shape seeds the first forward solve too);
    heading: optional desired tip heading [rad], weighted as an arm length of error per rad;
    tolerance [m] / heading_tolerance [rad]: what counts as reached; max_evaluations: forward
    solves allowed; deadline: wall seconds (``time.monotonic``) the solve may take, checked
    before each forward solve after the first, so one forward solve may overrun it; ``None``
    for no limit. Wall time, so the answer comes on time on a busy machine too; there the
    solve may stop with a larger remaining error (the caller decides what error it accepts:
    :class:`~softarm_ros.ik.goal.GoalSolver` takes a stop within its 1 mm tolerance).
    cold_starts: also try the fixed cold starts after the warm start (``False``: the warm start
    alone, so the answer stays on the warm start's solution branch: a small move of the target
    gives a small move of the pressures, as a closed loop's corrections need). damping: weight
    of the scaled pressure change from the warm start beside the tip error (damped least
    squares: one unit of ``p / max_pressure`` costs as much as ``damping`` arm lengths of
    error), so near a fold of the reachable set, where the tip Jacobian is nearly singular, a
    small target move cannot throw the pressures across the range; 0 (default) for none.
    trust_region: with a warm start and ``cold_starts=False``, the largest change of each
    scaled pressure ``p / max_pressure`` from it (the closed loop's corrections: a step never
    crosses a fold onto the other bending branch; a target beyond is answered with the best
    pressures within the region, ``success=False``); ``None`` (default) for the whole range.

    Never raises for a well-formed request: an unreachable target, or one not reached by the
    deadline, gives ``success=False`` with the best pressures found and the remaining error.
    Raises ``ValueError`` for NaN/inf or wrongly sized inputs.
    """
    started = time.monotonic()
    if not isinstance(arm, PlanarArm):
        raise ValueError(f'arm must be a PlanarArm, got {type(arm).__name__}')
    s = arm.n_segments
    goal = _finite_vector(target, 'target', 2)
    force = _finite_vector(tip_force, 'tip_force', 2)
    bound = _finite_vector(max_pressure, 'max_pressure')
    if bound.size == 1:
        bound = np.full(s, bound[0])
    if bound.size != s or np.any(bound <= 0):
        raise ValueError(f'max_pressure must be > 0, one value or {s}, got {max_pressure!r}')
    goal_heading = None if heading is None else float(_finite_vector(heading, 'heading', 1)[0])
    for name, value in (('tolerance', tolerance), ('heading_tolerance', heading_tolerance)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f'{name} must be a finite number > 0, got {value!r}')
    if deadline is not None and not (isinstance(deadline, (int, float))
                                     and math.isfinite(deadline) and deadline > 0):
        raise ValueError(f'deadline must be a finite number of seconds > 0, got {deadline!r}')
    starts = []
    warm_angles = None
    if isinstance(warm_start, IkResult):
        warm_angles, warm_start = warm_start.angles, warm_start.pressures
        if warm_angles is not None and np.shape(warm_angles) != (arm.n_elements,):
            raise ValueError('warm_start: this IkResult comes from an arm with a different '
                             'number of elements')
    if warm_start is not None:
        starts.append(np.clip(_finite_vector(warm_start, 'warm_start', s) / bound, -1.0, 1.0))
    if cold_starts or not starts:
        starts += [np.full(s, c) for c in _COLD_STARTS[:None if cold_starts else 1]]

    problem = _TipProblem(arm, goal, force, bound, goal_heading, tolerance, heading_tolerance,
                          warm_angles, None if deadline is None else started + deadline)
    if damping and warm_start is not None:
        if not (math.isfinite(damping) and damping > 0):
            raise ValueError(f'damping must be a finite number >= 0, got {damping!r}')
        problem.damping, problem.u_anchor = float(damping), starts[0]
    low, high = -np.ones(s), np.ones(s)
    if trust_region is not None and warm_start is not None and not cold_starts:
        if not (math.isfinite(trust_region) and trust_region > 0):
            raise ValueError(f'trust_region must be a finite number > 0, got {trust_region!r}')
        low = np.maximum(low, starts[0] - trust_region)
        high = np.minimum(high, starts[0] + trust_region)
    best = None
    out_of_time = False
    for u0 in starts:
        if problem.evaluations >= max_evaluations:
            break
        try:
            fit = least_squares(problem.residual, u0, jac=problem.jacobian, bounds=(low, high),
                                method='trf', x_scale=1.0, **_LSQ_TOL,
                                max_nfev=max(1, max_evaluations - problem.evaluations))
            u = fit.x
        except _Reached as done:
            u = done.u
        except _OutOfTime:
            out_of_time = True
            u = problem.last_u  # the last point evaluated (in the cache: no new solve)
        u = np.clip(u, low, high)
        err, herr, tj = problem.errors(u)
        reached = err <= tolerance and herr <= heading_tolerance and tj.shape.success
        candidate = (err + herr * problem.scale, u, err, herr, tj, reached)
        if best is None or candidate[0] < best[0]:
            best = candidate
        if reached or out_of_time:
            break
    _, u, err, herr, tj, reached = best
    miss = f'best tip misses by {err:.3g} m' + (
        f' and {herr:.3g} rad' if heading is not None else '')
    if reached:
        reason = 'reached'
    elif not tj.shape.success:
        reason = 'forward model did not converge'
    elif out_of_time:
        reason = (f'not reached within the {deadline:.3g} s deadline '
                  f'({problem.evaluations} forward solves): {miss}')
    else:
        reason = f'unreachable within |p| <= max_pressure: {miss}'
    return IkResult(pressures=u * bound, tip=tuple(float(v) for v in tj.tip), error=err,
                    heading_error=herr, success=bool(reached), iterations=problem.evaluations,
                    reason=reason, angles=tj.shape.angles, converged=bool(tj.shape.success),
                    timed_out=bool(out_of_time and not reached),
                    deadline_stopped=out_of_time)


def _wrap(angle: float) -> float:
    """Angle wrapped to (-pi, pi] [rad]."""
    return float((angle + math.pi) % (2 * math.pi) - math.pi)
