"""Shape predictors: a robot profile → a function from measured chamber pressures to a shape.

``shape_node`` publishes whatever a predictor returns, for any robot model, without knowing
the physics. A predictor is built by :func:`predictor_for` from the model section a profile
has, and maps one measured pressure vector [Pa gauge, the profile's chamber order] to a
:class:`ShapePrediction` in the robot's base frame.

* ``arm`` (paper 000): chambers ``[seg1_A, seg1_B, seg2_A, seg2_B]``, signed segment pressure
  ``P_A − P_B``, solved under the modelled dead load ``tip_force`` (base frame, N).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np


@dataclass(frozen=True)
class ShapePrediction:
    """A predicted shape in the base frame (SI units).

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
    """Predictor of the planar two-segment arm (``PlanarArm.solve``) under a dead load."""
    force = tuple(float(v) for v in tip_force)

    def predict(pressure) -> ShapePrediction:
        p = np.asarray(pressure, dtype=float).reshape(-1, 2)
        shape = arm.solve(p[:, 0] - p[:, 1], tip_force=force)
        xy = np.asarray(shape.points, dtype=float)
        points = np.column_stack([xy, np.zeros(len(xy))])
        x, y, heading = (float(v) for v in shape.tip)
        return ShapePrediction(points=points, tip_position=np.array([x, y, 0.0]),
                               tip_quaternion=planar_quaternion(heading))

    return predict


def predictor_for(profile: Mapping[str, Any], model: str = '',
                  tip_force=(0.0, -0.294)) -> tuple[str, int, Callable]:
    """``(model name, number of chambers, predictor)`` for a profile.

    ``model`` picks a section when a profile has several; empty = the first known one.
    Raises ``ValueError`` when the profile has no model a predictor exists for.
    """
    known = ['arm']
    chosen = model or next((name for name in known if name in profile), '')
    if chosen not in known or chosen not in profile:
        raise ValueError(f'no shape predictor for model "{model or "?"}" in this profile; '
                         f'known: {known}')
    from softarm_ros.sim.bench import arm_model

    return 'arm', 4, arm_predictor(arm_model(profile), tip_force)
