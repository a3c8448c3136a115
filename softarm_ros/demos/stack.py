"""
The full-stack demo of the two-segment arm: bringup in simulation, tip goals, settle times.

Used by ``softarm demo``. Brings the profile's nodes up in this process, adds an operator node
that sends each tip goal on ``tip_goal`` and watches the arm's true tip, the predicted
``tip_pose`` and ``shape``, and reports per goal the reached tip, the error and the settle
time. Two ways to run the hardware:

* :func:`run_arm_stack_on_board` (the demo's default): ``serial_bridge_node`` and the simulated
  Arduino on a real pseudo-terminal, in real time; settle times in wall seconds;
* :func:`run_arm_stack`: ``sim_hardware_node`` in lockstep (deterministic in simulated time,
  as fast as the machine allows); settle times in simulated seconds.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import threading
import time
from typing import Any, Mapping

import numpy as np

SETTLE_HOLD = 1.0  # s (simulated): the tip must stay within tolerance this long
MAX_GOAL_TIME = 8.0  # s (simulated) per goal before it counts as not reached
WALL_TIMEOUT = 120.0  # s per goal: only a hung stack takes this long


@dataclass(frozen=True)
class GoalResult:
    """
    One goal of the stack demo and how the stack met it.

    One goal: goal (2,) [m], true tip (3,) [m, m, rad], predicted tip (2,) [m], errors [m], settle
    time [s of simulated time] (inf if never settled), and the shape (N, 2) [m].
    """

    goal: np.ndarray
    reached: np.ndarray
    predicted: np.ndarray
    error: float
    predicted_error: float
    settle_time: float
    shape: np.ndarray
    ok: bool


@dataclass(frozen=True)
class StackDemoResult:
    """All goals, plus the true tip trace (T, 3) [s, m, m] for the plot."""

    goals: list
    trace: np.ndarray
    tolerance: float
    link: dict = field(default_factory=dict)  # board runs: link counters and applied commands

    @property
    def ok(self) -> bool:
        return bool(self.goals) and all(g.ok for g in self.goals)


class _Watch:
    """Thread-safe store of what the operator node receives."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.truth: list[tuple[float, float, float, float]] = []  # t, x, y, heading
        self.tip: tuple | None = None
        self.shape: np.ndarray | None = None
        self.setpoints = 0

    def on_truth(self, msg) -> None:
        q = msg.pose.orientation
        heading = 2.0 * math.atan2(q.z, q.w)
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        with self.lock:
            self.truth.append((t, msg.pose.position.x, msg.pose.position.y, heading))

    def on_tip(self, msg) -> None:
        with self.lock:
            self.tip = (msg.pose.position.x, msg.pose.position.y)

    def on_shape(self, msg) -> None:
        points = np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses])
        with self.lock:
            self.shape = points

    def on_setpoint(self, msg) -> None:  # noqa: ARG002 - only counted
        with self.lock:
            self.setpoints += 1

    def now(self) -> float:
        with self.lock:
            return self.truth[-1][0] if self.truth else -math.inf


def run_arm_stack(profile: Mapping[str, Any], goals, tolerance: float = 2e-3,
                  time_scale: float = 50.0, log=print) -> StackDemoResult:
    """Bring up the profile in simulation and drive the arm through ``goals`` (K, 2) [m]."""
    from geometry_msgs.msg import PointStamped, PoseStamped
    from nav_msgs.msg import Path
    from softarm_ros.nodes._bringup import Bringup
    from softarm_ros.nodes.qos import COMMAND_QOS, SENSOR_QOS
    from std_msgs.msg import Float64MultiArray

    # Lockstep pauses wall time whenever the machine is slow, so the wall-clock safety timeouts
    # (the sim's watchdog, the controller's silent-sensor vent) are relaxed to match; the
    # EventsExecutor keeps the lockstep round trip short (docs/benchmarks.md, "Node suite").
    extra = {'sim_hardware_node': {'lockstep': True, 'time_scale': float(time_scale),
                                   'lockstep_timeout': 2.0, 'watchdog': 30.0},
             'pressure_controller_node': {'sensor_timeout': 30.0}}
    stack = Bringup(profile, mode='sim', extra=extra, executor='events')
    watch = _Watch()
    from rclpy.node import Node

    operator = Node('demo_operator', namespace=stack.namespace, context=stack.context)
    operator.create_subscription(PoseStamped, 'sim/tip_truth', watch.on_truth, SENSOR_QOS)
    operator.create_subscription(PoseStamped, 'tip_pose', watch.on_tip, COMMAND_QOS)
    operator.create_subscription(Path, 'shape', watch.on_shape, COMMAND_QOS)
    operator.create_subscription(Float64MultiArray, 'pressure_setpoint', watch.on_setpoint,
                                 COMMAND_QOS)
    goal_pub = operator.create_publisher(PointStamped, 'tip_goal', COMMAND_QOS)
    try:
        results = _drive_goals(stack, operator, goal_pub, watch, goals, tolerance, log,
                               ready_after=0.2, what='the stack to come up')
    finally:
        stack.shutdown()
    with watch.lock:
        trace = np.array([t[:3] for t in watch.truth])
    return StackDemoResult(goals=results, trace=trace, tolerance=tolerance)


