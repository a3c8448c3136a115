"""Build the simulated bench a robot profile describes (ROS-free; used by sim_hardware_node).

A profile's ``pneumatics`` section gives :class:`PneumaticParams` keys, its ``hardware``
section the board's limits (``max_pressure`` per chamber [Pa], ``max_duty``, ``watchdog`` [s])
and its ``sim`` section the bench's own knobs (mechanical lag, tip load, sensor noise). Which
bench is built follows from the model sections present: ``arm`` → :class:`ArmBench`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from softarm_ros.profile import ProfileError, section
from softarm_ros.sim.pneumatics import PneumaticParams

# The board's keys (shared with the hardware link, config/valve_board.yaml).
HARDWARE_KEYS = {'name', 'valves', 'sensors', 'encoders', 'pwm_frequency', 'watchdog',
                 'report_period', 'max_pressure', 'max_duty', 'baud', 'pressure_full_scale',
                 'pressure_noise', 'encoder_counts_per_revolution'}
HARDWARE_DEFAULTS = {'max_pressure': 120e3, 'max_duty': 1.0, 'watchdog': 0.5,
                     'report_period': 1.0 / 30.0}
SIM_KEYS = {'mechanical_time_constant', 'tip_force', 'pressure_noise', 'angle_noise',
            'oversample', 'conductance_spread'}


def _checked(profile: Mapping[str, Any], name: str, known) -> dict:
    data = section(profile, name) if name in profile else {}
    unknown = sorted(set(data) - set(known))
    if unknown:
        where = profile.get('_path', 'profile')
        raise ProfileError(f'{where}: unknown key(s) {unknown} in "{name}"; '
                           f'known: {sorted(known)}')
    return data


def hardware_limits(profile: Mapping[str, Any]) -> dict[str, Any]:
    """The ``hardware`` section with defaults: max_pressure [Pa], max_duty, watchdog [s],
    report_period [s] and the derived ``sensor_rate`` = 1 / report_period [Hz].

    ``max_pressure`` may be one value or one per chamber; the smallest applies to all (a
    node parameter holds one number).
    """
    data = {**HARDWARE_DEFAULTS, **_checked(profile, 'hardware', HARDWARE_KEYS)}
    limit = data['max_pressure']
    data['max_pressure'] = float(min(limit) if isinstance(limit, (list, tuple)) else limit)
    for key in ('max_duty', 'watchdog', 'report_period'):
        data[key] = float(data[key])
    if not data['report_period'] > 0.0:
        raise ProfileError(f'hardware.report_period must be > 0, got {data["report_period"]}')
    data['sensor_rate'] = 1.0 / data['report_period']
    return data


def pneumatic_params(profile: Mapping[str, Any]) -> PneumaticParams:
    """The profile's ``pneumatics`` section as :class:`PneumaticParams` (defaults if absent)."""
    data = section(profile, 'pneumatics') if 'pneumatics' in profile else {}
    return PneumaticParams.from_dict(data)


def arm_operating_point(profile: Mapping[str, Any]) -> tuple[tuple, float]:
    """``((Fx, Fy) dead load [N], max |signed pressure| [Pa])`` from the ``arm`` section."""
    from softarm_ros.models.discretized import arm_operating_point as operating_point

    load, max_pressure = operating_point(section(profile, 'arm'))
    return (float(load[0]), float(load[1])), float(max_pressure)


def arm_model(profile: Mapping[str, Any]):
    """The planar arm of the profile's ``arm`` section (softarm_ros.models.discretized)."""
    from softarm_ros.models.discretized import PlanarArm

    return PlanarArm.from_dict(section(profile, 'arm'))


def build_bench(profile: Mapping[str, Any], seed: int = 0):
    """The simulated bench for ``profile``; raises ProfileError when it names no known robot."""
    sim = _checked(profile, 'sim', SIM_KEYS)
    pneumatics = pneumatic_params(profile)
    if 'arm' in profile:
        from softarm_ros.sim.arm import ArmBench
        from softarm_ros.sim.sensors import SensorParams, board_pressure_sensor_params

        pressure = board_pressure_sensor_params(pneumatics.supply_pressure,
                                         float(sim.get('pressure_noise', 300.0)))
        return ArmBench(
            arm_model(profile), pneumatics,
            tip_force=sim.get('tip_force', arm_operating_point(profile)[0]),
            mechanical_time_constant=float(sim.get('mechanical_time_constant', 0.1)),
            pressure_sensor=pressure,
            angle_sensor=SensorParams(noise_std=float(sim.get('angle_noise', 1e-3))),
            oversample=int(sim.get('oversample', 8)),
            conductance_spread=float(sim.get('conductance_spread', 0.0)), seed=seed)
    if 'joint' in profile:
        return JointBench(profile, seed=seed,
                          pressure_noise=float(sim.get('pressure_noise', 300.0)))
    if 'extensor' in profile and 'extensor_arm' not in profile:
        return ExtensorBench(profile, seed=seed,
                             pressure_noise=float(sim.get('pressure_noise', 300.0)))
    where = profile.get('_path', 'profile')
    raise ProfileError(f'{where}: no robot model section the simulator knows (arm, joint, '
                       f'extensor muscle)')


