"""
Planar arm of paper 000: exact forward solve, batched solve, IK warm vs cold.

Targets: exact solve of one 40-subsegment segment under a dead tip load <= 200 us
median (paper: 25 ms in MATLAB), against plain ``scipy.optimize.root`` with a finite-difference
Jacobian on the same equations in the same run; ``solve_many`` >= 20,000 solves/s for a batch
of 1,000; IK on the loaded two-segment arm warm-started <= 5 ms, cold <= 50 ms.
"""

from __future__ import annotations

import itertools
import time

import numpy as np
from scipy.optimize import root
from softarm_ros.bench._harness import summary, time_calls

NAME = 'arm'
TITLE = 'planar arm (paper 000): exact solve vs scipy root, solve_many, IK warm/cold'


def _arm():
    from softarm_ros.models.discretized import arm_operating_point, PlanarArm
    from softarm_ros.profile import load_profile, section

    arm_section = section(load_profile('two_segment_arm'), 'arm')
    load, max_pressure = arm_operating_point(arm_section)
    return PlanarArm.from_dict(arm_section), load, max_pressure


def _row(case, durations, **extra):
    s = summary(durations)
    return {'case': case, 'median_ms': s['median_s'] * 1e3, 'p99_ms': s['p99_s'] * 1e3,
            'n': s['n'], **extra}


