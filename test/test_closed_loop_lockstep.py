"""
Closed-loop tip control on real nodes in lockstep simulated time (issue 16's rows).

sim_hardware_node (lockstep: it advances only when the pressure controller has answered; its
simulated tracker on), pressure_controller_node and ik_node (``closed_loop``, and
``use_sim_time``: its loop's predictions, staleness and settled tips follow ``/clock``) in one
process on loopback, with a profile whose ``truth`` section makes the simulated arm 15 % stiffer
with a 20 % heavier dead load than the model, or leaves it the model (the seven demo goals);
and the Timoshenko segment and the extensor arm 15 % stiffer or their models (three 3-D goals
each); and the tracker silent for 1 s, then one 20 mm outlier. Judged in simulated time, on the
stamps of ``sim/tip_truth``.

Truths: the true tip (``sim/tip_truth``, the simulator's own arm); the truth section's own
scales for the model fit ``ik_node`` reports.

Machine condition: any. The simulation waits for the pressure loop, so a loaded machine slows
it instead of changing it; the one thing not in lockstep is ik_node's correction solve (7-10 ms
median round trip to the solver process, 18 ms worst, idle or beside two burners; at
TIME_SCALE twice that in simulated time; the ROS-free lockstep loop, sim/tip_loop.py, takes
30 ms). Measured, idle and beside two burners, at TIME_SCALE 2: all the tests in 82-86 s.
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped, PoseStamped
import numpy as np
import pytest
from rclpy.parameter import Parameter
from ros_harness import RosHarness, sim_time, wait_until
from softarm_ros.demos.arm_model import demo_targets
from softarm_ros.demos.closed_loop import MISMATCH, write_profile_with_truth
from softarm_ros.models.discretized import arm_operating_point, PlanarArm
from softarm_ros.nodes.diagnostics import key_values
from softarm_ros.nodes.ik_node import IkNode
from softarm_ros.nodes.messages import stamp_seconds
from softarm_ros.nodes.pressure_controller_node import PressureControllerNode
from softarm_ros.nodes.sim_hardware_node import SimHardwareNode
from softarm_ros.profile import load_profile, section

pytestmark = [pytest.mark.slow]

REACHED = 0.5e-3  # m
WALL_TIMEOUT = 120.0  # s per wait: generous for a loaded 2-core machine
# Simulated s per wall s at most (lockstep slows it when the machine is slow). ik_node's
# correction solves (7-10 ms of wall time) take this many times as much simulated time.
TIME_SCALE = 2.0


def _goals():
    arm = section(load_profile('two_segment_arm'), 'arm')
    return [tuple(map(float, g)) for g in demo_targets(PlanarArm.from_dict(arm),
                                                       arm_operating_point(arm)[0])]


def _run(tmp_path, truth, hold, robot='two_segment_arm', goals=None, then=None):
    """
    Send ``goals`` (default: the arm's seven demo goals) for ``hold`` simulated s each.

    ``then(ros, sim, ik, truth_rec)``, if given, runs after the goals, the stack still up; what
    it returns is in the result's ``then``. Returns a dict: ``runs`` (per goal, seconds since
    it was sent and true-tip errors [m]), ``values`` (ik_node's last /diagnostics key/values),
    ``tips`` ((simulated time [s], true tip (3,) [m]) throughout) and ``statuses`` (ik_node's
    /diagnostics: (stamp [s], level, message) each).
    """
    profile = str(write_profile_with_truth(load_profile(robot), tmp_path / f'{robot}.yaml',
                                           truth)['_path'])
    ros = RosHarness()
    try:
        sim = ros.add(SimHardwareNode, profile=profile, lockstep=True, time_scale=TIME_SCALE,
                      lockstep_timeout=2.0, watchdog=30.0)
        ros.add(PressureControllerNode, profile=profile, sensor_timeout=30.0)
        ik = ros.add(IkNode, profile=profile, closed_loop=True)
        ik.set_parameters([Parameter('use_sim_time', value=True)])
        truth_rec = ros.record_sensor('sim/tip_truth', PoseStamped)
        diagnostics = ros.record('/diagnostics', DiagnosticArray)
        ros.wait_for_subscribers('tip_goal', PointStamped)
        wait_until(lambda: len(truth_rec) > 30, WALL_TIMEOUT, 'the stack to run')
        windows = []
        for goal in goals or _goals():
            msg = PointStamped()
            msg.header.frame_id = 'softarm_base'
            msg.point.x, msg.point.y = goal[:2]
            msg.point.z = float(goal[2]) if len(goal) > 2 else 0.0
            start = sim_time(truth_rec)
            ros.publish('tip_goal', msg)
            wait_until(lambda start=start: sim_time(truth_rec) >= start + hold, WALL_TIMEOUT,
                       f'{hold} s of simulated time')
            windows.append((goal, start))
        after = then(ros, sim, ik, truth_rec) if then is not None else None
    finally:
        ros.shutdown()
    tips = [(stamp_seconds(m.header.stamp),
             np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z]))
            for m in truth_rec.messages()]
    statuses = [(stamp_seconds(m.header.stamp), s.level, s.message, key_values(s))
                for m in diagnostics.messages() for s in m.status if s.name.endswith('ik_node')]
    runs = []
    for goal, start in windows:
        sel = [(t - start, float(np.linalg.norm(p[:len(goal)] - np.asarray(goal))))
               for t, p in tips if start <= t <= start + hold]
        runs.append((np.array([t for t, _ in sel]), np.array([e for _, e in sel])))
    return {'runs': runs, 'values': statuses[-1][3], 'tips': tips, 'statuses': statuses,
            'then': after}


def _settled_after(times, errors, bound) -> float:
    outside = np.flatnonzero(errors > bound)
    if not outside.size:
        return 0.0
    return float(times[outside[-1] + 1]) if outside[-1] + 1 < len(times) else float('inf')


@pytest.mark.timeout(400)
def test_mismatched_arm_every_goal_within_half_a_millimetre_in_3_s_and_the_fit_learns(tmp_path):
    """
    E +15 %, dead load +20 %: every goal within 0.5 mm for good within 3 s (the issue's row).

    And the model scales ik_node fitted from the settled goals are the truth's within 2 %;
    switching the closed loop off forgets them (the open loop is the profile's model).
    """
    def switch_off(ros, sim, ik, truth_rec):
        ik.set_parameters([Parameter('closed_loop', value=False)])
        return (ik.solver.settings.stiffness_scale, ik.solver.settings.load_scale)

    result = _run(tmp_path, MISMATCH, hold=4.0, then=switch_off)
    runs, values = result['runs'], result['values']
    settle = [_settled_after(t, e, REACHED) for t, e in runs]
    final = [float(e[-1]) for _, e in runs]
    print(f'\nlockstep nodes, mismatched arm: final {np.round(np.array(final) * 1e3, 3)} mm, '
          f'within 0.5 mm after {np.round(settle, 2)} s, model_scales {values["model_scales"]}')
    assert max(final) <= REACHED, final
    assert max(settle) <= 3.0, settle
    scales = [float(v) for v in values['model_scales'].strip('[]').split(',')]
    np.testing.assert_allclose(scales, [MISMATCH['stiffness_scale'], MISMATCH['load_scale']],
                               rtol=0.02)
    assert result['then'] == (1.0, 1.0)


@pytest.mark.timeout(300)
def test_truth_is_the_model_every_goal_within_0_2_mm(tmp_path):
    """Truth = model: the mean error over each goal's last 0.5 s of 3 s within 0.2 mm."""
    runs = _run(tmp_path, {'stiffness_scale': 1.0}, hold=3.0)['runs']
    means = [float(np.mean(e[t >= t[-1] - 0.5])) for t, e in runs]
    print(f'\nlockstep nodes, truth = model: mean error over the last 0.5 s '
          f'{np.round(np.array(means) * 1e3, 3)} mm')
    assert max(means) <= 0.2e-3, means


@pytest.mark.timeout(300)
@pytest.mark.parametrize('robot,stiffness', [('timoshenko_segment', 1.15),
                                             ('timoshenko_segment', 1.0),
                                             ('extensor_arm', 1.15),
                                             ('extensor_arm', 1.0)])
def test_3d_robots_closed_loop_within_half_a_millimetre(tmp_path, robot, stiffness):
    """
    The segment (E and G x 1.15) and the extensor arm (muscles x 1.15), or their models.

    Three 3-D goals (the model's FK of fixed chamber pressures, as test_closed_loop.py sends
    them), 4 s each. Every goal ends within 0.5 mm (the issue's rows); the stiffer segment is
    within it for good after 3 s at most (its row). The stiffer extensor arm closes ten times
    the segment's miss and has no 3 s row: 2.3-3.6 s measured here, idle and beside two
    burners, as its real-time test (2.8-3.1 s).
    """
    from test_closed_loop import _chamber_robot_goals

    goals = [tuple(float(v) for v in g) for g in _chamber_robot_goals(robot)]
    runs = _run(tmp_path, {'stiffness_scale': stiffness}, 4.0, robot, goals)['runs']
    settle = [_settled_after(t, e, REACHED) for t, e in runs]
    final = [float(e[-1]) for _, e in runs]
    print(f'\nlockstep nodes, {robot} x{stiffness}: final {np.round(np.array(final) * 1e3, 3)} '
          f'mm, within 0.5 mm after {np.round(settle, 2)} s')
    assert max(final) <= REACHED, final
    if robot == 'timoshenko_segment' and stiffness > 1.0:
        assert max(settle) <= 3.0, settle


@pytest.mark.timeout(300)
def test_a_silent_tracker_warns_and_holds_and_an_outlier_is_ignored(tmp_path):
    """
    Mismatched arm at its third goal: the tracker silent for 1 s, then one measurement 20 mm off.

    The issue's two rows, in simulated time. Silence: WARN on /diagnostics ("silent"), the loop
    open with the correction held: the true tip moves by no more than 1 mm from the silence's
    start to 1 s after it ended. Outlier (stamped now, 20 mm off in x): rejected and counted,
    the true tip's error grows by no more than 0.5 mm over the next 1.5 s.
    """
    from rclpy.time import Time

    goal = _goals()[2]

    def silence_then_outlier(ros, sim, ik, truth_rec):
        def hold_for(seconds):
            until = sim_time(truth_rec) + seconds
            wait_until(lambda: sim_time(truth_rec) >= until, WALL_TIMEOUT,
                       f'{seconds} s of simulated time')

        silent = sim_time(truth_rec)
        sim.set_parameters([Parameter('tracker', value=False)])
        hold_for(1.0)
        sim.set_parameters([Parameter('tracker', value=True)])
        spoken = sim_time(truth_rec)
        hold_for(1.0)
        last = truth_rec.last()
        outlier = PointStamped()
        outlier.header.frame_id = 'softarm_base'
        outlier.header.stamp = Time(seconds=stamp_seconds(last.header.stamp)).to_msg()
        outlier.point.x = last.pose.position.x + 0.02
        outlier.point.y = last.pose.position.y
        at = sim_time(truth_rec)
        ros.publish('tip_measurement', outlier)
        hold_for(1.5)
        return silent, spoken, at

    result = _run(tmp_path, MISMATCH, 4.0, goals=[goal], then=silence_then_outlier)
    silent, spoken, at = result['then']

    def errors(start, end):
        return [float(np.hypot(*(p[:2] - goal))) for t, p in result['tips'] if start <= t <= end]

    warned = [message for t, level, message, _ in result['statuses']
              if silent <= t <= spoken + 0.5 and level == DiagnosticStatus.WARN]
    assert any('silent' in m for m in warned), warned
    held = errors(silent, spoken + 1.0)
    before, after = errors(at - 0.2, at), errors(at, at + 1.5)
    print(f'\nlockstep nodes, silence: error {min(held) * 1e3:.3f}-{max(held) * 1e3:.3f} mm; '
          f'outlier: {before[-1] * 1e3:.3f} mm before, at most {max(after) * 1e3:.3f} mm after')
    assert max(held) - min(held) <= 1e-3, held
    assert max(after) - before[-1] <= REACHED, (before[-1], max(after))
    assert int(result['values'].get('outlier_measurements', 0)) >= 1, result['values']