@dataclass(frozen=True)
class BenchReading:
    """One step of a bench: measured values and, where the robot has one, the true tip."""

    time: float  # s, simulated
    pressure: np.ndarray  # (n_valves,) Pa gauge, measured
    joint_names: tuple
    joint_positions: np.ndarray  # rad or m, measured
    tip: tuple | None = None  # (x, y, heading) true tip [m, m, rad] or None


class _PlantBench:
    """What the single-plant benches share: the clipped duty vector and the plant's clock.

    Subclasses set ``n_valves`` and, in ``__init__``, ``self.plant`` (with ``.time`` [s]) and
    ``self._duty``.
    """

    n_valves: int

    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return self.plant.time

    def set_duty(self, duty) -> None:
        """Duties 0..1, one per valve (NaN vents); a wrong length raises ``ValueError``."""
        values = np.asarray(duty, dtype=float).reshape(-1)
        if values.shape != (self.n_valves,):
            raise ValueError(f'expected {self.n_valves} duty values, got {values.size}')
        self._duty = np.clip(np.nan_to_num(values, nan=0.0), 0.0, 1.0)

    def vent(self) -> None:
        """Every valve to the venting state."""
        self._duty = np.zeros(self.n_valves)


class JointBench(_PlantBench):
    """The rPAM joint bench (paper 002): 2 valves ``[rpam_1, rpam_2]``, chambers, encoder.

    A thin adapter of :class:`softarm_ros.sim.joint.JointPlant` (issue 3) to the bench
    interface of sim_hardware_node; the encoder reading is the plant's own (12-bit AMT203).
    """

    robot = 'rpam_joint'
    n_valves = 2
    joint_names = ('rpam_joint',)

    def __init__(self, profile: Mapping[str, Any], seed: int = 0,
                 pressure_noise: float = 300.0) -> None:
        from softarm_ros.sim.joint import joint_plant_from_profile
        from softarm_ros.sim.sensors import Sensor, board_pressure_sensor_params

        self.plant = joint_plant_from_profile(profile, seed=seed)
        self.pressure_sensor = Sensor(board_pressure_sensor_params(
            self.plant.pneumatic_params.supply_pressure, pressure_noise), seed=seed + 1)
        self._duty = np.full(self.n_valves, 0.5)  # the plant starts at its neutral duty

    @property
    def true_pressure(self) -> np.ndarray:
        return np.asarray(self.plant.pressures, dtype=float)

    def step(self, duration: float) -> BenchReading:
        angle = self.plant.step(self._duty, duration)
        return BenchReading(time=self.plant.time,
                            pressure=self.pressure_sensor.measure(self.true_pressure),
                            joint_names=self.joint_names,
                            joint_positions=np.array([angle]))


class ExtensorBench(_PlantBench):
    """The extensor muscle bench (paper 003): 1 valve, the muscle, an ultrasonic length sensor.

    A thin adapter of issue 4's :class:`softarm_ros.sim.extensor.ExtensorPlant`;
    ``joint_states`` carries the measured muscle length [m] as ``extensor_length``.
    """

    robot = 'extensor_muscle'
    n_valves = 1
    joint_names = ('extensor_length',)

    def __init__(self, profile: Mapping[str, Any], seed: int = 0,
                 pressure_noise: float = 300.0) -> None:
        from softarm_ros.sim.extensor import ExtensorPlant
        from softarm_ros.sim.sensors import Sensor, board_pressure_sensor_params

        self.plant = ExtensorPlant.from_profile(profile, seed=seed)
        self.pressure_sensor = Sensor(board_pressure_sensor_params(
            self.plant.pneumatics.params.supply_pressure, pressure_noise), seed=seed + 1)
        self._duty = np.zeros(self.n_valves)

    @property
    def true_pressure(self) -> np.ndarray:
        return np.array([self.plant.pressure])

    def step(self, duration: float) -> BenchReading:
        length = self.plant.step(float(self._duty[0]), duration)
        return BenchReading(time=self.plant.time,
                            pressure=self.pressure_sensor.measure(self.true_pressure),
                            joint_names=self.joint_names, joint_positions=np.array([length]))
