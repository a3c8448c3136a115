"""
``softarm check PROFILE``: read every section of a robot profile as the stack would.

Each top-level section is built by the code that uses it (the typed loader behind each model,
plant, controller and board), so a typo, a wrong type or a value out of range is found before
a bringup, with one error naming the file, the section and the key. ``bringup`` is checked for
its node names and hardware swap; node parameters are checked by the nodes themselves
(``softarm params PROFILE`` builds them).
"""

from __future__ import annotations

from typing import Any, Callable, Mapping

COMMAND = ('check',)
HELP = 'check every section of a robot profile (keys, types, ranges); exit 1 on the first error'


def _where(profile: Mapping[str, Any]) -> str:
    return str(profile.get('_path', 'profile'))


def _arm(profile):
    from softarm_ros.models.discretized import PlanarArm

    return PlanarArm.from_dict(profile['arm'], _where(profile))


def _timoshenko(profile):
    from softarm_ros.models.timoshenko import TimoshenkoSegment

    return TimoshenkoSegment.from_dict(profile['timoshenko'], _where(profile))


def _planar_module(profile):
    from softarm_ros.models.planar_module import PlanarModule

    return PlanarModule.from_dict(profile['planar_module'], _where(profile))


def _joint(profile):
    from softarm_ros.sim.joint import joint_plant_from_profile

    return joint_plant_from_profile(profile)


def _joint_controller(profile):
    from softarm_ros.control.joint_gains import JointControllerConfig

    return JointControllerConfig.from_profile(profile)


def _feedforward(profile):
    from softarm_ros.control.feedforward import FeedforwardMap

    return FeedforwardMap.from_dict(profile['feedforward'], _where(profile))


def _pressure_controller(profile):
    from softarm_ros.control.pressure import PressureControllerParams

    return profile.section(PressureControllerParams)


def _extensor(profile):
    from softarm_ros.models.extensor_muscle import ExtensorMuscle

    return ExtensorMuscle.from_dict(profile['extensor'], _where(profile))


def _extensor_arm(profile):
    from softarm_ros.models.extensor_arm import ExtensorArm
    from softarm_ros.models.extensor_muscle import ExtensorMuscle

    muscle = ExtensorMuscle.from_dict(profile.get('extensor') or {}, _where(profile))
    return ExtensorArm.from_dict(profile['extensor_arm'], muscle=muscle, where=_where(profile))


def _extensor_plant(profile):
    from softarm_ros.sim.extensor import ExtensorPlantParams

    return ExtensorPlantParams.from_dict(profile['extensor_plant'], _where(profile))


def _narma(profile):
    from softarm_ros.control.narma_l2 import NarmaConfig

    return NarmaConfig.from_dict(profile['narma'], _where(profile))


def _pneumatics(profile):
    from softarm_ros.sim.pneumatics import pneumatics_from_profile

    return pneumatics_from_profile(profile)


def _hardware(profile):
    from softarm_ros.hardware.board import hardware_params

    return hardware_params(profile)


def _sim(profile):
    from softarm_ros.sim.bench import build_bench, sim_params

    sim_params(profile)
    return build_bench(profile)


def _bringup(profile):
    from softarm_ros.profile import ProfileError

    try:
        from softarm_ros.nodes._bringup import node_class, plan
    except ImportError as exc:  # no rclpy: check what needs none
        raise ProfileError(f'{_where(profile)}: bringup: cannot check without rclpy '
                           f'({exc})') from None
    for mode in ('sim', 'port'):
        _, nodes = plan(profile, mode=mode, port='/dev/null')
        for name in nodes:
            node_class(name)
    return True


SECTIONS: dict[str, Callable[[Mapping[str, Any]], Any]] = {
    'arm': _arm, 'timoshenko': _timoshenko, 'planar_module': _planar_module,
    'joint': _joint, 'joint_controller': _joint_controller, 'feedforward': _feedforward,
    'pressure_controller': _pressure_controller, 'extensor': _extensor,
    'extensor_arm': _extensor_arm, 'extensor_plant': _extensor_plant, 'narma': _narma,
    'pneumatics': _pneumatics, 'hardware': _hardware, 'sim': _sim, 'bringup': _bringup,
}


def check(profile: Mapping[str, Any], with_nodes: bool = True) -> list[str]:
    """
    Return the sections of ``profile`` that were checked; raises ProfileError on the first error.

    ``with_nodes=False`` leaves out the ``bringup`` section (checking it imports the nodes,
    hence rclpy).
    """
    from softarm_ros.profile import ProfileError

    unknown = sorted(k for k in profile if not k.startswith('_') and k not in SECTIONS)
    if unknown:
        raise ProfileError(f'{_where(profile)}: unknown section(s) {unknown}; known: '
                           f'{sorted(SECTIONS)}')
    checked = []
    for name, build in SECTIONS.items():
        if name == 'bringup' and not with_nodes:
            continue
        if name in profile:
            build(profile)
            checked.append(name)
    return checked


def add_arguments(parser) -> None:
    parser.add_argument('profile', metavar='PROFILE', help='a profile path or shipped name')


def run(args) -> int:
    import importlib.util

    from softarm_ros.profile import load_profile

    profile = load_profile(args.profile)
    with_nodes = importlib.util.find_spec('rclpy') is not None
    checked = check(profile, with_nodes=with_nodes)
    note = '' if with_nodes or 'bringup' not in profile else '; bringup not checked: no rclpy'
    print(f'{profile.path}: ok ({", ".join(checked)}){note}')
    return 0
