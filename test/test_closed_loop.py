"""
Closed-loop tip control on a robot that is not the model (issue 16), real nodes over loopback.

``softarm bringup`` runs a profile whose ``truth`` section makes the simulated arm 15 % stiffer
with a 20 % heavier dead load than the model the IK uses; ``sim_hardware_node``'s simulated
tracker publishes ``tip_measurement`` (0.3 mm noise, 30 ms latency, 60 Hz). The seven demo goals
are sent open loop (``ik_node`` parameter ``closed_loop`` false) and then closed loop; the
tracker is then silenced for 1 s, and one 20 mm outlier is injected.

Truths: the true tip (``sim/tip_truth``, the simulator's own arm); the open-loop miss the
model mismatch implies (computed apart, with no ROS, from the same truth: the model's pressures
for the goal on the true arm).

Machine condition: the 2-core machine with the suite alone or beside two CPU burners; the
simulation runs in real time, so a closed-loop goal's settling time is wall time.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped, PoseStamped
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from ros_harness import RosHarness, wait_until
from softarm_ros.demos.arm_model import demo_targets
from softarm_ros.ik.tip import solve_tip_ik
from softarm_ros.models.discretized import arm_operating_point, PlanarArm
from softarm_ros.profile import config_dir, load_profile, section
from softarm_ros.sim.truth import true_arm_section, TruthParams

pytestmark = [pytest.mark.ros, pytest.mark.slow]

STIFFNESS, LOAD = 1.15, 1.2
OPEN_HOLD = 1.5  # s per goal open loop (the demo's goals settle in under 1 s)
CLOSED_HOLD = 6.0  # s per goal closed loop
REACHED = 0.5e-3  # m, closed-loop target
# Goals of the seven the closed loop reaches within 0.5 mm in their 6 s and holds to the end:
# all of them since the bench averages its pressure readings as the valve board does (before,
# the far goals (139, 24) and (129, 35) mm wandered up to 0.7 mm: docs/models.md "Closed-loop
# tip control"). Measured: within 0.5 mm after 1.3-3.6 s, idle and beside two burners
# (2026-12-18); 1.8-3.3 s with the gate's rest test (2026-12-25, idle, beside a CI run).
REACHED_AT_LEAST = 7
HOLD_GOAL = 2  # the goal held while the tracker falls silent and the outlier comes
STARTUP_TIMEOUT = 60.0  # s


def _profile(tmp_path) -> str:
    text = (config_dir() / 'two_segment_arm.yaml').read_text(encoding='utf-8')
    path = tmp_path / 'arm_not_the_model.yaml'
    path.write_text(text + f'\ntruth:\n  stiffness_scale: {STIFFNESS}\n  load_scale: {LOAD}\n',
                    encoding='utf-8')
    return str(path)


def _goals():
    arm = section(load_profile('two_segment_arm'), 'arm')
    return [tuple(map(float, g)) for g in demo_targets(PlanarArm.from_dict(arm),
                                                       arm_operating_point(arm)[0])]


def _open_loop_misses(goals) -> list[float]:
    """Return the true tip's miss [m] with the model's pressures: the mismatch alone, no ROS."""
    arm = section(load_profile('two_segment_arm'), 'arm')
    model = PlanarArm.from_dict(arm)
    load, bound = arm_operating_point(arm)
    true = PlanarArm.from_dict(true_arm_section(arm, TruthParams(stiffness_scale=STIFFNESS)))
    true_load = tuple(LOAD * f for f in load)
    misses = []
    for goal in goals:
        pressures = solve_tip_ik(model, goal, load, bound).pressures
        misses.append(float(np.hypot(*(np.array(true.solve(pressures, true_load).tip[:2])
                                       - goal))))
    return misses


def _set(ros: RosHarness, node: str, name: str, value: bool) -> None:
    result = ros.call(SetParameters, f'{node}/set_parameters', SetParameters.Request(
        parameters=[Parameter(name=name, value=ParameterValue(
            type=ParameterType.PARAMETER_BOOL, bool_value=value))])).results[0]
    assert result.successful, result.reason


def _errors(tips, goal, start, end):
    """(seconds after start, true-tip error [m]) over [start, end]."""
    return [(t - start, float(np.hypot(x - goal[0], y - goal[1])))
            for t, x, y in tips if start <= t <= end]


def _settled(errors, bound):
    """First time after which every error is within ``bound``, or None."""
    for i, (t, _) in enumerate(errors):
        if all(e <= bound for _, e in errors[i:]):
            return t
    return None


@pytest.mark.timeout(300)
def test_closed_loop_reaches_goals_the_open_loop_misses(tmp_path):
    goals = _goals()
    ros = RosHarness()
    truth = ros.record_sensor('sim/tip_truth', PoseStamped)
    diagnostics = ros.record('/diagnostics', DiagnosticArray)
    stack = subprocess.Popen([sys.executable, '-m', 'softarm_ros.cli', 'bringup',
                              _profile(tmp_path), '--sim'],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def tips():
        return [(t, m.pose.position.x, m.pose.position.y) for t, m in truth.stamped()]

    def send(goal, hold):
        msg = PointStamped()
        msg.header.frame_id = 'softarm_base'
        msg.point.x, msg.point.y = goal
        start = time.monotonic()
        ros.publish('tip_goal', msg)
        time.sleep(hold)
        return start, time.monotonic()

    try:
        ros.wait_for_subscribers('tip_goal', PointStamped, timeout=STARTUP_TIMEOUT)
        # The outlier's publisher, matched now: one made at the moment would lose its message.
        ros.wait_for_subscribers('tip_measurement', PointStamped, timeout=STARTUP_TIMEOUT)
        wait_until(lambda: len(truth) > 30, STARTUP_TIMEOUT, 'the stack to run')
        _set(ros, 'ik_node', 'closed_loop', False)
        open_windows = [send(goal, OPEN_HOLD) for goal in goals]
        _set(ros, 'ik_node', 'closed_loop', True)
        closed_windows = [send(goal, CLOSED_HOLD) for goal in goals]
        # Back to a goal the loop holds; the tracker falls silent for 1 s, then one outlier.
        send(goals[HOLD_GOAL], CLOSED_HOLD)
        silent_start = time.monotonic()
        _set(ros, 'sim_hardware_node', 'tracker', False)
        time.sleep(1.0)
        _set(ros, 'sim_hardware_node', 'tracker', True)
        silent_end = time.monotonic()
        time.sleep(1.0)
        last = tips()[-1]
        outlier = PointStamped()
        outlier.header.frame_id = 'softarm_base'
        outlier.point.x, outlier.point.y = last[1] + 0.02, last[2]
        outlier_at = time.monotonic()
        ros.publish('tip_measurement', outlier)
        time.sleep(1.5)
        end = time.monotonic()
    finally:
        stack.send_signal(2)
        _, err = stack.communicate(timeout=30)
        ros.shutdown()
    assert stack.returncode == 0 and 'Traceback' not in err, err
    history = tips()

    open_errors = [_errors(history, g, s, e)[-1][1]
                   for g, (s, e) in zip(goals, open_windows, strict=True)]
    expected = _open_loop_misses(goals)
    closed = [_errors(history, g, s, e) for g, (s, e) in zip(goals, closed_windows, strict=True)]
    closed_errors = [errors[-1][1] for errors in closed]
    settle = [_settled(errors, REACHED) for errors in closed]
    print(f'\nopen loop, true-tip errors {np.round(np.array(open_errors) * 1e3, 2)} mm '
          f'(the mismatch alone: {np.round(np.array(expected) * 1e3, 2)} mm)\n'
          f'closed loop, errors {np.round(np.array(closed_errors) * 1e3, 3)} mm, within '
          f'{REACHED * 1e3} mm after {settle} s')
    # Open loop: the miss is the mismatch's (the stack adds little to it).
    np.testing.assert_allclose(open_errors, expected, atol=0.5e-3)
    assert min(open_errors) > 5e-3  # several mm: the case the closed loop is for
    # Closed loop: goals reached within 0.5 mm and held to the end of their windows; every
    # goal no worse than open loop.
    assert sum(t is not None for t in settle) >= REACHED_AT_LEAST, (closed_errors, settle)
    assert all(c <= o for c, o in zip(closed_errors, open_errors, strict=True)), closed_errors

    # Tracker silent 1 s: WARN, open loop with the correction held: no jump > 1 mm.
    warned = [s.message for t, m in diagnostics.stamped() for s in m.status
              if silent_start <= t <= silent_end + 0.5 and s.name.endswith('ik_node')
              and s.level == DiagnosticStatus.WARN]
    assert any('silent' in w for w in warned), warned
    held = _errors(history, goals[HOLD_GOAL], silent_start, silent_end + 1.0)
    assert max(e for _, e in held) - min(e for _, e in held) <= 1e-3, held
    # One 20 mm outlier: ignored, no jump > 0.5 mm.
    before = _errors(history, goals[HOLD_GOAL], outlier_at - 0.2, outlier_at)
    after = _errors(history, goals[HOLD_GOAL], outlier_at, end)
    assert max(e for _, e in after) - before[-1][1] <= REACHED, (before[-1], after)
    counts = [{kv.key: kv.value for kv in s.values} for _, m in diagnostics.stamped()
              for s in m.status if s.name.endswith('ik_node')]
    assert int(counts[-1].get('outlier_measurements', 0)) >= 1, counts[-1]
    # The model learnt from the settled goals: its scales are the truth's (within 3 %).
    assert int(counts[-1].get('model_fits', 0)) >= 5, counts[-1]
    scales = [float(v) for v in counts[-1]['model_scales'].strip('[]').split(',')]
    np.testing.assert_allclose(scales, [STIFFNESS, LOAD], rtol=0.03)


def _chamber_robot_goals(name: str) -> list:
    """Three reachable 3-D tips: the model's FK of fixed chamber pressures [Pa]."""
    profile = load_profile(name)
    if name == 'timoshenko_segment':
        from softarm_ros.models.timoshenko import TimoshenkoSegment

        segment = TimoshenkoSegment.from_dict(section(profile, 'timoshenko'))
        return [segment.tip_pose(p).tip for p in ([60e3, 20e3, 0.0], [10e3, 70e3, 30e3],
                                                  [30e3, 0.0, 80e3])]
    from softarm_ros.models.extensor_arm import ExtensorArm
    from softarm_ros.models.extensor_muscle import ExtensorMuscle

    arm = ExtensorArm.from_dict(section(profile, 'extensor_arm'),
                                muscle=ExtensorMuscle.from_dict(section(profile, 'extensor')))
    return [arm.tip_position(p) for p in ([200e3, 300e3, 100e3, 150e3],
                                          [250e3, 120e3, 280e3, 200e3],
                                          [150e3, 180e3, 160e3, 320e3])]


