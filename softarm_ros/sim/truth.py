"""
A simulated robot that is not the model, and a simulated tip tracker (ROS-free).

Profile section ``truth`` (planar arm): the robot the simulator runs may differ from the model
the IK and shape estimation use -- stiffer (``stiffness_scale`` multiplies every segment's E),
a heavier or lighter dead load (``load_scale``), a base mounted ``base_offset`` away from where
the model puts it. Without the section the truth is the model. The Timoshenko segment's E and
G scale together (:func:`true_segment_section`); the extensor arm's muscles take the pressure
scale (:func:`true_extensor_arm_tip`).

:class:`SimulatedTracker` stands in for a camera or motion-capture system: it samples the true
tip at ``tracker_rate`` on the simulation's clock, adds white noise (``tracker_noise``, per
axis), drops a sample with probability ``tracker_dropout`` and delivers each after
``tracker_latency``; seeded, so the same seed gives the same measurements.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math
from typing import Any, ClassVar, Mapping

import numpy as np
from softarm_ros.schema import build, quantity


@dataclass(frozen=True)
class TruthParams:
    """The profile's ``truth`` section: how the simulated robot differs from the model."""

    SECTION: ClassVar[str] = 'truth'

    stiffness_scale: float = quantity(1.0, low=0.2, high=5.0,
                                      doc="true Young's modulus / the model's, every segment "
                                          "(extensor arm: the muscles' pressure scale)")
    load_scale: float = quantity(1.0, low=0.0, high=5.0,
                                 doc="true dead load / the model's (the arm section's)")
    base_offset: tuple[float, float] = quantity((0.0, 0.0), unit='m',
                                                doc='true base position in the model base '
                                                    'frame (x, y)')
    tracker_rate: float = quantity(60.0, unit='Hz', low=0.0, high=1000.0,
                                   doc='simulated tip tracker samples per second (0: none)')
    tracker_noise: float = quantity(3e-4, unit='m', low=0.0, high=0.01,
                                    doc='tracker noise, standard deviation per axis')
    tracker_latency: float = quantity(0.03, unit='s', low=0.0, high=1.0,
                                      doc='delay from a sample to its delivery')
    tracker_dropout: float = quantity(0.0, low=0.0, high=0.9,
                                      doc='probability that a sample is lost')


def truth_params(profile: Mapping[str, Any]) -> TruthParams | None:
    """Return the profile's ``truth`` section, or ``None`` when it has none (truth = model)."""
    if 'truth' not in profile:
        return None
    return build(TruthParams, profile.get('truth') or {}, str(profile.get('_path', 'profile')),
                 'truth')


def true_arm_section(arm: Mapping[str, Any], truth: TruthParams | None) -> dict:
    """Return the true robot's ``arm`` section: every segment's E times ``stiffness_scale``."""
    out = dict(arm)
    if truth is None or truth.stiffness_scale == 1.0:
        return out
    segments = []
    for segment in arm.get('segments', []):
        segment = dict(segment)
        segment['youngs_modulus'] = float(segment['youngs_modulus']) * truth.stiffness_scale
        segments.append(segment)
    out['segments'] = segments
    return out


def true_segment_section(segment: Mapping[str, Any], truth: TruthParams | None) -> dict:
    """
    Return the true Timoshenko segment's section: E and G times ``stiffness_scale``.

    Both moduli scale together (the same rubber, stiffer: G = E / 3 stays true).
    """
    out = dict(segment)
    if truth is None or truth.stiffness_scale == 1.0:
        return out
    for name in ('youngs_modulus', 'shear_modulus'):
        if name in out:
            out[name] = float(out[name]) * truth.stiffness_scale
    return out


def true_extensor_arm_tip(arm: Any, truth: TruthParams | None):
    """
    Return the true extensor arm's tip [m] as a function of its 4 chamber pressures [Pa].

    The muscles' elastomer ``stiffness_scale`` times stiffer: at pressure ``p`` a muscle extends
    and bends as the model's does at ``p / stiffness_scale`` (a linear elastic reading: the
    pressure's work against a stiffer wall; paper 003 fits each muscle's characteristic, so a
    stiffer batch shifts it along the pressure axis). ``load_scale`` has no effect: the arm's
    model carries no dead load. ``arm``: the model's
    :class:`~softarm_ros.models.extensor_arm.ExtensorArm`.
    """
    scale = 1.0 if truth is None else float(truth.stiffness_scale)

    def tip(pressures):
        return arm.tip_position(np.asarray(pressures, dtype=float) / scale)

    return tip


class SimulatedTracker:
    """
    Tip measurements [m] from the true tip: sampled, noisy, late, sometimes lost.

    ``advance(t0, t1, tip)`` samples the (held) true ``tip`` at every tracker instant in
    ``(t0, t1]`` [s, simulation time]; ``due(t)`` returns the measurements delivered by ``t``
    as ``(sample time [s], measured tip (D,) [m])``, oldest first.
    """

    def __init__(self, params: TruthParams, seed: int = 0) -> None:
        self.params = params
        self.period = 1.0 / params.tracker_rate if params.tracker_rate > 0 else math.inf
        self._rng = np.random.default_rng(np.random.SeedSequence([int(seed), 16]))
        self._next = 0.0
        self._queue: deque = deque()
        self.samples = 0
        self.dropped = 0

    def advance(self, t0: float, t1: float, tip) -> None:
        """Sample the true ``tip`` [m], held over ``(t0, t1]`` [s]."""
        tip = np.asarray(tip, dtype=float).reshape(-1)
        self._next = max(self._next, t0)
        while self._next <= t1 + 1e-12:
            t = self._next
            self._next += self.period
            if self.params.tracker_dropout > 0 and self._rng.random() < \
                    self.params.tracker_dropout:
                self.dropped += 1
                continue
            noise = self._rng.normal(0.0, self.params.tracker_noise, tip.size) \
                if self.params.tracker_noise > 0 else 0.0
            self.samples += 1
            self._queue.append((t, tip + noise))

    def due(self, now: float) -> list[tuple[float, np.ndarray]]:
        """Return (and forget) the measurements whose latency has passed by ``now`` [s]."""
        out = []
        while self._queue and self._queue[0][0] + self.params.tracker_latency <= now + 1e-12:
            out.append(self._queue.popleft())
        return out
