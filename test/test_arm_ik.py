"""
Tip IK of the planar arm (softarm_ros.ik.solve_tip_ik) and the Fig. 4 model demo.

References: round trip through the forward model (targets are FK of random pressures);
the bounds of the request; the paper 000 Fig. 4 result that IK ignoring the 0.294 N load
misses far more than IK modelling it.
"""

import math

import numpy as np
import pytest
from softarm_ros.demos.arm_model import run_arm_demo
from softarm_ros.ik import IkResult, solve_tip_ik
from softarm_ros.models.discretized import arm_operating_point, PlanarArm
from softarm_ros.profile import load_profile, section

PROFILE = section(load_profile('two_segment_arm'), 'arm')
ARM = PlanarArm.from_dict(PROFILE)
LOAD, MAX_PRESSURE = arm_operating_point(PROFILE)


@pytest.mark.parametrize('load', [(0.0, 0.0), tuple(LOAD)], ids=['no-load', '0.294N'])
def test_round_trip_recovers_random_targets(load):
    """
    Truth: FK of 50 random in-bounds pressures gives reachable targets.

    IK must put the tip back on each within 0.1 mm, never leaving |p| <= max_pressure.
    """
    rng = np.random.default_rng(2024)
    pressures = rng.uniform(-MAX_PRESSURE, MAX_PRESSURE, size=(50, 2))
    targets = ARM.solve_many(pressures, load).tip[:, :2]
    for target in targets:
        result = solve_tip_ik(ARM, target, load, MAX_PRESSURE)
        assert result.success, result.reason
        assert np.all(np.abs(result.pressures) <= MAX_PRESSURE)
        tip = ARM.solve(result.pressures, load).tip
        assert math.dist(tip[:2], target) < 1e-4
        assert result.error < 1e-4


@pytest.mark.parametrize('target', [(0.3, 0.0), (0.0, 0.0), (-0.2, -0.2)])
def test_unreachable_target_fails_honestly(target):
    """
    Unreachable target fails honestly.

    Truth: the tip can never be farther than the arm length (0.142 m) from the base, and the
    workspace within the bounds excludes the base; IK says so without raising and returns in-bounds
    pressures with the true remaining error.
    """
    result = solve_tip_ik(ARM, target, tuple(LOAD), MAX_PRESSURE)
    assert isinstance(result, IkResult)
    assert not result.success
    assert np.all(np.abs(result.pressures) <= MAX_PRESSURE)
    tip = ARM.solve(result.pressures, tuple(LOAD)).tip
    assert result.error == pytest.approx(math.dist(tip[:2], target), abs=1e-9)
    assert result.error > 1e-3
    assert 'unreachable' in result.reason


def test_tight_bounds_are_respected():
    """
    Truth: a target needing ~40 kPa cannot be reached with |p| <= 10 kPa.

    The best answer sits on the bound.
    """
    target = ARM.solve([40e3, 40e3], tuple(LOAD)).tip[:2]
    result = solve_tip_ik(ARM, target, tuple(LOAD), 10e3)
    assert not result.success
    assert np.all(np.abs(result.pressures) <= 10e3 + 1e-9)
    assert np.max(np.abs(result.pressures)) == pytest.approx(10e3)


def test_warm_start_reaches_nearby_target_with_fewer_solves():
    """
    Warm start reaches nearby target with fewer solves.

    Truth: starting from the previous goal's solution, a nearby goal is reached with no more
    forward solves than a cold start.
    """
    first = solve_tip_ik(ARM, ARM.solve([20e3, 30e3], tuple(LOAD)).tip[:2], tuple(LOAD))
    target = ARM.solve([21e3, 29e3], tuple(LOAD)).tip[:2]
    warm = solve_tip_ik(ARM, target, tuple(LOAD), warm_start=first.pressures)
    cold = solve_tip_ik(ARM, target, tuple(LOAD))
    assert warm.success and cold.success
    assert warm.iterations <= cold.iterations


def test_warm_start_from_previous_result():
    """
    Warm start from the previous result.

    Truth: the previous IkResult (pressures and shape) as warm start reaches the same target as
    pressures alone, with no more forward solves; a result from another arm is rejected.
    """
    first = solve_tip_ik(ARM, ARM.solve([20e3, 30e3], tuple(LOAD)).tip[:2], tuple(LOAD))
    target = ARM.solve([21e3, 29e3], tuple(LOAD)).tip[:2]
    by_result = solve_tip_ik(ARM, target, tuple(LOAD), warm_start=first)
    by_pressures = solve_tip_ik(ARM, target, tuple(LOAD), warm_start=first.pressures)
    assert by_result.success and by_pressures.success
    np.testing.assert_allclose(by_result.tip[:2], target, atol=1e-5)
    assert by_result.iterations <= by_pressures.iterations
    other = PlanarArm([ARM.segments[0]])
    with pytest.raises(ValueError, match='warm_start'):
        solve_tip_ik(other, (0.05, 0.02), warm_start=first)


def test_heading_target_is_met():
    """Truth: round trip with orientation; (x, y, heading) of FK is reachable by construction."""
    x, y, heading = ARM.solve([35e3, -20e3], tuple(LOAD)).tip
    result = solve_tip_ik(ARM, (x, y), tuple(LOAD), MAX_PRESSURE, heading=heading)
    assert result.success, result.reason
    assert result.heading_error < 1e-3 and result.error < 1e-4


