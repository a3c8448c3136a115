"""
The closed tip loop in lockstep simulated time (issue 16), ROS-free: sim/tip_loop.py.

The simulated arm is the profile's ``truth`` (15 % stiffer, 20 % heavier dead load than the
model the IK uses, or the model itself); the tracker has 0.3 mm noise, 30 ms latency, 60 Hz;
the correction's solve is answered 30 ms later, as ik_node's solver process does. Seeded, and
independent of the machine's load: these tests hold on a busy machine.

Truths: the true tip (the simulator's own arm); the open-loop miss the mismatch causes (the
same run with the loop off).
"""

import numpy as np
import pytest
from softarm_ros.demos.arm_model import demo_targets
from softarm_ros.demos.closed_loop import MISMATCH, write_profile_with_truth
from softarm_ros.models.discretized import arm_operating_point, PlanarArm
from softarm_ros.profile import load_profile, section
from softarm_ros.sim.tip_loop import final_mean_errors, run_tip_loop, settle_times, TipLoopSettings

pytestmark = pytest.mark.slow

NODE_LIKE = TipLoopSettings(solve_time=0.03)
OPEN = TipLoopSettings(closed_loop=False)
REACHED = 0.5e-3  # m


def _goals():
    arm = section(load_profile('two_segment_arm'), 'arm')
    return demo_targets(PlanarArm.from_dict(arm), arm_operating_point(arm)[0])


def _profile(tmp_path, truth):
    return write_profile_with_truth(load_profile('two_segment_arm'), tmp_path / 'arm.yaml',
                                    truth=truth)


def test_mismatched_arm_near_goals_within_half_a_millimetre_in_3_s(tmp_path):
    """
    Mismatched arm (E +15 %, dead load +20 %): open loop misses by 5-30 mm.

    Closed loop, every goal ends within 0.5 mm of the true tip, and is within it for good after
    3 s at most: the issue's row. With the model's scale fit and the robustness filter
    (2026-12-25): seeds 0-3, 1.1-1.9 s; before them 1.9-2.9 s (``softarm bench --only
    tip_loop``). Truth also: the fit learnt the truth's own scales (1.15, 1.2) within 1 %.
    """
    goals = _goals()
    profile = _profile(tmp_path, MISMATCH)
    open_errors, _ = settle_times(run_tip_loop(profile, goals, 2.0, OPEN), goals, REACHED)
    assert min(open_errors) > 4e-3 and max(open_errors) > 25e-3
    run = run_tip_loop(profile, goals, 5.0, NODE_LIKE)
    errors, times = settle_times(run, goals, REACHED)
    assert max(errors) <= REACHED, errors
    assert max(times) <= 3.0, times
    assert len(run.fits) == len(goals) - 1  # every goal but the last settled and was a sample
    assert run.fits[-1].stiffness == pytest.approx(MISMATCH['stiffness_scale'], rel=0.01)
    assert run.fits[-1].load == pytest.approx(MISMATCH['load_scale'], rel=0.01)


def test_truth_is_the_model_closed_loop_keeps_the_tip_within_0_2_mm(tmp_path):
    """
    Truth = model: the open loop is already right; the closed loop must not spoil it.

    Judged on the mean error over the last 0.5 s of a 3 s hold (the tip's wander with the
    tracker's noise is part of what is judged; a single sample would judge the noise). The
    issue's target. Seeds 0-3: 0.07-0.14 mm with the robustness filter (2026-12-25), 0.12-0.32
    mm without it (its test in test_tip_correction.py; docs/models.md "Closed-loop tip
    control"). Truth also: the scale fit of the exact model stays at 1 within 1 %.
    """
    goals = _goals()
    profile = _profile(tmp_path, {'stiffness_scale': 1.0})
    run = run_tip_loop(profile, goals, 3.0, NODE_LIKE)
    closed = final_mean_errors(run, goals)
    assert max(closed) <= 0.2e-3, closed
    assert run.fits and all(fit.stiffness == pytest.approx(1.0, rel=0.01) and
                            fit.load == pytest.approx(1.0, rel=0.01) for fit in run.fits)


