"""Build the simulated bench a robot profile describes (ROS-free; used by sim_hardware_node).

A profile's ``pneumatics`` section gives :class:`PneumaticParams` keys, its ``hardware``
section the board's limits (``max_pressure`` per chamber [Pa], ``max_duty``, ``watchdog`` [s])
and its ``sim`` section the bench's own knobs (mechanical lag, tip load, sensor noise). Which
bench is built follows from the model sections present: ``arm`` → :class:`ArmBench`.
"""

from __future__ import annotations

from typing import Any, Mapping

from softarm_ros.profile import ProfileError, section
from softarm_ros.sim.pneumatics import PneumaticParams

HARDWARE_KEYS = {'chambers': list, 'max_pressure': float, 'max_duty': float,
                 'watchdog': float, 'sensor_rate': float}
HARDWARE_DEFAULTS = {'max_pressure': 62e3, 'max_duty': 1.0, 'watchdog': 0.5,
                     'sensor_rate': 30.0}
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
    """The ``hardware`` section with defaults: max_pressure [Pa], max_duty, watchdog [s].

    ``max_pressure`` may be one value or one per chamber; the smallest applies to all (a
    node parameter holds one number).
    """
    data = {**HARDWARE_DEFAULTS, **_checked(profile, 'hardware', HARDWARE_KEYS)}
    limit = data['max_pressure']
    data['max_pressure'] = float(min(limit) if isinstance(limit, (list, tuple)) else limit)
    for key in ('max_duty', 'watchdog', 'sensor_rate'):
        data[key] = float(data[key])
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
        from softarm_ros.sim.sensors import SensorParams, pressure_sensor_params

        full_scale = max(206.8e3, 1.2 * pneumatics.supply_pressure)
        pressure = pressure_sensor_params(full_scale, noise_std=float(
            sim.get('pressure_noise', 300.0)))
        return ArmBench(
            arm_model(profile), pneumatics,
            tip_force=sim.get('tip_force', arm_operating_point(profile)[0]),
            mechanical_time_constant=float(sim.get('mechanical_time_constant', 0.1)),
            pressure_sensor=pressure,
            angle_sensor=SensorParams(noise_std=float(sim.get('angle_noise', 1e-3))),
            oversample=int(sim.get('oversample', 8)),
            conductance_spread=float(sim.get('conductance_spread', 0.0)), seed=seed)
    where = profile.get('_path', 'profile')
    raise ProfileError(f'{where}: no robot model section the simulator knows (arm)')
