"""Iterative sliding-mode joint controller of paper 002 (eq. 14-23), with optional feedforward.

Eq. (23):  u(t) = u(t - Δt) + K·(ė_x + D_x·e_x),   e_x = α_ref - α  (eq. 14 with C = 1).

The paper tunes K = 30 and D_x = 0.0033 without units. Read in SI (rad, s, duty 0..1) they
make no controller: D_x = 0.0033 /s is a 300 s manifold (no reaching in 0.8 s), and K = 30
duty per rad/s per step saturates the valves on a 0.1° error. The reading used here
(docs/models.md) takes the units of the bench, where the duty was "a single number between
0 and 100" (section 4), angles were in degrees and time in milliseconds (the Arduino clock):

* K = 30 % duty per (deg/ms) of error rate, per controller period Δt_ref = 10 ms;
* D_x = 0.0033 /ms = 3.3 /s: the manifold ė + 3.3·e = 0 reaches 5 % in ~0.9 s (paper: ~0.8 s).

In SI: K_SI = 30 · 0.01 · (180/π) / 1000 = 0.0172 duty·s/rad, D_SI = 3.3 /s. The update is
scaled by dt/Δt_ref so the law is the same at any call rate (a ROS timer with jitter):

    u_k = u_{k-1} + (dt/Δt_ref)·K_SI·(ė_k + D_SI·e_k),   ė_k = (e_k - e_{k-1})/dt,

i.e. a velocity-form PI: u = (K_SI/Δt_ref)·e + (K_SI·D_SI/Δt_ref)·∫e dt, with P gain 1.72
duty/rad and I gain 5.67 duty/(rad·s) at the defaults. Eq. (19)-(21) need (G_x B)^-1; K is
that inverse as a tuning factor, as in the paper.

Anti-windup: the state u itself is clamped to the duty range after every update (the
iterative law has no separate integrator to wind up), so leaving saturation is immediate.

SM+FF, eq. (24)-(25): u_h = Map(α_ref) + u, with u still updated by eq. (23) and clamped so
that u_h stays in 0..1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from softarm_ros.control.feedforward import FeedforwardMap
from softarm_ros.profile import field_names, reject_unknown_keys

PERCENT = 0.01  # duty per % duty
DEG_PER_RAD = 180.0 / math.pi
S_PER_MS = 1e-3


@dataclass(frozen=True)
class SlidingModeParams:
    """Eq. (23) gains in the paper's bench units (see the module docstring)."""

    gain: float = 30.0  # K, % duty per (deg/ms), per period
    manifold: float = 0.0033  # D_x, 1/ms
    period: float = 0.02  # s, Δt_ref, the controller period the gains refer to
    neutral_duty: float = 0.5  # duty the SM-only controller starts from (joint at neutral)
    lower: float = 0.0  # duty limits
    upper: float = 1.0

    def __post_init__(self) -> None:
        for name in ('gain', 'manifold', 'period'):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0.0:
                raise ValueError(f'sliding mode {name} must be finite and > 0, got {value!r}')
        if not 0.0 <= self.lower < self.upper <= 1.0:
            raise ValueError(f'duty limits must satisfy 0 <= lower < upper <= 1, got '
                             f'{self.lower}, {self.upper}')
        if not self.lower <= self.neutral_duty <= self.upper:
            raise ValueError('neutral_duty must lie within the duty limits')

    @property
    def gain_si(self) -> float:
        """K in duty·s/rad (per period)."""
        return self.gain * PERCENT * DEG_PER_RAD * S_PER_MS

    @property
    def manifold_si(self) -> float:
        """D_x in 1/s."""
        return self.manifold / S_PER_MS

    @property
    def proportional_gain(self) -> float:
        """Equivalent P gain K_SI/Δt_ref [duty/rad]."""
        return self.gain_si / self.period

    @property
    def integral_gain(self) -> float:
        """Equivalent I gain K_SI·D_SI/Δt_ref [duty/(rad·s)]."""
        return self.gain_si * self.manifold_si / self.period

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> 'SlidingModeParams':
        reject_unknown_keys(data, field_names(cls), 'sliding mode')
        return cls(**{k: float(v) for k, v in data.items()})

    @classmethod
    def from_yaml(cls, path) -> 'SlidingModeParams':
        """Load the ``joint_controller`` section of a profile."""
        from softarm_ros.profile import load_profile, section

        return cls.from_dict(section(load_profile(path), 'joint_controller'))


class SlidingModeController:
    """Eq. (23) (``feedforward=None``: SM) or eq. (25) (with a :class:`FeedforwardMap`: SM+FF).

    ``update(reference, measurement, dt) -> duty``: reference and measured joint angle [rad],
    dt [s] since the previous update (> 0); returns the duty 0..1 of rpam_1's valve (use
    :func:`antagonistic_duties` for both valves).
    """

    def __init__(self, params: SlidingModeParams | None = None,
                 feedforward: FeedforwardMap | None = None) -> None:
        self.params = params or SlidingModeParams()
        self.feedforward = feedforward
        self.reset()

    @property
    def name(self) -> str:
        return 'smff' if self.feedforward is not None else 'sm'

    def reset(self) -> None:
        """Forget the past: zero previous error; u at neutral (SM) or 0 on top of Map (SM+FF)."""
        self._u = 0.0 if self.feedforward is not None else self.params.neutral_duty
        self._previous_error = 0.0
        self._output = self.params.neutral_duty

    @property
    def state(self) -> float:
        """The iterated term u of eq. (23) (duty, or duty correction for SM+FF)."""
        return self._u

    @property
    def output(self) -> float:
        """The last duty returned."""
        return self._output

    def update(self, reference: float, measurement: float, dt: float) -> float:
        """One controller step; returns the duty 0..1 (see the class docstring)."""
        if not (np.isfinite(reference) and np.isfinite(measurement)):
            raise ValueError(f'reference and measurement must be finite, got '
                             f'{reference!r}, {measurement!r}')
        if not np.isfinite(dt) or dt <= 0.0:
            raise ValueError(f'dt must be finite and > 0, got {dt!r}')
        p = self.params
        error = float(reference) - float(measurement)  # eq. (14), C = 1
        error_rate = (error - self._previous_error) / dt
        self._previous_error = error
        step = (dt / p.period) * p.gain_si * (error_rate + p.manifold_si * error)  # eq. (23)
        offset = 0.0
        if self.feedforward is not None:
            offset = float(self.feedforward(reference))  # Map(α_ref), eq. (24)
        # Clamp the iterated state so that the output stays in range: no wind-up.
        self._u = min(max(self._u + step, p.lower - offset), p.upper - offset)
        self._output = offset + self._u  # eq. (25)
        return self._output


def antagonistic_duties(duty: float) -> np.ndarray:
    """Purely antagonistic valve scheme (section 4): [d, 1 - d] for [rpam_1, rpam_2]."""
    if not np.isfinite(duty):
        raise ValueError(f'duty must be finite, got {duty!r}')
    d = min(max(float(duty), 0.0), 1.0)
    return np.array([d, 1.0 - d])
