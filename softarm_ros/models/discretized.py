"""Discretized planar pneumatic continuum arm of paper 000 (Skorina & Onal).

Frames and units (DESIGN.md): base frame at the clamp, the undeformed arm along +x, bending in
the x-y plane; a positive signed pressure inflates chamber A and bends toward +y; heading is the
tangent angle from +x [rad]. Lengths [m], forces [N], pressures [Pa], moments [N m].

Each segment is cut into ``subsegments`` constant-curvature arcs of equal length; stiff
interface sections between segments are straight rigid links (the limit of the paper's
"Young's modulus much higher than the bending segments"). The unknowns are the bending angles
``theta`` of the flexible arcs, base first.

Two solvers:

* ``method='exact'``: static equilibrium of the discretized beam. For every arc ``k``,
  ``E I theta_k / l_k = M_p,k + ((r_tip - c_k) x F)_z`` where ``M_p,k`` is the pressure moment
  of eq. 3, ``c_k`` the midpoint of arc ``k`` on the deformed backbone and ``F`` the dead tip
  load in the base frame. Solved by Newton's method with the analytic (semiseparable)
  Jacobian, batched over pressure vectors, with a backtracking line search; rows where it
  stalls are solved again by continuation in the load. ``tip_jacobian`` gives d tip / d p by
  the implicit function theorem.
* ``method='paper'``: Algorithm 1 (normal-force moments by eqs. 1-2, tangential moment arm by
  the reversed kinematics) inside the global-to-tip force conversion loop of Algorithm 2.

See docs/models.md (paper 000) for the readings of unclear passages.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence, Union

import numpy as np
from scipy.linalg.blas import dtrsv as _dtrsv
from scipy.linalg.lapack import dgesv as _dgesv

PSI = 6894.757293168  # Pa per psi

# Paper 000, Sec. III-B: the chamber cross-section grows from 65 mm^2 at 0 psi to 125 mm^2 at
# 9 psi; the paper's lookup table is only given by these end points, so it interpolates
# linearly between them and holds the end values outside.
PAPER_AREA_PRESSURES = (0.0, 9.0 * PSI)  # Pa
PAPER_AREA_VALUES = (65e-6, 125e-6)  # m^2

# Below this |angle| [rad] arc derivatives use their Taylor series (difference quotients lose
# about eps/angle relative accuracy above it: 2e-11 at the threshold).
_SMALL_ANGLE = 1e-5
# Batches at least this large use the O(n) structured linear solve instead of dense LAPACK.
_STRUCTURED_MIN_BATCH = 8
# Batches without any load are evaluated by blocks of this many rows (work arrays reused).
_BLOCK_ROWS = 128
# Arrays at least this large take cos(a/4) from sin(a/4) (one sqrt) instead of np.cos.
_SQRT_COS_MIN_SIZE = 4096
# Per-row arrays of an equilibrium state of PlanarArm._equilibrium that depend on theta (the
# state also refers to the solve's constant 'fabs' and 'u').
_ROW_STATE_KEYS = ('rho', 'theta', 'abs_min', 'w2c', 'turn', 'inv', 'second', 'chord', 'link',
                   'ends', 'lever')
_FRESH: dict = {}  # "no arrays to overwrite" for PlanarArm._equilibrium (never filled)


# --------------------------------------------------------------------------- chamber area


@dataclass(frozen=True)
class ChamberAreaTable:
    """Chamber cross-section as a function of gauge pressure: linear lookup, clamped.

    pressures: increasing gauge pressures [Pa]; areas: cross-sections there [m^2].
    Calling it with a pressure [Pa] (scalar or array) returns the area [m^2] at ``|p|``.
    """

    pressures: tuple = PAPER_AREA_PRESSURES
    areas: tuple = PAPER_AREA_VALUES

    def __post_init__(self):
        p = np.asarray(self.pressures, dtype=float)
        a = np.asarray(self.areas, dtype=float)
        if p.ndim != 1 or p.shape != a.shape or p.size < 1:
            raise ValueError('chamber area table: pressures and areas must be 1-D, same length')
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(a))):
            raise ValueError('chamber area table: values must be finite')
        if np.any(np.diff(p) <= 0):
            raise ValueError('chamber area table: pressures must be strictly increasing')
        if np.any(a <= 0):
            raise ValueError('chamber area table: areas must be positive')
        object.__setattr__(self, 'pressures', tuple(float(v) for v in p))
        object.__setattr__(self, 'areas', tuple(float(v) for v in a))
        object.__setattr__(self, '_p', p)  # arrays for np.interp (not fields)
        object.__setattr__(self, '_a', a)
        object.__setattr__(self, '_slopes', np.diff(a) / np.diff(p))

    def __call__(self, pressure):
        return np.interp(np.abs(pressure), self._p, self._a)

    def derivative(self, pressure):
        """d area / d |pressure| [m^2/Pa] (zero where clamped)."""
        p = np.abs(np.asarray(pressure, dtype=float))
        if self._slopes.size == 0:
            return np.zeros_like(p)
        idx = np.searchsorted(self._p, p, side='right') - 1
        inside = (idx >= 0) & (idx < self._slopes.size)
        return np.where(inside, self._slopes[np.clip(idx, 0, self._slopes.size - 1)], 0.0)


PAPER_CHAMBER_AREA = ChamberAreaTable()

AreaLike = Union[float, Callable[[Any], Any], ChamberAreaTable]


# --------------------------------------------------------------------------- segment


@dataclass(frozen=True)
class Segment:
    """One bending actuator of two antagonistic chambers around an inextensible layer.

    length [m]; youngs_modulus E [Pa]; second_moment I [m^4]; moment_arm w [m] from the
    chamber centroid to the neutral axis; chamber_area [m^2] as a constant or a callable of
    pressure [Pa] (array in, array out), default the paper's 65 -> 125 mm^2 lookup;
    subsegments: number of constant-curvature arcs.
    """

    length: float
    youngs_modulus: float
    second_moment: float
    moment_arm: float
    chamber_area: AreaLike = PAPER_CHAMBER_AREA
    subsegments: int = 40

    def __post_init__(self):
        for name in ('length', 'youngs_modulus', 'second_moment', 'moment_arm'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
                raise ValueError(f'Segment.{name} must be a number, got {value!r}')
            if not math.isfinite(value) or value <= 0:
                raise ValueError(f'Segment.{name} must be finite and > 0, got {value!r}')
            object.__setattr__(self, name, float(value))
        if isinstance(self.subsegments, bool) or int(self.subsegments) != self.subsegments \
                or self.subsegments < 1:
            raise ValueError(f'Segment.subsegments must be an integer >= 1, '
                             f'got {self.subsegments!r}')
        object.__setattr__(self, 'subsegments', int(self.subsegments))
        area = self.chamber_area
        if not callable(area):
            if not isinstance(area, (int, float, np.floating)) or not math.isfinite(area) \
                    or area <= 0:
                raise ValueError(f'Segment.chamber_area must be > 0 or callable, got {area!r}')
            object.__setattr__(self, 'chamber_area', float(area))

    @property
    def bending_stiffness(self) -> float:
        """E I [N m^2]."""
        return self.youngs_modulus * self.second_moment

    def area(self, pressure):
        """Chamber cross-section [m^2] at gauge pressure ``pressure`` [Pa] (array ok)."""
        p = np.asarray(pressure, dtype=float)
        if isinstance(self.chamber_area, ChamberAreaTable):
            return self.chamber_area(p)
        if callable(self.chamber_area):
            return np.asarray(self.chamber_area(np.abs(p)), dtype=float) * np.ones_like(p)
        return np.full_like(p, self.chamber_area)

    def pressure_moment(self, pressure):
        """Eq. 3 pressure moment [N m] of a signed pressure [Pa] (array ok).

        ``M = P_a A(P_a) w - P_b A(P_b) w``; a signed pressure ``p`` means ``P_a = p`` for
        p > 0 and ``P_b = -p`` for p < 0 (the other chamber at 0 gauge), so ``M = p A(|p|) w``.
        """
        p = np.asarray(pressure, dtype=float)
        return p * self.area(p) * self.moment_arm

    def pressure_moment_derivative(self, pressure):
        """d M / d p [N m / Pa] of :meth:`pressure_moment` (array ok)."""
        p = np.asarray(pressure, dtype=float)
        area = self.chamber_area
        if isinstance(area, ChamberAreaTable):
            slope = area.derivative(p)
        elif callable(area):
            step = 1e-3 * np.maximum(np.abs(p), 100.0)  # central difference, Pa
            slope = (self.area(np.abs(p) + step) - self.area(np.maximum(np.abs(p) - step, 0)))
            slope = slope / (np.abs(p) + step - np.maximum(np.abs(p) - step, 0))
        else:
            slope = np.zeros_like(p)
        return self.moment_arm * (self.area(p) + np.abs(p) * slope)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> 'Segment':
        """Build from a mapping with the constructor's keys.

        ``chamber_area`` may be a number [m^2] or ``{pressures: [Pa...], areas: [m^2...]}``.
        """
        if not isinstance(d, Mapping):
            raise ValueError(f'segment must be a mapping, got {type(d).__name__}')
        known = {'length', 'youngs_modulus', 'second_moment', 'moment_arm', 'chamber_area',
                 'subsegments'}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f'segment: unknown keys {unknown}; known: {sorted(known)}')
        missing = sorted({'length', 'youngs_modulus', 'second_moment', 'moment_arm'} - set(d))
        if missing:
            raise ValueError(f'segment: missing keys {missing}')
        kwargs = dict(d)
        area = kwargs.get('chamber_area')
        if isinstance(area, Mapping):
            kwargs['chamber_area'] = ChamberAreaTable(tuple(area['pressures']),
                                                      tuple(area['areas']))
        return cls(**kwargs)


# --------------------------------------------------------------------------- shapes


@dataclass(frozen=True)
class ArmShape:
    """Solved shape of a planar arm.

    points: (N+1, 2) backbone points [m] in the base frame, base first (ends of every arc and
    interface link); tip: (x [m], y [m], heading [rad]); angles: (N,) bending angle of every
    element [rad] (0 for rigid interfaces); success: the solver converged; iterations: Newton
    (exact) or Algorithm 2 (paper) iterations; residual: final equilibrium residual [rad]
    (exact) or tip-angle error of Algorithm 2 [rad] (paper).
    """

    points: np.ndarray
    tip: tuple
    angles: np.ndarray
    success: bool
    iterations: int
    residual: float
    method: str


@dataclass(frozen=True)
class ArmShapes:
    """A batch of solved shapes: the fields of :class:`ArmShape` with a leading axis B.

    points (B, N+1, 2) [m]; tip (B, 3) [m, m, rad]; angles (B, N) [rad]; success (B,);
    iterations (B,); residual (B,). Indexing gives one :class:`ArmShape`.
    """

    points: np.ndarray
    tip: np.ndarray
    angles: np.ndarray
    success: np.ndarray
    iterations: np.ndarray
    residual: np.ndarray
    method: str

    def __len__(self) -> int:
        return self.tip.shape[0]

    def __getitem__(self, i: int) -> ArmShape:
        return ArmShape(points=self.points[i], tip=tuple(float(v) for v in self.tip[i]),
                        angles=self.angles[i], success=bool(self.success[i]),
                        iterations=int(self.iterations[i]), residual=float(self.residual[i]),
                        method=self.method)

    def __iter__(self):
        return (self[i] for i in range(len(self)))


@dataclass(frozen=True)
class TipJacobian:
    """Tip pose and its sensitivity to the pressures (implicit function theorem, exact model).

    tip: (3,) [m, m, rad]; jacobian: (3, S) d tip / d pressure [m/Pa, m/Pa, rad/Pa];
    angle_jacobian: (N, S) d element angles / d pressure [rad/Pa] (a first-order predictor
    of the shape at nearby pressures); shape: the solved :class:`ArmShape`.
    """

    tip: np.ndarray
    jacobian: np.ndarray
    angle_jacobian: np.ndarray
    shape: ArmShape


# --------------------------------------------------------------------------- arc functions


def _arc_s(a):
    """sin(a)/a, exact at 0."""
    safe = np.where(a == 0.0, 1.0, a)
    return np.where(a == 0.0, 1.0, np.sin(safe) / safe)


def _arc_c(a):
    """(1 - cos a)/a = 2 sin^2(a/2)/a without cancellation, exact at 0."""
    safe = np.where(a == 0.0, 1.0, a)
    return np.where(a == 0.0, 0.0, 2.0 * np.sin(0.5 * safe) ** 2 / safe)


def _rotate(angle, x, y):
    """Rotate the vectors (x, y) by ``angle`` [rad]; returns (x', y')."""
    c, s = np.cos(angle), np.sin(angle)
    return c * x - s * y, s * x + c * y


# --------------------------------------------------------------------------- arm


def _all_finite(values: np.ndarray) -> bool:
    """No NaN or infinity in ``values`` (a direct ufunc reduction: cheap on small arrays)."""
    return bool(np.logical_and.reduce(np.isfinite(values), axis=None))


def _as_forces(tip_force, batch: int | None = None) -> np.ndarray:
    f = np.asarray(tip_force, dtype=float)
    if f.shape == (2,):
        f = f[None, :]
    if f.ndim != 2 or f.shape[1] != 2:
        raise ValueError(f'tip_force must be (Fx, Fy) [N] or a (B, 2) array, got shape {f.shape}')
    if not _all_finite(f):
        raise ValueError(f'tip_force must be finite, got {tip_force!r}')
    if batch is not None and f.shape[0] not in (1, batch):
        raise ValueError(f'tip_force has {f.shape[0]} rows for a batch of {batch}')
    return f


@dataclass(frozen=True)
class PlanarArm:
    """Segments in series, base first, with rigid interface links between them.

    segments: sequence of :class:`Segment`; interface_lengths: one length [m] per joint
    between consecutive segments (default: none, i.e. 0); paper_tolerance [rad] and
    paper_relaxation: Algorithm 2's tip-angle tolerance (0.01 in the paper) and gain ``Alpha``;
    tolerance [rad]: Newton's convergence bound on the equilibrium residual (angle units);
    max_iterations: for Newton and for Algorithm 2; paper_moment_arm: Algorithm 1's
    tangential moment arm, 'tentative' (xo_t, the reading used, docs/models.md) or
    'previous' (the listing's literal xo).
    """

    segments: tuple
    interface_lengths: tuple = ()
    paper_tolerance: float = 0.01
    paper_relaxation: float = 0.5
    tolerance: float = 1e-10
    max_iterations: int = 60
    paper_moment_arm: str = 'tentative'
    _layout: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        segments = tuple(self.segments)
        if not segments or not all(isinstance(s, Segment) for s in segments):
            raise ValueError('PlanarArm needs a non-empty sequence of Segment')
        interfaces = tuple(float(v) for v in self.interface_lengths)
        if interfaces and len(interfaces) != len(segments) - 1:
            raise ValueError(f'interface_lengths needs {len(segments) - 1} values '
                             f'(one per joint), got {len(interfaces)}')
        if any(not math.isfinite(v) or v < 0 for v in interfaces):
            raise ValueError('interface_lengths must be finite and >= 0')
        if not interfaces:
            interfaces = (0.0,) * (len(segments) - 1)
        for name, low, high in (('paper_tolerance', 0.0, math.inf),
                                ('paper_relaxation', 0.0, 1.0), ('tolerance', 0.0, math.inf)):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and low < value <= high):
                raise ValueError(f'PlanarArm.{name} must be in ({low}, {high}], got {value!r}')
        if self.paper_moment_arm not in ('tentative', 'previous'):
            raise ValueError(f'PlanarArm.paper_moment_arm must be "tentative" or "previous", '
                             f'got {self.paper_moment_arm!r}')
        if not (isinstance(self.max_iterations, int) and self.max_iterations >= 1):
            raise ValueError(f'PlanarArm.max_iterations must be an integer >= 1, '
                             f'got {self.max_iterations!r}')
        object.__setattr__(self, 'segments', segments)
        object.__setattr__(self, 'interface_lengths', interfaces)
        lengths, stiff, seg_of, flex = [], [], [], []
        for i, seg in enumerate(segments):
            n = seg.subsegments
            lengths += [seg.length / n] * n
            stiff += [seg.bending_stiffness / (seg.length / n)] * n
            seg_of += [i] * n
            flex += [True] * n
            if i < len(segments) - 1 and interfaces[i] > 0:
                lengths.append(interfaces[i])
                stiff.append(np.inf)
                seg_of.append(-1)
                flex.append(False)
        flex = np.array(flex)
        layout = {
            'length': np.array(lengths),  # (E,) element lengths [m]
            'stiffness': np.array(stiff),  # (E,) K = E I / l [N m / rad]
            'segment': np.array(seg_of),  # (E,) segment index, -1 for interfaces
            'flex': flex,  # (E,) True for bending arcs
            'flex_index': np.flatnonzero(flex),  # (n,)
            'all_flex': bool(flex.all()),
        }
        layout['flex_length'] = layout['length'][layout['flex_index']]
        layout['arcs_per_segment'] = np.array([seg.subsegments for seg in segments])
        layout['flex_stiffness'] = layout['stiffness'][layout['flex_index']]
        layout['inv_flex_stiffness'] = 1.0 / layout['flex_stiffness']  # [rad / (N m)]
        layout['minus_chord_scale'] = -2.0 * layout['flex_length']  # [m]
        layout['ones'] = np.ones(layout['flex_index'].size)
        layout['ones'].flags.writeable = False
        layout['half_length'] = 0.5 * layout['flex_length']  # [m]
        # interface links: element index, length [m], and the arc each follows (flex index)
        links = np.flatnonzero(~flex)
        layout['link_elements'] = links
        layout['link_lengths'] = layout['length'][links]
        layout['link_arcs'] = links - np.arange(1, links.size + 1)
        object.__setattr__(self, '_layout', layout)

    # ------------------------------------------------------------------ construction

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> 'PlanarArm':
        """Build from a profile's ``arm`` section.

        Keys: ``segments`` (list of :meth:`Segment.from_dict` mappings), optional
        ``interface_lengths`` (list [m]) or ``interface_length`` (one value [m] for every
        joint), optional ``paper_tolerance``, ``paper_relaxation``, ``tolerance``,
        ``max_iterations``. Operating keys ``dead_load`` and ``max_pressure`` belong to the
        same section (see :func:`arm_operating_point`) and are ignored here.
        """
        if not isinstance(d, Mapping):
            raise ValueError(f'arm section must be a mapping, got {type(d).__name__}')
        known = {'segments', 'interface_lengths', 'interface_length', 'paper_tolerance',
                 'paper_relaxation', 'tolerance', 'max_iterations',
                 'paper_moment_arm'} | OPERATING_KEYS
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f'arm: unknown keys {unknown}; known: {sorted(known)}')
        if 'segments' not in d or not isinstance(d['segments'], Sequence) \
                or isinstance(d['segments'], str):
            raise ValueError('arm: "segments" must be a list of segment mappings')
        segments = tuple(Segment.from_dict(s) for s in d['segments'])
        if 'interface_lengths' in d:
            interfaces = tuple(d['interface_lengths'])
        elif 'interface_length' in d:
            interfaces = (float(d['interface_length']),) * (len(segments) - 1)
        else:
            interfaces = ()
        options = {k: d[k] for k in ('paper_tolerance', 'paper_relaxation', 'tolerance',
                                     'max_iterations', 'paper_moment_arm') if k in d}
        return cls(segments=segments, interface_lengths=interfaces, **options)

    @classmethod
    def from_yaml(cls, path: str | os.PathLike) -> 'PlanarArm':
        """Build from the ``arm`` section of a profile (path or name in ``config/``)."""
        from softarm_ros.profile import load_profile, section

        return cls.from_dict(section(load_profile(path), 'arm'))

    # ------------------------------------------------------------------ properties

    @property
    def length(self) -> float:
        """Total arm length [m], interfaces included."""
        return float(self._layout['length'].sum())

    @property
    def n_segments(self) -> int:
        return len(self.segments)

    @property
    def n_elements(self) -> int:
        """Number of elements (arcs and interface links): ArmShape.points has this + 1 rows."""
        return int(self._layout['length'].size)

    # ------------------------------------------------------------------ inputs

    def _pressures(self, pressures, batch: bool) -> np.ndarray:
        p = np.asarray(pressures, dtype=float)
        s = self.n_segments
        if not batch:
            if p.ndim == 0 and s == 1:
                p = p.reshape(1)
            if p.shape != (s,):
                raise ValueError(f'pressures must have one value per segment ({s}), '
                                 f'got shape {p.shape}')
            p = p[None, :]
        elif p.ndim != 2 or p.shape[1] != s:
            raise ValueError(f'pressures must be a (B, {s}) array, got shape {p.shape}')
        if not _all_finite(p):
            raise ValueError(f'pressures must be finite, got {pressures!r}')
        return p

    def pressure_moments(self, pressures: np.ndarray) -> np.ndarray:
        """Eq. 3 per element: (B, S) pressures [Pa] -> (B, E) moments [N m] (0 on links)."""
        lay = self._layout
        out = np.zeros((pressures.shape[0], lay['length'].size))
        out[:, lay['flex_index']] = self._flex_moments(pressures)
        return out

    def _flex_moments(self, pressures: np.ndarray) -> np.ndarray:
        """Eq. 3 on the bending arcs only: (B, S) pressures [Pa] -> (B, n) moments [N m]."""
        per_segment = np.empty(pressures.shape)
        for i, seg in enumerate(self.segments):
            per_segment[:, i] = seg.pressure_moment(pressures[:, i])
        return per_segment.repeat(self._layout['arcs_per_segment'], axis=1)

    def _pressure_moment_derivatives(self, pressures: np.ndarray) -> np.ndarray:
        """(B, S) -> (B, S) d M_p / d p of each segment [N m / Pa]."""
        return np.stack([seg.pressure_moment_derivative(pressures[:, i])
                         for i, seg in enumerate(self.segments)], axis=1)

    # ------------------------------------------------------------------ public solves

    def solve(self, pressures, tip_force=(0.0, 0.0), method: str = 'exact',
              initial_angles=None) -> ArmShape:
        """Solve the shape for one signed pressure per segment [Pa] and a dead tip load.

        tip_force: (Fx, Fy) [N] in the base frame; method: 'exact' or 'paper';
        initial_angles: optional (N,) element angles [rad] to start Newton from (e.g. the
        previous solution when pressures change slowly); ignored by 'paper'.
        """
        p = self._pressures(pressures, batch=False)
        f = _as_forces(tip_force, 1)
        theta0 = None
        if initial_angles is not None:
            theta0 = self._initial_angles(initial_angles, 1)
        if method == 'exact':
            return self._solve_exact(p, f, theta0, single=True)[0]
        return self._solve(p, f, method, theta0)[0]

    def solve_many(self, pressures, tip_force=(0.0, 0.0), method: str = 'exact',
                   initial_angles=None) -> ArmShapes:
        """Solve a batch: pressures (B, S) [Pa]; tip_force (2,) or (B, 2) [N]. Vectorised."""
        p = self._pressures(pressures, batch=True)
        f = _as_forces(tip_force, p.shape[0])
        theta0 = None
        if initial_angles is not None:
            theta0 = self._initial_angles(initial_angles, p.shape[0])
        return self._solve(p, f, method, theta0)

    def tip_jacobian(self, pressures, tip_force=(0.0, 0.0), initial_angles=None) -> TipJacobian:
        """Tip pose and d tip / d pressures (3, S) of the exact model.

        Implicit function theorem on the equilibrium ``R(theta, p) = 0``:
        ``d theta / d p = -(dR/dtheta)^-1 dR/dp`` and ``d tip / d p = d tip/d theta
        d theta / d p``; exact to round-off at the converged solution.
        """
        p = self._pressures(pressures, batch=False)
        f = _as_forces(tip_force, 1)
        theta0 = None if initial_angles is None else self._initial_angles(initial_angles, 1)
        shapes, (jac, dtheta) = self._solve_exact(p, f, theta0, with_jacobian=True)
        shape = shapes[0]
        angle_jac = np.zeros((self.n_elements, self.n_segments))
        angle_jac[self._layout['flex_index']] = dtheta[0]
        return TipJacobian(tip=np.array(shape.tip), jacobian=jac[0],
                           angle_jacobian=angle_jac, shape=shape)

    # ------------------------------------------------------------------ internals

    def _initial_angles(self, angles, batch: int) -> np.ndarray:
        a = np.asarray(angles, dtype=float)
        e = self.n_elements
        if a.shape == (e,):
            a = np.broadcast_to(a, (batch, e))
        if a.shape != (batch, e) or not np.all(np.isfinite(a)):
            raise ValueError(f'initial_angles must be finite with shape ({e},) or ({batch}, {e})')
        return a[:, self._layout['flex_index']].copy()

    def _solve(self, p, f, method, theta0):
        if method == 'exact':
            return self._solve_exact(p, f, theta0)[0]
        if method == 'paper':
            return self._solve_paper(p, f)
        raise ValueError(f'method must be "exact" or "paper", got {method!r}')

    def _full_angles(self, theta: np.ndarray, straight: float = 0.0) -> np.ndarray:
        """(B, n) arc angles -> (B, E) element angles, ``straight`` on the rigid links."""
        lay = self._layout
        full = np.full((theta.shape[0], lay['length'].size), straight)
        full[:, lay['flex_index']] = theta
        return full

    def _points(self, full: np.ndarray) -> np.ndarray:
        """Forward kinematics of element angles (B, E) [rad] -> points (B, E+1, 2) [m]."""
        lay = self._layout
        length = lay['length']
        phi = np.cumsum(full, axis=1) - full  # base orientation of every element
        cx, cy = _rotate(phi, length * _arc_s(full), length * _arc_c(full))
        points = np.zeros((full.shape[0], length.size + 1, 2))
        points[:, 1:, 0] = np.cumsum(cx, axis=1)
        points[:, 1:, 1] = np.cumsum(cy, axis=1)
        return points

    def _context(self, m_p, f):
        """Constants of one exact solve, shared by all its equilibrium evaluations.

        m_p (B, n) eq. 3 pressure moments of the flexible arcs [N m]; f (B, 1) complex tip
        force Fx + i Fy [N]. Returns 'mpk' (B, n) = M_p / K, the eq. 4 angles of the unloaded
        arcs [rad]; 'fabs' (B, 1) = |F| [N]; 'gain' (B, n) = |F| / K [rad/m]; 'u' (B, 1) =
        conj(F) / |F| (1 without load). The solver works in this *load frame*: a planar vector
        z [m] of the base frame is kept as u z, so that the products with the load become
        (z x F)_z = -|F| Im(u z) and z . F = |F| Re(u z) and need no arithmetic with F.
        """
        inv_k = self._layout['inv_flex_stiffness']
        if f.shape[0] == 1:  # one row: scalar arithmetic
            force = complex(f[0, 0])
            magnitude = abs(force)
            fabs = np.array([[magnitude]])
            u = np.array([[force.conjugate() / magnitude if magnitude > 0.0 else 1.0 + 0.0j]])
            return {'mpk': m_p * inv_k, 'fabs': fabs, 'gain': magnitude * inv_k[None, :],
                    'u': u}
        fabs = np.abs(f)
        loaded = fabs > 0.0
        u = np.conj(f) / np.where(loaded, fabs, 1.0)
        u[~loaded] = 1.0
        return {'mpk': m_p * inv_k, 'fabs': fabs, 'gain': fabs * inv_k, 'u': u}

    def _equilibrium(self, theta, m_p, f, ctx=None, out=None):
        """Residual of the exact equilibrium, with the geometry the Jacobian needs.

        theta (B, n) flexible-arc angles [rad]; m_p (B, n) pressure moments [N m]; f (B, 1)
        complex tip force Fx + i Fy [N]; ctx: :meth:`_context` of (m_p, f), made here if not
        given (m_p and f are then not used); out: a state of the same shape that is no
        longer needed, whose arrays are overwritten instead of allocating new ones (batches).
        Planar vectors are complex numbers x + i y in the load frame of :meth:`_context`.

        Returns a dict with 'rho' (B, n) = theta - M / K, the residual in angle units [rad],
        M = M_p + ((r_tip - c_k) x F)_z; 'turn' (B, n) the tangent at the end of each arc;
        'second' (B, n) [m] the chord of each arc's second half (midpoint c_k to end);
        'chord' (B, n) [m] the chord of each arc plus, for the last arc of a segment
        followed by an interface, that link; 'link' (B, L) [m] the links; 'ends' (B, n) [m]
        the running end points (past the link where one follows the arc); 'lever' (B, n)
        r_tip - c_k [m]; 'inv' 1 / theta; 'w2c' e^{-i theta / 2}; 'abs_min' (B,) the smallest
        |theta| of each row [rad]. Keys starting with '_' are work arrays.
        """
        if ctx is None:
            ctx = self._context(m_p, f)
        lay = self._layout
        if out is None or out['rho'].shape != theta.shape:
            out = _FRESH
        get = out.get  # an array to overwrite, or None: allocate (np ufuncs' out=None)
        # (ufunc methods rather than np.min / np.cumprod / ...: for one row the wrappers'
        # overhead would cost more than the arithmetic)
        work = np.abs(theta, out=get('_work'))
        abs_min = np.minimum.reduce(work, axis=1, out=get('abs_min'))
        # Straight arcs (unloaded unpressurised, |a| < 1e-200) get the angle 1e-300: a turn
        # of 1e-300 rad changes nothing, and sin(x)/x then needs no special case (sin(x) == x
        # exactly for such x).
        angle = theta
        if _smallest(abs_min) < 1e-200:
            angle = np.where(work < 1e-200, 1e-300, theta)
        # Short-lived arrays share memory with results made after them: -a/4 with |theta|,
        # e^{-ia/4} with the lever arms, the chord factor with rho, |a/4| with 1/a.
        quarter = np.multiply(angle, -0.25, out=work)  # -a/4
        w4 = get('lever')  # e^{-i a/4}; its powers give each rotation
        if w4 is None:
            w4 = np.empty(angle.shape, dtype=complex)
        sin4, cos4 = w4.imag, w4.real  # -sin(a/4), cos(a/4)
        np.sin(quarter, out=sin4)
        if angle.size >= _SQRT_COS_MIN_SIZE and \
                np.maximum.reduce(np.abs(quarter, out=get('inv')), axis=None) < 1.5:
            # |a/4| < pi/2: cos from sin (cheaper than np.cos on large batches)
            np.multiply(sin4, sin4, out=cos4)
            np.subtract(1.0, cos4, out=cos4)
            np.sqrt(cos4, out=cos4)
        else:
            np.cos(quarter, out=cos4)
        w2c = np.multiply(w4, w4, out=get('w2c'))  # e^{-i a/2}
        # u e^{i(phi_k + a_k)}: tangent at the end of arc k (the base tangent +x is u)
        turn = np.multiply(w2c, w2c, out=get('turn'))
        np.conjugate(turn, out=turn)
        np.multiply.accumulate(turn, axis=1, out=turn)
        turn *= ctx['u']
        inv = np.divide(1.0, angle, out=get('inv'))
        # Second half of arc k (length l/2, angle a/2, from the midpoint c_k to the end):
        #   (l/2) e^{i(phi + 3a/4)} sin(a/4)/(a/4) = e^{i(phi + a)} e^{-ia/4} (2 l sin(a/4) / a);
        # the first half is the second turned back by a/2, the chord the sum of both.
        coef = np.multiply(lay['minus_chord_scale'], sin4, out=get('rho'))
        coef *= inv
        second = np.multiply(turn, w4, out=get('second'))
        second *= coef
        chord = np.multiply(second, w2c, out=get('chord'))
        chord += second
        arcs = lay['link_arcs']
        if arcs.size:  # a rigid link of length L_j leaves the end of arc k along its tangent
            link = np.multiply(turn[:, arcs], lay['link_lengths'], out=get('link'))
            chord[:, arcs] += link
        else:
            link = turn[:, :0]
        ends = np.add.accumulate(chord, axis=1, out=get('ends'))
        lever = np.subtract(ends[:, -1:], ends, out=w4)
        if arcs.size:
            lever[:, arcs] += link
        lever += second  # d_k = r_tip - c_k
        # eq. 4 with the load: K theta = M_p + (d_k x F)_z, (d_k x F)_z = -|F| Im(d_k)
        rho = np.multiply(lever.imag, ctx['gain'], out=coef)
        rho += theta
        rho -= ctx['mpk']
        state = {'rho': rho, 'theta': theta, 'abs_min': abs_min, 'w2c': w2c, 'turn': turn,
                 'inv': inv, 'second': second, 'chord': chord, 'link': link, 'ends': ends,
                 'lever': lever, 'fabs': ctx['fabs'], 'u': ctx['u'], '_work': work}
        if out is not _FRESH:  # hand the remaining work arrays (Jacobian, step) on
            for key, value in out.items():
                if key not in state and key[0] == '_':
                    state[key] = value
        return state

    def _jacobian_parts(self, eq, f=None):
        """Semiseparable Jacobian dR/dtheta (R = K rho [N m]) at the state ``eq``.

        Adds 'lower' a_k (row k, columns j < k), 'upper' b_j (column j, rows k < j) and
        'diag' (B, n). With d_k = r_tip - c_k: for j < k the distal part turns rigidly,
        d(d_k)/d theta_j = i d_k, so dR_k/dtheta_j = d_k . F; for j > k only the tip moves,
        dR_k/dtheta_j = -(g_j x F) with g_j = d r_tip / d theta_j (:meth:`_tip_gradient`).
        In the load frame z . F = |F| Re z and z x F = -|F| Im z; (i z) x F = -(z . F).
        ``f`` is not used (the load is in ``eq``); kept for callers.
        """
        lay = self._layout
        get = eq.get
        inv, turn_im, second = eq['inv'], eq['turn'].imag, eq['second']
        # -(.. x F) / |F| of d chord / d a = (l e^{i(phi + a)} - chord) / a and of the
        # own-shape part of d (second half) / d a = ((l/2) e^{i(phi + a)} - second) / a
        x_dchord = np.multiply(lay['flex_length'], turn_im, out=get('_upper'))
        np.subtract(eq['chord'].imag, x_dchord, out=x_dchord)
        x_dhalf = np.multiply(lay['half_length'], turn_im, out=get('_diag'))
        np.subtract(second.imag, x_dhalf, out=x_dhalf)
        ends = eq['ends']
        distal = np.subtract(ends[:, -1:].real, ends.real, out=get('_lower'))
        arcs = lay['link_arcs']
        if arcs.size:  # 'chord' and 'ends' include the link that follows these arcs
            x_dchord[:, arcs] -= eq['link'].imag
            distal[:, arcs] += eq['link'].real
        x_dchord *= inv
        x_dhalf *= inv
        if _smallest(eq['abs_min']) < _SMALL_ANGLE:
            small = np.abs(eq['theta']) < _SMALL_ANGLE
            dchord, dhalf = self._small_angle_derivatives(eq, small)
            x_dchord[small] = -dchord.imag
            x_dhalf[small] = -dhalf.imag
        fabs = eq['fabs']
        # b_j = (r_tip - r_end_j) . F - (d chord_j / d a x F); the diagonal likewise
        upper = np.subtract(distal, x_dchord, out=x_dchord)
        upper *= fabs
        diag = np.subtract(distal, x_dhalf, out=x_dhalf)
        diag += 0.5 * second.real
        diag *= fabs
        diag += lay['flex_stiffness']
        lower = np.multiply(eq['lever'].real, fabs, out=distal)
        eq['lower'] = eq['_lower'] = lower
        eq['upper'] = eq['_upper'] = upper
        eq['diag'] = eq['_diag'] = diag
        return eq

    def _small_angle_derivatives(self, eq, small):
        """Taylor series of d chord/da and d(second half)/da at the ``small`` entries."""
        t = eq['theta'][small]
        lsm = np.broadcast_to(self._layout['flex_length'], small.shape)[small]
        w2c = eq['w2c'][small]
        base = eq['turn'][small] * w2c * w2c  # u e^{i phi}: tangent at the arc base
        dchord = lsm * base * (0.5j - t / 3 - 0.125j * t * t)
        dhalf = 0.25 * lsm * base * w2c.conj() * (0.5j - t / 6 - 0.03125j * t * t)
        return dchord, dhalf

    def _tip_gradient(self, eq):
        """g_j = d r_tip / d theta_j (B, n) complex [m/rad], base frame: own chord change +
        rigid turn of everything distal."""
        lay = self._layout
        dchord = lay['flex_length'] * eq['turn'] - eq['chord']
        ends = eq['ends']
        distal = ends[:, -1:] - ends  # r_tip - r_end_j
        arcs = lay['link_arcs']
        if arcs.size:  # 'chord' and 'ends' include the link that follows these arcs
            dchord[:, arcs] += eq['link']
            distal[:, arcs] += eq['link']
        dchord *= eq['inv']
        small = np.abs(eq['theta']) < _SMALL_ANGLE
        if small.any():
            dchord[small] = self._small_angle_derivatives(eq, small)[0]
        return (dchord + 1j * distal) * eq['u'].conj()

    def _element_ends(self, ends, link, u, out=None):
        """(B, E) complex end point of every element [m] in the base frame, from the running
        ends and links of :meth:`_equilibrium` in the load frame ``u`` (B, 1); written to
        ``out`` if given."""
        lay = self._layout
        if lay['all_flex']:
            return np.multiply(ends, u.conj(), out=out)
        if out is None:
            out = np.empty((ends.shape[0], lay['length'].size), dtype=complex)
        arcs = lay['link_arcs']
        out[:, lay['flex_index']] = ends
        out[:, lay['flex_index'][arcs]] -= link  # the arc ends where its link starts
        out[:, lay['link_elements']] = ends[:, arcs]
        out *= u.conj()
        return out

    @staticmethod
    def _dense_jacobian(eq):
        """The (B, n, n) matrix of the semiseparable parts in ``eq``."""
        lower, upper, diag = eq['lower'], eq['upper'], eq['diag']
        n = diag.shape[1]
        below = _strictly_lower(n)
        jac = np.where(below, lower[:, :, None], upper[:, None, :])
        jac.reshape(jac.shape[0], -1)[:, ::n + 1] = diag
        return jac

    def _newton_step(self, eq, rhs):
        """Solve J delta = rhs for the semiseparable Jacobian of :meth:`_equilibrium`.

        J[k, j] = lower[k] (j < k), upper[j] (j > k), diag[k] (j = k), i.e. J = L + 1 b^T
        with b = upper and L lower triangular, L[k, j] = lower_k - upper_j (j < k),
        L[k, k] = diag_k - upper_k. Sherman-Morrison: delta = y - z (b . y) / (1 + b . z)
        with L y = rhs and L z = 1. One row: two BLAS triangular solves; a batch: one O(n)
        sweep vectorised over the rows, y and z together: with Y_k = sum_{j<k} y_j and
        Z_k = sum_{j<k} b_j y_j, y_k = (rhs_k - lower_k Y_k + Z_k) / L[k, k], and
        b . y = Z_n. The elimination does not pivot (L is dominated by its diagonal K);
        rows where it breaks down fall back to LAPACK with partial pivoting.
        """
        batch, n = rhs.shape
        lower, upper, diag = eq['lower'], eq['upper'], eq['diag']
        if batch == 1:
            b = upper[0]
            tri = lower[0][None, :] - b[:, None]  # tri[j, k] = L[k, j] for j < k
            tri.reshape(-1)[::n + 1] = diag[0] - b
            y = _dtrsv(tri.T, rhs[0], lower=1)  # tri.T is L in Fortran order: no copy
            z = _dtrsv(tri.T, self._layout['ones'], lower=1)
            by, bz = float(b @ y), 1.0 + float(b @ z)
            if bz != 0.0 and math.isfinite(by) and math.isfinite(bz):
                return (y - z * (by / bz))[None, :]
            return self._dense_step(eq, rhs)
        if batch < _STRUCTURED_MIN_BATCH:
            return self._dense_step(eq, rhs)
        # arcs along rows (contiguous for the sweep), in work arrays of the state
        low = _scratch(eq, '_step_lower', (n, batch))
        low[...] = lower.T
        up = _scratch(eq, '_step_upper', (n, batch))
        up[...] = upper.T
        inv_pivot = _scratch(eq, '_step_pivot', (n, batch))
        np.subtract(diag.T, upper.T, out=inv_pivot)
        yz = _scratch(eq, '_step_yz', (n, 2, batch))
        yz[:, 0] = rhs.T
        yz[:, 1] = 1.0
        total = np.zeros((2, batch))  # Y_k
        weighted = np.zeros((2, batch))  # Z_k
        tmp = np.empty((2, batch))
        with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
            np.divide(1.0, inv_pivot, out=inv_pivot)
            for k in range(n):
                v = yz[k]
                np.multiply(low[k], total, out=tmp)
                v -= tmp
                v += weighted
                v *= inv_pivot[k]
                total += v
                np.multiply(up[k], v, out=tmp)
                weighted += tmp
            gain = weighted[0] / (1.0 + weighted[1])
            delta = yz[:, 1].T * gain[:, None]
            np.subtract(yz[:, 0].T, delta, out=delta)
        bad = ~np.isfinite(gain) | ~np.isfinite(delta).all(axis=1)
        if bad.any():
            delta[bad] = self._dense_step(_take(eq, np.flatnonzero(bad)), rhs[bad])
        return delta

    @classmethod
    def _dense_step(cls, eq, rhs):
        """Solve J delta = rhs row by row with LAPACK (partial pivoting); zero if singular."""
        jac = cls._dense_jacobian(eq)
        out = np.empty_like(rhs)
        for b in range(rhs.shape[0]):
            _, _, out[b], info = _dgesv(jac[b], rhs[b])
            if info != 0:  # singular: no step (the line search keeps theta)
                out[b] = 0.0
        return out

    def _newton_one(self, theta, ctx, picard):
        """:meth:`_newton` for a single row, without the bookkeeping of active sets."""
        stiffness, tol = self._layout['flex_stiffness'], self.tolerance
        evaluate = self._equilibrium
        eq = evaluate(theta, None, None, ctx)
        norm = _inf_norm(eq['rho'])
        if picard and norm > tol:
            trial = evaluate(theta - eq['rho'], None, None, ctx)
            trial_norm = _inf_norm(trial['rho'])
            if trial_norm < norm:
                eq, norm = trial, trial_norm
        iterations = 0
        while norm > tol and iterations < self.max_iterations:
            iterations += 1
            self._jacobian_parts(eq)
            delta = self._newton_step(eq, eq['rho'] * stiffness)
            step = 1.0
            trial = evaluate(eq['theta'] - delta, None, None, ctx)
            trial_norm = _inf_norm(trial['rho'])
            while not trial_norm < norm and step > 1e-6:  # backtracking
                step *= 0.5
                trial = evaluate(eq['theta'] - step * delta, None, None, ctx)
                trial_norm = _inf_norm(trial['rho'])
            if not trial_norm < norm:
                break  # stalled: left to the continuation
            eq, norm = trial, trial_norm
        return eq['theta'], eq, np.array([norm]), np.array([iterations])

    def _newton(self, theta, ctx, picard=False):
        """Damped Newton from ``theta`` (B, n); returns (theta, state, norm (B,), iterations).

        ctx: :meth:`_context` of the rows. Only rows still above the tolerance are iterated
        (the batch shrinks as rows converge). ``picard``: first take one fixed-point step
        theta <- M(theta) / K (cheap, no Jacobian) where it lowers the residual, which saves
        about one Newton iteration from the pure-moment start under a moderate load. Once
        the step is known only theta of the current state is needed, so each trial
        overwrites the arrays of the state it replaces: a large batch allocates (and
        page-faults) its state once, not at every evaluation.
        """
        if theta.shape[0] == 1:
            return self._newton_one(theta, ctx, picard)
        stiffness, tol = self._layout['flex_stiffness'], self.tolerance
        evaluate = self._equilibrium
        batch = theta.shape[0]
        iterations = np.zeros(batch, dtype=int)
        eq = evaluate(np.array(theta, dtype=float), None, None, ctx)
        norm = np.abs(eq['rho']).max(axis=1)
        if picard and norm.max() > tol:
            start = eq['theta']
            trial = evaluate(start - eq['rho'], None, None, ctx, out=eq)
            trial_norm = np.abs(trial['rho']).max(axis=1)
            worse = np.flatnonzero(~(trial_norm < norm))
            if worse.size:  # those rows start from the pure-moment arcs after all
                _put(trial, worse, evaluate(start[worse], None, None, _take(ctx, worse)))
                trial_norm[worse] = norm[worse]
            eq, norm = trial, trial_norm
        act = np.arange(batch)[norm > tol]
        if act.size == 0:
            return eq['theta'], eq, norm, iterations
        rows = None  # (theta, ends, link) of every row, once the active set is a subset
        if act.size < batch:
            rows = (eq['theta'].copy(), eq['ends'].copy(), eq['link'].copy())
            eq, ctx = _take(eq, act), _take(ctx, act)
        spare_theta = None  # the theta array of two iterations ago, overwritten next
        moving = np.ones(act.size, dtype=bool)  # rows of the active set still iterated
        for _ in range(self.max_iterations):
            base_norm = norm[act]
            iterations[act[moving]] += 1
            self._jacobian_parts(eq)
            delta = self._newton_step(eq, eq['rho'] * stiffness)
            delta[~moving] = 0.0
            start = eq['theta']
            trial = evaluate(np.subtract(start, delta, out=spare_theta), None, None, ctx,
                             out=eq)
            spare_theta = start
            trial_norm = np.abs(trial['rho']).max(axis=1)
            improved = trial_norm < base_norm
            if not improved[moving].all():  # backtracking where the residual did not decrease
                step = np.ones(act.size)
                for _ in range(30):  # only those rows are evaluated again
                    worse = np.flatnonzero(moving & ~(trial_norm < base_norm) & (step > 1e-6))
                    if worse.size == 0:
                        break
                    step[worse] *= 0.5
                    retry = evaluate(start[worse] - step[worse, None] * delta[worse], None, None,
                                     _take(ctx, worse))
                    _put(trial, worse, retry)
                    trial_norm[worse] = np.abs(retry['rho']).max(axis=1)
                improved = trial_norm < base_norm
            norm[act] = trial_norm
            eq = trial
            # rows that converged stop; rows that cannot improve are left to continuation.
            # The active set is compacted (a copy of the state) only once it has shrunk enough
            # to pay for the copy; until then finished rows just take zero steps.
            moving = moving & improved & (trial_norm > tol)
            if not moving.any():
                break
            if moving.sum() < 0.6 * moving.size:
                if rows is None:
                    rows = (eq['theta'].copy(), eq['ends'].copy(), eq['link'].copy())
                else:
                    rows[0][act], rows[1][act], rows[2][act] = eq['theta'], eq['ends'], eq['link']
                keep = np.flatnonzero(moving)
                eq, ctx, spare_theta = _take(eq, keep), _take(ctx, keep), None
                act = act[keep]
                moving = np.ones(act.size, dtype=bool)
        if rows is None:  # every row was iterated to the end: the state is complete
            return eq['theta'], eq, norm, iterations
        rows[0][act], rows[1][act], rows[2][act] = eq['theta'], eq['ends'], eq['link']
        # only what the shapes need; _solve_exact completes it if asked
        return rows[0], {'theta': rows[0], 'ends': rows[1], 'link': rows[2]}, norm, iterations

    def _solve_exact(self, p, f, theta0=None, with_jacobian=False, single=False):
        """Batched Newton on the exact equilibrium.

        Returns (ArmShapes, None) or, with_jacobian, (ArmShapes, (d tip/dp (B, 3, S),
        d theta/dp (B, n, S))); single (one row, no Jacobian): (ArmShape, None).

        Starts from the pure-moment arcs (eq. 4 with no load) unless ``theta0`` is given. Rows
        where damped Newton stalls (heavy loads on strongly bent arms) are solved again by
        :meth:`_continuation` in the load.
        """
        lay = self._layout
        batch = p.shape[0]
        fc = f[:, :1] + 1j * f[:, 1:]  # (B, 1) complex force
        if fc.shape[0] != batch:
            fc = np.repeat(fc, batch, axis=0)
        m_p = self._flex_moments(p)
        ctx = self._context(m_p, fc)
        theta = ctx['mpk'].copy() if theta0 is None else theta0
        if theta0 is None and batch > _BLOCK_ROWS and \
                not np.logical_or.reduce(ctx['fabs'], axis=None):
            theta, eq, norm, iterations = self._unloaded(theta, ctx)
        else:
            theta, eq, norm, iterations = self._newton(theta, ctx, picard=theta0 is None)
        tol = self.tolerance
        if not (norm[0] <= tol if batch == 1 else (norm <= tol).all()):
            theta, eq, norm, iterations = self._continuation(m_p, fc, theta, eq, norm,
                                                             iterations)
        if single:  # one ArmShape without the batch containers
            angles = theta[0].copy() if lay['all_flex'] else self._full_angles(theta)[0]
            corners = np.zeros(angles.size + 1, dtype=complex)
            corners[1:] = self._element_ends(eq['ends'], eq['link'], ctx['u'])[0]
            points = corners.view(float).reshape(angles.size + 1, 2)  # (x, y) pairs
            residual = float(norm[0])
            return ArmShape(points=points,
                            tip=(float(points[-1, 0]), float(points[-1, 1]),
                                 float(np.add.reduce(angles))),
                            angles=angles, success=math.isfinite(residual) and residual <= tol,
                            iterations=int(iterations[0]), residual=residual,
                            method='exact'), None
        success = np.isfinite(norm) & (norm <= tol)
        full = theta.copy() if lay['all_flex'] else self._full_angles(theta)
        corners = np.empty((batch, full.shape[1] + 1), dtype=complex)
        corners[:, 0] = 0.0
        self._element_ends(eq['ends'], eq['link'], ctx['u'], out=corners[:, 1:])
        points = corners.view(float).reshape(batch, full.shape[1] + 1, 2)  # (x, y) pairs
        tip = np.empty((batch, 3))
        tip[:, :2] = points[:, -1]
        tip[:, 2] = full.sum(axis=1)
        shapes = ArmShapes(points=points, tip=tip, angles=full, success=success,
                           iterations=iterations, residual=norm, method='exact')
        if not with_jacobian:
            return shapes, None
        # implicit function theorem: dR/dp_s = -dM_p/dp_s on the arcs of segment s
        if 'lever' not in eq:
            eq = self._equilibrium(theta.copy(), m_p, fc, ctx)
        self._jacobian_parts(eq)
        dmdp = self._pressure_moment_derivatives(p)  # (B, S)
        seg = lay['segment'][lay['flex_index']]
        rhs = np.zeros((batch, seg.size, self.n_segments))
        for s in range(self.n_segments):
            rhs[:, seg == s, s] = dmdp[:, s:s + 1]
        jac_theta = self._dense_jacobian(eq)
        if batch == 1:
            dtheta = _dgesv(jac_theta[0], rhs[0])[2][None]
        else:
            dtheta = np.linalg.solve(jac_theta, rhs)  # (B, n, S)
        jac = np.empty((batch, 3, self.n_segments))
        dtip = np.einsum('bn,bns->bs', self._tip_gradient(eq), dtheta)
        jac[:, 0, :], jac[:, 1, :] = dtip.real, dtip.imag
        jac[:, 2, :] = dtheta.sum(axis=1)
        return shapes, (jac, dtheta)

    def _unloaded(self, theta, ctx):
        """Shapes of a large batch without any load, from the pure-moment arcs ``theta``.

        With no load the arcs of eq. 4 are the equilibrium; their residual (zero) and
        geometry are evaluated by blocks of rows that reuse one set of work arrays, keeping
        only what the shapes need. Arguments and result as :meth:`_newton`.
        """
        batch = theta.shape[0]
        ends = np.empty(theta.shape, dtype=complex)
        link = np.empty((batch, self._layout['link_arcs'].size), dtype=complex)
        norm = np.empty(batch)
        state = None
        for start in range(0, batch, _BLOCK_ROWS):
            rows = slice(start, start + _BLOCK_ROWS)
            state = self._equilibrium(theta[rows], None, None,
                                      {key: value[rows] for key, value in ctx.items()},
                                      out=state)
            ends[rows], link[rows] = state['ends'], state['link']
            np.maximum.reduce(np.abs(state['rho']), axis=1, out=norm[rows])
        return theta, {'theta': theta, 'ends': ends, 'link': link}, norm, \
            np.zeros(batch, dtype=int)

    def _continuation(self, m_p, fc, theta, eq, norm, iterations):
        """Solve the rows above the tolerance again by continuation in the load.

        From the unloaded shape, 8, then 32 equal load steps, each started from the previous
        equilibrium - the load applied slowly. Arguments and result as :meth:`_newton`, plus
        the pressure moments m_p (B, n) [N m] and complex forces fc (B, 1) [N].
        """
        for steps in (8, 32):
            failed = np.flatnonzero(~(norm <= self.tolerance))
            if failed.size == 0:
                break
            sub_theta = m_p[failed] * self._layout['inv_flex_stiffness']
            for fraction in np.arange(1, steps + 1) / steps:
                sub_theta, sub_eq, sub_norm, sub_it = self._newton(
                    sub_theta, self._context(m_p[failed], fraction * fc[failed]))
                iterations[failed] += sub_it
            ends, link = eq['ends'].copy(), eq['link'].copy()
            ends[failed], link[failed] = sub_eq['ends'], sub_eq['link']
            theta[failed], norm[failed] = sub_theta, sub_norm
            eq = {'theta': theta, 'ends': ends, 'link': link}
        return theta, eq, norm, iterations

    # ------------------------------------------------------------------ paper algorithms

    def _algorithm1(self, m_p_full, force_n, force_t):
        """Algorithm 1: element angles (B, E) from the pressure moments and tip-frame forces.

        Walks from the tip. force_n: load normal to the tip tangent (+ toward the tip's left,
        i.e. toward +y for a straight arm) [N]; force_t: along the tip tangent (+ outward) [N].
        Positions are kept in the tip frame (u along the tip tangent, v along its left normal)
        of the current arc base relative to the tip: the paper's (xo, yo) with xo = -v, yo = -u.
        """
        lay = self._layout
        length, stiffness, flex = lay['length'], lay['stiffness'], lay['flex']
        batch, n_el = m_p_full.shape
        tentative = self.paper_moment_arm == 'tentative'
        theta = np.zeros((batch, n_el))
        m_n = np.zeros(batch)
        u = np.zeros(batch)
        v = np.zeros(batch)
        t_sum = np.zeros(batch)
        for k in range(n_el - 1, -1, -1):
            l_k = length[k]
            # eq. 1 (the only external normal force is at the tip: N_i = F_n) and eq. 2
            m_n = m_n + force_n * l_k
            if not flex[k]:
                du, dv = _rotate(-t_sum, -l_k, 0.0)
                u, v = u + du, v + dv
                continue
            m_total = m_p_full[:, k] + m_n  # eq. 3
            th = m_total / stiffness[k]  # eq. 4: theta = M L / (E I)
            # reversed kinematics: this arc's base relative to its end, rotated into the tip
            # frame by the bending between here and the tip (tentative position xo_t)
            du, dv = _rotate(-t_sum, -l_k * _arc_s(th), l_k * _arc_c(th))
            # tangential moment with the tentative arm: the listing's "-Ft*xo" read as
            # "-Ft*xo_t" (paper_moment_arm='tentative'); 'previous' keeps the literal xo
            v_t = v + dv if tentative else v
            m_total = m_total + force_t * v_t
            th = m_total / stiffness[k]
            du, dv = _rotate(-t_sum, -l_k * _arc_s(th), l_k * _arc_c(th))
            u, v = u + du, v + dv
            t_sum = t_sum + th
            theta[:, k] = th
        return theta

    def _solve_paper(self, p, f):
        """Algorithm 2 around Algorithm 1, batched; returns :class:`ArmShapes`."""
        batch = p.shape[0]
        f = np.broadcast_to(f, (batch, 2))
        m_p_full = self.pressure_moments(p)
        fx, fy = f[:, 0], f[:, 1]
        loaded = np.hypot(fx, fy) > 0

        def local_kinematics(angle):
            # Rotate(GlobalForces, ForceAngle): components along the tip tangent and normal
            force_t = fx * np.cos(angle) + fy * np.sin(angle)
            force_n = -fx * np.sin(angle) + fy * np.cos(angle)
            theta = self._algorithm1(m_p_full, force_n, force_t)
            return theta, theta.sum(axis=1)

        force_angle = np.zeros(batch)
        theta, tip_angle = local_kinematics(force_angle)
        error = np.where(loaded, tip_angle - force_angle, 0.0)
        iterations = np.zeros(batch, dtype=int)
        # The paper does not give Alpha; it starts at paper_relaxation and is halved for a row
        # whenever its |Error| grows (heavy loads make the plain update oscillate).
        alpha = np.full(batch, self.paper_relaxation)
        for _ in range(self.max_iterations):
            active = np.abs(error) > self.paper_tolerance
            if not np.any(active):
                break
            iterations += active
            force_angle = np.where(active, force_angle + alpha * error, force_angle)
            new_theta, new_tip = local_kinematics(force_angle)
            theta = np.where(active[:, None], new_theta, theta)
            tip_angle = np.where(active, new_tip, tip_angle)
            new_error = np.where(loaded, tip_angle - force_angle, 0.0)
            alpha = np.where(active & (np.abs(new_error) > np.abs(error)), 0.5 * alpha, alpha)
            error = new_error
        points = self._points(theta)
        tip = np.column_stack([points[:, -1, 0], points[:, -1, 1], theta.sum(axis=1)])
        success = np.abs(error) <= self.paper_tolerance
        return ArmShapes(points=points, tip=tip, angles=theta, success=success,
                         iterations=iterations, residual=np.abs(error), method='paper')


@functools.lru_cache(maxsize=16)
def _strictly_lower(n: int) -> np.ndarray:
    """(n, n) mask of the entries below the diagonal."""
    return np.tri(n, n, -1, dtype=bool)


def _inf_norm(values: np.ndarray) -> float:
    """max |values| over the whole array, as a float."""
    return float(np.maximum.reduce(np.abs(values), axis=None))


def _smallest(values: np.ndarray) -> float:
    """The smallest entry of a 1-D array (no reduction call for one entry)."""
    return values[0] if values.size == 1 else values.min()


def _take(state: dict, rows: np.ndarray) -> dict:
    """The rows ``rows`` of every batch array in a solver state dict (work arrays, keys
    starting with '_', are left out)."""
    return {key: value[rows] for key, value in state.items() if key[0] != '_'}


def _put(state: dict, rows: np.ndarray, part: dict) -> None:
    """Overwrite the rows ``rows`` of a solver state with the state ``part`` of those rows."""
    for key in _ROW_STATE_KEYS:
        state[key][rows] = part[key]


def _scratch(state: dict, key: str, shape: tuple) -> np.ndarray:
    """The float work array ``state[key]`` of this shape, made if missing (its contents are
    not kept; it is reused when the state's arrays are recycled)."""
    array = state.get(key)
    if array is None or array.shape != shape:
        array = state[key] = np.empty(shape)
    return array


# --------------------------------------------------------------------------- profile helpers

OPERATING_KEYS = frozenset({'dead_load', 'max_pressure'})


def arm_operating_point(d: Mapping[str, Any]) -> tuple[np.ndarray, float]:
    """``(dead_load (2,) [N] in the base frame, max_pressure [Pa])`` of an ``arm`` section.

    Defaults: no load, and 9 psi (the top of the paper's chamber-area table).
    """
    load = np.asarray(d.get('dead_load', (0.0, 0.0)), dtype=float)
    if load.shape != (2,) or not np.all(np.isfinite(load)):
        raise ValueError(f'arm.dead_load must be [Fx, Fy] in N, got {d.get("dead_load")!r}')
    max_pressure = float(d.get('max_pressure', PAPER_AREA_PRESSURES[-1]))
    if not math.isfinite(max_pressure) or max_pressure <= 0:
        raise ValueError(f'arm.max_pressure must be > 0 Pa, got {max_pressure!r}')
    return load, max_pressure
