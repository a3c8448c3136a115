"""
Simulated two-segment arm bench: 4 valve-driven chambers, sensors and the arm's true shape.

Chamber order ``[seg1_A, seg1_B, seg2_A, seg2_B]``; the signed pressure of segment k is
``p_k = P_kA − P_kB`` (positive bends toward +y, the frame of docs/architecture.md).

Mechanics (a documented modelling choice, docs/models.md "Node suite"): the arm is
quasi-static -- its shape is the static equilibrium of the planar-arm model
(``softarm_ros.models.discretized.PlanarArm.solve``) under a dead tip load -- driven by the
*effective* segment pressures, which follow the chamber pressures through a first-order lag of
time constant ``mechanical_time_constant`` (the elastomer's viscous response). The lag filters
the 30 Hz PWM ripple of the chamber pressure the way the real actuator's inertia and damping do.

Sensing: every :meth:`ArmBench.step` integrates ``oversample`` equal sub-steps and reports the
mean of the pressure sensor's readings over them (an oversampled ADC, as the valve board does),
and the true tip heading through an IMU-like angle sensor.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

import numpy as np
from softarm_ros.models.chambers import chamber_setpoints, segment_pressures  # noqa: F401
from softarm_ros.sim.pneumatics import PneumaticParams, PneumaticPlant
from softarm_ros.sim.sampling import BOARD_OVERSAMPLE, lag_mean_through, oversampled_period
from softarm_ros.sim.sensors import board_pressure_sensor_params, Sensor, SensorParams

CHAMBERS = ('seg1_A', 'seg1_B', 'seg2_A', 'seg2_B')
PAPER_000_LOAD = 0.294  # N, vertical tip load of paper 000 Fig. 4
DEAD_LOAD = (0.0, -PAPER_000_LOAD)  # N, (Fx, Fy) in the base frame: hanging weight along -y
IMU_JOINTS = ('tip_heading',)


class ArmMechanics:
    """
    The arm's mechanics alone: chamber pressures → lagged segment pressures → static shape.

    ``update(chamber_pressures, dt)`` advances the first-order lag of time constant
    ``time_constant`` by ``dt`` with the pressures held and returns the quasi-static shape
    under ``tip_force`` (warm-started from the previous one). Used by :class:`ArmBench` and by
    a demo that takes its pressures from the simulated valve board.
    """

    def __init__(self, arm: Any, tip_force=DEAD_LOAD, time_constant: float = 0.1) -> None:
        if not math.isfinite(time_constant) or time_constant <= 0.0:
            raise ValueError('time_constant must be finite and > 0')
        self.arm = arm
        self.tip_force = tuple(float(v) for v in tip_force)
        self.time_constant = float(time_constant)
        self.effective = np.zeros(2)
        self.shape = self._solve()

    def _solve(self):
        previous = getattr(self, 'shape', None)
        angles = getattr(previous, 'angles', None)
        if angles is not None and getattr(previous, 'success', True):
            try:
                return self.arm.solve(self.effective.copy(), tip_force=self.tip_force,
                                      initial_angles=angles)
            except TypeError:  # a model without warm starts
                pass
        return self.arm.solve(self.effective.copy(), tip_force=self.tip_force)

    def update(self, chamber_pressures, dt: float):
        """Lag over ``dt`` [s] towards ``P_A − P_B`` of ``chamber_pressures`` (4,) [Pa]."""
        decay = 1.0 - math.exp(-float(dt) / self.time_constant)
        self.effective += decay * (segment_pressures(chamber_pressures) - self.effective)
        self.shape = self._solve()
        return self.shape


@dataclass(frozen=True)
class ArmReading:
    """What one bench step returns: measurements and the truth (SI units, base frame)."""

    time: float  # s, simulated time at the end of the step
    joint_names: tuple  # names of joint_positions
    pressure: np.ndarray  # (4,) Pa gauge, measured (mean of oversampled readings)
    joint_positions: np.ndarray  # (1,) rad, measured tip heading (IMU)
    true_pressure: np.ndarray  # (4,) Pa gauge, chamber pressures at the end of the step
    effective_pressure: np.ndarray  # (2,) Pa, lagged signed segment pressures driving the arm
    tip: tuple  # (x [m], y [m], heading [rad]) true tip
    points: np.ndarray  # (N+1, 2) m, true backbone


class ArmBench:
    """
    The simulated bench of the two-segment arm; deterministic for a given ``seed``.

    Parameters
    ----------
    arm : object with ``solve(pressures, tip_force) -> shape`` (``shape.tip``, ``shape.points``)
        The planar-arm model of paper 000 (``softarm_ros.models.discretized.PlanarArm``).
    pneumatics : PneumaticParams
        Valve/chamber parameters, shared by the 4 chambers.
    tip_force : (Fx, Fy) [N] in the base frame; default the 0.294 N dead load of Fig. 4.
    mechanical_time_constant : float [s], lag from chamber pressure to arm shape.
    pressure_sensor, angle_sensor : SensorParams of the pressure sensors and the tip IMU.
    oversample : int, pressure readings averaged per step.
    seed : int, seeds the chamber spread and the sensor noise.
    base_offset : (x, y) [m], where the true base sits in the model's base frame: the true
        tip and backbone points are reported shifted by it (a mounting error).

    """

    robot = 'two_segment_arm'
    n_valves = len(CHAMBERS)

    def __init__(self, arm: Any, pneumatics: PneumaticParams | None = None,
                 tip_force=DEAD_LOAD, mechanical_time_constant: float = 0.05,
                 pressure_sensor: SensorParams | None = None,
                 angle_sensor: SensorParams | None = None,
                 oversample: int = BOARD_OVERSAMPLE,
                 conductance_spread: float = 0.0, seed: int = 0,
                 base_offset=(0.0, 0.0)) -> None:
        self._arguments = {'arm': arm, 'pneumatics': pneumatics, 'tip_force': tip_force,
                           'mechanical_time_constant': mechanical_time_constant,
                           'pressure_sensor': pressure_sensor, 'angle_sensor': angle_sensor,
                           'oversample': oversample, 'conductance_spread': conductance_spread,
                           'seed': seed, 'base_offset': base_offset}
        offset = np.asarray(base_offset, dtype=float).reshape(-1)
        if offset.shape != (2,) or not np.all(np.isfinite(offset)):
            raise ValueError(f'base_offset must be two finite numbers, got {base_offset!r}')
        self.base_offset = offset
        if not math.isfinite(mechanical_time_constant) or mechanical_time_constant <= 0.0:
            raise ValueError('mechanical_time_constant must be finite and > 0')
        if int(oversample) < 1:
            raise ValueError('oversample must be >= 1')
        force = np.asarray(tip_force, dtype=float).reshape(-1)
        if force.shape != (2,) or not np.all(np.isfinite(force)):
            raise ValueError(f'tip_force must be two finite numbers, got {tip_force!r}')
        self.arm = arm
        self.tip_force = (float(force[0]), float(force[1]))
        self.time_constant = float(mechanical_time_constant)
        self.oversample = int(oversample)
        seeds = np.random.SeedSequence(seed).spawn(3)
        self.plant = PneumaticPlant(pneumatics, n_chambers=len(CHAMBERS),
                                    seed=int(seeds[0].generate_state(1)[0]),
                                    conductance_spread=conductance_spread)
        self.pressure_sensor = Sensor(pressure_sensor or board_pressure_sensor_params(
                                          self.plant.params.supply_pressure),
                                      seed=int(seeds[1].generate_state(1)[0]))
        self.angle_sensor = Sensor(angle_sensor or SensorParams(noise_std=1e-3),
                                   seed=int(seeds[2].generate_state(1)[0]))
        self._effective = np.zeros(len(CHAMBERS) // 2)
        self._shape = None  # the first solve starts from the straight arm, also after reset()
        self._shape = self._solve(self._effective.copy())

    def _solve(self, segment_pressures: np.ndarray):
        """Quasi-static shape, warm-started from the previous one when the model allows."""
        previous = getattr(self, '_shape', None)
        angles = getattr(previous, 'angles', None)
        if angles is not None and getattr(previous, 'success', True):
            try:
                return self.arm.solve(segment_pressures, tip_force=self.tip_force,
                                      initial_angles=angles)
            except TypeError:  # a model without warm starts
                pass
        return self.arm.solve(segment_pressures, tip_force=self.tip_force)

    @property
    def time(self) -> float:
        """Return simulated time [s]."""
        return self.plant.time

    @property
    def true_pressure(self) -> np.ndarray:
        """Return True chamber gauge pressures [Pa], shape (4,)."""
        return self.plant.pressure

    @property
    def shape(self):
        """Return the arm's true shape now (the model's shape object)."""
        return self._shape

    def set_duty(self, duty) -> None:
        """Command the 4 valve duties (0..1; NaN vents); wrong length raises ValueError."""
        self.plant.set_duty(duty)

    def vent(self) -> None:
        """Every valve to the venting state."""
        self.plant.vent()

    def reset(self) -> None:
        """Back to the bench as built: the same arguments, the same seed (plant contract)."""
        type(self).__init__(self, **self._arguments)

    def step(self, duty, dt: float) -> ArmReading:
        """Hold the 4 valve ``duty`` values for ``dt`` s; return the readings and the truth."""
        if not math.isfinite(dt) or dt <= 0.0:
            raise ValueError(f'dt must be finite and > 0, got {dt!r}')
        self.set_duty(duty)
        reading, ends, lengths = oversampled_period(self.plant, self.pressure_sensor, dt,
                                                    self.oversample)
        # The lag is linear: lagging each chunk's signed segment pressures is lagging the
        # segment pressures of the chamber pressures. The shape reported is the period's mean
        # (the valves' PWM makes the instantaneous one ripple about it at the PWM frequency, up
        # to +-0.4 mm at the demo's far goals): a sample at the period's end is always the same
        # PWM phase, a bias that a tracker sampling in step would feed the closed loop.
        self._effective, mean = lag_mean_through(self._effective, ends[:, 0::2] - ends[:, 1::2],
                                                 lengths, self.time_constant)
        self._shape = self._solve(mean)
        x, y, heading = (float(v) for v in self._shape.tip)
        x, y = x + float(self.base_offset[0]), y + float(self.base_offset[1])
        points = np.asarray(self._shape.points, dtype=float)
        if np.any(self.base_offset):
            points = points.copy()
            points[..., :2] += self.base_offset
        return ArmReading(
            time=self.time, joint_names=IMU_JOINTS, pressure=reading,
            joint_positions=self.angle_sensor.measure(np.array([heading])),
            true_pressure=self.plant.pressure, effective_pressure=self._effective.copy(),
            tip=(x, y, heading), points=points)