def test_silent_tracker_and_an_outlier_move_the_tip_by_less_than_their_bounds(tmp_path):
    """
    Tracker silent for 1 s, then one measurement 20 mm off: the tip holds.

    Truth: the true tip's largest move from one 33 ms step to the next after the goal has
    settled, against the issue's bounds (1 mm for the silence, 0.5 mm for the outlier), and its
    error staying within 0.5 mm throughout.
    """
    goal = [_goals()[2]]
    profile = _profile(tmp_path, MISMATCH)
    run = run_tip_loop(profile, goal, 6.0, NODE_LIKE, silence=(3.0, 1.0),
                       outlier=(5.0, [0.02, 0.0]))
    t, tip, _, _ = run.arrays()
    late = t >= 2.9
    error = np.linalg.norm(tip[late] - goal[0], axis=1)
    moves = np.linalg.norm(np.diff(tip[late], axis=0), axis=1)
    assert error.max() <= REACHED
    assert moves.max() <= 0.5e-3


def _segment_goals():
    """Five reachable tips of the Timoshenko segment: the model's FK of random pressures."""
    from softarm_ros.models.timoshenko import TimoshenkoSegment

    segment = TimoshenkoSegment.from_dict(section(load_profile('timoshenko_segment'),
                                                  'timoshenko'))
    pressures = np.random.default_rng(16).uniform(0.0, 100e3, (5, 3))
    return [segment.tip_pose(p).tip for p in pressures]


@pytest.mark.parametrize('stiffness', [1.0, 1.15], ids=['truth-is-model', 'E+15%'])
def test_segment_closed_loop_within_half_a_millimetre_in_3_s(tmp_path, stiffness):
    """
    The Timoshenko segment (paper 001), 3-D goals, true E and G 15 % higher or the model's.

    Truth: the true segment's tip (the same Timoshenko model with the scaled moduli, on the
    simulated chambers). Open loop with E +15 % the tip falls short by 0.8-1.6 mm (the
    segment bends less); closed loop every goal within 0.5 mm within 3 s, either way.
    """
    goals = _segment_goals()
    profile = write_profile_with_truth(load_profile('timoshenko_segment'),
                                       tmp_path / 'segment.yaml',
                                       truth={'stiffness_scale': stiffness})
    open_errors, _ = settle_times(run_tip_loop(profile, goals, 2.0, OPEN), goals, REACHED)
    if stiffness > 1.0:
        assert min(open_errors) > REACHED  # the case the loop is for
    else:
        assert max(open_errors) <= 0.1e-3  # truth = model: the open loop is right
    errors, times = settle_times(run_tip_loop(profile, goals, 3.0, NODE_LIKE), goals, REACHED)
    assert max(errors) <= REACHED, errors
    assert max(times) <= 3.0, times


def test_truth_is_the_model_the_open_loop_holds_every_goal_within_0_2_mm(tmp_path):
    """
    Truth = model, open loop: every goal within 0.2 mm (the issue's row), noise and all.

    Judged as the closed loop above. The bench reports the tip of the period's mean lagged
    pressures: at the far goals the model's tip moves 4.7-5.4 mm per kPa (largest singular value
    of the tip Jacobian), and the valves' 30 Hz PWM makes the tip ripple about that mean by up
    to +-0.43 mm (seventh goal; +-0.07 mm at the first). Reported at the period's end, always
    the same PWM phase, the tip was 0.16-0.26 mm off on average at the sixth goal (seeds 0-3);
    its mean position is 0.01-0.06 mm off. Truth also: the same run with the bench's two noise
    sources removed (valve PWM at 120 Hz instead of paper 002's 30 Hz, noiseless pressure
    sensors), every goal within 0.2 mm and within 0.5 mm for good in 1 s.
    """
    goals = _goals()
    profile = _profile(tmp_path, {'stiffness_scale': 1.0})
    bench = final_mean_errors(run_tip_loop(profile, goals, 3.0, OPEN), goals)
    profile['pneumatics']['pwm_frequency'] = 120.0
    profile['sim']['pressure_noise'] = 0.0
    run = run_tip_loop(profile, goals, 3.0, OPEN)
    quiet = final_mean_errors(run, goals)
    _, times = settle_times(run, goals, REACHED)
    print(f'\nopen loop, truth = model, mean error over the last 0.5 s of 3 s: profile bench '
          f'{np.round(np.array(bench) * 1e3, 3)} mm, quiet bench '
          f'{np.round(np.array(quiet) * 1e3, 3)} mm, within 0.5 mm after {np.round(times, 2)} s')
    assert max(bench) <= 0.2e-3, bench
    assert max(quiet) <= 0.2e-3, quiet
    assert max(times) <= 1.0, times


