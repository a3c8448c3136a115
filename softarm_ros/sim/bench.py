"""
Build the simulated bench a robot profile describes (ROS-free; used by sim_hardware_node).

A profile's ``pneumatics`` section gives :class:`PneumaticParams` keys, its ``hardware``
section the board's limits (``max_pressure`` per chamber [Pa], ``max_duty``, ``watchdog`` [s])
and its ``sim`` section the bench's own knobs (mechanical lag, tip load, sensor noise). Which
bench is built follows from the model sections present: ``arm`` → :class:`ArmBench`,
``joint`` → :class:`JointBench`, ``extensor`` (the muscle alone) → :class:`ExtensorBench`, and
``timoshenko`` / ``planar_module`` / ``extensor_arm`` → :class:`ChamberBench` (robots whose
shape the model predicts from the chamber pressures alone).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
from typing import Any, ClassVar, Mapping

import numpy as np
from softarm_ros.hardware.board import hardware_limits, hardware_params
from softarm_ros.profile import ProfileError, section
from softarm_ros.schema import build, quantity
from softarm_ros.sim.pneumatics import PneumaticParams, PneumaticPlant, pneumatics_from_profile
from softarm_ros.sim.sampling import BOARD_OVERSAMPLE, lag_mean_through, oversampled_period
from softarm_ros.sim.sensors import (
    board_pressure_sensor_params,
    pressure_sensor_params,
    Sensor,
    SensorParams,
)

# Robots whose shape the model predicts from chamber pressures alone: model section ->
# (robot name, chamber/valve order as shape_node reads it, softarm_ros.models.predictors).
# In the predictors' order of precedence, for a profile with several such sections.
CHAMBER_ROBOTS = {
    'timoshenko': ('timoshenko_segment', ('chamber_1', 'chamber_2', 'chamber_3')),
    'planar_module': ('planar_module', ('e1+', 'e1-', 'e2+', 'e2-', 'e3+', 'e3-', 'e4+', 'e4-')),
    'extensor_arm': ('extensor_arm', ('central', 'm1', 'm2', 'm3')),
}


@dataclass(frozen=True)
class SimParams:
    """The profile's ``sim`` section: the simulated bench's own knobs."""

    SECTION: ClassVar[str] = 'sim'

    mechanical_time_constant: float = quantity(0.1, unit='s', positive=True,
                                               doc='lag from chamber pressure to arm shape')
    tip_force: tuple[float, float] | None = quantity(
        None, unit='N', doc='true dead load (Fx, Fy) in the base frame (default: the arm '
        "section's dead_load)")
    pressure_noise: float | None = quantity(
        None, unit='Pa', low=0.0, doc='standard deviation of one pressure reading (default: '
        "the hardware section's pressure_noise)")
    angle_noise: float = quantity(1e-3, unit='rad', low=0.0,
                                  doc='tip IMU noise, standard deviation')
    oversample: int = quantity(BOARD_OVERSAMPLE, low=1, high=1000,
                               doc='readings averaged per published pressure (the valve '
                                   "board's period mean)")
    conductance_spread: float = quantity(0.0, low=0.0, high=0.29,
                                         doc="relative spread of the chambers' valves")


def sim_params(profile: Mapping[str, Any]) -> SimParams:
    """Return the profile's ``sim`` section (defaults where absent), pressure noise resolved."""
    where = str(profile.get('_path', 'profile'))
    params = build(SimParams, profile.get('sim') or {}, where, 'sim')
    if params.pressure_noise is None:
        params = replace(params, pressure_noise=hardware_params(profile).pressure_noise)
    return params


def pneumatic_params(profile: Mapping[str, Any]) -> PneumaticParams:
    """
    Return the profile's ``pneumatics`` section as :class:`PneumaticParams`.

    Defaults if absent.
    """
    return pneumatics_from_profile(profile)


