"""
The closed-loop demo: the arm the simulator runs is not the model the IK uses.

Used by ``softarm demo --closed-loop``. The profile gets a ``truth`` section (unless it has one:
E 15 % higher and the dead load 20 % heavier than the model's, softarm_ros/sim/truth.py), so the
simulated arm misses every goal the IK solves in the model's world; ``sim_hardware_node``'s
simulated tracker publishes ``tip_measurement``. The seven demo goals are driven first open
loop (``ik_node``'s ``closed_loop`` off) and then closed loop, in real time; per goal the true
tip's error at the end of its window and, closed loop, when it came within the tolerance for
good.
"""

from __future__ import annotations

import math
import time
from typing import Any, Mapping

import numpy as np

MISMATCH = {'stiffness_scale': 1.15, 'load_scale': 1.2}
OPEN_HOLD = 1.5  # s per goal open loop (the demo's goals settle in under 1 s)
CLOSED_HOLD = 6.0  # s per goal closed loop


def write_profile_with_truth(profile: Mapping[str, Any], path, truth=None):
    """
    Write ``profile``'s file with a ``truth`` section to ``path``; return the loaded profile.

    The section is ``truth``, else the profile's own, else :data:`MISMATCH`. A file, because
    every node of a bringup loads its profile from the path it is given.
    """
    from pathlib import Path

    from softarm_ros.profile import load_profile
    import yaml

    section = dict(truth if truth is not None else profile.get('truth') or MISMATCH)
    text = Path(profile['_path']).read_text(encoding='utf-8')
    if 'truth' in profile:  # replace the profile's own section: drop it from the copy
        data = {k: v for k, v in yaml.safe_load(text).items() if k != 'truth'}
        text = yaml.safe_dump(data, sort_keys=False)
    path = Path(path)
    path.write_text(text.rstrip('\n') + '\n\n# added by softarm demo --closed-loop: the '
                    'simulated arm is not the model\n'
                    + yaml.safe_dump({'truth': section}, sort_keys=False), encoding='utf-8')
    return load_profile(str(path))


def _errors(trace: np.ndarray, goal, start: float, end: float) -> np.ndarray:
    window = trace[(trace[:, 0] >= start) & (trace[:, 0] <= end)]
    return np.column_stack([window[:, 0] - start,
                            np.hypot(window[:, 1] - goal[0], window[:, 2] - goal[1])])


def settle_time(errors: np.ndarray, tolerance: float) -> float:
    """Seconds until the error stays within ``tolerance`` to the end (inf if it never does)."""
    if not len(errors):
        return math.inf
    outside = np.flatnonzero(errors[:, 1] > tolerance)
    if not outside.size:
        return float(errors[0, 0])
    return float(errors[outside[-1] + 1, 0]) if outside[-1] + 1 < len(errors) else math.inf


def run_closed_loop_demo(profile: Mapping[str, Any], goals, tolerance: float = 0.5e-3,
                         open_hold: float = OPEN_HOLD, closed_hold: float = CLOSED_HOLD,
                         log=print) -> dict:
    """
    Drive ``goals`` (K, 2) [m] open loop, then closed loop, on the arm ``profile`` simulates.

    ``profile`` should have a ``truth`` section (:func:`write_profile_with_truth`).

    Returns ``open_loop_errors`` and ``closed_loop_errors`` (m, at the end of each goal's
    window), ``settle_times`` (s, closed loop, inf where never within ``tolerance``),
    ``truth`` (the section used), ``trace`` ((T, 3): s, m, m), ``windows`` and ``ik_counters``
    (ik_node's diagnostic counters at each window's end, per mode).
    """
    from geometry_msgs.msg import PoseStamped
    from rclpy.node import Node
    from softarm_ros.demos.stack import _Watch
    from softarm_ros.nodes._bringup import Bringup
    from softarm_ros.nodes.qos import SENSOR_QOS

    stack = Bringup(profile, mode='sim', executor='events')
    watch = _Watch()
    operator = Node('demo_operator', namespace=stack.namespace, context=stack.context)
    operator.create_subscription(PoseStamped, 'sim/tip_truth', watch.on_truth, SENSOR_QOS)
    try:
        windows, counters = _drive_open_then_closed(stack, operator, watch, goals, open_hold,
                                                    closed_hold, log)
    finally:
        stack.shutdown()
    return _result(profile, goals, watch, windows, counters, tolerance)


