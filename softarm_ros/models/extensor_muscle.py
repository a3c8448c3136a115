"""
Extensor McKibben muscle of paper 003 (Al-Ibadi et al. 2018): length law, force, calibration.

Paper 003 lost almost every coefficient of its formulas in extraction; the *forms* survive and
the text states the figures the defaults honour. Every reading is documented in
``docs/models.md`` (section "Paper 003"). Units are SI: m, Pa, N, rad, kg (payload mass).

* :class:`SigmoidLength` -- eq. 1: the muscle length as a four-parameter logistic in gauge
  pressure, L(p) = d + (a - d) / (1 + (p / c)^b), with L(0) = a = L0.
* :class:`ExtensorMuscle` -- eq. 2 (logistic parameters as polynomials in the initial length
  L0), eq. 3 (extension ratio), eq. 9-11 (extension force, Tondu-Lopez adapted, 45 kPa dead
  zone, correction factor q(p)), and the load effect of section 6.
* :func:`fit_sigmoid_length` -- eq. 1 fitted to measured (pressure, length) pairs.

The four-muscle arm built from these muscles: :mod:`softarm_ros.models.extensor_arm`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
import math
from typing import Any, ClassVar, Mapping

import numpy as np
from numpy.polynomial import polynomial as P
from softarm_ros.schema import build

#: Braid angle at which pressure produces no axial force: tan^2(theta) = 2, 54.74 deg.
NEUTRAL_BRAID_ANGLE = math.atan(math.sqrt(2.0))
#: One bar [Pa]: the unit in which q(p) of eq. 10 is read (see docs/models.md).
BAR = 1.0e5


def _finite_positive(name: str, value: float) -> None:
    if not np.isfinite(value) or value <= 0.0:
        raise ValueError(f'{name} must be finite and > 0, got {value!r}')


def _pressure_array(pressure) -> np.ndarray:
    p = np.asarray(pressure, dtype=float)
    if not np.all(np.isfinite(p)):
        raise ValueError('pressure must be finite')
    return p


# --------------------------------------------------------------------------------------------
# Eq. 1: four-parameter logistic length law of one muscle
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class SigmoidLength:
    """
    Eq. 1: L(p) = d + (a - d) / (1 + (p / c)^b) for gauge pressure p >= 0.

    ``rest_length`` a [m] is L(0); ``full_length`` d [m] is the asymptote for p -> inf;
    ``half_pressure`` c [Pa] is where half the extension is reached; ``slope`` b [-] is the
    logistic (Hill) exponent. With d > a and b > 0 the law is strictly increasing in p.
    """

    rest_length: float
    full_length: float
    half_pressure: float
    slope: float

    def __post_init__(self) -> None:
        for name in ('rest_length', 'full_length', 'half_pressure', 'slope'):
            _finite_positive(name, getattr(self, name))
        if not self.full_length > self.rest_length:
            raise ValueError(f'full_length {self.full_length} must exceed rest_length '
                             f'{self.rest_length} (an extensor lengthens with pressure)')

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = 'profile') -> 'SigmoidLength':
        """Build from a mapping with the four keys (the typed loader's checks)."""
        return build(cls, data, where, 'extensor.sigmoid')

    def as_dict(self) -> dict[str, float]:
        """Return the four parameters as a plain dict (SI)."""
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}

    def length(self, pressure) -> np.ndarray:
        """Eq. 1: length [m] at gauge pressure [Pa] (any shape; negative p counts as 0)."""
        p = np.clip(_pressure_array(pressure), 0.0, None)
        ratio = (p / self.half_pressure) ** self.slope
        return self.full_length + (self.rest_length - self.full_length) / (1.0 + ratio)

    def pressure(self, length) -> np.ndarray:
        """
        Inverse of eq. 1: gauge pressure [Pa] giving ``length`` [m].

        Lengths at or below ``rest_length`` give 0; lengths at or above ``full_length`` give
        ``inf`` (the asymptote is never reached).
        """
        lengths = np.asarray(length, dtype=float)
        a, d = self.rest_length, self.full_length
        frac = np.clip((lengths - a) / (d - a), 0.0, 1.0)
        with np.errstate(divide='ignore'):
            ratio = frac / (1.0 - frac)
            return self.half_pressure * ratio ** (1.0 / self.slope)


# --------------------------------------------------------------------------------------------
# One extensor muscle: eq. 2, 3, 9-11 and section 6
# --------------------------------------------------------------------------------------------