def arm_operating_point(profile: Mapping[str, Any]) -> tuple[tuple, float]:
    """``((Fx, Fy) dead load [N], max |signed pressure| [Pa])`` from the ``arm`` section."""
    from softarm_ros.models.discretized import arm_operating_point as operating_point

    load, max_pressure = operating_point(section(profile, 'arm'))
    return (float(load[0]), float(load[1])), float(max_pressure)


def arm_model(profile: Mapping[str, Any]):
    """Return the planar arm of the profile's ``arm`` section (softarm_ros.models.discretized)."""
    from softarm_ros.models.discretized import PlanarArm

    return PlanarArm.from_dict(section(profile, 'arm'))


#: The IK's pressure ceiling lies this fraction of the board's vent limit (hardware.max_pressure)
#: below it, so a chamber held at a setpoint never reaches the vent: the planar arm's profile
#: sets its IK bound (62 kPa) 11 % below its 70 kPa vent limit; the 3-D robots, whose profiles
#: name no IK bound, get 10 %.
IK_VENT_MARGIN = 0.1


@dataclass(frozen=True)
class TipGoalSetup:
    """
    What tip IK needs of a profile (``ik_node``, ``softarm ik segment|extensor-arm``).

    model: :func:`softarm_ros.ik.goal.goal_model`; section: its profile section (``arm``,
    ``timoshenko``, ``extensor_arm``); dimensions: 2 (planar goals) or 3; tip_force: modelled
    dead load (Fx, Fy) [N] (planar arm; (0, 0) otherwise); max_pressure [Pa]: |signed pressure|
    bound (planar arm, from its profile) or each chamber's 0..max bound (3-D robots: the
    model's range -- the segment's ``max_pressure``, the extensor arm's eq. 12 saturation --
    capped at the board's vent limit less :data:`IK_VENT_MARGIN`); workspace: a default goal
    box (planar: ``None``, the node's own default; 3-D: around the model's reach).
    """

    model: Any
    section: str
    dimensions: int
    tip_force: tuple
    max_pressure: float
    workspace: list | None


def tip_goal_setup(profile: Mapping[str, Any], wanted: str | None = None) -> TipGoalSetup:
    """
    Return the :class:`TipGoalSetup` of a profile; ``wanted`` names the section to insist on.

    Raises :class:`ProfileError` when the profile has no tip-goal model (or not ``wanted``).
    """
    from softarm_ros.ik.goal import goal_dimensions, goal_model, GOAL_MODELS, model_workspace

    if wanted is not None and wanted not in profile:
        where = profile.get('_path', 'profile')
        raise ProfileError(f'{where}: has no "{wanted}" section')
    model = goal_model(profile)
    name = next(key for key in GOAL_MODELS if key in profile)
    if name == 'arm':
        load, max_pressure = arm_operating_point(profile)
        return TipGoalSetup(model, name, 2, load, max_pressure, None)
    model_range = model.max_pressure if name == 'timoshenko' else model.saturation_pressure
    vent = hardware_limits(profile)['max_pressure'] if 'hardware' in profile else math.inf
    max_pressure = float(min(model_range, (1.0 - IK_VENT_MARGIN) * vent))
    return TipGoalSetup(model, name, goal_dimensions(model), (0.0, 0.0), max_pressure,
                        model_workspace(model, max_pressure))


def true_arm(profile: Mapping[str, Any]) -> tuple[Any, tuple, tuple]:
    """
    Return the planar arm simulated as the truth: ``(arm, dead load [N], base offset [m])``.

    The profile's ``truth`` section (``sim/truth.py``) makes it differ from the model (stiffness,
    load, base); without one it is the model. ``sim.tip_force``, when given, is the true dead
    load itself. The simulated bench (:func:`build_bench`) and the simulated board's arm
    (``sim/board_process.py``) are both this arm.
    """
    from softarm_ros.models.discretized import PlanarArm
    from softarm_ros.sim.truth import true_arm_section, truth_params

    truth = truth_params(profile)
    load = arm_operating_point(profile)[0]
    if truth is not None:
        load = tuple(truth.load_scale * f for f in load)
    arm = PlanarArm.from_dict(true_arm_section(section(profile, 'arm'), truth))
    offset = tuple(truth.base_offset) if truth is not None else (0.0, 0.0)
    return arm, sim_params(profile).tip_force or load, offset


