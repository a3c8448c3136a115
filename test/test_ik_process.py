"""
The IK solver in a process of its own (softarm_ros.ik.process).

Same answers as in-process, a dead child is replaced and the goal reported failed, never a hang.

Truth: the in-process GoalSolver on the same requests (bit-identical pressures: the same code on
the same floats).
"""

import os
import signal

import numpy as np
import pytest
from softarm_ros.ik import GoalSolver
from softarm_ros.ik.process import SolverDied, SolverProcess, SolverSettings
from softarm_ros.profile import load_profile
from softarm_ros.sim.bench import arm_model, arm_operating_point

PROFILE = load_profile('two_segment_arm')
ARM = arm_model(PROFILE)
LOAD, MAX_PRESSURE = arm_operating_point(PROFILE)
SETTINGS = SolverSettings(tuple(LOAD), MAX_PRESSURE, 1e-3, 1e-5, None)


@pytest.fixture
def process():
    solver = SolverProcess(ARM, SETTINGS)
    yield solver
    solver.close()


def test_the_child_answers_as_the_in_process_solver_does(process):
    local = GoalSolver(ARM, LOAD, MAX_PRESSURE, 1e-3, 1e-5, None)
    targets = [ARM.solve(p, LOAD).tip[:2] for p in ([20e3, -20e3], [10e3, 30e3], [-5e3, 5e3])]
    for target in [*targets, (0.05, 0.0)]:  # the last one is unreachable
        here, there = local.solve(target), process.solve(target)
        assert (here.setpoint is None) == (there.setpoint is None)
        np.testing.assert_array_equal(here.result.pressures, there.result.pressures)
        assert here.reason == there.reason


def test_a_killed_child_is_replaced_and_the_goal_reported(process):
    target = ARM.solve([20e3, -20e3], LOAD).tip[:2]
    old = process.pid
    os.kill(old, signal.SIGKILL)
    with pytest.raises(SolverDied):
        process.solve(target)
    assert process.restarts == 1 and process.pid != old
    assert process.solve(target).setpoint is not None


def test_the_child_ignores_sigint(process):
    """A terminal's Ctrl-C reaches the whole process group; the parent decides."""
    os.kill(process.pid, signal.SIGINT)
    target = ARM.solve([5e3, 5e3], LOAD).tip[:2]
    assert process.solve(target).setpoint is not None
    assert process.restarts == 0


def test_fresh_ignores_the_warm_start_here_and_in_the_child(process):
    """
    ``fresh`` (a closed loop's new goal) solves as a solver with no history would.

    Truth: a new GoalSolver on the same target; bit-identical pressures, in the child too.
    """
    target = ARM.solve([40e3, 50e3], LOAD).tip[:2]
    after = ARM.solve([57e3, -40e3], LOAD).tip[:2]  # a history that leaves another branch
    history = GoalSolver(ARM, LOAD, MAX_PRESSURE, 1e-3, 1e-5, None)
    history.solve(after)
    process.solve(after)
    clean = GoalSolver(ARM, LOAD, MAX_PRESSURE, 1e-3, 1e-5, None).solve(target)
    for outcome in (history.solve(target, fresh=True), process.solve(target, fresh=True)):
        np.testing.assert_array_equal(outcome.result.pressures, clean.result.pressures)


def test_the_child_fits_the_scales_and_solves_with_them(process):
    """
    Truth: the in-process fit on the same samples, and the in-process solver rescaled by it.

    Samples: the model made 10 % stiffer (its own forward model, noise-free).
    """
    import dataclasses

    from softarm_ros.ik.scale_fit import fit_arm_scales, scaled_arm

    stiffer = scaled_arm(ARM, 1.1)
    samples = [(p, stiffer.solve(p, LOAD).tip[:2]) for p in ([20e3, -20e3], [10e3, 30e3])]
    here = fit_arm_scales(ARM, LOAD, samples)
    there = process.fit(samples)
    assert there == here
    process.settings = dataclasses.replace(SETTINGS, stiffness_scale=there.stiffness,
                                           load_scale=there.load)
    local = GoalSolver(ARM, LOAD, MAX_PRESSURE, 1e-3, 1e-5, None)
    local.rescale(here.stiffness, here.load)
    target = ARM.solve([15e3, 5e3], LOAD).tip[:2]
    np.testing.assert_array_equal(process.solve(target).result.pressures,
                                  local.solve(target).result.pressures)