def run_closed_loop_on_board(profile: Mapping[str, Any], goals, tolerance: float = 0.5e-3,
                             open_hold: float = OPEN_HOLD, closed_hold: float = CLOSED_HOLD,
                             seed: int = 0, log=print) -> dict:
    """
    :func:`run_closed_loop_demo` through the hardware link: ``softarm bringup --port``.

    The simulated Arduino on a real pseudo-terminal runs the chambers, and the true arm (the
    profile's ``truth`` section) is driven by the mean chamber pressures the board's plant
    integrates (:class:`~softarm_ros.sim.arm.ArmMechanics`, every ``TRUTH_PERIOD``), both in a
    process of their own (:class:`~softarm_ros.sim.board_process.BoardProcess`: the board and
    the arm keep physical time whatever this process's threads do). A
    :class:`~softarm_ros.sim.truth.SimulatedTracker` on each true-tip sample publishes
    ``tip_measurement`` from here, stamped with its capture time (wall clock: there is no
    simulated clock on the link).
    Returns what :func:`run_closed_loop_demo` returns.
    """
    import tempfile

    from geometry_msgs.msg import PointStamped
    from rclpy.node import Node
    from rclpy.time import Time
    from softarm_ros.demos.stack import _Watch, TRUTH_PERIOD
    from softarm_ros.nodes._bringup import Bringup
    from softarm_ros.nodes.base import BASE_FRAME
    from softarm_ros.nodes.qos import SENSOR_QOS
    from softarm_ros.sim.board_process import BoardProcess
    from softarm_ros.sim.truth import SimulatedTracker, truth_params

    truth = truth_params(profile) or truth_params({'truth': {}})
    tracker = SimulatedTracker(truth, seed=seed)
    watch = _Watch()
    start = time.monotonic()
    last = {'wall': 0.0}

    def on_tip(sample: tuple) -> None:
        # The board's process samples the true arm on its own clock; the tracker sees each.
        now = sample[0] - start
        with watch.lock:
            watch.truth.append((now, *sample[1:]))
            tracker.advance(last['wall'], now, np.asarray(sample[1:3], dtype=float))
            last['wall'] = now

    with tempfile.TemporaryDirectory(prefix='softarm_closed_loop_') as tmp:
        link = f'{tmp}/ttySOFTARM'
        board = BoardProcess(profile, link, seed=seed, truth_period=TRUTH_PERIOD,
                             on_tip=on_tip).start()
        stack = None
        try:
            stack = Bringup(profile, mode='port', port=link, executor='events')
            operator = Node('demo_operator', namespace=stack.namespace, context=stack.context)
            measurement_pub = operator.create_publisher(PointStamped, 'tip_measurement',
                                                        SENSOR_QOS)

            def publish_measurements() -> None:
                now = time.monotonic() - start
                clock = operator.get_clock().now().nanoseconds
                with watch.lock:
                    due = tracker.due(now)
                for sampled, point in due:
                    msg = PointStamped()
                    msg.header.frame_id = BASE_FRAME
                    # Stamped with its capture time, as a tracker stamps it.
                    msg.header.stamp = Time(nanoseconds=clock - int((now - sampled) * 1e9)
                                            ).to_msg()
                    msg.point.x, msg.point.y = float(point[0]), float(point[1])
                    measurement_pub.publish(msg)

            operator.create_timer(TRUTH_PERIOD / 2.0, publish_measurements)
            windows, counters = _drive_open_then_closed(stack, operator, watch, goals,
                                                        open_hold, closed_hold, log)
        finally:
            if stack is not None:
                stack.shutdown()
            board.stop()
    return _result(profile, goals, watch, windows, counters, tolerance)