def build_bench(profile: Mapping[str, Any], seed: int = 0):
    """
    Return the simulated bench for ``profile``.

    Raises ProfileError when it names no known robot.
    """
    sim = sim_params(profile)
    pneumatics = pneumatic_params(profile)
    if 'arm' in profile:
        from softarm_ros.sim.arm import ArmBench

        arm, load, offset = true_arm(profile)
        pressure = board_pressure_sensor_params(pneumatics.supply_pressure, sim.pressure_noise)
        return ArmBench(
            arm, pneumatics, tip_force=load,
            mechanical_time_constant=sim.mechanical_time_constant,
            pressure_sensor=pressure,
            angle_sensor=SensorParams(noise_std=sim.angle_noise),
            oversample=sim.oversample, conductance_spread=sim.conductance_spread, seed=seed,
            base_offset=offset)
    if 'joint' in profile:
        return JointBench(profile, seed=seed,
                          pressure_noise=sim.pressure_noise)
    if 'extensor' in profile and 'extensor_arm' not in profile:
        return ExtensorBench(profile, seed=seed,
                             pressure_noise=sim.pressure_noise)
    if any(name in profile for name in CHAMBER_ROBOTS):
        return ChamberBench.from_profile(profile, seed=seed)
    where = profile.get('_path', 'profile')
    raise ProfileError(f'{where}: no robot model section the simulator knows (arm, joint, '
                       f'extensor muscle, {", ".join(CHAMBER_ROBOTS)})')


def _true_tip(profile: Mapping[str, Any], model: str, sim) -> dict:
    """
    Return ChamberBench's true-tip arguments for a profile with a ``truth`` section.

    The Timoshenko segment (its true robot: :func:`~softarm_ros.sim.truth.
    true_segment_section`) and the extensor arm (:func:`~softarm_ros.sim.truth.
    true_extensor_arm_tip`); other robots, or no ``truth`` section: none.
    """
    from softarm_ros.sim.truth import true_extensor_arm_tip, true_segment_section, truth_params

    truth = truth_params(profile)
    if truth is None or model not in ('timoshenko', 'extensor_arm'):
        return {}
    if model == 'extensor_arm':
        from softarm_ros.ik.goal import goal_model

        tip = true_extensor_arm_tip(goal_model(profile), truth)  # the IK's model, made true
    else:
        from softarm_ros.models.timoshenko import TimoshenkoSegment

        segment = TimoshenkoSegment.from_dict(true_segment_section(section(profile, model),
                                                                   truth))

        def tip(pressures):
            # The model holds for 0..max_pressure; a chamber filling past it (its supply is
            # higher, and the over-pressure vent acts on the readings) bends no further here.
            return segment.tip_pose(np.clip(pressures, 0.0, segment.max_pressure)).tip

    return {'tip_model': tip, 'mechanical_time_constant': sim.mechanical_time_constant,
            'base_offset': truth.base_offset}


@dataclass(frozen=True)
class BenchReading:
    """One step of a bench: measured values and, where the robot has one, the true tip."""

    time: float  # s, simulated
    pressure: np.ndarray  # (n_valves,) Pa gauge, measured
    joint_names: tuple
    joint_positions: np.ndarray  # rad or m, measured
    # true tip: (x, y, heading) [m, m, rad] planar, (x, y, z, 0) [m, m, m, rad] 3-D, or None
    tip: tuple | None = None