@pytest.mark.timeout(240)
@pytest.mark.parametrize('robot', ['timoshenko_segment', 'extensor_arm'])
def test_3d_robot_closed_loop_reaches_goals_on_a_stiffer_robot(tmp_path, robot):
    """
    A 3-D robot 15 % stiffer than its model, through ``softarm bringup --sim``.

    The Timoshenko segment (E and G x 1.15) and the extensor arm (muscles x 1.15: the model at
    the pressures / 1.15, sim/truth.py). Truth: the simulator's true tip (``sim/tip_truth``).
    Open loop the tip falls short (segment ~1 mm, extensor arm ~10 mm); closed loop, from the
    simulated tracker's 3-D ``tip_measurement``, every goal within 0.5 mm: the segment within
    3 s, the extensor arm by the end of its 4 s (in lockstep, test_tip_loop.py: segment
    0.9-1.1 s, extensor arm 1.8-2.8 s; here real time, the suite's machine).
    """
    text = (config_dir() / f'{robot}.yaml').read_text(encoding='utf-8')
    path = tmp_path / f'{robot}_not_the_model.yaml'
    path.write_text(text + f'\ntruth:\n  stiffness_scale: {STIFFNESS}\n', encoding='utf-8')
    goals = _chamber_robot_goals(robot)
    ros = RosHarness()
    truth = ros.record_sensor('sim/tip_truth', PoseStamped)
    stack = subprocess.Popen([sys.executable, '-m', 'softarm_ros.cli', 'bringup', str(path),
                              '--sim'], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True)

    def send(goal, hold):
        msg = PointStamped()
        msg.header.frame_id = 'softarm_base'
        msg.point.x, msg.point.y, msg.point.z = (float(v) for v in goal)
        start = time.monotonic()
        ros.publish('tip_goal', msg)
        time.sleep(hold)
        return start, time.monotonic()

    def errors(goal, window):
        start, end = window
        return [(t - start, float(np.linalg.norm([m.pose.position.x - goal[0],
                                                  m.pose.position.y - goal[1],
                                                  m.pose.position.z - goal[2]])))
                for t, m in truth.stamped() if start <= t <= end]

    try:
        ros.wait_for_subscribers('tip_goal', PointStamped, timeout=STARTUP_TIMEOUT)
        wait_until(lambda: len(truth) > 30, STARTUP_TIMEOUT, 'the stack to run')
        _set(ros, 'ik_node', 'closed_loop', False)
        open_windows = [send(goal, 2.0) for goal in goals]
        _set(ros, 'ik_node', 'closed_loop', True)
        closed_windows = [send(goal, 4.0) for goal in goals]
    finally:
        stack.send_signal(2)
        _, err = stack.communicate(timeout=30)
        ros.shutdown()
    assert stack.returncode == 0 and 'Traceback' not in err, err
    open_errors = [errors(g, w)[-1][1] for g, w in zip(goals, open_windows, strict=True)]
    closed = [errors(g, w) for g, w in zip(goals, closed_windows, strict=True)]
    settle = [_settled(e, REACHED) for e in closed]
    print(f'\n{robot}: open loop {np.round(np.array(open_errors) * 1e3, 3)} mm, closed loop '
          f'{np.round(np.array([e[-1][1] for e in closed]) * 1e3, 3)} mm, within 0.5 mm after '
          f'{settle} s')
    assert min(open_errors) > REACHED
    # The 3 s is the segment's row; the extensor arm's is 0.5 mm (it closes ten times
    # the segment's miss: 2.8-3.1 s measured here, idle).
    within = 3.0 if robot == 'timoshenko_segment' else 4.0
    assert all(t is not None and t <= within for t in settle), settle


