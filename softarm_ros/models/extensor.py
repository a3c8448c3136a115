"""
Extensor McKibben muscles and the four-muscle continuum arm (paper 003, Al-Ibadi et al. 2018).

Paper 003 lost almost every coefficient of its formulas in extraction; the *forms* survive and
the text states the figures the defaults honour. Every reading is documented in
``docs/models.md`` (section "Paper 003"). Units are SI: m, Pa, N, rad, kg (payload mass).

* :class:`SigmoidLength` -- eq. 1: the muscle length as a four-parameter logistic in gauge
  pressure, L(p) = d + (a - d) / (1 + (p / c)^b), with L(0) = a = L0.
* :class:`ExtensorMuscle` -- eq. 2 (logistic parameters as polynomials in the initial length
  L0), eq. 3 (extension ratio), eq. 9-11 (extension force, Tondu-Lopez adapted, 45 kPa dead
  zone, correction factor q(p)), and the load effect of section 6.
* :class:`ExtensorArm` -- sections 7-8: bending angle of eq. 12 as a function of pressure and
  payload, bending directions 90, 210, 330 deg, resultant of eq. 13, and the backbone as a
  constant-curvature arc. Frame: base at the fixed end, z along the undeformed axis; muscle k
  bends the arm toward azimuth ``directions[k]`` about z (measured from +x).

Chamber order of the arm: ``[central, m1 (90 deg), m2 (210 deg), m3 (330 deg)]``.

The code is in two modules, one job each: :mod:`softarm_ros.models.extensor_muscle` (the
muscle and its calibration) and :mod:`softarm_ros.models.extensor_arm` (the arm); this one
names both, for the imports that predate the split.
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
