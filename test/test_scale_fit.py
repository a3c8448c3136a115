"""
The online fit of the planar arm model's stiffness and dead-load scales (softarm_ros.ik.scale_fit).

Truth: the forward model of the arm made stiffer and heavier by known scales (the exact
equilibrium, as the simulated bench's true arm is built: sim/truth.py); the fit must give those
scales back, and the solver rescaled with them must put that true arm's tip on the goal.
"""

import dataclasses

import numpy as np
import pytest
from softarm_ros.ik import GoalSolver
from softarm_ros.ik.scale_fit import (
    fit_arm_scales,
    LOAD_BOUNDS,
    scaled_arm,
    ScaleFit,
    STIFFNESS_BOUNDS,
)
from softarm_ros.profile import load_profile, section
from softarm_ros.sim.bench import arm_model, arm_operating_point, true_arm
from softarm_ros.sim.truth import true_arm_section, TruthParams

PROFILE = load_profile('two_segment_arm')
ARM = arm_model(PROFILE)
LOAD, MAX_PRESSURE = arm_operating_point(PROFILE)


def _samples(stiffness, load, count, seed=0, noise=0.0):
    """Return (segment pressures, tip) of the arm ``stiffness`` x stiffer, ``load`` x load."""
    rng = np.random.default_rng(seed)
    pressures = rng.uniform(-0.8, 0.8, (count, 2)) * MAX_PRESSURE
    true = scaled_arm(ARM, stiffness)
    tips = np.asarray(true.solve_many(pressures, load * np.asarray(LOAD)).tip)[:, :2]
    tips = tips + rng.normal(0.0, noise, tips.shape)
    return list(zip(pressures, tips, strict=True))


def test_scaled_arm_is_the_true_arm_the_simulator_builds():
    """Truth: sim/truth.py's true arm section (E times the scale), built from the profile."""
    from softarm_ros.models.discretized import PlanarArm

    here = scaled_arm(ARM, 1.15)
    there = PlanarArm.from_dict(true_arm_section(section(PROFILE, 'arm'),
                                                 TruthParams(stiffness_scale=1.15)))
    np.testing.assert_allclose(here.solve([20e3, -10e3], LOAD).tip,
                               there.solve([20e3, -10e3], LOAD).tip, atol=1e-12)
    assert scaled_arm(ARM, 1.0) is ARM


def test_the_fit_gives_back_the_scales_of_the_arm_that_made_the_samples():
    """Noise-free samples: without the prior exactly (1e-4), with it within 0.3 % (20 samples)."""
    samples = _samples(1.15, 1.2, 20)
    exact = fit_arm_scales(ARM, LOAD, samples, prior_weight=0.0)
    assert exact.stiffness == pytest.approx(1.15, rel=1e-4)
    assert exact.load == pytest.approx(1.2, rel=1e-4)
    assert exact.residual < 1e-6 and exact.samples == 20
    prior = fit_arm_scales(ARM, LOAD, samples)
    assert prior.stiffness == pytest.approx(1.15, rel=3e-3)
    assert prior.load == pytest.approx(1.2, rel=3e-3)


def test_with_the_trackers_noise_seven_settled_goals_fit_within_one_percent():
    """
    0.05 mm per axis: the tracker's 0.3 mm averaged over a settled goal's 0.5 s (30 samples).

    Seven samples, as the demo's seven goals leave.
    """
    fit = fit_arm_scales(ARM, LOAD, _samples(1.15, 1.2, 7, seed=3, noise=5e-5))
    assert fit.stiffness == pytest.approx(1.15, rel=0.01)
    assert fit.load == pytest.approx(1.2, rel=0.01)


def test_the_models_own_tips_fit_to_the_model_and_no_samples_change_nothing():
    fit = fit_arm_scales(ARM, LOAD, _samples(1.0, 1.0, 3))
    assert fit.stiffness == pytest.approx(1.0, abs=1e-5)
    assert fit.load == pytest.approx(1.0, abs=1e-5)
    assert fit_arm_scales(ARM, LOAD, []) == ScaleFit()


def test_the_scales_stay_within_their_bounds_and_bad_samples_are_refused():
    """An arm 3 x stiffer is a profile to fix: the fit stops at the bound."""
    fit = fit_arm_scales(ARM, LOAD, _samples(3.0, 1.0, 5), prior_weight=0.0)
    assert STIFFNESS_BOUNDS[0] <= fit.stiffness <= STIFFNESS_BOUNDS[1]
    assert fit.stiffness == pytest.approx(STIFFNESS_BOUNDS[1])
    assert LOAD_BOUNDS[0] <= fit.load <= LOAD_BOUNDS[1]
    with pytest.raises(ValueError, match='finite'):
        fit_arm_scales(ARM, LOAD, [([np.nan, 0.0], [0.1, 0.0])])


def test_the_rescaled_solver_puts_the_true_arms_tip_on_the_goal(tmp_path):
    """
    Truth: the simulator's true arm (E +15 %, dead load +20 %) at the rescaled solver's answer.

    The profile's solver misses by millimetres; rescaled by the true scales it is on the goal
    (0.01 mm), by the fit of seven noise-free samples within 0.3 mm (the prior's pull: the fit's
    stiffness 0.1 % short).
    """
    from softarm_ros.demos.closed_loop import MISMATCH, write_profile_with_truth

    profile = write_profile_with_truth(PROFILE, tmp_path / 'arm.yaml', MISMATCH)
    arm, load, _ = true_arm(profile)
    goal = (0.134, -0.044)
    fit = fit_arm_scales(ARM, LOAD, _samples(1.15, 1.2, 7, seed=5))
    solver = GoalSolver(ARM, LOAD, MAX_PRESSURE)
    missed = arm.solve(solver.solve(goal).result.pressures, load).tip[:2]
    assert np.linalg.norm(np.subtract(missed, goal)) > 3e-3
    solver.rescale(1.15, 1.2)
    assert solver.solved_force == pytest.approx(tuple(1.2 * f for f in LOAD))
    exact = arm.solve(solver.solve(goal).result.pressures, load).tip[:2]
    assert np.linalg.norm(np.subtract(exact, goal)) < 0.01e-3
    solver.rescale(fit.stiffness, fit.load)
    fitted = arm.solve(solver.solve(goal).result.pressures, load).tip[:2]
    assert np.linalg.norm(np.subtract(fitted, goal)) < 0.3e-3
    solver.rescale(1.0, 1.0)
    assert solver.arm is ARM


def test_rescale_refuses_bad_scales_and_the_3d_robots():
    solver = GoalSolver(ARM, LOAD, MAX_PRESSURE)
    with pytest.raises(ValueError):
        solver.rescale(0.0, 1.0)
    with pytest.raises(ValueError):
        solver.rescale(1.0, float('nan'))
    from softarm_ros.sim.bench import tip_goal_setup

    setup = tip_goal_setup(load_profile('timoshenko_segment'))
    segment = GoalSolver(setup.model, (0.0, 0.0), setup.max_pressure)
    with pytest.raises(ValueError, match='no scale fit'):
        segment.rescale(1.1, 1.0)
    assert dataclasses.is_dataclass(ScaleFit())
