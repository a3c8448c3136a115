"""
3-D tip IK of the Timoshenko segment (paper 001) and the extensor arm (paper 003).

Truths: targets are forward solutions of the same models at random in-bound pressures (so
they are reachable by construction) and the IK's answer is judged by the forward model again;
unreachable targets lie beyond the tip the model reaches at full pressure; the least-pressure
claim is judged against the pressures that generated the target.
"""

import math
import time

import numpy as np
import pytest
from softarm_ros.ik.tip3d import solve_extensor_arm_ik, solve_segment_ik
from softarm_ros.models.extensor import ExtensorArm
from softarm_ros.models.timoshenko import TimoshenkoSegment
from softarm_ros.profile import load_profile
from softarm_ros.sim.bench import tip_goal_setup

SEGMENT = TimoshenkoSegment.from_yaml('timoshenko_segment')
ARM = ExtensorArm.from_yaml('extensor_arm')
SEGMENT_MAX = tip_goal_setup(load_profile('timoshenko_segment')).max_pressure
ARM_MAX = tip_goal_setup(load_profile('extensor_arm')).max_pressure
ROUND_TRIP = 1e-4  # m, 0.1 mm


def segment_tip(p):
    return np.asarray(SEGMENT.tip_pose(p).tip)


def arm_tip(p):
    return np.asarray(ARM.pose(p).tip)  # the model's own pose(), not the IK's fast path


def test_extensor_fast_tip_and_jacobian_match_the_model():
    """
    Truth: ExtensorArm.pose (numpy) for the tip.

    Central differences of it for the analytic Jacobian, at random pressures and payloads.
    """
    rng = np.random.default_rng(0)
    for _ in range(200):
        p = rng.uniform(0.0, 600e3, 4)
        load = float(rng.uniform(0.0, 0.5))
        np.testing.assert_allclose(ARM.tip_position(p, load), ARM.pose(p, load).tip,
                                   atol=1e-14)
        tip, jac = ARM.tip_jacobian(p, load)
        fd = np.column_stack([(ARM.pose(p + e, load).tip - ARM.pose(p - e, load).tip) / 2.0
                              for e in np.eye(4)])
        assert np.max(np.abs(fd - jac)) <= 1e-6 * np.max(np.abs(jac))


def test_segment_round_trip_random_reachable_targets():
    """
    Truth: the forward model of random pressures in [0, max]^3.

    The IK's pressures put the model tip back within 0.1 mm (it aims for 10 um), inside the bounds.
    """
    rng = np.random.default_rng(1)
    for _ in range(60):
        p = rng.uniform(0.0, SEGMENT_MAX, 3)
        target = segment_tip(p)
        result = solve_segment_ik(SEGMENT, target, max_pressure=SEGMENT_MAX)
        assert result.success, (p, result.reason)
        assert np.all((result.pressures >= 0) & (result.pressures <= SEGMENT_MAX))
        assert np.linalg.norm(segment_tip(result.pressures) - target) <= ROUND_TRIP
        assert math.dist(result.tip, target) == pytest.approx(result.error, abs=1e-12)


def test_extensor_arm_round_trip_and_least_pressure():
    """
    Truth: the forward model of random pressures in [0, max]^4 gives the target.

    The IK's pressures put the model tip back within 0.1 mm, and their norm |p| (the quantity the
    solver minimises) is no larger than that of the pressures that generated the target.

    The minimum is local (module doc of softarm_ros.ik.tip3d): measured, 1 in 100 random
    targets ends at a larger |p| or is not found (a muscle needed just above eq. 12's onset,
    where the bending's derivative vanishes). Here: 30 targets, seeded, at most one such miss.
    """
    rng = np.random.default_rng(2)
    misses = []
    for _ in range(30):
        p = rng.uniform(0.0, ARM_MAX, 4)
        target = arm_tip(p)
        result = solve_extensor_arm_ik(ARM, target, max_pressure=ARM_MAX)
        if not result.success:
            misses.append(('not reached', p, result.reason))
            continue
        assert np.all((result.pressures >= 0) & (result.pressures <= ARM_MAX))
        assert np.linalg.norm(arm_tip(result.pressures) - target) <= ROUND_TRIP
        if np.linalg.norm(result.pressures) > np.linalg.norm(p) + 1.0:  # 1 Pa
            misses.append(('more pressure', p, result.pressures))
    assert len(misses) <= 1, misses