def bench_single_segment(quick):
    """
    Time the solve of one 60 mm segment under a changing dead load.

    One 60 mm segment, 40 arcs, 0.294 N dead load turning from call to call (like the paper's speed
    test with a changing global force) and pressures from a seeded generator.
    """
    from softarm_ros.models.discretized import PlanarArm

    arm, load, max_pressure = _arm()
    one = PlanarArm([arm.segments[0]])
    rng = np.random.default_rng(0)
    cases = [(np.array([p]), 0.294 * np.array([np.sin(a), -np.cos(a)]))
             for p, a in zip(rng.uniform(-max_pressure, max_pressure, 64),
                             rng.uniform(-0.5, 0.5, 64), strict=True)]
    ours = itertools.cycle(cases)
    repeat = 200 if quick else 2000
    t_ours = time_calls(lambda: one.solve(*next(ours)), repeat)

    def scipy_root(p, f):
        # the same equilibrium, solved by MINPACK hybr with a finite-difference Jacobian
        solver = one.exact_solver
        ctx = solver.load_context(p[None, :], np.asarray(f)[None, :])  # per-solve constants

        def residual(theta):
            return solver.residual(theta[None, :], ctx)[0]

        return root(residual, ctx.mpk[0], method='hybr', tol=1e-12)  # start: eq. 4 angles

    # same answers (checked, not timed)
    worst = max(np.max(np.abs(scipy_root(p, f).x - one.solve(p, f).angles)) for p, f in cases)
    theirs = itertools.cycle(cases)
    t_root = time_calls(lambda: scipy_root(*next(theirs)), max(20, repeat // 10))
    ratio = float(np.median(t_root) / np.median(t_ours))
    return [_row('exact solve, 1 segment x 40 arcs, 0.294 N load', t_ours,
                 target='<= 0.200 ms', result=''),
            _row('baseline: scipy.optimize.root hybr, finite-difference Jacobian', t_root,
                 target='', result=f'ours {ratio:.1f}x faster (max angle diff {worst:.1e})')]


def bench_solve_many(quick):
    """Batch of 1,000 random pressure pairs on the loaded two-segment arm (81 elements)."""
    arm, load, max_pressure = _arm()
    rng = np.random.default_rng(1)
    batch = rng.uniform(-max_pressure, max_pressure, size=(1000, 2))
    durations = time_calls(lambda: arm.solve_many(batch, load), 3 if quick else 15, warmup=1)
    shapes = arm.solve_many(batch, load)
    rate = 1000 / float(np.median(durations))
    unloaded = time_calls(lambda: arm.solve_many(batch, (0.0, 0.0)), 3 if quick else 15,
                          warmup=1)
    subset = batch[:100 if quick else 1000]
    looped = time_calls(lambda: [arm.solve(p, load) for p in subset], 1 if quick else 3,
                        warmup=0) * (1000 / len(subset))
    gain = float(np.median(looped) / np.median(durations))
    return [_row('solve_many, batch 1000, two segments, 0.294 N load', durations,
                 target='>= 20000 solves/s',
                 result=f'{rate:,.0f} solves/s (all converged: {bool(shapes.success.all())})'),
            _row('baseline: the same 1000 solves one by one (solve in a loop)', looped,
                 target='', result=f'solve_many {gain:.1f}x faster'),
            _row('solve_many, batch 1000, two segments, no load (closed-form arcs)', unloaded,
                 target='', result=f'{1000 / float(np.median(unloaded)):,.0f} solves/s')]


def bench_ik(quick):
    """IK along a smooth circle of 40 targets (like Fig. 4c) on the loaded two-segment arm."""
    from softarm_ros.ik import solve_tip_ik

    arm, load, max_pressure = _arm()
    angles = np.linspace(0, 2 * np.pi, 20 if quick else 40, endpoint=False)
    pressures = np.column_stack([30e3 + 12e3 * np.cos(angles), 30e3 + 12e3 * np.sin(angles)])
    targets = arm.solve_many(pressures, load).tip[:, :2]
    warm_times, cold_times, warm_ok, cold_ok = [], [], 0, 0
    previous = solve_tip_ik(arm, targets[-1], load, max_pressure)
    for target in targets:  # each goal timed once: warm from the previous goal, then cold
        start = time.perf_counter()
        warm = solve_tip_ik(arm, target, load, max_pressure, warm_start=previous)
        warm_times.append(time.perf_counter() - start)
        start = time.perf_counter()
        cold = solve_tip_ik(arm, target, load, max_pressure)
        cold_times.append(time.perf_counter() - start)
        warm_ok += warm.success
        cold_ok += cold.success
        previous = warm  # the whole IkResult: pressures and arm shape
    n = len(targets)
    return [_row('IK warm-started from previous goal, loaded arm', np.array(warm_times),
                 target='<= 5 ms', result=f'{warm_ok}/{n} reached'),
            _row('IK cold start, loaded arm', np.array(cold_times), target='<= 50 ms',
                 result=f'{cold_ok}/{n} reached')]


def bench_ik_deadline(quick):
    """
    Solve time with ik_node's default deadline (wall time).

    Random reachable goals solved cold (what the deadline must never refuse: ik_node publishes a
    stop within its 1 mm tolerance), and in-workspace goals the loaded arm cannot reach (what it
    bounds). Worst case reported beside median and p99.
    """
    from softarm_ros.ik import solve_tip_ik
    from softarm_ros.ik.goal import DEFAULT_DEADLINE

    node_tolerance = 1e-3  # m, ik_node's default tolerance: what it publishes

    arm, load, max_pressure = _arm()
    rng = np.random.default_rng(3)
    n = 30 if quick else 200
    reachable = arm.solve_many(rng.uniform(-max_pressure, max_pressure, (n, 2)), load).tip[:, :2]
    unreachable = [(0.10, -0.04), (0.09, -0.03), (0.11, -0.05), (0.08, -0.02), (0.10, -0.03),
                   (0.05, 0.0)] * (1 if quick else 5)
    rows = []
    for case, targets in (('reachable, cold', reachable), ('unreachable', unreachable)):
        times, ok, near = [], 0, 0
        for target in targets:
            start = time.perf_counter()
            result = solve_tip_ik(arm, target, load, max_pressure, deadline=DEFAULT_DEADLINE)
            times.append(time.perf_counter() - start)
            ok += result.success
            near += result.converged and result.error <= node_tolerance
        times = np.array(times)
        rows.append(_row(f'IK with the {DEFAULT_DEADLINE * 1e3:.0f} ms deadline, {case}', times,
                         target='reachable: all within 1 mm; worst <= deadline + one solve',
                         result=f'{ok}/{len(targets)} reached, {near} within 1 mm, worst '
                                f'{times.max() * 1e3:.1f} ms'))
    return rows


def paper_vs_exact(quick):
    """
    Compare the tips of method='paper' and 'exact' (not a timing).

    Not a timing: tip distance between method='paper' and 'exact' on the two-segment arm, 500
    random pressure pairs within the bounds, per dead load (docs/models.md, paper 000).
    """
    arm, _, max_pressure = _arm()
    rng = np.random.default_rng(0)
    batch = rng.uniform(-max_pressure, max_pressure, size=(100 if quick else 500, 2))
    rows = []
    for load in (0.01, 0.05, 0.1, 0.294):
        exact = arm.solve_many(batch, (0.0, -load))
        paper = arm.solve_many(batch, (0.0, -load), method='paper')
        diff = 100 * np.hypot(*(exact.tip[:, :2] - paper.tip[:, :2]).T) / arm.length
        rows.append({'case': f'paper vs exact tip distance, {load} N load (% of length)',
                     'median_ms': '', 'p99_ms': '', 'n': len(batch),
                     'target': '',
                     'result': f'median {np.median(diff):.2f}, p95 {np.percentile(diff, 95):.2f}, '
                               f'max {diff.max():.2f}; paper converged '
                               f'{100 * paper.success.mean():.0f} %'})
    return rows


def run(quick: bool = False) -> list[dict]:
    return (bench_single_segment(quick) + bench_solve_many(quick) + bench_ik(quick)
            + bench_ik_deadline(quick) + paper_vs_exact(quick))
