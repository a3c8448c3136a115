"""
The closed tip loop on the demo arm in lockstep simulated time, over seeds (issue 16's table).

:func:`softarm_ros.sim.tip_loop.run_tip_loop` with ik_node's defaults (the correction's solve
answered 30 ms later), the seven demo goals, for two simulated arms: the profile's ``truth``
of the closed-loop demo (E +15 %, dead load +20 %) and truth = model. Per case and goal, over
the seeds: the worst true-tip error at the end of the hold, the worst time after which the tip
stays within 0.5 mm, and the worst mean error over the last 0.5 s of a 3 s hold. The open loop
of the same runs is the baseline; the closed loop without its model scale fit, and without its
robustness filter, show what each does. Seeded and machine-independent: the figures are the same on
any machine, so this measures the controller, not the processor.
"""

from __future__ import annotations

import math
import tempfile

import numpy as np

NAME = 'tip_loop'
TITLE = 'closed tip loop in lockstep, seven demo goals over seeds: closed vs open loop'
REACHED = 0.5e-3  # m
MISMATCH_HOLD = 5.0  # s per goal
SAME_HOLD = 3.0  # s per goal, truth = model (judged on the mean of its last 0.5 s)


def measure(seeds) -> list[dict]:
    """Rows per case: worst over ``seeds`` of each goal's figures (mm, s)."""
    from pathlib import Path

    from softarm_ros.demos.arm_model import demo_targets
    from softarm_ros.demos.closed_loop import MISMATCH, write_profile_with_truth
    from softarm_ros.models.discretized import arm_operating_point, PlanarArm
    from softarm_ros.profile import load_profile, section
    from softarm_ros.sim.tip_loop import (
        final_mean_errors,
        run_tip_loop,
        settle_times,
        TipLoopSettings,
    )

    base = load_profile('two_segment_arm')
    arm = section(base, 'arm')
    goals = demo_targets(PlanarArm.from_dict(arm), arm_operating_point(arm)[0])
    loops = {'open loop': TipLoopSettings(closed_loop=False),
             'closed loop': TipLoopSettings(solve_time=0.03),
             'closed loop, no scale fit': TipLoopSettings(solve_time=0.03, adapt_model=False),
             'closed loop, no robustness filter': TipLoopSettings(solve_time=0.03,
                                                                  robustness_filter=0.0)}
    rows = []
    with tempfile.TemporaryDirectory(prefix='softarm_tip_loop_') as tmp:
        mismatched = write_profile_with_truth(base, Path(tmp) / 'mismatch.yaml', MISMATCH)
        same = write_profile_with_truth(base, Path(tmp) / 'same.yaml', {'stiffness_scale': 1.0})
        for mode, settings in loops.items():
            finals, times, means = [], [], []
            for seed in seeds:
                final, settle = settle_times(run_tip_loop(mismatched, goals, MISMATCH_HOLD,
                                                          settings, seed=seed), goals, REACHED)
                finals.append(final)
                times.append(settle)
                means.append(final_mean_errors(run_tip_loop(same, goals, SAME_HOLD, settings,
                                                            seed=seed), goals))
            finals, times, means = np.array(finals), np.array(times), np.array(means)
            rows.append({'case': f'E +15 %, load +20 %, {mode}', 'seeds': len(seeds),
                         'final_error_mm': _per_goal(finals.max(axis=0) * 1e3),
                         'within_0.5mm_after_s': _per_goal(times.max(axis=0)),
                         'goals_over_3s': int((times > 3.0).sum())})
            rows.append({'case': f'truth = model, {mode}', 'seeds': len(seeds),
                         'mean_error_last_0.5s_mm': _per_goal(means.max(axis=0) * 1e3),
                         'worst_mm': round(float(means.max()) * 1e3, 3)})
    open_same = rows[1]['worst_mm']
    for row in rows[3::2]:  # every closed loop's truth = model row against the open loop's
        row['ratio_to_open'] = round(row['worst_mm'] / open_same, 2) if open_same else math.nan
    return rows


def _per_goal(values) -> str:
    return ' '.join('inf' if not math.isfinite(v) else f'{v:.2f}' for v in values)


def run(quick: bool) -> list[dict]:
    return measure(range(2) if quick else range(4))