def test_extensor_arm_redundancy_is_resolved_towards_less_pressure():
    """
    Extensor arm redundancy is resolved towards less pressure.

    Truth: a target made with every muscle pressurised (100 kPa more than needed in each of the
    four, which bends nothing extra but lengthens) is reached with less total and less norm of
    pressure than the pressures that made it.
    """
    p = np.array([250e3, 300e3, 200e3, 200e3])
    target = arm_tip(p)
    result = solve_extensor_arm_ik(ARM, target, max_pressure=ARM_MAX)
    assert result.success, result.reason
    assert np.linalg.norm(result.pressures) < np.linalg.norm(p)
    assert np.linalg.norm(arm_tip(result.pressures) - target) <= ROUND_TRIP


@pytest.mark.parametrize('robot', ['segment', 'extensor_arm'])
def test_unreachable_targets_fail_honestly(robot):
    """
    Unreachable targets fail honestly.

    Truth: targets beyond what the model reaches -- above the tip at full pressure in every chamber
    (the robots only lengthen under pressure), far to the side, and below the base. success is
    False, the reason says unreachable, and the pressures stay in the bounds.
    """
    if robot == 'segment':
        solve, bound, top = solve_segment_ik, SEGMENT_MAX, segment_tip([SEGMENT_MAX] * 3)
        model = SEGMENT
        far = [0.05, 0.0, 0.02]
    else:
        solve, bound, top = solve_extensor_arm_ik, ARM_MAX, arm_tip([ARM_MAX] * 4)
        model = ARM
        far = [0.5, 0.0, 0.1]
    for target in ([0.0, 0.0, top[2] + 0.01], far, [0.0, 0.0, -0.01]):
        result = solve(model, target, max_pressure=bound)
        assert not result.success, target
        assert 'unreachable' in result.reason
        assert result.error > 1e-3
        assert np.all((result.pressures >= 0) & (result.pressures <= bound))


@pytest.mark.parametrize('robot', ['segment', 'extensor_arm'])
def test_deadline_is_respected(robot):
    """
    Truth: the thread's processor clock (the deadline's, as in tip.py).

    An unreachable target (which would use every allowed forward solve) under a 5 ms deadline
    returns within the deadline plus one step's overrun (generous 50 ms), success False with the
    deadline in the reason; the wall time stays bounded too (2 s, a loaded machine).
    """
    if robot == 'segment':
        solve, model, target = solve_segment_ik, SEGMENT, [0.05, 0.0, 0.02]
    else:
        solve, model, target = solve_extensor_arm_ik, ARM, [0.5, 0.0, 0.1]
    solve(model, target, deadline=0.005)  # warm up imports
    started, wall = time.thread_time(), time.monotonic()
    result = solve(model, target, deadline=0.005, max_evaluations=100000)
    elapsed, wall = time.thread_time() - started, time.monotonic() - wall
    assert not result.success
    assert 'deadline' in result.reason
    assert elapsed < 0.005 + 0.05, elapsed
    assert wall < 2.0, wall


@pytest.mark.parametrize('robot', ['segment', 'extensor_arm'])
def test_warm_start_needs_fewer_forward_solves(robot):
    """
    Truth: counted forward solves.

    Along a path of nearby targets (2 % of the range per step), starting from the previous solution
    takes fewer forward solves in total than starting cold, and every goal is reached either way.
    """
    rng = np.random.default_rng(3)
    if robot == 'segment':
        solve, model, bound, tip, n = solve_segment_ik, SEGMENT, SEGMENT_MAX, segment_tip, 3
    else:
        solve, model, bound, tip, n = solve_extensor_arm_ik, ARM, ARM_MAX, arm_tip, 4
    p = np.full(n, 0.5 * bound)
    warm = solve(model, tip(p), max_pressure=bound)
    cold_total = warm_total = 0
    for _ in range(15):
        p = np.clip(p + rng.normal(0.0, 0.02 * bound, n), 0.1 * bound, 0.9 * bound)
        target = tip(p)
        cold = solve(model, target, max_pressure=bound)
        warm = solve(model, target, max_pressure=bound, warm_start=warm)
        assert cold.success and warm.success, (cold.reason, warm.reason)
        cold_total += cold.iterations
        warm_total += warm.iterations
    assert warm_total < cold_total, (warm_total, cold_total)


