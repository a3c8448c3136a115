"""
Simulated extensor muscle: PWM valve -> chamber pressure -> length lag -> ultrasonic sensor.

Chain (paper 003, sections 3-4; docs/models.md):

1. the shared :class:`~softarm_ros.sim.pneumatics.PneumaticPlant` (one valve, one chamber)
   turns the duty cycle into gauge pressure; the extensor defaults
   (:func:`extensor_pneumatic_params`) use a 600 kPa supply (the paper tests up to 500 kPa)
   and a muscle-sized volume;
2. the equilibrium length is the model's loaded length
   (:meth:`ExtensorMuscle.loaded_length`, eq. 1-2 and section 6) at that pressure;
3. the true length follows it through a first-order lag that is slower on contraction than on
   elongation (the hysteresis of Fig. 3 and Fig. 9: "the contracting time is more than the
   elongation time");
4. an HC-SR04-like ultrasonic sensor (3 mm resolution, 1 mm noise) reports the length.

:class:`ExtensorPlant` is free of ROS; ``step(duty, dt)`` advances it and returns the reading.
:class:`ExtensorArmPlant` is the four-muscle arm on four valves (pressures and pose).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Callable, ClassVar, Mapping

import numpy as np
from softarm_ros.models.extensor_arm import ArmPose, ExtensorArm
from softarm_ros.models.extensor_muscle import ExtensorMuscle
from softarm_ros.schema import build
from softarm_ros.sim.pneumatics import PneumaticParams, PneumaticPlant, pneumatics_from_profile
from softarm_ros.sim.sensors import pressure_sensor_params, Sensor, SensorParams


def extensor_pneumatic_params(**overrides: float) -> PneumaticParams:
    """
    Valve + chamber defaults for the 30 cm extensor muscle (any field can be overridden).

    600 kPa supply; 250 cm^3 chamber (the 3.3 cm x 30 cm muscle is 257 cm^3 at rest);
    sonic conductances of a small solenoid valve (about 240 NL/min), the exhaust 1.5 times
    the inlet so that the steady length spreads over duties 0.3..0.7; at full duty the
    pressure rises about 50 kPa per 0.1 s sample, slow enough for the one-step NARMA-L2
    model to be nearly affine in the duty (docs/models.md); a 1 ms
    integration step (33 steps per 30 Hz PWM period) to keep the plant cheap.
    """
    values: dict[str, float] = {
        'supply_pressure': 600e3,  # Pa gauge
        'volume': 250e-6,  # m^3
        'inlet_conductance': 4.0e-9,  # m^3/(s Pa), about 240 NL/min
        'exhaust_conductance': 6.0e-9,  # m^3/(s Pa)
        'step': 1.0e-3,  # s
    }
    values.update(overrides)
    return PneumaticParams(**values)


def ultrasonic_sensor_params(resolution: float = 3e-3, noise_std: float = 1e-3,
                             lower: float = 0.02, upper: float = 4.0) -> SensorParams:
    """HC-SR04-like range sensor [m]: 3 mm ranging resolution, 1 mm noise, 2 cm..4 m range."""
    return SensorParams(noise_std=noise_std, resolution=resolution, lower=lower, upper=upper)


@dataclass(frozen=True)
class ExtensorPlantParams:
    """Mechanical lag, payload and length sensor of the simulated muscle (SI)."""

    SECTION: ClassVar[str] = 'extensor_plant'

    elongation_time_constant: float = 0.03  # s, first-order lag while lengthening
    contraction_time_constant: float = 0.06  # s, slower while shortening (hysteresis)
    load: float = 0.0  # kg, hanging payload (section 6)
    sensor_resolution: float = 3e-3  # m, HC-SR04 ranging resolution
    sensor_noise: float = 1e-3  # m, standard deviation of the reading
    lag_step: float = 5e-3  # s, update interval of the length lag inside step()

    def __post_init__(self) -> None:
        for name in ('elongation_time_constant', 'contraction_time_constant', 'lag_step'):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0.0:
                raise ValueError(f'{name} must be finite and > 0, got {value!r}')
        for name in ('load', 'sensor_resolution', 'sensor_noise'):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0.0:
                raise ValueError(f'{name} must be finite and >= 0, got {value!r}')

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = 'profile') -> 'ExtensorPlantParams':
        """Build from an ``extensor_plant`` profile section (the typed loader's checks)."""
        return build(cls, data, where, cls.SECTION)


class ExtensorPlant:
    """
    One extensor muscle on one PWM valve, with an ultrasonic length sensor; seeded.

    Parameters
    ----------
    muscle : ExtensorMuscle
        Static length law and load effect.
    params : ExtensorPlantParams
        Lag time constants, payload, sensor.
    pneumatics : PneumaticParams
        Valve and chamber; default :func:`extensor_pneumatic_params`.
    seed : int or None
        Seeds the sensor noise (same seed, same readings).

    """

    def __init__(self, muscle: ExtensorMuscle | None = None,
                 params: ExtensorPlantParams | None = None,
                 pneumatics: PneumaticParams | None = None, seed: int | None = 0) -> None:
        self.muscle = muscle or ExtensorMuscle()
        self.params = params or ExtensorPlantParams()
        self.pneumatics = PneumaticPlant(pneumatics or extensor_pneumatic_params(), 1, seed=seed)
        self.sensor_params = ultrasonic_sensor_params(self.params.sensor_resolution,
                                                      self.params.sensor_noise)
        self._seed = seed
        self.reset()

    @classmethod
    def from_profile(cls, profile: Mapping[str, Any], seed: int | None = 0) -> 'ExtensorPlant':
        """
        Build from a loaded profile.

        Sections ``extensor`` and optional ``pneumatics`` (PneumaticParams keys over
        :func:`extensor_pneumatic_params`) and ``extensor_plant``.
        """
        from softarm_ros.profile import section

        where = str(profile.get('_path', 'profile'))
        muscle = ExtensorMuscle.from_dict(section(profile, 'extensor'), where)
        pneumatics = pneumatics_from_profile(profile, base=extensor_pneumatic_params())
        params = ExtensorPlantParams.from_dict(profile.get('extensor_plant') or {}, where)
        return cls(muscle, params, pneumatics, seed=seed)

    def reset(self) -> None:
        """Vent, time to zero, muscle at its (loaded) rest length, sensor re-seeded."""
        self.pneumatics.reset()
        self._length = float(self.equilibrium_length(0.0))
        self._sensor = Sensor(self.sensor_params, seed=self._seed)

    @property
    def time(self) -> float:
        """Return simulated time since reset [s]."""
        return self.pneumatics.time

    @property
    def pressure(self) -> float:
        """Chamber gauge pressure [Pa]."""
        return float(self.pneumatics.pressure[0])

    @property
    def length(self) -> float:
        """Return True muscle length [m]."""
        return self._length

    @property
    def duty(self) -> float:
        """Commanded duty 0..1."""
        return float(self.pneumatics.duty[0])

    def equilibrium_length(self, pressure: float) -> float:
        """
        Return static length [m] at gauge pressure [Pa] with the plant's payload.

        Eq. 1-2, sec. 6.
        """
        return float(self.muscle.loaded_length(pressure, self.params.load))

    def measure(self) -> float:
        """One ultrasonic reading of the current length [m]."""
        return float(self._sensor.measure(self._length))

    def step(self, duty: float, dt: float) -> float:
        """Hold ``duty`` (0..1, clipped) for ``dt`` seconds; return the measured length [m]."""
        if not np.isfinite(dt) or dt <= 0.0:
            raise ValueError(f'dt must be finite and > 0, got {dt!r}')
        self.pneumatics.set_duty([duty])
        p = self.params
        n_sub = max(1, int(round(dt / p.lag_step)))
        sub = dt / n_sub
        for _ in range(n_sub):
            target = self.equilibrium_length(self.pneumatics.advance(sub)[0])
            tau = (p.elongation_time_constant if target >= self._length
                   else p.contraction_time_constant)
            # Exact update of the first-order lag over one sub-step (pressure held).
            self._length = target + (self._length - target) * math.exp(-sub / tau)
        return self.measure()


# --------------------------------------------------------------------------------------------
# Closed-loop runs (used by `softarm sim extensor`, the tests and the ROS sim node's checks)
# --------------------------------------------------------------------------------------------

def step_reference(low: float, high: float, frequency: float) -> Callable[[float], float]:
    """Square wave [m]: ``low`` for the first half of each period 1/``frequency``, then high."""
    if not frequency > 0.0:
        raise ValueError(f'frequency must be > 0, got {frequency!r}')
    return lambda t: low if (t * frequency) % 1.0 < 0.5 - 1e-9 else high


def sine_reference(mean: float, amplitude: float, frequency: float) -> Callable[[float], float]:
    """Sine [m]: mean + amplitude sin(2 pi f t)."""
    if not frequency > 0.0:
        raise ValueError(f'frequency must be > 0, got {frequency!r}')
    return lambda t: mean + amplitude * math.sin(2.0 * math.pi * frequency * t)


@dataclass
class ClosedLoopRun:
    """
    One closed-loop record sampled every ``dt``: arrays of shape (N,).

    ``reference[k]`` is the length wanted at ``t[k]``, ``length`` the true and ``measured``
    the sensed length at ``t[k]``, ``duty[k]`` the duty held over (t[k] - dt, t[k]] and
    ``pressure`` the gauge pressure at ``t[k]`` [Pa].
    """

    t: np.ndarray
    reference: np.ndarray
    length: np.ndarray
    measured: np.ndarray
    duty: np.ndarray
    pressure: np.ndarray


def run_closed_loop(plant: ExtensorPlant, controller, reference: Callable[[float], float],
                    duration: float, dt: float) -> ClosedLoopRun:
    """
    Run ``controller.update(r(t + dt), measurement, dt) -> duty`` on ``plant`` from reset.

    The controller is asked, at each sample t, for the duty that brings the length to the
    reference of the next sample t + dt.
    """
    if not np.isfinite(duration) or duration <= 0.0 or not np.isfinite(dt) or dt <= 0.0:
        raise ValueError('duration and dt must be finite and > 0')
    plant.reset()
    controller.reset()
    n = int(round(duration / dt))
    out = np.empty((n, 6))
    measured = plant.measure()
    for k in range(n):
        t_next = (k + 1) * dt
        target = float(reference(t_next))
        duty = float(controller.update(target, measured, dt))
        measured = plant.step(duty, dt)
        out[k] = (t_next, target, plant.length, measured, duty, plant.pressure)
    return ClosedLoopRun(*out.T.copy())


def plateau_errors(run: ClosedLoopRun, frequency: float, settled: float = 0.3
                   ) -> np.ndarray:
    """
    Steady-state error [m] of each plateau of a step reference at ``frequency``.

    Each half period is one plateau; its error is the mean true length over the last
    ``settled`` fraction of the plateau minus the reference. Incomplete plateaus are skipped.
    """
    half = 0.5 / frequency
    index = np.floor(run.t / half + 1e-9).astype(int)  # t in [j half, (j+1) half) -> j
    errors = []
    for j in range(int(np.floor(run.t[-1] / half + 1e-9))):
        start = j * half
        mask = (index == j) & (run.t >= start + (1.0 - settled) * half - 1e-9)
        if np.any(mask):
            errors.append(float(np.mean(run.length[mask] - run.reference[mask])))
    return np.array(errors)


# --------------------------------------------------------------------------------------------
# The four-muscle arm on four valves (for the simulated hardware of the extensor arm)
# --------------------------------------------------------------------------------------------

#: 0-100 psi gauge pressure sensor [Pa] for the extensor chambers (the 600 kPa supply).
EXTENSOR_PRESSURE_FULL_SCALE = 689.5e3


class ExtensorArmPlant:
    """
    Four extensor muscles ``[central, m1, m2, m3]`` on four PWM valves, seeded.

    Pressures come from one shared :class:`PneumaticPlant` with four chambers (extensor
    valve defaults unless given); the arm's shape is the static model of sections 7-8 at
    the current pressures (pressure dynamics dominate; eq. 12 has no dynamics of its own).
    ``step(duties, dt)`` returns the measured pressures [Pa] (0-100 psi sensors on a 10-bit
    ADC); ``measure_bending()`` an MPU-6050-like reading of (bending, direction) [rad].
    """

    def __init__(self, arm: ExtensorArm | None = None, pneumatics: PneumaticParams | None = None,
                 load: float = 0.0, seed: int | None = 0, bending_noise: float = 0.005) -> None:
        if not np.isfinite(load) or load < 0.0:
            raise ValueError(f'load must be finite and >= 0 kg, got {load!r}')
        if not np.isfinite(bending_noise) or bending_noise < 0.0:
            raise ValueError('bending_noise must be finite and >= 0 rad')
        self.arm = arm or ExtensorArm()
        self.arm.bending_angle(0.0, load)  # load within the range of eq. 12, or ValueError
        self.load = float(load)
        self.pneumatics = PneumaticPlant(pneumatics or extensor_pneumatic_params(), 4, seed=seed)
        self._seed = seed
        self._bending_noise = float(bending_noise)
        self.reset()

    @classmethod
    def from_profile(cls, profile: Mapping[str, Any], seed: int | None = 0,
                     load: float = 0.0) -> 'ExtensorArmPlant':
        """From sections ``extensor``, ``extensor_arm`` and optional ``pneumatics``."""
        from softarm_ros.profile import section

        where = str(profile.get('_path', 'profile'))
        arm = ExtensorArm.from_dict(section(profile, 'extensor_arm'), where=where,
                                    muscle=ExtensorMuscle.from_dict(section(profile, 'extensor'),
                                                                    where))
        return cls(arm, pneumatics_from_profile(profile, base=extensor_pneumatic_params()),
                   load=load, seed=seed)

    def reset(self) -> None:
        """Vent all four chambers, time to zero, sensors re-seeded."""
        self.pneumatics.reset()
        rng_seed = None if self._seed is None else self._seed + 1
        self._pressure_sensor = Sensor(pressure_sensor_params(EXTENSOR_PRESSURE_FULL_SCALE),
                                       seed=self._seed)
        self._rng = np.random.default_rng(rng_seed)

    @property
    def time(self) -> float:
        """Return simulated time since reset [s]."""
        return self.pneumatics.time

    @property
    def pressure(self) -> np.ndarray:
        """Return True gauge pressures [Pa], shape (4,)."""
        return self.pneumatics.pressure

    def step(self, duties, dt: float) -> np.ndarray:
        """Hold ``duties`` (4 values, 0..1) for ``dt`` s; return measured pressures [Pa] (4,)."""
        if not np.isfinite(dt) or dt <= 0.0:
            raise ValueError(f'dt must be finite and > 0, got {dt!r}')
        self.pneumatics.set_duty(duties)
        self.pneumatics.advance(dt)
        return self._pressure_sensor.measure(self.pressure)

    def pose(self) -> ArmPose:
        """Return the true tip pose at the current pressures (base frame, z along the axis)."""
        return self.arm.pose(self.pressure, self.load)

    def backbone(self, samples: int = 21) -> np.ndarray:
        """Return the true backbone points [m], (samples, 3), base first."""
        return self.arm.backbone(self.pressure, self.load, samples)

    def measure_bending(self) -> tuple[float, float]:
        """
        Noisy (bending, direction) [rad].

        The tip-angle vector of eq. 13 plus Gaussian noise of ``bending_noise`` per component (0.3
        deg, MPU-6050-like).
        """
        vector = self.arm.bending_vector(self.pressure, self.load)
        vector = vector + self._rng.normal(0.0, self._bending_noise, 2)
        bending = float(np.hypot(*vector))
        return bending, float(np.arctan2(vector[1], vector[0])) if bending > 0.0 else 0.0