TRUTH_PERIOD = 1.0 / 30.0  # s, how often the board demo updates the arm's true shape


def run_arm_stack_on_board(profile: Mapping[str, Any], goals, tolerance: float = 2e-3,
                           seed: int = 0, log=print, relay=None,
                           executor: str = 'events', record=None) -> StackDemoResult:
    """
    Run the same goals through the hardware link.

    ``serial_bridge_node`` talks to the simulated Arduino on a real pseudo-terminal, in real time.

    The board's plant gives the true chamber pressures; :class:`ArmMechanics` turns them into
    the arm's true tip (what a motion-capture system would see), updated every
    ``TRUTH_PERIOD`` s; board and arm run in a process of their own
    (:class:`~softarm_ros.sim.board_process.BoardProcess`), as a real board is a chip of its
    own. Times are wall seconds here (there is no simulated clock on the link).
    Board, bridge and controllers run with the profile's own settings, exactly as
    ``softarm bringup PROFILE --port`` starts them (``executor`` as its ``--executor``).

    ``relay``: optional object between bridge and board (e.g. a test's byte-corrupting pty
    relay) with ``start(board_link) -> host_link`` and ``stop()``. The result's ``link`` holds
    the bridge's :meth:`~SerialBridgeNode.link_stats`, the board's ``rx_errors`` and the
    duties of every ValveCommand the board applied (``applied``). ``record``: a bag directory
    to record every topic into (the result's ``bag`` holds its summary line).
    """
    import tempfile

    from geometry_msgs.msg import PointStamped, PoseStamped
    from nav_msgs.msg import Path
    from rclpy.node import Node
    from softarm_ros.nodes._bringup import Bringup
    from softarm_ros.nodes.qos import COMMAND_QOS
    from softarm_ros.sim.board_process import BoardProcess

    watch = _Watch()
    start = time.monotonic()

    def on_tip(sample: tuple) -> None:
        # The board's process samples the true arm (the chambers' mean pressures since the
        # last sample drive its lag: an instantaneous sample every TRUTH_PERIOD, the 30 Hz PWM
        # period, would alias the valve ripple into a bias of several kPa).
        with watch.lock:
            watch.truth.append((sample[0] - start, *sample[1:]))

    with tempfile.TemporaryDirectory(prefix='softarm_demo_') as tmp:
        link = f'{tmp}/ttySOFTARM'
        board = BoardProcess(profile, link, seed=seed, truth_period=TRUTH_PERIOD,
                             on_tip=on_tip).start()
        stack = recorder = None
        link_stats: dict = {}
        try:
            if relay is not None:
                link = relay.start(link)
            stack = Bringup(profile, mode='port', port=link, executor=executor)
            if record is not None:
                from softarm_ros.recording.recorder import attach_recorder

                recorder = attach_recorder(stack, record, profile)
            operator = Node('demo_operator', namespace=stack.namespace, context=stack.context)
            operator.create_subscription(PoseStamped, 'tip_pose', watch.on_tip, COMMAND_QOS)
            operator.create_subscription(Path, 'shape', watch.on_shape, COMMAND_QOS)
            goal_pub = operator.create_publisher(PointStamped, 'tip_goal', COMMAND_QOS)
            # A recorder subscribes to tip_goal too: wait for it, so the first goal is recorded.
            results = _drive_goals(stack, operator, goal_pub, watch, goals, tolerance, log,
                                   ready_after=0.5, what='the stack and the board to come up',
                                   subscribers=2 if recorder is not None else 1)
            link_stats = dict(stack.nodes['serial_bridge_node'].link_stats())
        finally:
            if stack is not None:
                stack.shutdown()
            if recorder is not None:  # after the shutdown: the final vents are in the bag
                link_stats['bag'] = recorder.close().line()
                recorder.destroy()
            board.stop()
            if relay is not None:
                relay.stop()
    link_stats.update(board_rx_errors=board.rx_errors,
                      applied=[tuple(duties) for _, duties in board.applied])
    with watch.lock:
        trace = np.array([t[:3] for t in watch.truth])
    return StackDemoResult(goals=results, trace=trace, tolerance=tolerance, link=link_stats)