def test_bad_requests_raise():
    """Targets with NaN, wrong sizes and a bound above the segment's model range are errors."""
    with pytest.raises(ValueError):
        solve_segment_ik(SEGMENT, [math.nan, 0.0, 0.04])
    with pytest.raises(ValueError):
        solve_segment_ik(SEGMENT, [0.0, 0.04])
    with pytest.raises(ValueError):
        solve_segment_ik(SEGMENT, [0.0, 0.0, 0.045], max_pressure=2 * SEGMENT.max_pressure)
    with pytest.raises(ValueError):
        solve_extensor_arm_ik(ARM, [0.0, 0.0, 0.3], warm_start=[1.0, 2.0])
    with pytest.raises(ValueError):
        solve_extensor_arm_ik(ARM, [0.0, 0.0, 0.3], load=2.0)


def softarm(*words):
    import subprocess
    import sys

    return subprocess.run([sys.executable, '-m', 'softarm_ros.cli', *words],
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize('words,tip,p', [
    (('ik', 'segment'), segment_tip, [20e3, 60e3, 5e3]),
    (('ik', 'extensor-arm'), arm_tip, [50e3, 300e3, 150e3, 20e3]),
])
def test_cli_json_round_trip_and_unreachable_exit_2(words, tip, p):
    """
    The CLI's JSON round trip, and exit 2 for an unreachable target.

    Truth: round trip through the CLI -- its pressures put the model's tip on the target (from the
    model at given pressures); a target 1 m away exits 2 with the JSON still out.
    """
    import json

    target = tip(p)
    run = softarm(*words, '--target', *(repr(float(v)) for v in target), '--json')
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout)
    assert {'tip', 'pressures', 'error', 'success', 'reason', 'iterations',
            'solve_time'} <= set(out)
    assert out['success'] is True
    assert np.linalg.norm(tip(out['pressures']) - target) <= ROUND_TRIP
    run = softarm(*words, '--target', '1', '0', '0', '--json')
    assert run.returncode == 2, run.stderr
    assert json.loads(run.stdout)['success'] is False


def test_replay_check_resolves_segment_goals_by_ik_node_rules():
    """
    Truth: the segment model's tip at given pressures.

    softarm replay --check's IK replay (the rules ik_node applies) accepts the 3-D goal and expects
    a 3-chamber setpoint whose model tip is on it; a recorded setpoint that differs by 10 kPa is a
    mismatch.
    """
    from types import SimpleNamespace

    from softarm_ros.recording.check import _IkReplay, CheckReport

    replay = _IkReplay(load_profile('timoshenko_segment'), {}, pressure_tolerance=100.0)
    goal = segment_tip([30e3, 90e3, 10e3])
    point = SimpleNamespace(x=goal[0], y=goal[1], z=goal[2])
    header = SimpleNamespace(frame_id='softarm_base', stamp=SimpleNamespace(sec=1, nanosec=0))
    report = CheckReport()
    replay.goal(report, SimpleNamespace(point=point, header=header), 1.0)
    expected = replay.pending.expected
    assert expected.shape == (3,)
    assert np.linalg.norm(segment_tip(expected) - goal) <= 1e-3
    replay.setpoint(report, SimpleNamespace(data=list(expected + 1e4)), 1.1)
    replay.finish(report)  # judged once what followed the goal is in
    assert len(report.mismatches) == 1


@pytest.mark.parametrize('words,flag,values', [
    (('ik', 'segment', '--target', '0', '0', '0.046'), '--max-pressure', ['2e5']),
    (('ik', 'extensor-arm', '--target', '0', '0', '0.31'), '--warm-start',
     ['0', '0', '0', '6e5']),
])
def test_cli_refuses_pressures_beyond_the_ik_bound(words, flag, values):
    """
    CLI refuses pressures beyond the IK bound.

    Truth: the profile's IK bound (tip_goal_setup), as the other model commands refuse inputs
    beyond the profile's limits: exit 1 with one line naming the limit.
    """
    run = softarm(*words, flag, *values)
    assert run.returncode == 1, run.stderr
    assert 'above the limit' in run.stderr and '--unchecked' in run.stderr