@pytest.mark.timeout(240)
def test_port_stack_closes_the_loop_on_a_mismatched_arm(tmp_path):
    """
    The arm row with mismatch through the hardware link (``softarm bringup --port``).

    serial_bridge_node and the simulated Arduino on a real pseudo-terminal; the true arm
    (E +15 %, dead load +20 %) driven by the mean chamber pressures of the board's plant, and a
    simulated tracker on it publishing ``tip_measurement`` (demos/closed_loop.py,
    ``run_closed_loop_on_board``). Truth: that true arm's tip. The three nearest demo goals:
    open loop 5-10 mm off; closed loop within 0.5 mm for good within 3 s of each goal (the
    issue's row) and at the end of its 4 s. Measured 1.0-1.9 s in nine idle runs since the board
    and the true arm run in a process of their own (sim/board_process.py); before, sharing this
    process's interpreter lock with the stack, 1.9-3.0 s, and 8 of 13 runs one evening missed.

    Machine condition: the 2-core machine with the suite alone (the board's process at nice
    -10, as a chip of its own).
    """
    from softarm_ros.demos.closed_loop import run_closed_loop_on_board

    profile = load_profile(_profile(tmp_path))
    goals = _goals()[:3]
    result = run_closed_loop_on_board(profile, goals, open_hold=OPEN_HOLD, closed_hold=4.0,
                                      log=lambda *a: None)
    print(f'\n--port: open loop {np.round(np.array(result["open_loop_errors"]) * 1e3, 2)} mm, '
          f'closed loop {np.round(np.array(result["closed_loop_errors"]) * 1e3, 3)} mm, '
          f'within 0.5 mm after {result["settle_times"]} s')
    assert min(result['open_loop_errors']) > 4e-3
    # On a miss, what ik_node did per goal (counters at each window's end) and the machine's
    # load say whether the loop stalled (unmet or saturated corrections, solver restarts) or
    # was starved.
    why = (result['closed_loop_errors'], result['settle_times'], result['ik_counters']['closed'],
           f'load average {os.getloadavg()}')
    assert max(result['closed_loop_errors']) <= REACHED, why
    assert max(result['settle_times']) <= 3.0, why