class _PlantBench:
    """
    What the single-plant benches share: the clipped duty vector and the plant's clock.

    Subclasses set ``n_valves`` and, in ``__init__``, ``self.plant`` (with ``.time`` [s]) and
    ``self._duty``.
    """

    n_valves: int

    @property
    def time(self) -> float:
        """Return simulated time [s]."""
        return self.plant.time

    @property
    def duty(self) -> np.ndarray:
        """Duties the valves are driven with, 0..1 per valve (a copy)."""
        return self._duty.copy()

    def set_duty(self, duty) -> None:
        """Duties 0..1, one per valve (NaN vents); a wrong length raises ``ValueError``."""
        values = np.asarray(duty, dtype=float).reshape(-1)
        if values.shape != (self.n_valves,):
            raise ValueError(f'expected {self.n_valves} duty values, got {values.size}')
        self._duty = np.clip(np.nan_to_num(values, nan=0.0), 0.0, 1.0)

    def vent(self) -> None:
        """Every valve to the venting state."""
        self._duty = np.zeros(self.n_valves)

    def reset(self) -> None:
        """Back to the bench as built: the same arguments, the same seed (plant contract)."""
        type(self).__init__(self, **self._arguments)

    def step(self, duty, dt: float) -> BenchReading:
        """Hold ``duty`` (0..1 per valve; NaN vents) for ``dt`` s; return the readings."""
        if not np.isfinite(dt) or dt <= 0.0:
            raise ValueError(f'dt must be finite and > 0, got {dt!r}')
        self.set_duty(duty)
        return self._advance(dt)


class JointBench(_PlantBench):
    """
    The rPAM joint bench (paper 002): 2 valves ``[rpam_1, rpam_2]``, chambers, encoder.

    A thin adapter of :class:`softarm_ros.sim.joint.JointPlant` to the bench
    interface of sim_hardware_node; the encoder reading is the plant's own (12-bit AMT203).
    """

    robot = 'rpam_joint'
    n_valves = 2
    joint_names = ('rpam_joint',)

    def __init__(self, profile: Mapping[str, Any], seed: int = 0,
                 pressure_noise: float = 300.0) -> None:
        from softarm_ros.sim.joint import joint_plant_from_profile

        self._arguments = {'profile': profile, 'seed': seed, 'pressure_noise': pressure_noise}
        self.plant = joint_plant_from_profile(profile, seed=seed)
        self.pressure_sensor = Sensor(board_pressure_sensor_params(
            self.plant.pneumatic_params.supply_pressure, pressure_noise), seed=seed + 1)
        self._duty = np.full(self.n_valves, 0.5)  # the plant starts at its neutral duty

    @property
    def true_pressure(self) -> np.ndarray:
        return np.asarray(self.plant.pressures, dtype=float)

    def _advance(self, duration: float) -> BenchReading:
        angle = self.plant.step(self._duty, duration)
        return BenchReading(time=self.plant.time,
                            pressure=self.pressure_sensor.measure(self.true_pressure),
                            joint_names=self.joint_names,
                            joint_positions=np.array([angle]))


class ExtensorBench(_PlantBench):
    """
    The extensor muscle bench (paper 003): 1 valve, the muscle, an ultrasonic length sensor.

    A thin adapter of the :class:`softarm_ros.sim.extensor.ExtensorPlant`;
    ``joint_states`` carries the measured muscle length [m] as ``extensor_length``.
    """

    robot = 'extensor_muscle'
    n_valves = 1
    joint_names = ('extensor_length',)

    def __init__(self, profile: Mapping[str, Any], seed: int = 0,
                 pressure_noise: float = 300.0) -> None:
        from softarm_ros.sim.extensor import ExtensorPlant

        self._arguments = {'profile': profile, 'seed': seed, 'pressure_noise': pressure_noise}
        self.plant = ExtensorPlant.from_profile(profile, seed=seed)
        self.pressure_sensor = Sensor(board_pressure_sensor_params(
            self.plant.pneumatics.params.supply_pressure, pressure_noise), seed=seed + 1)
        self._duty = np.zeros(self.n_valves)

    @property
    def true_pressure(self) -> np.ndarray:
        return np.array([self.plant.pressure])

    def _advance(self, duration: float) -> BenchReading:
        length = self.plant.step(float(self._duty[0]), duration)
        return BenchReading(time=self.plant.time,
                            pressure=self.pressure_sensor.measure(self.true_pressure),
                            joint_names=self.joint_names, joint_positions=np.array([length]))