def test_gravity_compensation_reproduces_fig4():
    """
    Gravity compensation reproduces Fig. 4.

    Truth: paper 000 Fig. 4(b) - with the 0.294 N load on the arm, IK that models it reaches the
    targets while IK that ignores it misses by far more (here: 1000x and > 10 mm).
    """
    result = run_arm_demo(ARM, LOAD, MAX_PRESSURE)
    assert result.ok
    comp, uncomp = result.miss['compensated'], result.miss['uncompensated']
    assert np.all(comp < 1e-4)
    assert np.all(uncomp > 0.01)
    assert uncomp.mean() > 1000 * comp.mean()
    # ignoring the load means planning too little pressure against it: the real tips sag to -y
    sag = result.reached['uncompensated'][:, 1] - result.targets[:, 1]
    assert np.all(sag < 0)


@pytest.mark.parametrize('kwargs, match', [
    ({'target': (np.nan, 0.1)}, 'target'),
    ({'target': (np.inf, 0.1)}, 'target'),
    ({'target': (0.1, 0.1, 0.0)}, 'target'),
    ({'target': (0.1,)}, 'target'),
    ({'tip_force': (0.0, np.nan)}, 'tip_force'),
    ({'warm_start': (1.0, 2.0, 3.0)}, 'warm_start'),
    ({'warm_start': (np.nan, 2.0)}, 'warm_start'),
    ({'max_pressure': -1.0}, 'max_pressure'),
    ({'max_pressure': np.inf}, 'max_pressure'),
    ({'heading': np.nan}, 'heading'),
    ({'tolerance': 0.0}, 'tolerance'),
])
def test_bad_input_raises_value_error(kwargs, match):
    """Bad input: NaN, infinite or wrongly sized values -> ValueError naming the argument."""
    request = {'target': (0.1, 0.05), 'tip_force': (0.0, 0.0)} | kwargs
    with pytest.raises(ValueError, match=match):
        solve_tip_ik(ARM, **request)


def test_deadline_ends_a_hopeless_solve_with_its_best_answer():
    """
    Deadline ends a hopeless solve with its best answer.

    An in-workspace target 75 mm from the loaded arm's reach takes many forward solves to give up
    on; with a 20 ms deadline the solver stops after the forward solve in hand and says so. Truth:
    without a deadline the same request uses more solves and also fails; the deadline answer's
    pressures stay within the bounds and its error is the model's miss.
    """
    import time

    target = (0.05, 0.0)
    full = solve_tip_ik(ARM, target, tuple(LOAD), MAX_PRESSURE)
    started = time.thread_time()
    cut = solve_tip_ik(ARM, target, tuple(LOAD), MAX_PRESSURE, deadline=0.02)
    elapsed = time.thread_time() - started
    assert not full.success and not cut.success
    assert 'deadline' in cut.reason and '0.02 s' in cut.reason
    assert cut.iterations < full.iterations
    assert np.all(np.abs(cut.pressures) <= MAX_PRESSURE)
    tip = ARM.solve(cut.pressures, tuple(LOAD)).tip
    assert math.dist(tip[:2], target) == pytest.approx(cut.error, rel=1e-6)
    # Processor time, so the machine's load does not matter: one forward solve is < 0.05 s.
    assert elapsed < 0.02 + 0.05
    assert cut.converged


def test_deadline_does_not_change_a_solve_that_finishes_in_time():
    """Truth: a reachable target solved with a generous deadline gives the same answer."""
    target = ARM.solve([20e3, -10e3], tuple(LOAD)).tip[:2]
    free = solve_tip_ik(ARM, target, tuple(LOAD), MAX_PRESSURE)
    timed = solve_tip_ik(ARM, target, tuple(LOAD), MAX_PRESSURE, deadline=30.0)
    assert timed.success and free.success
    np.testing.assert_array_equal(timed.pressures, free.pressures)


@pytest.mark.parametrize('deadline', [0.0, -1.0, math.nan, math.inf])
def test_deadline_must_be_a_positive_number(deadline):
    with pytest.raises(ValueError, match='deadline'):
        solve_tip_ik(ARM, (0.1, -0.05), tuple(LOAD), MAX_PRESSURE, deadline=deadline)


def test_trust_region_bounds_each_pressure_step_from_the_warm_start():
    """
    A correction's solve (warm start alone) moves no scaled pressure by more than the region.

    Truth: the bound itself, |p - p_warm| <= r * max_pressure; a target the region cannot reach
    is answered with success=False and the best pressures inside it, which come nearer to the
    target than the warm start's tip (the region's edge, on the way).
    """
    warm = np.array([0.5, 0.3]) * MAX_PRESSURE
    far = ARM.solve(np.array([0.7, 0.1]) * MAX_PRESSURE, LOAD).tip[:2]
    result = solve_tip_ik(ARM, far, LOAD, MAX_PRESSURE, warm_start=warm, cold_starts=False,
                          trust_region=0.05)
    assert not result.success
    assert np.all(np.abs(result.pressures - warm) <= 0.05 * MAX_PRESSURE * (1 + 1e-9))
    start_tip = ARM.solve(warm, LOAD).tip[:2]
    assert result.error < math.dist(start_tip, far)
    free = solve_tip_ik(ARM, far, LOAD, MAX_PRESSURE, warm_start=warm, cold_starts=False)
    assert free.success  # the same request without the region reaches it
    with pytest.raises(ValueError):
        solve_tip_ik(ARM, far, LOAD, MAX_PRESSURE, warm_start=warm, cold_starts=False,
                     trust_region=0.0)