def _drive_open_then_closed(stack, operator, watch, goals, open_hold: float,
                            closed_hold: float, log) -> tuple[dict, dict]:
    """
    Start ``stack`` with ``operator``; drive ``goals`` open loop, then closed loop.

    Returns the windows per mode, ``(goal, start, end)`` on ``watch``'s clock, and ik_node's
    diagnostic counters at each window's end (``corrections``, ``unmet_corrections``, ...,
    cumulative), per mode. Removes and destroys ``operator`` (the caller shuts the stack
    down).
    """
    from geometry_msgs.msg import PointStamped
    from rclpy.parameter import Parameter
    from softarm_ros.demos.stack import _wait, WALL_TIMEOUT
    from softarm_ros.nodes.base import BASE_FRAME
    from softarm_ros.nodes.qos import COMMAND_QOS

    goal_pub = operator.create_publisher(PointStamped, 'tip_goal', COMMAND_QOS)
    ik = stack.nodes['ik_node']
    stack.add_node(operator)
    windows: dict[str, list] = {'open': [], 'closed': []}
    counters: dict[str, list] = {'open': [], 'closed': []}  # ik_node's, at each window's end
    try:
        stack.start()
        _wait(lambda: goal_pub.get_subscription_count() >= 1 and watch.now() > 0.5,
              WALL_TIMEOUT, 'the stack to come up')
        for mode, hold in (('open', open_hold), ('closed', closed_hold)):
            ik.set_parameters([Parameter('closed_loop', value=mode == 'closed')])
            log(f'{mode} loop:')
            for goal in np.asarray(goals, dtype=float):
                msg = PointStamped()
                msg.header.frame_id = BASE_FRAME
                msg.point.x, msg.point.y = float(goal[0]), float(goal[1])
                start = watch.now()
                goal_pub.publish(msg)
                time.sleep(hold)
                windows[mode].append((goal, start, watch.now()))
                counters[mode].append(ik.diagnostics.counts())
                with watch.lock:
                    trace = np.array([t[:3] for t in watch.truth])
                error = _errors(trace, goal, start, windows[mode][-1][2])
                log(f'  goal ({goal[0] * 1e3:6.1f}, {goal[1] * 1e3:6.1f}) mm: true-tip error '
                    f'{error[-1, 1] * 1e3:.3f} mm')
    finally:
        stack.remove_node(operator)
        operator.destroy_node()
    return windows, counters


def _result(profile, goals, watch, windows, counters, tolerance: float) -> dict:
    with watch.lock:
        trace = np.array([t[:3] for t in watch.truth])
    errors = {mode: [_errors(trace, g, s, e) for g, s, e in windows[mode]] for mode in windows}
    return {'truth': dict(profile.get('truth') or {}),
            'open_loop_errors': [float(e[-1, 1]) for e in errors['open']],
            'closed_loop_errors': [float(e[-1, 1]) for e in errors['closed']],
            'settle_times': [settle_time(e, tolerance) for e in errors['closed']],
            'tolerance': tolerance, 'goals': np.asarray(goals, dtype=float).tolist(),
            'trace': trace, 'windows': windows, 'ik_counters': counters}


def plot_closed_loop(result: dict, path) -> None:
    """PNG: true-tip error against time per goal, open loop and closed loop."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    trace = result['trace']
    for ax, mode in zip(axes, ('open', 'closed'), strict=True):
        for goal, start, end in result['windows'][mode]:
            error = _errors(trace, goal, start, end)
            ax.semilogy(error[:, 0], np.maximum(error[:, 1], 1e-6) * 1e3, lw=1,
                        label=f'({goal[0] * 1e3:.0f}, {goal[1] * 1e3:.0f}) mm')
        ax.axhline(result['tolerance'] * 1e3, color='k', ls='--', lw=0.8)
        ax.set_title(f'{mode} loop')
        ax.set_xlabel('time after the goal [s]')
    axes[0].set_ylabel('true-tip error [mm]')
    axes[1].legend(fontsize=7, loc='upper right')
    truth = result['truth']
    fig.suptitle(f'Arm not the model: E x{truth.get("stiffness_scale", 1.0):g}, dead load '
                 f'x{truth.get("load_scale", 1.0):g}; tracker 0.3 mm, 30 ms, 60 Hz')
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
