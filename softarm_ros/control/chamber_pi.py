"""Per-chamber pressure PI controller for PWM solenoid valves (duty 0..max_duty per chamber).

``update(reference, measurement, dt) -> duty``, vectorised over chambers. The valve's steady
map duty -> pressure is monotone and saturating (softarm_ros.sim.pneumatics), so a PI with a
feedforward bias and conditional-integration anti-windup is enough to hold a setpoint:

    e = r - p
    d = clip(d0(r) + kp·e + ki·∫e dt, 0, max_duty)
    the integral only accumulates while d is not saturated in the direction of e
    (conditional integration, Åström & Hägglund, *Advanced PID Control*, §3.5).

The feedforward ``d0(r) = r / supply_pressure`` is the duty that would hold ``r`` if the fill
and vent conductances were equal and the chamber linear; the integral removes what remains.
A setpoint of 0 Pa (or below) vents: duty 0 and integral reset, so a vented chamber does not
wind up against atmosphere. Gains are in duty per Pa and duty per Pa·s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ChamberPIParams:
    """Gains and limits of the chamber PI (SI units, duty 0..1)."""

    kp: float = 2.0e-5  # duty per Pa
    ki: float = 1.0e-4  # duty per (Pa·s)
    supply_pressure: float = 100e3  # Pa gauge, for the feedforward bias
    max_duty: float = 1.0  # 0..1, a safety limit
    vent_below: float = 1.0  # Pa: a setpoint at or below this vents the chamber

    def __post_init__(self) -> None:
        for name in ('kp', 'ki'):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0.0:
                raise ValueError(f'{name} must be finite and >= 0, got {value!r}')
        if not np.isfinite(self.supply_pressure) or self.supply_pressure <= 0.0:
            raise ValueError(f'supply_pressure must be > 0, got {self.supply_pressure!r}')
        if not 0.0 < self.max_duty <= 1.0:
            raise ValueError(f'max_duty must be in (0, 1], got {self.max_duty!r}')


class ChamberPI:
    """PI pressure control of ``n`` chambers; state: one integral per chamber."""

    def __init__(self, params: ChamberPIParams | None = None, n_chambers: int = 1) -> None:
        if n_chambers < 1:
            raise ValueError(f'n_chambers must be >= 1, got {n_chambers}')
        self.params = params or ChamberPIParams()
        self.n_chambers = int(n_chambers)
        self.reset()

    def reset(self) -> None:
        """Zero the integrals."""
        self._integral = np.zeros(self.n_chambers)

    def _vector(self, values, what: str) -> np.ndarray:
        array = np.asarray(values, dtype=float).reshape(-1)
        if array.shape != (self.n_chambers,):
            raise ValueError(f'expected {self.n_chambers} {what} values, got {array.size}')
        if not np.all(np.isfinite(array)):
            raise ValueError(f'{what} must be finite, got {array.tolist()}')
        return array

    def update(self, reference, measurement, dt: float) -> np.ndarray:
        """Duty per chamber (0..max_duty) for setpoints ``reference`` [Pa] and readings [Pa].

        ``dt`` [s] is the time since the previous update. Bad input raises ``ValueError`` and
        leaves the state unchanged.
        """
        r = self._vector(reference, 'reference')
        p = self._vector(measurement, 'measurement')
        if not np.isfinite(dt) or dt <= 0.0:
            raise ValueError(f'dt must be finite and > 0, got {dt!r}')
        c = self.params
        error = r - p
        bias = r / c.supply_pressure
        candidate = self._integral + c.ki * error * dt
        unclipped = bias + c.kp * error + candidate
        saturated_high = (unclipped > c.max_duty) & (error > 0)
        saturated_low = (unclipped < 0.0) & (error < 0)
        integral = np.where(saturated_high | saturated_low, self._integral, candidate)
        vent = r <= c.vent_below
        integral = np.where(vent, 0.0, integral)
        duty = np.clip(bias + c.kp * error + integral, 0.0, c.max_duty)
        duty = np.where(vent, 0.0, duty)
        self._integral = integral
        return duty
