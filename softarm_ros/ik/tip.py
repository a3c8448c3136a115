"""Tip inverse kinematics of a planar arm (paper 000, Sec. II-D) by bounded least squares.

The paper minimises the tip position (and orientation) error over the pressures with MATLAB's
active-set constrained minimiser, the pressures bounded by what the actuators withstand, one
signed pressure per segment. Here: scipy's bounded trust-region least squares
(``least_squares(method='trf')``) on the scaled variables ``u = p / max_pressure`` in [-1, 1],
with the analytic tip Jacobian of the exact model (implicit function theorem), and the dead load
(e.g. gravity) inside the forward model, so no frame-conversion loop is needed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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


class _Reached(Exception):
    """Raised inside the least-squares callbacks once the target is met well within tolerance,
    to stop scipy from polishing a zero-residual solution further."""

    def __init__(self, u):
        super().__init__()
        self.u = u


@dataclass(frozen=True)
class IkResult:
    """Outcome of :func:`solve_tip_ik`.

    pressures: (S,) signed pressures [Pa], the best found (within the bounds even on failure);
    tip: (x [m], y [m], heading [rad]) the model reaches with them; error: remaining tip
    position error [m]; heading_error [rad] (0 if no heading was asked); success: the target
    was reached within tolerance; iterations: forward solves used; reason: why it stopped;
    angles: (N,) element angles [rad] of the arm at ``pressures`` (pass the whole result as
    the next ``warm_start`` to also reuse the shape).
    """

    pressures: np.ndarray
    tip: tuple
    error: float
    heading_error: float
    success: bool
    iterations: int
    reason: str
    angles: np.ndarray = None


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


def solve_tip_ik(arm: PlanarArm, target, tip_force=(0.0, 0.0),
                 max_pressure=DEFAULT_MAX_PRESSURE, warm_start=None, heading=None,
                 tolerance: float = DEFAULT_TOLERANCE,
                 heading_tolerance: float = DEFAULT_HEADING_TOLERANCE,
                 max_evaluations: int = 200) -> IkResult:
    """Signed pressures [Pa] that put the arm's tip at ``target``.

    arm: the model; target: (x, y) [m] in the base frame; tip_force: dead load (Fx, Fy) [N]
    in the base frame included in the model (gravity compensation; (0, 0) ignores it);
    max_pressure: bound on |p| [Pa], scalar or one per segment; warm_start: (S,) pressures
    [Pa] to start from (e.g. the previous goal's solution), clipped into the bounds, or the
    previous :class:`IkResult` itself (then its arm shape seeds the first forward solve too);
    heading: optional desired tip heading [rad], weighted as an arm length of error per rad;
    tolerance [m] / heading_tolerance [rad]: what counts as reached.

    Never raises for a well-formed request: an unreachable target gives ``success=False``
    with the best pressures and the remaining error. Raises ``ValueError`` for NaN/inf or
    wrongly sized inputs.
    """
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
    want_heading = heading is not None
    goal_heading = float(_finite_vector(heading, 'heading', 1)[0]) if want_heading else 0.0
    for name, value in (('tolerance', tolerance), ('heading_tolerance', heading_tolerance)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f'{name} must be a finite number > 0, got {value!r}')
    starts = []
    warm_angles = None
    if isinstance(warm_start, IkResult):
        warm_angles, warm_start = warm_start.angles, warm_start.pressures
        if warm_angles is not None and np.shape(warm_angles) != (arm.n_elements,):
            raise ValueError('warm_start: this IkResult comes from an arm with a different '
                             'number of elements')
    if warm_start is not None:
        starts.append(np.clip(_finite_vector(warm_start, 'warm_start', s) / bound, -1.0, 1.0))
    starts += [np.full(s, c) for c in _COLD_STARTS]

    scale = arm.length  # residuals as fractions of the arm length
    cache: dict = {}
    count = [0]
    previous_pressures = [None]

    def evaluate(u):
        key = u.tobytes()
        if key not in cache:
            count[0] += 1
            pressures = u * bound
            guess = None
            previous = cache.get('last')
            if previous is not None:  # first-order predictor of the shape (IFT sensitivity)
                guess = previous.shape.angles + previous.angle_jacobian @ (
                    pressures - previous_pressures[0])
            elif count[0] == 1 and warm_angles is not None:
                guess = warm_angles  # the shape of the previous solution
            tj = arm.tip_jacobian(pressures, force, initial_angles=guess)
            cache.clear()
            if tj.shape.success:
                cache['last'] = tj
                previous_pressures[0] = pressures
            cache[key] = tj
        return cache[key]

    def residual(u):
        tj = evaluate(u)
        r = (tj.tip[:2] - goal) / scale
        heading_miss = _wrap(tj.tip[2] - goal_heading) if want_heading else 0.0
        if (tj.shape.success and np.hypot(*r) * scale <= _POLISH * tolerance
                and abs(heading_miss) <= _POLISH * heading_tolerance):
            raise _Reached(np.array(u))
        return np.append(r, heading_miss) if want_heading else r

    def jacobian(u):
        tj = evaluate(u)
        jac = tj.jacobian * bound[None, :]
        rows = jac[:2] / scale
        return np.vstack([rows, jac[2:3]]) if want_heading else rows

    def errors(u):
        tj = evaluate(u)
        return (float(np.hypot(*(tj.tip[:2] - goal))),
                abs(_wrap(tj.tip[2] - goal_heading)) if want_heading else 0.0, tj)

    best = None
    for u0 in starts:
        if count[0] >= max_evaluations:
            break
        try:
            fit = least_squares(residual, u0, jac=jacobian, bounds=(-1.0, 1.0), method='trf',
                                x_scale=1.0, xtol=1e-15, ftol=1e-15, gtol=1e-15,
                                max_nfev=max(1, max_evaluations - count[0]))
            u = fit.x
        except _Reached as done:
            u = done.u
        u = np.clip(u, -1.0, 1.0)
        err, herr, tj = errors(u)
        reached = err <= tolerance and herr <= heading_tolerance and tj.shape.success
        candidate = (err + herr * scale, u, err, herr, tj, reached)
        if best is None or candidate[0] < best[0]:
            best = candidate
        if reached:
            break
    _, u, err, herr, tj, reached = best
    if reached:
        reason = 'reached'
    elif not tj.shape.success:
        reason = 'forward model did not converge'
    else:
        reason = (f'unreachable within |p| <= max_pressure: best tip misses by {err:.3g} m'
                  + (f' and {herr:.3g} rad' if want_heading else ''))
    return IkResult(pressures=u * bound, tip=tuple(float(v) for v in tj.tip), error=err,
                    heading_error=herr, success=bool(reached), iterations=count[0],
                    reason=reason, angles=tj.shape.angles)


def _wrap(angle: float) -> float:
    """Angle wrapped to (-pi, pi] [rad]."""
    return float((angle + math.pi) % (2 * math.pi) - math.pi)
