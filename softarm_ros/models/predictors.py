"""
Shape predictors: a robot profile → a function from measured chamber pressures to a shape.

``shape_node`` publishes whatever a predictor returns, for any robot model, without knowing
the physics. A predictor is built by :func:`predictor_for` from the model section a profile
has, and maps one measured pressure vector [Pa gauge, the profile's chamber order] to a
:class:`ShapePrediction` in the robot's base frame.

* ``arm`` (paper 000): chambers ``[seg1_A, seg1_B, seg2_A, seg2_B]``, signed segment pressure
  ``P_A − P_B``, solved under the modelled dead load ``tip_force`` (base frame, N).
* ``timoshenko`` (paper 001): chambers ``[1, 2, 3]`` (chamber 1 at +y, 2 and 3 at +120°,
  +240°); backbone of a co-rotational chain of ``points − 1`` elements, tip orientation from
  the same chain's rotation vector.
* ``planar_module`` (paper 004): 8 muscles ``[e1+, e1−, e2+, e2−, e3+, e3−, e4+, e4−]`` (the
  antagonistic pair of each edge); the signed edge pressure ``P+ − P−`` picks the muscle as
  :meth:`PlanarModule.bending_angles` defines; backbone = the four edges around the loop,
  "tip" = joint 3 (opposite the base joint 1), surface = the n × n Bezier grid as triangles.
* ``extensor_arm`` (paper 003): chambers ``[central, m1 (90°), m2 (210°), m3 (330°)]``;
  constant-curvature backbone of :meth:`ExtensorArm.backbone` under the profile's payload,
  tip frame from :meth:`ExtensorArm.pose`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, Callable, Mapping

import numpy as np


@dataclass(frozen=True)
class ShapePrediction:
    """
    A predicted shape in the base frame (SI units).

    points : (N, 3) backbone points [m], base first.
    tip_position : (3,) [m]; tip_quaternion : (x, y, z, w) orientation of the tip frame.
    triangles : (M, 3, 3) surface triangles [m] (empty for a backbone-only robot).
    """

    points: np.ndarray
    tip_position: np.ndarray
    tip_quaternion: tuple
    triangles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 3)))


def planar_quaternion(heading: float) -> tuple:
    """(x, y, z, w) of a rotation by ``heading`` rad about +z (planar tangent angle)."""
    return (0.0, 0.0, math.sin(heading / 2.0), math.cos(heading / 2.0))


def arm_predictor(arm: Any, tip_force=(0.0, -0.294)) -> Callable[[np.ndarray], ShapePrediction]:
    """
    Predictor of the planar two-segment arm (``PlanarArm.solve``) under a dead load.

    Each solve starts from the previous converged shape: successive readings differ by little,
    so Newton needs fewer steps than from the straight arm (the solution is the same to the
    solver's tolerance, 1e-10 rad).
    """
    force = tuple(float(v) for v in tip_force)
    last = {'angles': None}

    def predict(pressure) -> ShapePrediction:
        p = np.asarray(pressure, dtype=float).reshape(-1, 2)
        shape = arm.solve(p[:, 0] - p[:, 1], tip_force=force, initial_angles=last['angles'])
        last['angles'] = shape.angles if shape.success else None
        xy = np.asarray(shape.points, dtype=float)
        points = np.column_stack([xy, np.zeros(len(xy))])
        x, y, heading = (float(v) for v in shape.tip)
        return ShapePrediction(points=points, tip_position=np.array([x, y, 0.0]),
                               tip_quaternion=planar_quaternion(heading))

    return predict


def rotation_vector_quaternion(rotation) -> tuple:
    """(x, y, z, w) of the rotation by the rotation vector ``rotation`` (3,) [rad]."""
    r = np.asarray(rotation, dtype=float).reshape(3)
    angle = float(np.linalg.norm(r))
    if angle < 1e-12:
        return (0.0, 0.0, 0.0, 1.0)
    axis = r / angle * math.sin(angle / 2.0)
    return (float(axis[0]), float(axis[1]), float(axis[2]), math.cos(angle / 2.0))


def timoshenko_predictor(segment: Any, points: int = 11) -> Callable[[np.ndarray],
                                                                     ShapePrediction]:
    """Predictor of the Timoshenko segment (paper 001) for 3 chamber pressures [Pa]."""
    def predict(pressure) -> ShapePrediction:
        p = np.asarray(pressure, dtype=float).reshape(3)
        backbone = np.asarray(segment.backbone(p, points=points), dtype=float)
        tip = segment.tip_pose(p, elements=points - 1)
        return ShapePrediction(points=backbone, tip_position=backbone[-1].copy(),
                               tip_quaternion=rotation_vector_quaternion(tip.rotation))

    return predict


def grid_triangles(grid: np.ndarray) -> np.ndarray:
    """Two triangles per cell of a (n, n, 3) point grid: (2 (n−1)², 3, 3)."""
    g = np.asarray(grid, dtype=float)
    a, b = g[:-1, :-1], g[1:, :-1]
    c, d = g[1:, 1:], g[:-1, 1:]
    first = np.stack([a, b, c], axis=2).reshape(-1, 3, 3)
    second = np.stack([a, c, d], axis=2).reshape(-1, 3, 3)
    return np.concatenate([first, second])


def _decimate(n: int, keep: int) -> np.ndarray:
    """At most ``keep`` indices of 0..n-1, evenly spread, first and last included."""
    return np.unique(np.round(np.linspace(0, n - 1, min(n, keep))).astype(int))


def planar_module_predictor(module: Any, edge_points: int = 25, grid: int = 10
                            ) -> Callable[[np.ndarray], ShapePrediction]:
    """
    Predictor of the planar module (paper 004) for 8 muscle pressures [Pa], warm-started.

    For display the loop keeps ``edge_points`` samples per edge and the surface a
    ``grid`` x ``grid`` subset of the model's grid (the model's own resolution is unchanged).
    """
    state = {'previous': None}

    def predict(pressure) -> ShapePrediction:
        p = np.asarray(pressure, dtype=float).reshape(4, 2)
        phi = module.bending_angles(p[:, 0] - p[:, 1])
        shape = module.solve(phi, warm_start=state['previous'])
        if not shape.success:
            state['previous'] = None
            raise ValueError(f'planar module loop closure failed: {shape.reason}')
        state['previous'] = shape
        edges = np.asarray(shape.edges, dtype=float)
        loop = edges[:, _decimate(edges.shape[1], edge_points)].reshape(-1, 3)
        surface = np.asarray(shape.surface, dtype=float)
        rows = _decimate(surface.shape[0], grid)
        cols = _decimate(surface.shape[1], grid)
        return ShapePrediction(points=loop, tip_position=np.asarray(shape.corners[2], float),
                               tip_quaternion=(0.0, 0.0, 0.0, 1.0),
                               triangles=grid_triangles(surface[np.ix_(rows, cols)]))

    return predict


def matrix_quaternion(rotation) -> tuple:
    """(x, y, z, w) of a rotation matrix (3, 3) (columns: the frame's axes)."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(np.asarray(rotation, dtype=float)).as_quat()
    return (float(x), float(y), float(z), float(w))


def extensor_arm_predictor(arm: Any, load: float = 0.0, samples: int = 21
                           ) -> Callable[[np.ndarray], ShapePrediction]:
    """Predictor of the four-muscle extensor arm (paper 003) for 4 pressures [Pa]."""
    def predict(pressure) -> ShapePrediction:
        p = np.asarray(pressure, dtype=float).reshape(4)
        points = np.asarray(arm.backbone(p, load, samples), dtype=float)
        pose = arm.pose(p, load)
        return ShapePrediction(points=points, tip_position=np.asarray(pose.tip, dtype=float),
                               tip_quaternion=matrix_quaternion(pose.rotation))

    return predict


KNOWN_MODELS = ('arm', 'timoshenko', 'planar_module', 'extensor_arm')


def predictor_for(profile: Mapping[str, Any], model: str = '',
                  tip_force=(0.0, -0.294)) -> tuple[str, int, Callable]:
    """
    ``(model name, number of chambers, predictor)`` for a profile.

    ``model`` picks a section when a profile has several; empty = the first known one.
    Raises ``ValueError`` when the profile has no model a predictor exists for.
    """
    chosen = model or next((name for name in KNOWN_MODELS if name in profile), '')
    if chosen not in KNOWN_MODELS or chosen not in profile:
        raise ValueError(f'no shape predictor for model "{model or "?"}" in this profile; '
                         f'known: {list(KNOWN_MODELS)}')
    if chosen == 'timoshenko':
        from softarm_ros.models.timoshenko import TimoshenkoSegment

        return chosen, 3, timoshenko_predictor(TimoshenkoSegment.from_dict(profile[chosen]))
    if chosen == 'extensor_arm':
        from softarm_ros.models.extensor_arm import ExtensorArm
        from softarm_ros.models.extensor_muscle import ExtensorMuscle

        arm = ExtensorArm.from_dict(profile[chosen],
                                    muscle=ExtensorMuscle.from_dict(profile['extensor']))
        return chosen, 4, extensor_arm_predictor(arm)
    if chosen == 'planar_module':
        from softarm_ros.models.planar_module import PlanarModule

        return chosen, 8, planar_module_predictor(PlanarModule.from_dict(profile[chosen]))
    from softarm_ros.models.discretized import PlanarArm

    return 'arm', 4, arm_predictor(PlanarArm.from_dict(profile['arm'],
                                                       str(profile.get('_path', 'profile'))),
                                   tip_force)
