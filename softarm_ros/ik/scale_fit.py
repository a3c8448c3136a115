"""
Online fit of the planar arm model's stiffness and dead-load scales from settled tips (issue 16).

The closed loop (:mod:`softarm_ros.control.tip_correction`) removes a model error by integral
action, goal after goal, from zero each time. On the demo arm made 15 % stiffer with a 20 %
heavier dead load the far goals need 38-52 mm of correction, where the true tip's response to
the correction is rotated and scaled against the model's (``d true tip / d correction`` has
eigenvalues 0.32-0.86, or 0.48 +- 0.29j), and those goals took 2.9-5 s in lockstep. A robot
whose model is wrong by a stiffness and a load is better served by learning them: each time a
goal has settled, the pressures in force and the measured tip become a sample, and the two
scales that make the model's forward kinematics meet every sample are fitted by least squares.
The IK then solves with the fitted model, so the next goals start where the true arm is and the
integral only trims (lockstep: every goal within 0.5 mm in 1.93 s at most, seeds 0-3;
docs/models.md "Closed-loop tip control").

What is fitted: ``E -> stiffness * E`` for every segment and the dead load ``F -> load * F``
(two numbers from two tip coordinates per sample; a weak prior, ``prior_weight`` [m per unit of
scale], keeps the fit of one sample, where the two trade off, near the model). A base offset,
or any error outside that family, is left to the integral. Pure numpy/scipy, no ROS.

Units: Pa, m, N; the scales are dimensionless.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import least_squares

#: the scales a fit may reach: a model off by more than this is a profile to fix, not to learn
STIFFNESS_BOUNDS = (0.5, 2.0)
LOAD_BOUNDS = (0.0, 3.0)
#: m of tip misfit that a scale 1.0 away from the model's costs (the prior's weight)
PRIOR_WEIGHT = 0.01
#: settled goals a fit keeps, the newest (a drifting robot: the old ones age out)
MAX_SAMPLES = 20


@dataclass(frozen=True)
class ScaleFit:
    """
    A fit's result.

    stiffness, load: the scales (true / model's); residual [m]: the largest tip misfit left at a
    sample; samples: how many were fitted; evaluations: forward-model batches it took.
    """

    stiffness: float = 1.0
    load: float = 1.0
    residual: float = 0.0
    samples: int = 0
    evaluations: int = 0


def scaled_arm(arm, stiffness: float):
    """Return ``arm`` (a PlanarArm) with every segment's Young's modulus times ``stiffness``."""
    if stiffness == 1.0:
        return arm
    return replace(arm, segments=tuple(replace(s, youngs_modulus=s.youngs_modulus * stiffness)
                                       for s in arm.segments))


def fit_arm_scales(arm, tip_force, samples, start: ScaleFit | None = None,
                   prior_weight: float = PRIOR_WEIGHT) -> ScaleFit:
    """
    Fit the stiffness and load scales that make ``arm`` meet the samples.

    arm: the model (PlanarArm); tip_force: its dead load (Fx, Fy) [N] in the base frame;
    samples: (signed segment pressures (S,) [Pa], measured tip (2,) [m]) pairs, each taken with
    the arm at rest; start: the last fit (warm start). No samples: the model's scales, 1 and 1.
    """
    if not len(samples):
        return ScaleFit()
    pressures = np.array([np.asarray(p, dtype=float) for p, _ in samples]).reshape(
        len(samples), -1)
    tips = np.array([np.asarray(t, dtype=float)[:2] for _, t in samples]).reshape(-1, 2)
    if not (np.all(np.isfinite(pressures)) and np.all(np.isfinite(tips))):
        raise ValueError('samples must be finite')
    force = np.asarray(tip_force, dtype=float)
    prior = float(prior_weight)

    def misfit(theta: np.ndarray) -> np.ndarray:
        shapes = scaled_arm(arm, float(theta[0])).solve_many(pressures, theta[1] * force)
        model_tips = np.asarray(shapes.tip)[:, :2]
        return np.concatenate([(model_tips - tips).ravel(), prior * (theta - 1.0)])

    first = np.clip([start.stiffness if start else 1.0, start.load if start else 1.0],
                    [STIFFNESS_BOUNDS[0], LOAD_BOUNDS[0]], [STIFFNESS_BOUNDS[1], LOAD_BOUNDS[1]])
    fit = least_squares(misfit, first, bounds=([STIFFNESS_BOUNDS[0], LOAD_BOUNDS[0]],
                                               [STIFFNESS_BOUNDS[1], LOAD_BOUNDS[1]]),
                        x_scale=[0.1, 0.1], diff_step=1e-4)
    left = fit.fun[:-2].reshape(-1, 2)
    return ScaleFit(float(fit.x[0]), float(fit.x[1]),
                    float(np.linalg.norm(left, axis=1).max()), len(samples), int(fit.nfev))
