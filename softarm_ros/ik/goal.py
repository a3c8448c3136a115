"""
From a tip goal to chamber pressure setpoints: the rules ``ik_node`` applies, free of ROS.

:func:`validate_goal` says why a goal is refused (before anything is solved);
:class:`GoalSolver` solves an accepted goal warm-started from the last accepted one, within a
deadline, and accepts only a safe solution whose predicted tip is within tolerance. The node and
``softarm replay --check`` use the same two, so a replay judges what the node did by its rules.

Three robots have a tip-goal model (:data:`GOAL_MODELS`): the planar arm of paper 000 (2-D
goals in its plane, signed segment pressures, setpoints ``[seg1_A, seg1_B, ...]``), the
Timoshenko segment of paper 001 (3-D goals, setpoints ``[chamber_1, chamber_2, chamber_3]``)
and the extensor arm of paper 003 (3-D goals, least-pressure setpoints
``[central, m1, m2, m3]``) -- each in the valve order of its profile.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from softarm_ros.ik.tip import IkResult, solve_tip_ik
from softarm_ros.ik.tip3d import solve_extensor_arm_ik, solve_segment_ik
from softarm_ros.models.chambers import chamber_setpoints, segment_pressures
from softarm_ros.models.discretized import PlanarArm
from softarm_ros.models.extensor_arm import ExtensorArm
from softarm_ros.models.extensor_muscle import ExtensorMuscle
from softarm_ros.models.timoshenko import TimoshenkoSegment
from softarm_ros.profile import ProfileError, section

#: Damped least squares weight of a closed-loop correction's pressure change (planar arm; see
#: :func:`~softarm_ros.ik.tip.solve_tip_ik`): a full-range change of a segment's pressure
#: costs like 2 % of the arm length (3.6 mm) of tip error. Where the model's tip hardly moves
#: with one combination of pressures (near a fold: the demo's goal at (139, 24) mm), an undamped
#: step swings it across the range and the true arm, whose fold is elsewhere, moves the other
#: way (0.5 % let that goal's error grow to 2-3 mm in the lockstep loop, sim/tip_loop.py).
CORRECTION_DAMPING = 0.02
#: Largest change of a segment's scaled pressure ``p / max_pressure`` in one correction (planar
#: arm): 5 % (3.1 kPa at 62 kPa), so a correction never jumps across a fold of the reachable
#: set onto the other bending branch.
CORRECTION_TRUST_REGION = 0.05

#: wall s per goal (ik_node's ``deadline`` parameter): short, so an unreachable goal is
#: answered fast. 200 random reachable goals solved cold took 16 ms median, 75 ms worst of
#: processor time, and came within the 1 mm tolerance after 34 ms at worst (softarm bench
#: --only arm), so the solver may wait for a core for two thirds of the deadline before a
#: reachable goal is refused.
DEFAULT_DEADLINE = 0.1

#: Profile section -> robot with a tip-goal model, in order of precedence.
GOAL_MODELS = {'arm': 'two_segment_arm', 'timoshenko': 'timoshenko_segment',
               'extensor_arm': 'extensor_arm'}


def goal_model(profile):
    """
    Return the tip-goal model of a profile: a PlanarArm, TimoshenkoSegment or ExtensorArm.

    Raises :class:`ProfileError` when the profile has none of :data:`GOAL_MODELS`.
    """
    if 'arm' in profile:
        return PlanarArm.from_dict(section(profile, 'arm'))
    if 'timoshenko' in profile:
        return TimoshenkoSegment.from_dict(section(profile, 'timoshenko'))
    if 'extensor_arm' in profile:
        muscle = ExtensorMuscle.from_dict(section(profile, 'extensor')) \
            if 'extensor' in profile else None
        return ExtensorArm.from_dict(section(profile, 'extensor_arm'), muscle=muscle)
    where = profile.get('_path', 'profile') if hasattr(profile, 'get') else 'profile'
    raise ProfileError(f'{where}: no tip-goal model (sections {", ".join(GOAL_MODELS)})')


def chamber_count(model) -> int:
    """Chambers of a tip-goal model: 2 per planar segment, 3 (segment) or 4 (extensor arm)."""
    if isinstance(model, PlanarArm):
        return 2 * model.n_segments
    return 3 if isinstance(model, TimoshenkoSegment) else 4


def goal_dimensions(model) -> int:
    """2 for the planar arm (goals in its x-y plane), 3 for the 3-D robots."""
    return 2 if isinstance(model, PlanarArm) else 3


def validate_goal(point, frame_id: str, expected_frame: str, workspace,
                  plane_tolerance: float | None) -> str | None:
    """
    Why a goal is refused, or ``None``; ``point`` has x, y, z [m]. No side effects.

    workspace: ``[x_min, x_max, y_min, y_max]`` (planar) or ``[..., z_min, z_max]`` (3-D);
    plane_tolerance: largest |z| [m] of a planar goal, ``None`` for a 3-D robot (no plane).
    """
    coords = (point.x, point.y, point.z)
    if not all(math.isfinite(c) for c in coords):
        return f'goal has a non-finite coordinate {coords}'
    if frame_id != expected_frame:
        return f'goal frame "{frame_id}" is not "{expected_frame}"'
    if plane_tolerance is not None and abs(point.z) > plane_tolerance:
        return f'goal z={point.z:.4g} m is off the arm plane (|z| <= {plane_tolerance} m)'
    box = list(workspace)
    if len(box) == 6:
        x_min, x_max, y_min, y_max, z_min, z_max = box
        if not (x_min <= point.x <= x_max and y_min <= point.y <= y_max
                and z_min <= point.z <= z_max):
            return (f'goal ({point.x:.4g}, {point.y:.4g}, {point.z:.4g}) m is outside the '
                    f'workspace x in [{x_min}, {x_max}], y in [{y_min}, {y_max}], '
                    f'z in [{z_min}, {z_max}]')
        return None
    x_min, x_max, y_min, y_max = box
    if not (x_min <= point.x <= x_max and y_min <= point.y <= y_max):
        return (f'goal ({point.x:.4g}, {point.y:.4g}) m is outside the workspace '
                f'x in [{x_min}, {x_max}], y in [{y_min}, {y_max}]')
    return None


def model_workspace(model, max_pressure: float, margin: float = 0.1,
                    samples: int = 5) -> list[float]:
    """
    Return a 3-D goal box [m] around the tips the model reaches.

    The box ``[x_min, x_max, y_min, y_max, z_min, z_max]`` holds the tips on a
    ``samples``-per-chamber grid of pressures in ``[0, max_pressure]``, widened by ``margin`` of
    its extent on each side and rounded outward to 1 mm. A box is a coarse first check only: the
    solver decides reachability.
    """
    grid = np.linspace(0.0, float(max_pressure), samples)
    n = chamber_count(model)
    mesh = np.stack(np.meshgrid(*[grid] * n, indexing='ij'), axis=-1).reshape(-1, n)
    tips = np.array([_forward_tip(model, p) for p in mesh])
    low, high = tips.min(axis=0), tips.max(axis=0)
    pad = margin * (high - low)
    low, high = np.floor((low - pad) * 1e3) / 1e3, np.ceil((high + pad) * 1e3) / 1e3
    return [float(v) for pair in zip(low, high, strict=True) for v in pair]


def _forward_tip(model, pressures) -> np.ndarray:
    if isinstance(model, TimoshenkoSegment):
        return np.asarray(model.tip_pose(pressures).tip, dtype=float)
    return np.asarray(model.pose(pressures).tip, dtype=float)


@dataclass(frozen=True)
class GoalOutcome:
    """
    What became of one accepted goal.

    setpoint: per-chamber setpoints [Pa] in the profile's valve order (planar arm
    ``[seg1_A, seg1_B, seg2_A, ...]``; segment and extensor arm: the chamber pressures as
    solved) to publish, or ``None`` when the goal is not reached safely; result: the solver's
    :class:`IkResult`; reason: why not (empty when a setpoint is given).
    """

    setpoint: list[float] | None
    result: IkResult
    reason: str


class GoalSolver:
    """
    Solves tip goals one after another, each warm-started from the last accepted solution.

    A solution is accepted when the forward model converged at it, its pressures are finite and
    within the bounds, and its predicted tip is within ``tolerance`` of the goal.

    arm: the model (:func:`goal_model`: PlanarArm, TimoshenkoSegment or ExtensorArm);
    tip_force: modelled dead load (Fx, Fy) [N] in the base frame (planar arm only; the 3-D
    robots' profiles model no dead load, so it is ignored there); max_pressure: bound on
    |signed segment pressure| (planar) or on each chamber's gauge pressure, 0..max (3-D) [Pa];
    tolerance: largest predicted tip error [m] of an accepted solution; ik_tolerance: tip error
    the solver aims for [m]; deadline: wall seconds per goal (see
    :func:`solve_tip_ik`), or ``None``.
    """

    def __init__(self, arm, tip_force, max_pressure: float, tolerance: float = 1e-3,
                 ik_tolerance: float = 1e-5, deadline: float | None = None) -> None:
        if not isinstance(arm, (PlanarArm, TimoshenkoSegment, ExtensorArm)):
            raise ValueError(f'no tip IK for a {type(arm).__name__}')
        self.arm = arm
        self.model_arm = arm  # the profile's model; ``arm`` is it rescaled (rescale())
        self.stiffness_scale = 1.0
        self.load_scale = 1.0
        self.dimensions = goal_dimensions(arm)
        self.tip_force = tuple(float(f) for f in tip_force)
        self.max_pressure = float(max_pressure)
        self.tolerance = float(tolerance)
        self.ik_tolerance = float(ik_tolerance)
        self.deadline = deadline
        self.warm_start: np.ndarray | None = None

    @property
    def solved_force(self) -> tuple:
        """Return the dead load [N] the solver uses: ``tip_force`` times ``load_scale``."""
        return tuple(self.load_scale * f for f in self.tip_force)

    def rescale(self, stiffness: float, load: float) -> None:
        """
        Solve with the model's E times ``stiffness`` and its dead load times ``load``.

        The planar arm's online fit (:mod:`softarm_ros.ik.scale_fit`); the warm start stays.
        Raises ValueError for the 3-D robots or a scale that is not finite and > 0 (load >= 0).
        """
        from softarm_ros.ik.scale_fit import scaled_arm

        if not isinstance(self.model_arm, PlanarArm):
            raise ValueError(f'no scale fit for a {type(self.model_arm).__name__}')
        if not (math.isfinite(stiffness) and stiffness > 0 and math.isfinite(load) and
                load >= 0):
            raise ValueError(f'scales must be finite, stiffness > 0 and load >= 0, got '
                             f'{stiffness!r}, {load!r}')
        if float(stiffness) != self.stiffness_scale:
            self.arm = scaled_arm(self.model_arm, float(stiffness))
        self.stiffness_scale, self.load_scale = float(stiffness), float(load)

    def rest_target(self) -> tuple:
        """
        Return the model's tip with no pressure.

        A reachable target, for warming a solver up.
        """
        if isinstance(self.arm, PlanarArm):
            return tuple(self.arm.solve([0.0] * self.arm.n_segments, self.solved_force).tip[:2])
        return tuple(_forward_tip(self.arm, np.zeros(chamber_count(self.arm))))

    def solve(self, target, best_effort: bool = False, local: bool = False,
              fresh: bool = False) -> GoalOutcome:
        """
        Solve for ``target`` (x, y) or (x, y, z) [m].

        The first :attr:`dimensions` coordinates are used; on success the solution becomes the
        warm start. ``best_effort``: also accept the nearest safe solution the model converged
        at when the target is out of reach (the closed loop's corrected targets: its
        ``result.tip`` says where the model puts the tip, for anti-windup). ``local``: a small
        move from the last solution (a correction), solved from the warm start alone with
        damped least squares within a trust region (planar arm; :data:`CORRECTION_DAMPING`,
        :data:`CORRECTION_TRUST_REGION`), so the pressures follow the target smoothly.
        ``fresh``: ignore the warm start (a closed loop's new goal: its solution branch then
        does not depend on where the last goal's correction left the arm).
        """
        target = tuple(target)[:self.dimensions]
        common = {'max_pressure': self.max_pressure,
                  'warm_start': None if fresh else self.warm_start,
                  'tolerance': self.ik_tolerance, 'deadline': self.deadline}
        if isinstance(self.arm, PlanarArm):
            # A corrected target is a small move: stay on the current solution branch.
            local = local and self.warm_start is not None
            result = solve_tip_ik(self.arm, target, tip_force=self.solved_force,
                                  cold_starts=not local,
                                  damping=CORRECTION_DAMPING if local else 0.0,
                                  trust_region=CORRECTION_TRUST_REGION if local else None,
                                  **common)
        elif isinstance(self.arm, TimoshenkoSegment):
            result = solve_segment_ik(self.arm, target, **common)
        else:
            result = solve_extensor_arm_ik(self.arm, target, **common)
        pressures = np.asarray(result.pressures, dtype=float).reshape(-1)
        safe = self._safe(pressures)
        # Reached within the published tolerance by a converged model: accepted even when the
        # solver stopped (deadline) short of its own finer ik_tolerance.
        near = float(result.error) <= self.tolerance
        nearest = best_effort and not result.timed_out  # a minimum of the error, not a stop
        if not (result.converged and safe and (near or nearest)):
            return GoalOutcome(None, result, result.reason or 'no solution within tolerance')
        self.warm_start = pressures
        setpoint = chamber_setpoints(pressures) if self.dimensions == 2 else pressures
        return GoalOutcome(setpoint.tolist(), result, '')

    def _safe(self, pressures: np.ndarray) -> bool:
        """Finite and within the bounds: |p| (planar, signed) or 0..max (3-D) [Pa]."""
        limit = self.max_pressure * (1 + 1e-9)
        if not np.all(np.isfinite(pressures)):
            return False
        if self.dimensions == 2:
            return bool(np.all(np.abs(pressures) <= limit))
        return bool(np.all((pressures >= 0.0) & (pressures <= limit)))

    def solution_of(self, setpoint) -> np.ndarray:
        """Return the solver's pressures behind a published setpoint (exact: the inverse split)."""
        values = np.asarray(setpoint, dtype=float).reshape(-1)
        return segment_pressures(values) if self.dimensions == 2 else values

    def judge_setpoint(self, target, setpoint) -> str:
        """
        Why ``setpoint`` would not be accepted for ``target`` by :meth:`solve`'s rule, or ''.

        The rule for a solution found some other way (a recorded one that a deadline stopped):
        safe pressures at which the forward model converges and puts the tip within
        :attr:`tolerance` of the target. On '' the solution becomes the warm start, as after
        :meth:`solve`.
        """
        values = np.asarray(setpoint, dtype=float).reshape(-1)
        size = chamber_count(self.arm)
        if values.shape != (size,):
            return f'{values.size} setpoints, the model has {size} chambers'
        pressures = self.solution_of(values)
        if not self._safe(pressures):
            return f'pressures {pressures.tolist()} Pa are not within the bounds'
        target = np.asarray(tuple(target)[:self.dimensions], dtype=float)
        if self.dimensions == 2:
            shape = self.arm.solve(pressures, self.solved_force)
            if not shape.success:
                return 'the forward model does not converge at these pressures'
            tip = np.asarray(shape.tip[:2], dtype=float)
        else:
            tip = _forward_tip(self.arm, pressures)
        miss = float(np.linalg.norm(tip - target))
        if not miss <= self.tolerance:
            return (f'the model puts the tip {miss:.3g} m from the goal '
                    f'(tolerance {self.tolerance} m)')
        self.warm_start = pressures
        return ''
