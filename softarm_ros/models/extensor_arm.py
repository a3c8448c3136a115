"""
The four-muscle extensor continuum arm of paper 003 (Al-Ibadi et al. 2018), sections 7-8.

:class:`ExtensorArm`: bending angle of eq. 12 as a function of pressure and payload, bending
directions 90, 210, 330 deg, resultant of eq. 13, and the backbone as a constant-curvature arc.
Frame: base at the fixed end, z along the undeformed axis; muscle k bends the arm toward
azimuth ``directions[k]`` about z (measured from +x). Chamber order of the arm: ``[central,
m1 (90 deg), m2 (210 deg), m3 (330 deg)]``. Its muscles: :mod:`softarm_ros.models.
extensor_muscle`. Units are SI: m, Pa, N, rad, kg (payload mass); readings of the garbled
formulas in ``docs/models.md`` (section "Paper 003").
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, ClassVar, Mapping

import numpy as np
from numpy.polynomial import polynomial as P
from softarm_ros.models.extensor_muscle import _finite_positive, _pressure_array, ExtensorMuscle
from softarm_ros.schema import build


def _default_directions() -> tuple[float, float, float]:
    return tuple(math.radians(a) for a in (90.0, 210.0, 330.0))


@dataclass(frozen=True)
class ArmPose:
    """
    Forward kinematics of the extensor arm for one pressure set.

    ``bending`` [rad] is the tip tangent angle from +z (the arc's total turning, eq. 13
    magnitude); ``direction`` [rad] is the azimuth about z toward which it bends (eq. 13
    angle); ``length`` [m] is the backbone arc length; ``tip`` (3,) [m] the tip position and
    ``rotation`` (3, 3) the tip frame (columns: x, y, z axes in the base frame).
    """

    bending: float
    direction: float
    length: float
    tip: np.ndarray
    rotation: np.ndarray


@dataclass(frozen=True)
class ExtensorArm:
    """
    Four extensor muscles in parallel (section 7): one central, three at 120 deg.

    Attributes (SI; payload as mass in kg)
    --------------------------------------
    muscle : the (identical) 30 cm muscles.
    muscle_offset : distance [m] of the outer muscles from the central one (paper: 0.03 m).
    directions : bending azimuths [rad] of muscles 1, 2, 3 (paper: 90, 210, 330 deg).
    onset_pressure : the arm starts to bend when a muscle reaches this gauge pressure [Pa]
        (paper: 80 kPa).
    saturation_pressure : the bending angle is constant (delta_max) above this [Pa] (520 kPa).
    bending_max, bending_half_pressure, bending_slope, bending_asymmetry : eq. 12 parameters
        as ascending polynomials in the payload w [kg]: amplitude A(w) [rad], c(w) [Pa], d(w),
        e(w) of delta = A (1 - [1 + (x / c)^d]^-e), x = clip(p, onset, saturation) - onset.
    max_load : payload range [kg] in which eq. 12 holds (the paper tests 0-0.5 kg).

    """

    SECTION: ClassVar[str] = 'extensor_arm'
    BROADCAST: ClassVar[tuple[str, ...]] = ('bending_max', 'bending_half_pressure',
                                            'bending_slope', 'bending_asymmetry')

    muscle: ExtensorMuscle = field(default_factory=ExtensorMuscle)
    muscle_offset: float = 0.03
    directions: tuple[float, float, float] = field(default_factory=_default_directions)
    onset_pressure: float = 80e3
    saturation_pressure: float = 520e3
    # Unloaded: A = 52.0 deg, c = 200 kPa, d = 2.5, e = 1 -> 45.0 deg at 500 kPa; a payload
    # lowers the amplitude (to 55 % at 0.5 kg) and stiffens the response (Table 2, Fig. 20).
    bending_max: tuple[float, ...] = (math.radians(52.0), -math.radians(46.8))
    bending_half_pressure: tuple[float, ...] = (200e3, 120e3)
    bending_slope: tuple[float, ...] = (2.5,)
    bending_asymmetry: tuple[float, ...] = (1.0,)
    max_load: float = 0.5
    _tip_constants: tuple = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        _finite_positive('muscle_offset', self.muscle_offset)
        if len(self.directions) != 3:
            raise ValueError('directions needs three azimuths (muscles 1, 2, 3)')
        object.__setattr__(self, 'directions', tuple(float(a) for a in self.directions))
        if not 0.0 <= self.onset_pressure < self.saturation_pressure:
            raise ValueError('need 0 <= onset_pressure < saturation_pressure')
        if not np.isfinite(self.max_load) or self.max_load < 0.0:
            raise ValueError('max_load must be finite and >= 0')
        for name in ('bending_max', 'bending_half_pressure', 'bending_slope',
                     'bending_asymmetry'):
            coeffs = tuple(float(c) for c in getattr(self, name))
            if not coeffs or not np.all(np.isfinite(coeffs)):
                raise ValueError(f'{name} needs at least one finite coefficient')
            object.__setattr__(self, name, coeffs)
        for w in (0.0, self.max_load):
            self._bending_params(w)  # validates positivity over the load range

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], muscle: ExtensorMuscle | None = None,
                  where: str = 'profile') -> 'ExtensorArm':
        """
        Build from an ``extensor_arm`` section.

        ``directions`` may be given in degrees as ``directions_deg``; ``muscle`` (from the
        ``extensor`` section) defaults to the 30 cm muscle.
        """
        data = dict(data)
        if 'directions_deg' in data:
            if 'directions' in data:
                raise ValueError('give directions or directions_deg, not both')
            data['directions'] = [math.radians(float(a)) for a in data.pop('directions_deg')]
        if 'muscle' in data:
            raise ValueError('the arm muscle comes from the "extensor" section')
        return build(cls, data, where, cls.SECTION, given={'muscle': muscle or ExtensorMuscle()})

    @classmethod
    def from_yaml(cls, path) -> 'ExtensorArm':
        """Load sections ``extensor`` (the muscle) and ``extensor_arm`` of a profile."""
        from softarm_ros.profile import load_profile, section

        profile = load_profile(path)
        return cls.from_dict(section(profile, 'extensor_arm'),
                             muscle=ExtensorMuscle.from_dict(section(profile, 'extensor')))

    # ---- eq. 12 ------------------------------------------------------------------------

    def _bending_params(self, load: float) -> tuple[float, float, float, float]:
        if not np.isfinite(load) or not 0.0 <= load <= self.max_load + 1e-12:
            raise ValueError(f'load {load!r} kg outside the range of eq. 12 '
                             f'(0..{self.max_load} kg)')
        values = tuple(float(P.polyval(load, c)) for c in (
            self.bending_max, self.bending_half_pressure, self.bending_slope,
            self.bending_asymmetry))
        if min(values) <= 0.0:
            raise ValueError(f'eq. 12 polynomials give non-positive parameters at load {load} '
                             f'kg: {values}')
        return values

    def bending_angle(self, pressure, load: float = 0.0) -> np.ndarray:
        """
        Eq. 12: bending angle [rad] caused by one outer muscle at gauge pressure [Pa].

        Zero up to ``onset_pressure``, rising sigmoidally, constant above
        ``saturation_pressure``. ``load`` is the payload mass [kg] at the tip.
        """
        amplitude, half, slope, asym = self._bending_params(float(load))
        p = _pressure_array(pressure)
        x = np.clip(p, self.onset_pressure, self.saturation_pressure) - self.onset_pressure
        return amplitude * (1.0 - (1.0 + (x / half) ** slope) ** (-asym))

    def max_bending(self, load: float = 0.0) -> float:
        """delta_max(w) [rad]: the bending at saturation (Table 2)."""
        return float(self.bending_angle(self.saturation_pressure, load))

    # ---- eq. 13 ------------------------------------------------------------------------

    def _pressures(self, pressures) -> np.ndarray:
        p = np.asarray(pressures, dtype=float).reshape(-1)
        if p.shape != (4,):
            raise ValueError(f'expected 4 pressures [central, m1, m2, m3] in Pa, got {p.size}')
        if not np.all(np.isfinite(p)):
            raise ValueError('pressures must be finite')
        return p

    def bending_vector(self, pressures, load: float = 0.0) -> np.ndarray:
        """Eq. 13: sum of delta_k (cos phi_k, sin phi_k) over muscles 1-3 [rad], shape (2,)."""
        p = self._pressures(pressures)
        deltas = self.bending_angle(p[1:], load)
        phi = np.asarray(self.directions)
        return np.array([deltas @ np.cos(phi), deltas @ np.sin(phi)])

    def resultant_bending(self, pressures, load: float = 0.0) -> tuple[float, float]:
        """
        Eq. 13: (bending angle delta [rad], direction theta [rad] in (-pi, pi]).

        The direction of a straight arm (delta = 0) is reported as 0.
        """
        vx, vy = self.bending_vector(pressures, load)
        delta = math.hypot(vx, vy)
        return delta, (math.atan2(vy, vx) if delta > 1e-12 else 0.0)

    # ---- constant-curvature backbone ---------------------------------------------------

    def backbone_length(self, pressures, load: float = 0.0) -> float:
        """
        Return the arc length [m]: the mean of the four muscles' lengths.

        Arc length [m]: mean of the four muscles' lengths, each carrying a quarter of the payload
        (least-squares compromise of equally stiff muscles on one arc, whose outer lengths average
        to the axis length).
        """
        p = self._pressures(pressures)
        return float(np.mean(self.muscle.loaded_length(p, 0.25 * float(load))))

    def pose(self, pressures, load: float = 0.0) -> ArmPose:
        """Tip position and frame of the constant-curvature arc (base frame, z along axis)."""
        delta, theta = self.resultant_bending(pressures, load)
        length = self.backbone_length(pressures, load)
        points, frames = _arc(length, delta, theta, np.array([1.0]))
        return ArmPose(delta, theta, length, points[-1], frames[-1])

    def tip_position(self, pressures, load: float = 0.0) -> tuple[float, float, float]:
        """
        ``pose(pressures, load).tip`` as three floats [m], on plain floats.

        The same equations as :meth:`pose` (eq. 12, 13, section 6 and the arc), without the
        numpy arrays: about 30 times faster, for the inner loop of the tip IK
        (test/test_ik3d.py checks it against :meth:`pose`).
        """
        try:
            central, p1, p2, p3 = (float(v) for v in pressures)
        except (TypeError, ValueError):
            raise ValueError(f'expected 4 pressures [central, m1, m2, m3] in Pa, '
                             f'got {pressures!r}') from None
        if not all(math.isfinite(v) for v in (central, p1, p2, p3)):
            raise ValueError('pressures must be finite')
        key = float(load)
        cached = self._tip_constants
        if cached is None or cached[0] != key:
            amplitude, half, slope, asym = self._bending_params(key)
            law = self.muscle.length_law()
            cross = self.muscle.neutral_length if self.muscle.crossover_length is None \
                else self.muscle.crossover_length
            share = 0.25 * key / self.muscle.crossover_load  # each muscle's part of the load
            cached = (key, amplitude, half, slope, asym, law.rest_length, law.full_length,
                      law.half_pressure, law.slope, cross, share,
                      tuple(math.cos(a) for a in self.directions),
                      tuple(math.sin(a) for a in self.directions))
            object.__setattr__(self, '_tip_constants', cached)
        (_, amplitude, half, slope, asym, rest, full, c, b, cross, share, cosines,
         sines) = cached
        onset, saturation = self.onset_pressure, self.saturation_pressure
        vx = vy = 0.0
        for p, cs, sn in zip((p1, p2, p3), cosines, sines, strict=True):
            x = min(max(p, onset), saturation) - onset
            delta = amplitude * (1.0 - (1.0 + (x / half) ** slope) ** (-asym))
            vx += delta * cs
            vy += delta * sn
        length = 0.0
        for p in (central, p1, p2, p3):
            free = full + (rest - full) / (1.0 + (max(p, 0.0) / c) ** b)
            length += free + (cross - free) * share
        length *= 0.25
        delta = math.hypot(vx, vy)
        theta = math.atan2(vy, vx) if delta > 1e-12 else 0.0
        sinc = math.sin(delta) / delta if delta != 0.0 else 1.0
        versine = (1.0 - math.cos(delta)) / delta if abs(delta) > 1e-6 else 0.5 * delta
        radial = length * versine
        return radial * math.cos(theta), radial * math.sin(theta), length * sinc

    def tip_jacobian(self, pressures, load: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """
        ``(tip (3,) [m], d tip / d pressures (3, 4) [m/Pa])`` of :meth:`tip_position`.

        Analytic: the tip is ``[L g(delta) vx, L g(delta) vy, L sinc(delta)]`` with the bending
        vector (vx, vy) of eq. 13, delta = |(vx, vy)|, g = (1 - cos delta) / delta^2 and L the
        backbone length; chain rule through eq. 12 (zero derivative outside
        onset..saturation) and the length law. One-sided at the kinks of eq. 12's clip (the
        derivative of the side above onset / below saturation is 0 there).
        """
        p = np.asarray(pressures, dtype=float).reshape(-1)
        tip = np.array(self.tip_position(p, load))  # validates and fills the constants
        (_, amplitude, half, slope, asym, rest, full, c, b, cross, share, cosines,
         sines) = self._tip_constants
        onset, saturation = self.onset_pressure, self.saturation_pressure
        vx = vy = 0.0
        dv = np.zeros((2, 4))
        for k in range(3):
            pk = float(p[k + 1])
            x = min(max(pk, onset), saturation) - onset
            ratio = (x / half) ** slope
            delta_k = amplitude * (1.0 - (1.0 + ratio) ** (-asym))
            vx += delta_k * cosines[k]
            vy += delta_k * sines[k]
            if onset < pk < saturation and x > 0.0:
                d_delta = (amplitude * asym * (1.0 + ratio) ** (-asym - 1.0) * slope
                           * ratio / x)
                dv[0, k + 1] = d_delta * cosines[k]
                dv[1, k + 1] = d_delta * sines[k]
        length = 0.0
        dlength = np.zeros(4)
        for i in range(4):
            pi = max(float(p[i]), 0.0)
            ratio = (pi / c) ** b
            free = full + (rest - full) / (1.0 + ratio)
            length += free + (cross - free) * share
            if pi > 0.0:
                d_free = (full - rest) * b * ratio / (pi * (1.0 + ratio) ** 2)
                dlength[i] = 0.25 * d_free * (1.0 - share)
        length *= 0.25
        delta = math.hypot(vx, vy)
        if delta > 1e-4:
            g = (1.0 - math.cos(delta)) / delta ** 2
            dg = (delta * math.sin(delta) - 2.0 * (1.0 - math.cos(delta))) / delta ** 3
            sinc = math.sin(delta) / delta
            dsinc = (delta * math.cos(delta) - math.sin(delta)) / delta ** 2
        else:  # series: g = 1/2 - d^2/24, sinc = 1 - d^2/6
            g, dg = 0.5 - delta ** 2 / 24.0, -delta / 12.0
            sinc, dsinc = 1.0 - delta ** 2 / 6.0, -delta / 3.0
        # d delta / d v = v / delta; dg and dsinc are odd in delta, so dg / delta stays finite.
        dg_over = dg / delta if delta > 1e-4 else -1.0 / 12.0
        dsinc_over = dsinc / delta if delta > 1e-4 else -1.0 / 3.0
        # d tip / d (vx, vy, L)
        inner = np.array([
            [length * (g + dg_over * vx * vx), length * dg_over * vx * vy, g * vx],
            [length * dg_over * vx * vy, length * (g + dg_over * vy * vy), g * vy],
            [length * dsinc_over * vx, length * dsinc_over * vy, sinc]])
        return tip, inner @ np.vstack([dv, dlength])

    def backbone(self, pressures, load: float = 0.0, samples: int = 21) -> np.ndarray:
        """Backbone points [m], shape (samples, 3), base (origin) first, tip last."""
        return self.backbone_frames(pressures, load, samples)[0]

    def backbone_frames(self, pressures, load: float = 0.0,
                        samples: int = 21) -> tuple[np.ndarray, np.ndarray]:
        """Backbone points (K, 3) [m] and frames (K, 3, 3) (columns x, y, z; z tangent)."""
        if int(samples) < 2:
            raise ValueError(f'samples must be >= 2, got {samples}')
        delta, theta = self.resultant_bending(pressures, load)
        length = self.backbone_length(pressures, load)
        return _arc(length, delta, theta, np.linspace(0.0, 1.0, int(samples)))


def _arc(length: float, delta: float, theta: float,
         fractions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """
    Constant-curvature arc of ``length`` turning by ``delta`` toward azimuth ``theta``.

    At arc fraction u the tangent has turned by phi = delta u; the point lies at radial
    distance length (1 - cos phi) / delta and height length sin(phi) / delta (limits u length
    and 0 for a straight arc). The frame is the base frame rotated by phi about the axis
    n = (-sin theta, cos theta, 0). Returns points (K, 3) and frames (K, 3, 3).
    """
    phi = delta * fractions
    s = length * fractions
    # sin(phi)/phi and (1 - cos(phi))/phi, both well-behaved at phi -> 0.
    sinc = np.sinc(phi / math.pi)
    versine = np.where(np.abs(phi) > 1e-6, (1.0 - np.cos(phi)) / np.where(phi == 0, 1, phi),
                       0.5 * phi)
    radial = s * versine
    ct, st = math.cos(theta), math.sin(theta)
    points = np.stack([radial * ct, radial * st, s * sinc], axis=-1)
    # Rodrigues rotation about n by phi, vectorised over samples.
    n = np.array([-st, ct, 0.0])
    cross = np.array([[0.0, -n[2], n[1]], [n[2], 0.0, -n[0]], [-n[1], n[0], 0.0]])
    c, sn = np.cos(phi)[:, None, None], np.sin(phi)[:, None, None]
    frames = c * np.eye(3) + sn * cross + (1.0 - c) * np.outer(n, n)
    return points, frames
