"""
Chamber pressure controller: PI in velocity form on the pressure sensor, one per chamber.

Used by the arm's pressure_controller_node to track Pa setpoints with PWM valves (the shared
plant :mod:`softarm_ros.sim.pneumatics`). Same shape as the joint controllers:
``update(reference, measurement, dt) -> duty``, vectorised over chambers (arrays of shape
(n_chambers,)); ``reset()``.

Law (per chamber, e = p_ref - p):

    u_k = clip(u_{k-1} + K_p·(e_k - e_{k-1}) + K_i·dt·e_k, 0, 1)

plus three safety rules: a setpoint at or below ``vent_below`` vents the chamber (duty 0, state
reset) so that "zero pressure" really is atmosphere; a setpoint at or above the supply
saturates (duty 1); and a measurement that is not finite or lies outside
``[min_measurement, max_measurement]`` (the sensor's range with a margin) is no reading at
all, so every chamber vents (duty 0) and the state is reset rather than answering it. The
state is the clamped duty itself, so there is no wind-up. The defaults
are tuned on the default :class:`~softarm_ros.sim.pneumatics.PneumaticParams` (138 kPa supply,
20 cm³) and checked at a 100 kPa supply (test/test_pressure_controller.py): steps from 0 to
30..100 kPa settle (PWM-period average) within ±3 kPa in under 0.8 s with the 10-bit sensor
model at 100 Hz, steady error under 1.5 kPa; the 30 Hz PWM ripple itself is ±5..7 kPa.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, ClassVar, Mapping

import numpy as np
from softarm_ros.control.plausibility import pressure_range
from softarm_ros.schema import build, quantity

DEFAULT_SENSOR_FULL_SCALE = 206.8e3  # Pa: the valve board's 0-30 psi sensors
DEFAULT_MEASUREMENT_RANGE = pressure_range(DEFAULT_SENSOR_FULL_SCALE)  # Pa, -10 %..110 %


@dataclass(frozen=True)
class PressureControllerParams:
    """
    PI gains and limits (SI: duty per Pa, duty per Pa·s, Pa).

    The profile's ``pressure_controller`` section. The defaults suit the default pneumatic plant
    (138 kPa supply, 20 cm³); each robot's profile gives its own gains.
    """

    SECTION: ClassVar[str] = 'pressure_controller'

    proportional_gain: float = quantity(3.0e-6, unit='duty/Pa', low=0.0, high=1e-2,
                                        doc='proportional gain K_p')
    integral_gain: float = quantity(4.0e-5, unit='duty/(Pa s)', low=0.0, high=1e-1,
                                    doc='integral gain K_i')
    vent_below: float = quantity(500.0, unit='Pa', low=0.0, high=1e5,
                                 doc='a setpoint at or below this vents the chamber')
    lower: float = quantity(0.0, low=0.0, high=1.0, doc='lowest duty')
    upper: float = quantity(1.0, low=0.0, high=1.0, doc='highest duty')
    min_measurement: float = quantity(DEFAULT_MEASUREMENT_RANGE[0], unit='Pa',
                                      doc='lowest plausible reading (inclusive)')
    max_measurement: float = quantity(DEFAULT_MEASUREMENT_RANGE[1], unit='Pa',
                                      doc='highest plausible reading (inclusive)')

    def __post_init__(self) -> None:
        for name in ('proportional_gain', 'integral_gain'):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0.0:
                raise ValueError(f'{name} must be finite and >= 0, got {value!r}')
        if not np.isfinite(self.vent_below):
            raise ValueError('vent_below must be finite')
        if not 0.0 <= self.lower < self.upper <= 1.0:
            raise ValueError('duty limits must satisfy 0 <= lower < upper <= 1')
        if not (np.isfinite(self.min_measurement) and np.isfinite(self.max_measurement)
                and self.min_measurement < self.max_measurement):
            raise ValueError('need finite min_measurement < max_measurement [Pa]')

    @classmethod
    def from_dict(cls, data: Mapping[str, Any],
                  where: str = 'profile') -> 'PressureControllerParams':
        """Build from a ``pressure_controller`` section (the typed loader's checks)."""
        return build(cls, data, where, cls.SECTION)

    def on_board(self, max_duty: float, pressure_full_scale: float) -> 'PressureControllerParams':
        """
        Return these gains limited to a board: its duty ceiling and its sensor's readings.

        ``max_duty`` (0..1) caps the duty; the plausible readings are those of a sensor of
        ``pressure_full_scale`` [Pa] (:func:`~softarm_ros.control.plausibility.pressure_range`:
        the extensor arm's sensor reads to 600 kPa, so the default 207 kPa range would take its
        readings for a broken sensor and vent). ``pressure_controller_node`` and the lockstep
        tip loop both build their PI this way.
        """
        low, high = pressure_range(pressure_full_scale)
        return replace(self, upper=max(max_duty, 1e-9), min_measurement=low, max_measurement=high)

    @classmethod
    def from_yaml(cls, path) -> 'PressureControllerParams':
        """Load the ``pressure_controller`` section of a profile."""
        from softarm_ros.profile import load_profile, section

        return cls.from_dict(section(load_profile(path), 'pressure_controller'))


class PressureController:
    """Velocity-form PI per chamber; see the module docstring."""

    def __init__(self, n_chambers: int = 1, params: PressureControllerParams | None = None
                 ) -> None:
        if int(n_chambers) < 1:
            raise ValueError(f'n_chambers must be >= 1, got {n_chambers}')
        self.n_chambers = int(n_chambers)
        self.params = params or PressureControllerParams()
        self.reset()

    def reset(self) -> None:
        """All chambers vented (duty 0), no previous error."""
        self._duty = np.zeros(self.n_chambers)
        self._previous_error = np.zeros(self.n_chambers)

    @property
    def duty(self) -> np.ndarray:
        """Last duties returned, shape (n_chambers,)."""
        return self._duty.copy()

    def _vector(self, name: str, value) -> np.ndarray:
        v = np.asarray(value, dtype=float).reshape(-1)
        if v.size == 1 and self.n_chambers > 1:
            v = np.full(self.n_chambers, v[0])
        if v.shape != (self.n_chambers,) or not np.all(np.isfinite(v)):
            raise ValueError(f'{name} must be {self.n_chambers} finite value(s), got {value!r}')
        return v

    def measurement_problem(self, measurement) -> str | None:
        """Why ``measurement`` [Pa] is no reading to control on, or None if it is one."""
        meas = np.asarray(measurement, dtype=float).reshape(-1)
        if meas.shape != (self.n_chambers,):
            return f'{meas.size} pressures for {self.n_chambers} chambers'
        p = self.params
        bad = ~(np.isfinite(meas) & (meas >= p.min_measurement) & (meas <= p.max_measurement))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            return (f'pressure[{i}] = {meas[i]} Pa is not within [{p.min_measurement:.0f}, '
                    f'{p.max_measurement:.0f}] Pa')
        return None

    def update(self, reference, measurement, dt: float) -> np.ndarray:
        """
        Duties 0..1, shape (n_chambers,), for setpoints and measured pressures [Pa gauge].

        A measurement with a non-finite or out-of-range value (:meth:`measurement_problem`)
        vents every chamber: all-zero duties, state reset.
        """
        ref = self._vector('reference', reference)
        if not np.isfinite(dt) or dt <= 0.0:
            raise ValueError(f'dt must be finite and > 0, got {dt!r}')
        meas = np.asarray(measurement, dtype=float).reshape(-1)
        if meas.size == 1 and self.n_chambers > 1:
            meas = np.full(self.n_chambers, meas[0])
        if meas.shape != (self.n_chambers,):
            raise ValueError(f'measurement must be {self.n_chambers} value(s), '
                             f'got {measurement!r}')
        if self.measurement_problem(meas) is not None:
            self.reset()
            return self._duty.copy()
        p = self.params
        error = ref - meas
        step = p.proportional_gain * (error - self._previous_error) + p.integral_gain * dt * error
        duty = np.clip(self._duty + step, p.lower, p.upper)
        vent = ref <= p.vent_below
        duty[vent] = 0.0
        error[vent] = 0.0
        self._previous_error = error
        self._duty = duty
        return duty.copy()