def _drive_goals(stack, operator, goal_pub, watch: _Watch, goals, tolerance: float, log,
                 ready_after: float, what: str, subscribers: int = 1) -> list[GoalResult]:
    """
    Spin ``stack`` (with the ``operator`` node added) in a thread and drive every goal.

    Waits until the goal topic has a subscriber and ``watch`` has seen ``ready_after`` s of
    truth, then sends each goal in turn and logs what was reached; removes and destroys the
    operator node afterwards (the caller shuts the stack down).
    """
    from softarm_ros.nodes.base import BASE_FRAME

    stack.add_node(operator)
    stack.start()
    results = []
    try:
        _wait(lambda: goal_pub.get_subscription_count() >= subscribers
              and watch.now() > ready_after,
              WALL_TIMEOUT, what)
        for goal in np.asarray(goals, dtype=float):
            results.append(_drive_to(goal, goal_pub, watch, tolerance, BASE_FRAME))
            r = results[-1]
            log(f'  goal ({goal[0] * 1e3:6.1f}, {goal[1] * 1e3:6.1f}) mm: error '
                f'{r.error * 1e3:.2f} mm, settled in {r.settle_time:.2f} s')
    finally:
        stack.remove_node(operator)
        operator.destroy_node()
    return results


def _wait(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise RuntimeError(f'demo: timed out waiting for {what}')
        time.sleep(0.01)


def _drive_to(goal, publisher, watch: _Watch, tolerance: float, frame: str) -> GoalResult:
    from geometry_msgs.msg import PointStamped

    msg = PointStamped()
    msg.header.frame_id = frame
    msg.point.x, msg.point.y = float(goal[0]), float(goal[1])
    t0 = watch.now()
    with watch.lock:
        start = len(watch.truth)
    publisher.publish(msg)

    def settled_or_timed_out() -> bool:
        with watch.lock:
            samples = np.array(watch.truth[start:])
        if not len(samples):
            return False
        t = samples[:, 0] - t0
        if t[-1] >= MAX_GOAL_TIME:
            return True
        errors = np.hypot(samples[:, 1] - goal[0], samples[:, 2] - goal[1])
        recent = t >= t[-1] - SETTLE_HOLD
        return t[-1] >= SETTLE_HOLD and bool(np.all(errors[recent] <= tolerance))

    _wait(settled_or_timed_out, WALL_TIMEOUT, f'goal {goal.tolist()} to settle')
    time.sleep(0.1)  # let shape_node publish from the settled pressures
    with watch.lock:
        samples = np.array(watch.truth[start:])
        tip = watch.tip
        shape = watch.shape.copy() if watch.shape is not None else np.zeros((0, 2))
    t = samples[:, 0] - t0
    errors = np.hypot(samples[:, 1] - goal[0], samples[:, 2] - goal[1])
    outside = np.flatnonzero(errors > tolerance)
    if not outside.size:
        settle = float(t[0])
    elif outside[-1] + 1 < len(t):
        settle = float(t[outside[-1] + 1])
    else:
        settle = math.inf
    predicted = np.array(tip if tip is not None else (math.nan, math.nan))
    predicted_error = float(np.hypot(*(predicted - goal)))
    return GoalResult(goal=goal, reached=samples[-1, 1:], predicted=predicted,
                      error=float(errors[-1]), predicted_error=predicted_error,
                      settle_time=settle, shape=shape,
                      ok=bool(errors[-1] <= tolerance and math.isfinite(settle)))


def plot_stack_demo(result: StackDemoResult, path) -> None:
    """PNG: the true tip path against the goals, with the predicted shape at each goal."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 5.6))
    for g in result.goals:
        if len(g.shape):
            ax.plot(g.shape[:, 0] * 1e3, g.shape[:, 1] * 1e3, color='0.75', lw=1)
    if len(result.trace):
        ax.plot(result.trace[:, 1] * 1e3, result.trace[:, 2] * 1e3, color='tab:blue', lw=1,
                label='simulated true tip')
    goals = np.array([g.goal for g in result.goals])
    reached = np.array([g.reached[:2] for g in result.goals])
    ax.plot(goals[:, 0] * 1e3, goals[:, 1] * 1e3, 'k--', lw=0.8)
    ax.scatter(goals[:, 0] * 1e3, goals[:, 1] * 1e3, marker='x', color='k', s=60,
               label='goals', zorder=3)
    ax.scatter(reached[:, 0] * 1e3, reached[:, 1] * 1e3, facecolors='none',
               edgecolors='tab:red', s=60, label='reached', zorder=3)
    ax.set_xlabel('x [mm]')
    ax.set_ylabel('y [mm]')
    ax.set_aspect('equal')
    ax.set_title('Two-segment arm, full stack in simulation (0.294 N load)')
    ax.legend(loc='best', fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
