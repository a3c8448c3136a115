"""
The closed tip loop in lockstep simulated time, without ROS (issue 16).

What ``softarm bringup --sim`` runs for a tip goal, step for step in one thread: the simulated
bench of the profile (its ``truth`` section: the robot that is not the model), the pressure PI
at the sensor rate, the simulated tracker, :class:`~softarm_ros.control.tip_correction.
CorrectedGoal` and the :class:`~softarm_ros.ik.goal.GoalSolver`, with the tracker's latency and
the loop's delays in simulated time. Deterministic for a seed, and independent of the machine's
load, so it is where the loop is tuned and what its unit tests run; the node tests check that
the nodes do the same over ROS.

Units: s (simulated), m, Pa.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, Mapping

import numpy as np
from softarm_ros.control.pressure import PressureController, PressureControllerParams
from softarm_ros.control.tip_correction import (
    BACK_CALCULATE,
    CorrectedGoal,
    robustness_filter_for,
    TipCorrectionParams,
)
from softarm_ros.hardware.board import hardware_limits
from softarm_ros.ik.goal import GoalSolver
from softarm_ros.ik.scale_fit import fit_arm_scales, MAX_SAMPLES
from softarm_ros.models.discretized import PlanarArm
from softarm_ros.sim.bench import build_bench, tip_goal_setup
from softarm_ros.sim.truth import SimulatedTracker, truth_params


@dataclass(frozen=True)
class TipLoopSettings:
    """
    The ik_node parameters of the loop (same names and defaults as the node's).

    No ``deadline``: the loop runs in simulated time, and ik_node's wall-clock deadline would
    make a run depend on the machine's load.

    closed_loop False: the open loop, for comparison.
    """

    closed_loop: bool = True
    correction_gain: float = TipCorrectionParams.gain
    fine_gain: float = TipCorrectionParams.fine_gain
    fine_band: float = TipCorrectionParams.fine_band
    max_correction: float = 0.06
    settle_distance: float = CorrectedGoal.SETTLE_DISTANCE
    rest_window: float = CorrectedGoal.REST_WINDOW
    rest_spread: float = CorrectedGoal.REST_SPREAD
    tracker_latency: float = CorrectedGoal.DELAY
    actuator_time_constant: float = CorrectedGoal.TIME_CONSTANT
    actuator_damping: float = CorrectedGoal.DAMPING
    outlier_distance: float = TipCorrectionParams.outlier_distance
    robustness_filter: float | None = None  # s; None: the robot's (robustness_filter_for)
    adapt_model: bool = True
    measurement_timeout: float = TipCorrectionParams.stale_after
    tolerance: float = 1e-3
    fresh_goals: bool = True
    solve_time: float = 0.0  # s from a correction's target to its setpoint (the node: ~0.03)


@dataclass
class TipLoopRun:
    """
    What one run did, a sample per simulation step.

    t (T,) [s], true tip (T, D) [m], goal index (T,), correction (T, D) [m]; fits: the model's
    scale fits (:class:`~softarm_ros.ik.scale_fit.ScaleFit`), one per settled goal.
    """

    t: list = field(default_factory=list)
    tip: list = field(default_factory=list)
    goal: list = field(default_factory=list)
    correction: list = field(default_factory=list)
    fits: list = field(default_factory=list)

    def arrays(self):
        return (np.asarray(self.t), np.asarray(self.tip), np.asarray(self.goal),
                np.asarray(self.correction))


def run_tip_loop(profile: Mapping[str, Any], goals, hold: float,
                 settings: TipLoopSettings | None = None, seed: int = 0,
                 silence: tuple[float, float] | None = None,
                 outlier: tuple[float, Any] | None = None) -> TipLoopRun:
    """
    Drive ``goals`` (K, D) [m] for ``hold`` simulated s each; return the run.

    silence: (start, duration) [s] during which the tracker delivers nothing; outlier:
    (time [s], offset (D,) [m]) one measurement displaced by ``offset``.
    """
    settings = settings or TipLoopSettings()
    setup = tip_goal_setup(profile)
    dims = setup.dimensions
    bench = build_bench(profile, seed=seed)
    limits = hardware_limits(profile)
    dt = 1.0 / float(limits['sensor_rate'])
    # As pressure_controller_node builds it: limited to the board's duty and sensor.
    gains = PressureControllerParams.from_dict(profile.get('pressure_controller') or {}) \
        .on_board(limits['max_duty'], limits['pressure_full_scale'])
    n_chambers = len(bench.true_pressure)
    controller = PressureController(n_chambers, gains)
    # No wall-clock deadline: beside four CPU burners, a seeded open-loop run once ended a goal
    # 8.5 mm off (0.37 mm idle, same seed): a run depended on the machine. The solver's
    # latency is ``solve_time``, in simulated time.
    solver = GoalSolver(setup.model, setup.tip_force, setup.max_pressure, settings.tolerance,
                        deadline=None)
    feedback = CorrectedGoal(dims, TipCorrectionParams(
        gain=settings.correction_gain, fine_gain=settings.fine_gain,
        fine_band=settings.fine_band, max_correction=max(settings.max_correction, 1e-9),
        stale_after=settings.measurement_timeout, outlier_distance=settings.outlier_distance,
        robustness_filter=robustness_filter_for(setup.section)
        if settings.robustness_filter is None else settings.robustness_filter),
        timeout=settings.measurement_timeout, settle_distance=settings.settle_distance,
        delay=settings.tracker_latency, time_constant=settings.actuator_time_constant,
        damping=settings.actuator_damping, rest_window=settings.rest_window,
        rest_spread=settings.rest_spread)
    tracker = SimulatedTracker(truth_params(profile) or truth_params({'truth': {}}), seed=seed)
    setpoint = np.zeros(n_chambers)
    duty = np.zeros(n_chambers)
    run = TipLoopRun()
    t = 0.0
    reading = bench.step(duty, dt)

    def publish(outcome, goal, target):
        nonlocal setpoint
        setpoint = np.asarray(outcome.setpoint, dtype=float)
        feedback.commanded(goal, target, outcome.result.tip[:dims], t)
        if outcome.result.error > BACK_CALCULATE:  # not all of the target met: anti-windup
            feedback.achieved(outcome.result.tip[:dims])

    inflight = None  # (time its answer is published [s], outcome, target)
    waiting = None  # the newest target asked for while a solve was in flight

    def solve_correction(target):
        # The node's solver answers after solve_time; its setpoint is published then.
        return (t + settings.solve_time, solver.solve(target, best_effort=True, local=True),
                target)

    adapt = settings.closed_loop and settings.adapt_model and isinstance(setup.model, PlanarArm)
    samples: list = []  # (segment pressures [Pa], settled tip [m]), as ik_node keeps them
    for k, goal in enumerate(np.asarray(goals, dtype=float)):
        inflight = waiting = None
        settled = feedback.settled_tip(t) if adapt else None
        if settled is not None and solver.warm_start is not None:
            # As ik_node does before a new goal: the last one's settled tip is a sample.
            samples = (samples + [(solver.warm_start.copy(), settled)])[-MAX_SAMPLES:]
            fit = fit_arm_scales(setup.model, setup.tip_force, samples,
                                 start=run.fits[-1] if run.fits else None)
            solver.rescale(fit.stiffness, fit.load)
            run.fits.append(fit)
        outcome = solver.solve(goal, fresh=settings.closed_loop and settings.fresh_goals)
        if outcome.setpoint is not None:
            publish(outcome, goal, goal)
        end = t + hold
        while t < end - 1e-9:
            before = t
            duty = controller.update(setpoint, reading.pressure, dt)
            reading = bench.step(duty, dt)
            t = reading.time
            tip = np.asarray(reading.tip[:dims], dtype=float)
            run.t.append(t)
            run.tip.append(tip)
            run.goal.append(k)
            run.correction.append(feedback.correction.copy())
            if not settings.closed_loop:
                continue
            tracker.advance(before, t, tip)
            if inflight is not None and inflight[0] <= t + 1e-12:
                _, outcome, new = inflight
                inflight = None
                if np.array_equal(feedback.goal, goal):
                    if outcome.setpoint is not None:
                        publish(outcome, goal, new)
                    else:  # as ik_node: the correction may only shrink, the setpoint stays
                        feedback.unmet()
                if waiting is not None:
                    inflight, waiting = solve_correction(waiting), None
            for sampled, point in tracker.due(t):
                if silence is not None and silence[0] <= sampled < silence[0] + silence[1]:
                    continue
                if outlier is not None and before < outlier[0] <= t:
                    point = point + np.asarray(outlier[1], dtype=float)
                new = feedback.measure(point, sampled, t)
                if new is None:
                    continue
                if inflight is None:  # one solve at a time; the newest target waits
                    inflight = solve_correction(new)
                else:
                    waiting = new
    return run


def settle_times(run: TipLoopRun, goals, tolerance: float) -> tuple[list, list]:
    """Per goal: (final error [m], seconds until within ``tolerance`` for good, inf never)."""
    t, tip, index, _ = run.arrays()
    errors, times = [], []
    for k, goal in enumerate(np.asarray(goals, dtype=float)):
        sel = index == k
        err = np.linalg.norm(tip[sel] - goal, axis=1)
        ts = t[sel] - t[sel][0]
        outside = np.flatnonzero(err > tolerance)
        if not outside.size:
            times.append(0.0)
        elif outside[-1] + 1 < err.size:
            times.append(float(ts[outside[-1] + 1]))
        else:
            times.append(math.inf)
        errors.append(float(err[-1]))
    return errors, times


def final_mean_errors(run: TipLoopRun, goals, window: float = 0.5) -> list:
    """Per goal: the true tip's mean error [m] over the last ``window`` simulated s of its hold."""
    t, tip, index, _ = run.arrays()
    out = []
    for k, goal in enumerate(np.asarray(goals, dtype=float)):
        sel = index == k
        late = sel & (t >= t[sel][-1] - window)
        out.append(float(np.mean(np.linalg.norm(tip[late] - goal, axis=1))))
    return out