# Eq. 2 defaults (assumptions, docs/models.md): quadratics in L0 [m] through the values chosen
# for the paper's 20, 30 and 40 cm muscles: maximum extension 42 / 50 / 54 % ("up to 50 %",
# section 2), half-extension pressure 230 / 210 / 200 kPa and slope 2.0 / 2.2 / 2.3, so that the
# length is sigmoidal over the 0-500 kPa test range and nearly flat below the 45 kPa dead zone
# (3.3 % of the stroke at 45 kPa for the 30 cm muscle).
DEFAULT_MAX_EXTENSION = (0.14, 1.8, -2.0)  # eps_max(L0) = 0.14 + 1.8 L0 - 2 L0^2
DEFAULT_HALF_PRESSURE = (300e3, -450e3, 500e3)  # Pa; c(L0)
DEFAULT_SLOPE = (1.3, 4.5, -5.0)  # b(L0)


@dataclass(frozen=True)
class ExtensorMuscle:
    """
    An extensor McKibben muscle (braid angle above 54.7 deg): length, force, load effect.

    Attributes (SI)
    ---------------
    rest_length : L0 [m], unpressurised, unloaded length (paper: 0.20, 0.30, 0.40 m).
    diameter : initial outer diameter 2 r0 [m] (paper: 0.033 m).
    braid_angle : initial braid angle theta0 [rad] between axis and strand (71.5 deg).
    dead_zone_pressure : gauge pressure [Pa] below which no extension force develops (eq. 11).
    correction_rate : k [1/Pa] of q(p) = 1 / (1 + exp(-k p)) (eq. 10 read as a logistic with
        the paper's 0.5 per bar, i.e. 5e-6 per Pa).
    max_extension, half_pressure, slope : eq. 2, ascending polynomial coefficients in L0 [m]
        of the maximum extension ratio eps_max, of c [Pa] and of b.
    sigmoid : a calibrated eq.-1 law (from ``softarm calibrate extensor``) used instead of
        eq. 2 when given; its ``rest_length`` must equal ``rest_length``.
    crossover_load : payload mass [kg] at which the length no longer depends on pressure
        (section 6, Fig. 14: "all lines intersect around 3.5 kg").
    crossover_length : muscle length [m] at the crossover; ``None`` = the length at which the
        braid reaches the neutral angle 54.7 deg, L0 cos(54.7 deg) / cos(theta0).

    """

    SECTION: ClassVar[str] = 'extensor'
    BROADCAST: ClassVar[tuple[str, ...]] = ('max_extension', 'half_pressure', 'slope')

    rest_length: float = 0.30
    diameter: float = 0.033
    braid_angle: float = math.radians(71.5)
    dead_zone_pressure: float = 45e3
    correction_rate: float = 0.5 / BAR
    max_extension: tuple[float, ...] = DEFAULT_MAX_EXTENSION
    half_pressure: tuple[float, ...] = DEFAULT_HALF_PRESSURE
    slope: tuple[float, ...] = DEFAULT_SLOPE
    sigmoid: SigmoidLength | None = None
    crossover_load: float = 3.5
    crossover_length: float | None = None

    def __post_init__(self) -> None:
        for name in ('rest_length', 'diameter', 'correction_rate', 'crossover_load'):
            _finite_positive(name, getattr(self, name))
        if not NEUTRAL_BRAID_ANGLE < self.braid_angle < math.pi / 2:
            raise ValueError(f'braid_angle {self.braid_angle!r} rad must lie between the '
                             f'neutral angle {NEUTRAL_BRAID_ANGLE:.4f} rad (54.7 deg) and pi/2 '
                             f'for an extensor muscle')
        if not np.isfinite(self.dead_zone_pressure) or self.dead_zone_pressure < 0.0:
            raise ValueError('dead_zone_pressure must be finite and >= 0')
        for name in ('max_extension', 'half_pressure', 'slope'):
            coeffs = tuple(float(c) for c in getattr(self, name))
            if not coeffs or not np.all(np.isfinite(coeffs)):
                raise ValueError(f'{name} needs at least one finite coefficient')
            object.__setattr__(self, name, coeffs)
        if self.sigmoid is not None:
            if not math.isclose(self.sigmoid.rest_length, self.rest_length, rel_tol=1e-9):
                raise ValueError(f'sigmoid.rest_length {self.sigmoid.rest_length} differs from '
                                 f'rest_length {self.rest_length}')
        else:
            self.length_law()  # validates eq. 2 at this L0 (raises ValueError if unphysical)
        if self.crossover_length is not None:
            _finite_positive('crossover_length', self.crossover_length)

    # ---- construction ------------------------------------------------------------------

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = 'profile') -> 'ExtensorMuscle':
        """Build from an ``extensor`` profile section (the typed loader's checks)."""
        return build(cls, data, where, cls.SECTION)

    @classmethod
    def from_yaml(cls, path) -> 'ExtensorMuscle':
        """Load the ``extensor`` section of a profile (path or name in ``config/``)."""
        from softarm_ros.profile import load_profile, section

        return cls.from_dict(section(load_profile(path), 'extensor'))

    def with_length(self, rest_length: float) -> 'ExtensorMuscle':
        """Return the same construction (diameter, braid, eq. 2 polynomials) at another L0 [m]."""
        return replace(self, rest_length=float(rest_length), sigmoid=None)

    # ---- eq. 1-3: length ---------------------------------------------------------------

    def length_law(self) -> SigmoidLength:
        """Eq. 2: the eq.-1 logistic of this muscle (the calibrated one if set)."""
        if self.sigmoid is not None:
            return self.sigmoid
        L0 = self.rest_length
        eps_max = float(P.polyval(L0, self.max_extension))
        half = float(P.polyval(L0, self.half_pressure))
        slope = float(P.polyval(L0, self.slope))
        if eps_max <= 0.0 or half <= 0.0 or slope <= 0.0:
            raise ValueError(f'eq. 2 polynomials give unphysical parameters at L0 = {L0} m: '
                             f'eps_max={eps_max:.4g}, c={half:.4g} Pa, b={slope:.4g}')
        return SigmoidLength(L0, L0 * (1.0 + eps_max), half, slope)

    def free_length(self, pressure) -> np.ndarray:
        """Eq. 1-2: unloaded length [m] at gauge pressure [Pa] (any shape)."""
        return self.length_law().length(pressure)

    def extension_ratio(self, length) -> np.ndarray:
        """Eq. 3: eps = (L - L0) / L0 (dimensionless, positive when extended)."""
        return (np.asarray(length, dtype=float) - self.rest_length) / self.rest_length

    # ---- eq. 9-11: force ---------------------------------------------------------------

    @property
    def radius(self) -> float:
        """Return initial radius r0 [m]."""
        return 0.5 * self.diameter

    @property
    def force_alpha(self) -> float:
        """Eq. 9: alpha = 3 / tan^2(theta0) (Tondu-Lopez a)."""
        return 3.0 / math.tan(self.braid_angle) ** 2

    @property
    def force_beta(self) -> float:
        """Eq. 9: beta = 1 / sin^2(theta0) (Tondu-Lopez b)."""
        return 1.0 / math.sin(self.braid_angle) ** 2

    def correction_factor(self, pressure) -> np.ndarray:
        """Eq. 10: q(p) = 1 / (1 + exp(-k p)), rising from 1/2 towards 1 (perfect cylinder)."""
        p = np.clip(_pressure_array(pressure), 0.0, None)
        return 1.0 / (1.0 + np.exp(-self.correction_rate * p))

    def force(self, pressure, extension_ratio) -> np.ndarray:
        """
        Eq. 11: extension (pushing) force [N] at gauge pressure [Pa] and extension ratio eps.

        f = 0 for p <= p_dz;  f = pi r0^2 (p - p_dz) [beta - alpha (1 + q(p) eps)^2] above,
        the Tondu-Lopez law F = pi r0^2 p [a (1 - k kappa)^2 - b] with the contraction ratio
        kappa = -eps, the sign turned so that a pushing force is positive, the pressure
        shifted by the dead zone and k = q(p). Negative values mean the muscle pulls (it is
        stretched beyond its free extension). Inputs broadcast.
        """
        p = _pressure_array(pressure)
        eps = np.asarray(extension_ratio, dtype=float)
        q = self.correction_factor(p)
        bracket = self.force_beta - self.force_alpha * (1.0 + q * eps) ** 2
        active = np.clip(p - self.dead_zone_pressure, 0.0, None)
        return math.pi * self.radius ** 2 * active * bracket

    def blocked_force(self, pressure) -> np.ndarray:
        """Eq. 11 at eps = 0 (muscle held at L0) [N]."""
        return self.force(pressure, 0.0)

    # ---- section 6: load ---------------------------------------------------------------

    @property
    def neutral_length(self) -> float:
        """
        Length [m] at which the braid reaches 54.7 deg: L0 cos(54.7 deg) / cos(theta0).

        From eq. 7 with constant strand length b: L = b cos(theta).
        """
        return self.rest_length * math.cos(NEUTRAL_BRAID_ANGLE) / math.cos(self.braid_angle)

    def loaded_length(self, pressure, load) -> np.ndarray:
        """
        Section 6: length [m] at gauge pressure [Pa] carrying a hanging mass ``load`` [kg].

        Model (docs/models.md): for every pressure the length is linear in the load and all
        lines pass through (crossover_load, crossover_length), Fig. 14:
        L(p, w) = L(p) + (L* - L(p)) w / w*. Below w* a load lengthens the muscle, more at low
        pressure; above w* raising the pressure shortens it (the muscle acts as a contractor,
        Fig. 15). Inputs broadcast; ``load`` must be >= 0.
        """
        w = np.asarray(load, dtype=float)
        if np.any(~np.isfinite(w)) or np.any(w < 0.0):
            raise ValueError('load must be finite and >= 0 kg')
        free = self.free_length(pressure)
        cross = self.neutral_length if self.crossover_length is None else self.crossover_length
        return free + (cross - free) * w / self.crossover_load

    def as_dict(self) -> dict[str, Any]:
        """Parameters as plain YAML-ready values (SI)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, SigmoidLength):
                value = value.as_dict()
            elif isinstance(value, tuple):
                value = [float(v) for v in value]
            out[f.name] = value
        return out


# --------------------------------------------------------------------------------------------
# Calibration of eq. 1 from measured (pressure, length) pairs
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class SigmoidFit:
    """
    Result of :func:`fit_sigmoid_length`.

    The law, its 1-sigma parameter errors (same keys as :meth:`SigmoidLength.as_dict`), RMS
    residual [m], ``success`` and ``reason``.
    """

    law: SigmoidLength | None
    stderr: dict[str, float]
    rms: float
    success: bool
    reason: str


def fit_sigmoid_length(pressure, length, rest_length: float | None = None) -> SigmoidFit:
    """
    Fit eq. 1 to measured gauge pressures [Pa] and lengths [m] (1-D, same size, >= 5).

    ``rest_length`` fixes a = L0 when the unpressurised length is known; otherwise it is
    fitted. Uses ``scipy.optimize.curve_fit`` (trust-region reflective, bounded). Does not
    raise on non-convergence: ``success`` is False and ``reason`` says why.
    """
    from scipy.optimize import curve_fit

    p = np.asarray(pressure, dtype=float).reshape(-1)
    L = np.asarray(length, dtype=float).reshape(-1)
    if p.shape != L.shape:
        raise ValueError(f'pressure and length need the same size, got {p.size} and {L.size}')
    if p.size < 5:
        raise ValueError(f'need at least 5 (pressure, length) pairs, got {p.size}')
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(L))):
        raise ValueError('pressure and length must be finite')
    if np.any(p < 0.0) or np.any(L <= 0.0):
        raise ValueError('pressures must be >= 0 Pa (gauge) and lengths > 0 m')
    if np.ptp(p) <= 0.0:
        raise ValueError('pressures must not all be equal')
    a0 = float(L[np.argmin(p)]) if rest_length is None else float(rest_length)
    d0 = max(float(L.max()), a0 * 1.01) + 0.05 * max(float(np.ptp(L)), 1e-3)
    mid = a0 + 0.5 * (d0 - a0)
    c0 = float(np.interp(mid, np.sort(L), p[np.argsort(L)])) or float(np.median(p))
    c0 = max(c0, 1e3)

    def law(pp, *params):
        a = rest_length if rest_length is not None else params[0]
        d, c, b = params[-3:]
        return d + (a - d) / (1.0 + (np.clip(pp, 0.0, None) / c) ** b)

    guess = ([a0] if rest_length is None else []) + [d0, c0, 3.0]
    lower = ([0.0] if rest_length is None else []) + [0.0, 1.0, 0.2]
    upper = ([np.inf] if rest_length is None else []) + [np.inf, 1e8, 20.0]
    try:
        params, cov = curve_fit(law, p, L, p0=guess, bounds=(lower, upper), maxfev=20000)
    except (RuntimeError, ValueError) as exc:
        return SigmoidFit(None, {}, float('nan'), False, str(exc))
    values = ([] if rest_length is None else [float(rest_length)]) + [float(v) for v in params]
    errors = np.sqrt(np.clip(np.diag(cov), 0.0, None)) if np.all(np.isfinite(cov)) else \
        np.full(len(params), np.nan)
    errors = ([] if rest_length is None else [0.0]) + [float(e) for e in errors]
    names = ('rest_length', 'full_length', 'half_pressure', 'slope')
    try:
        fitted = SigmoidLength(*values)
    except ValueError as exc:
        return SigmoidFit(None, {}, float('nan'), False, f'fit is unphysical: {exc}')
    rms = float(np.sqrt(np.mean((fitted.length(p) - L) ** 2)))
    return SigmoidFit(fitted, dict(zip(names, errors, strict=True)), rms, True, 'converged')
