"""
Extensor McKibben muscles and the four-muscle continuum arm (paper 003, Al-Ibadi et al. 2018).

The code is in two modules, one job each: :mod:`softarm_ros.models.extensor_muscle` (eq. 1-11:
the muscle's length law and force, and their calibration) and
:mod:`softarm_ros.models.extensor_arm` (sections 7-8: the arm, chambers ``[central, m1 (90 deg),
m2 (210 deg), m3 (330 deg)]``). This one names both, for the imports that predate the split.
Readings of the garbled formulas: ``docs/models.md`` (section "Paper 003").
"""

from softarm_ros.models.extensor_arm import ArmPose, ExtensorArm
from softarm_ros.models.extensor_muscle import (
    BAR,
    DEFAULT_HALF_PRESSURE,
    DEFAULT_MAX_EXTENSION,
    DEFAULT_SLOPE,
    ExtensorMuscle,
    fit_sigmoid_length,
    NEUTRAL_BRAID_ANGLE,
    SigmoidFit,
    SigmoidLength,
)

__all__ = ['ArmPose', 'BAR', 'DEFAULT_HALF_PRESSURE', 'DEFAULT_MAX_EXTENSION', 'DEFAULT_SLOPE',
           'ExtensorArm', 'ExtensorMuscle', 'fit_sigmoid_length', 'NEUTRAL_BRAID_ANGLE',
           'SigmoidFit', 'SigmoidLength']