class ChamberBench(_PlantBench):
    """
    N PWM valves and chambers with their pressure sensors, and nothing else.

    The bench of a robot whose shape the model predicts from the chamber pressures alone
    (Timoshenko segment, planar module, extensor arm; :data:`CHAMBER_ROBOTS` gives their
    chamber orders). One shared :class:`PneumaticPlant` with ``len(chambers)`` chambers (the
    profile's ``pneumatics`` section); every :meth:`step` reports the mean of ``oversample``
    pressure readings spread evenly over the step (an oversampled ADC, as :class:`ArmBench`
    does), which averages the PWM ripple out of the measurement. There are no joints
    (``joint_names`` is empty) and no true tip (``tip`` is None): the only truth such a bench
    could give is the same model shape_node already evaluates, so it gives none -- unless
    ``tip_model`` is given (a profile's ``truth`` section for the Timoshenko segment, issue 16:
    a robot that is not the model), then ``tip`` is ``(x, y, z, 0)`` [m, m, m, rad]: the true
    model's tip at the *effective* chamber pressures, which follow the true ones through a
    first-order lag of ``mechanical_time_constant`` [s] (as :class:`ArmBench` does).

    Parameters
    ----------
    chambers : sequence of str, chamber/valve names in the order of ``pressure`` and
        ``valve_command`` (N = its length).
    pneumatics : PneumaticParams, shared by every chamber (default: PneumaticParams()).
    pressure_sensor : SensorParams of one pressure reading [Pa] (default: the valve board's
        sensor for the supply, :func:`board_pressure_sensor_params`).
    oversample : int >= 1, readings averaged per step.
    conductance_spread : relative spread of the chambers' valve conductances (0 = identical).
    seed : int, seeds the conductance spread and the sensor noise; same seed, same readings.
    robot : str, name reported in diagnostics.
    tip_model : optional callable, chamber pressures (N,) [Pa] -> tip (3,) [m], base frame.
    mechanical_time_constant : s, the lag of the effective pressures (with ``tip_model``).
    base_offset : (x, y) [m] added to the true tip (a mounting error).

    """

    joint_names = ()

    def __init__(self, chambers, pneumatics: PneumaticParams | None = None,
                 pressure_sensor: SensorParams | None = None,
                 oversample: int = BOARD_OVERSAMPLE,
                 conductance_spread: float = 0.0, seed: int = 0, robot: str = 'chambers',
                 tip_model=None, mechanical_time_constant: float = 0.1,
                 base_offset=(0.0, 0.0)) -> None:
        self._arguments = {'chambers': chambers, 'pneumatics': pneumatics,
                           'pressure_sensor': pressure_sensor, 'oversample': oversample,
                           'conductance_spread': conductance_spread, 'seed': seed,
                           'robot': robot, 'tip_model': tip_model,
                           'mechanical_time_constant': mechanical_time_constant,
                           'base_offset': base_offset}
        if not (math.isfinite(mechanical_time_constant) and mechanical_time_constant > 0):
            raise ValueError('mechanical_time_constant must be a finite number > 0, got '
                             f'{mechanical_time_constant!r}')
        self.tip_model = tip_model
        self.time_constant = float(mechanical_time_constant)
        self.base_offset = np.zeros(3)
        self.base_offset[:2] = np.asarray(base_offset, dtype=float).reshape(2)
        names = tuple(str(name) for name in chambers)
        if not names:
            raise ValueError('a chamber bench needs at least one chamber')
        if len(set(names)) != len(names):
            raise ValueError(f'chamber names must be distinct, got {names}')
        if int(oversample) != oversample or int(oversample) < 1:
            raise ValueError(f'oversample must be an integer >= 1, got {oversample!r}')
        self.robot = str(robot)
        self.chambers = names
        self.n_valves = len(names)
        self.oversample = int(oversample)
        plant_seed, sensor_seed = (int(s.generate_state(1)[0])
                                   for s in np.random.SeedSequence(seed).spawn(2))
        self.plant = PneumaticPlant(pneumatics, n_chambers=self.n_valves, seed=plant_seed,
                                    conductance_spread=conductance_spread)
        self.pressure_sensor = Sensor(pressure_sensor or board_pressure_sensor_params(
            self.plant.params.supply_pressure), seed=sensor_seed)
        self._duty = np.zeros(self.n_valves)
        self._effective = np.zeros(self.n_valves)  # Pa, what the elastomer feels (tip_model)

    @classmethod
    def from_profile(cls, profile: Mapping[str, Any], seed: int = 0) -> 'ChamberBench':
        """
        Return the bench of the first :data:`CHAMBER_ROBOTS` model section in ``profile``.

        Sections read: ``pneumatics`` (the chambers), ``hardware`` (``valves`` and ``sensors``
        must equal the model's chamber count; ``pressure_full_scale`` [Pa] is the sensor range,
        default the board's sensor for the supply), ``sim`` (``pressure_noise`` [Pa] per
        reading, default ``hardware.pressure_noise`` or 300 Pa; ``oversample``;
        ``conductance_spread``). Raises ProfileError naming an inconsistency.
        """
        where = profile.get('_path', 'profile')
        model = next((name for name in CHAMBER_ROBOTS if name in profile), None)
        if model is None:
            raise ProfileError(f'{where}: no chamber-only robot section '
                               f'({", ".join(CHAMBER_ROBOTS)})')
        robot, chambers = CHAMBER_ROBOTS[model]
        sim = sim_params(profile)
        hardware = dict(profile.get('hardware') or {})
        hw = hardware_params(profile)
        for key in ('valves', 'sensors'):
            if key in hardware and getattr(hw, key) != len(chambers):
                raise ProfileError(
                    f'{where}: hardware.{key} is {hardware[key]} but the {model} model reads '
                    f'{len(chambers)} chambers {list(chambers)}')
        pneumatics = pneumatic_params(profile)
        noise = sim.pressure_noise
        if 'pressure_full_scale' in hardware:
            full_scale = hw.pressure_full_scale
            limit = hardware_limits(profile)['max_pressure']
            if not full_scale > limit:
                raise ProfileError(f'{where}: hardware.pressure_full_scale {full_scale:g} Pa '
                                   f'must exceed max_pressure {limit:g} Pa (the sensor would '
                                   'saturate below the vent limit)')
            sensor = pressure_sensor_params(full_scale, noise_std=noise)
        else:
            sensor = board_pressure_sensor_params(pneumatics.supply_pressure, noise)
        return cls(chambers, pneumatics, pressure_sensor=sensor,
                   oversample=sim.oversample, conductance_spread=sim.conductance_spread,
                   seed=seed, robot=robot, **_true_tip(profile, model, sim))

    @property
    def true_pressure(self) -> np.ndarray:
        """Return True chamber gauge pressures [Pa], shape (N,)."""
        return self.plant.pressure

    def _advance(self, duration: float) -> BenchReading:
        """Hold the duties for ``duration`` s (whole plant steps); return the mean reading."""
        self.plant.set_duty(self._duty)
        reading, ends, lengths = oversampled_period(self.plant, self.pressure_sensor, duration,
                                                    self.oversample)
        tip = None
        if self.tip_model is not None:
            # The tip over the period, as ArmBench reports it: the mean of the lagged pressures
            # (the PWM's ripple averaged, not sampled at the same phase every period).
            self._effective, mean = lag_mean_through(self._effective, ends, lengths,
                                                     self.time_constant)
            x, y, z = np.asarray(self.tip_model(mean), dtype=float).reshape(3) + self.base_offset
            tip = (float(x), float(y), float(z), 0.0)
        return BenchReading(time=self.plant.time, pressure=reading,
                            joint_names=self.joint_names, joint_positions=np.zeros(0), tip=tip)