def test_the_actuator_model_fits_the_benchs_open_loop_steps(tmp_path):
    """
    The closed loop's default actuator model is the arm's step response.

    Truth: the simulated bench's own open-loop tip steps between the demo goals (truth = model,
    the noise sources off so the steps are clean), each projected on its move and normalised;
    their mean against :class:`CorrectedGoal`'s second-order response (natural frequency
    1 / TIME_CONSTANT, damping ratio DAMPING, from rest) over the first 1.4 s: rms misfit
    within 5 % of the step, and both overshoot by 15-30 %.
    """
    from softarm_ros.control.tip_correction import CorrectedGoal

    goals = _goals()
    profile = _profile(tmp_path, {'stiffness_scale': 1.0})
    profile['pneumatics']['pwm_frequency'] = 120.0
    profile['sim']['pressure_noise'] = 0.0
    t, tip, index, _ = run_tip_loop(profile, goals, 2.0, OPEN).arrays()
    grid = np.arange(0.0, 1.45, 0.05)
    steps = []
    for k in range(1, len(goals)):  # the first starts from rest, the others from a goal
        sel = np.flatnonzero(index == k)
        start = tip[sel[0] - 1]
        move = np.asarray(goals[k]) - start
        ts = t[sel] - t[sel[0] - 1]
        steps.append(np.interp(grid, ts, (tip[sel] - start) @ move / (move @ move)))
    measured = np.mean(steps, axis=0)
    w, zeta = 1.0 / CorrectedGoal.TIME_CONSTANT, CorrectedGoal.DAMPING
    wd = w * np.sqrt(1.0 - zeta ** 2)
    model = 1.0 - np.exp(-zeta * w * grid) * (np.cos(wd * grid)
                                              + zeta / np.sqrt(1.0 - zeta ** 2)
                                              * np.sin(wd * grid))
    misfit = float(np.sqrt(np.mean((measured - model) ** 2)))
    print(f'\nmean open-loop step {np.round(measured[::2], 2)}\nmodel              '
          f'{np.round(model[::2], 2)}\nrms misfit {misfit:.3f}')
    assert misfit <= 0.05
    assert 1.15 <= measured.max() <= 1.3 and 1.15 <= model.max() <= 1.3


def _extensor_goals():
    """Four reachable tips of the extensor arm: the model's FK of random pressures."""
    from softarm_ros.models.extensor_arm import ExtensorArm
    from softarm_ros.models.extensor_muscle import ExtensorMuscle

    profile = load_profile('extensor_arm')
    arm = ExtensorArm.from_dict(section(profile, 'extensor_arm'),
                                muscle=ExtensorMuscle.from_dict(section(profile, 'extensor')))
    pressures = np.random.default_rng(3).uniform(0.2, 0.8, (4, 4)) * arm.saturation_pressure
    return [arm.tip_position(p) for p in pressures]


@pytest.mark.parametrize('stiffness', [1.0, 1.15], ids=['truth-is-model', 'stiffer'])
def test_extensor_arm_closed_loop_within_half_a_millimetre(tmp_path, stiffness):
    """
    The extensor arm (paper 003), 3-D goals, muscles 15 % stiffer or the model's.

    Truth: the true arm's tip (the model at the chamber pressures / stiffness_scale, on the
    simulated chambers). Truth = model: open and closed loop within 0.5 mm (the issue's row;
    0.04-0.15 and 0.09-0.24 mm); stiffer: the open loop falls short by 11-19 mm, the closed
    loop is within 0.5 mm for good after 2.1-2.8 s (the segment's row, 3 s).
    """
    goals = _extensor_goals()
    profile = write_profile_with_truth(load_profile('extensor_arm'), tmp_path / 'extensor.yaml',
                                       truth={'stiffness_scale': stiffness})
    open_errors, _ = settle_times(run_tip_loop(profile, goals, 3.0, OPEN), goals, REACHED)
    errors, times = settle_times(run_tip_loop(profile, goals, 3.0, NODE_LIKE), goals, REACHED)
    print(f'\nextensor arm, stiffness x{stiffness}: open loop '
          f'{np.round(np.array(open_errors) * 1e3, 2)} mm, closed loop '
          f'{np.round(np.array(errors) * 1e3, 2)} mm, within 0.5 mm after {times} s')
    if stiffness > 1.0:
        assert min(open_errors) > REACHED  # the case the loop is for
        assert max(times) <= 3.0, times
    else:
        assert max(open_errors) <= REACHED
    assert max(errors) <= REACHED, errors
