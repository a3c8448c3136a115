"""
The valve path holds under a flood of goals and slow solves (bringup's thread isolation).

``softarm bringup two_segment_arm`` runs as a real subprocess, with ``--sim`` or with ``--port``
on the simulated Arduino (a real pseudo-terminal; the board and the true arm run in a process
of their own, ``softarm_ros.sim.board_process``, as a real board is a chip of its own); an operator
process floods ``tip_goal`` with random goals at 1 kHz for 30 s and ends with one reachable
goal. While it does, the pressure readings and the valve commands keep their 30 Hz, no gap
exceeds three report periods, the board never vents on its watchdog, and the last goal is
reached (true tip within 1 mm) within 5 s of the flood's end.

The flood starts 4 s after the flood process's participant matched ik_node, and the bounds
apply from the flood's start on (no watchdog vent until the final goal's 5 s are over): a
participant joining the domain is a different cause (it can hold a
publish of any rclpy process for ~0.35 s, in a few joins in a hundred; docs/architecture.md,
"A new participant"). What the valve path did while the flood process joined is printed.

Truths: the final goal is the model tip at (20, −20) kPa (reachable by construction); the true
tip comes from the simulator (``sim/tip_truth``) or, on the board, from the board's own chamber
pressures through the arm mechanics (as the demo computes it).

Machine condition: the 2-core test machine, with this test's processes (stack, solver, flood,
board, pytest) and whatever else the suite or a CI neighbour runs; the bounds also hold
under ``make test-stress`` (two CPU burners beside the suite).
"""

from __future__ import annotations

import gc
import json
import subprocess
import sys
import threading
import time

from board_truth import BoardTruth
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped
import machine_state
import numpy as np
import pytest
from ros_harness import RosHarness, wait_until
from softarm_ros.bench._stack import interrupt
from softarm_ros.profile import load_profile
from std_msgs.msg import Float64MultiArray

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.solo]

PROFILE = 'two_segment_arm'
RATE = 30.0  # Hz: the profile's report period is 1/30 s
PERIOD = 1.0 / RATE
FLOOD_RATE = 1000.0  # goals per second
FLOOD_DURATION = 30.0  # s
FINAL_GOAL = (0.1245, -0.0592)  # m, the model tip at (20, -20) kPa under the 0.294 N load
REACH_TOLERANCE = 1e-3  # m
REACH_WITHIN = 5.0  # s after the flood's end
REACH_HOLD = 0.5  # s the tip must stay within tolerance
UNREACHABLE_GOALS = [(0.10, -0.04), (0.09, -0.03), (0.11, -0.05), (0.08, -0.02), (0.10, -0.03)]
STARTUP_TIMEOUT = 60.0  # s, wall
# s between the flood process matching ik_node and its first goal: the join's stall came
# 0-1.3 s after the match in every run seen, and this is longer than Fast DDS's 3 s participant
# announcement period too.
JOIN_SETTLE = 4.0


def _stream_stats(stamps, start: float, end: float) -> tuple[float, float]:
    """(messages per second, largest gap [s]) of arrival times inside [start, end]."""
    t = np.array([s for s in stamps if start <= s <= end])
    if len(t) < 2:
        return 0.0, end - start
    edges = np.concatenate([[start], t, [end]])
    return len(t) / (end - start), float(np.diff(edges).max())


def _flood(final=FINAL_GOAL, duration=FLOOD_DURATION) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, '-m', 'softarm_ros.bench._load', 'flood', '--rate', str(FLOOD_RATE),
         '--duration', str(duration), '--final', str(final[0]), str(final[1]),
         '--settle', str(JOIN_SETTLE)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _bringup(*mode) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, '-m', 'softarm_ros.cli', 'bringup', PROFILE, *mode],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _stop(proc: subprocess.Popen) -> tuple[int, str]:
    rc, _, err = interrupt(proc)  # SIGINT, kill after 30 s
    return rc, err


def _reached(tips, goal, after: float, within: float) -> float | None:
    """Seconds after ``after`` when the tip came within tolerance and held, or None."""
    t = np.array([s[0] for s in tips])
    if not len(t):
        return None
    error = np.hypot(np.array([s[1] for s in tips]) - goal[0],
                     np.array([s[2] for s in tips]) - goal[1])
    for i in np.flatnonzero((t >= after) & (t <= after + within) & (error <= REACH_TOLERANCE)):
        hold = (t >= t[i]) & (t <= t[i] + REACH_HOLD)
        if t[hold][-1] - t[i] >= REACH_HOLD - 2 * PERIOD and np.all(error[hold] <=
                                                                    REACH_TOLERANCE):
            return float(t[i] - after)
    return None


def _run_flood(mode: tuple, truth_of, watchdog_vents, ros: RosHarness, pressures, commands):
    stack = _bringup(*mode)
    flood = None
    machine = ['machine: not sampled']
    # The recorders share this process with the whole test session: a full collection of its
    # heap would stall them, and the gaps they measure would be this process's. The collector
    # waits until the flood is over (30 s of recorded messages is a few MB).
    gc.collect()
    gc.disable()
    try:
        ros.wait_for_subscribers('tip_goal', PointStamped, timeout=STARTUP_TIMEOUT)
        wait_until(lambda: len(pressures) > 30 and len(commands) > 30, STARTUP_TIMEOUT,
                   'the stack to run')
        flood = _flood()
        # What the machine does halfway through the flood, for the message of a failure.
        sampler = threading.Timer(FLOOD_DURATION / 2,
                                  lambda: machine.__setitem__(0, machine_state.describe()))
        sampler.start()
        out, err = flood.communicate(timeout=JOIN_SETTLE + FLOOD_DURATION + 60)
        sampler.join()
        assert flood.returncode == 0, err
        report = json.loads(out.strip().splitlines()[-1])
        start, end = report['start'], report['end']
        assert report['sent'] >= 0.9 * FLOOD_RATE * FLOOD_DURATION, report
        wait_until(lambda: time.monotonic() > end + REACH_WITHIN, REACH_WITHIN + 5, 'the end')
        reached = _reached(truth_of(), FINAL_GOAL, end, REACH_WITHIN)
        vents = [(t, v) for t, v in watchdog_vents() if t >= start]
    finally:
        gc.enable()
        rc, err = _stop(stack)
        if flood is not None and flood.poll() is None:
            flood.kill()
    p_rate, p_gap = _stream_stats([t for t, _ in pressures.stamped()], start, end)
    c_rate, c_gap = _stream_stats([t for t, _ in commands.stamped()], start, end)
    _, join_gap = _stream_stats([t for t, _ in commands.stamped()], report['joined'], start)
    print(f'\nwhile the flood process joined (not asserted): largest valve_command gap '
          f'{join_gap * 1e3:.0f} ms')
    print(f'\n{" ".join(mode)}: {report["sent"]} goals in {end - start:.1f} s; pressure '
          f'{p_rate:.1f}/s max gap {p_gap * 1e3:.0f} ms; valve_command {c_rate:.1f}/s max gap '
          f'{c_gap * 1e3:.0f} ms; final goal reached after {reached} s; watchdog vents '
          f"{len(vents)} at {[round(t - start, 2) for t, _ in vents]} s after the flood's "
          f'start (it lasted {end - start:.1f} s)\n{machine[0]}')
    assert rc == 0 and 'Traceback' not in err, err
    assert p_rate >= 0.9 * RATE and c_rate >= 0.9 * RATE, (p_rate, c_rate, machine[0])
    assert p_gap <= 3 * PERIOD and c_gap <= 3 * PERIOD, (p_gap, c_gap, machine[0])
    assert not vents, (vents, machine[0])
    assert reached is not None, 'the final goal was not reached within 5 s of the flood'


@pytest.mark.timeout(300)
def test_goal_flood_on_the_simulated_bench():
    ros = RosHarness()
    pressures = ros.record_sensor('pressure', Float64MultiArray)
    commands = ros.record('valve_command', Float64MultiArray)
    truth = ros.record_sensor('sim/tip_truth', PoseStamped)
    diagnostics = ros.record('/diagnostics', DiagnosticArray)

    def tips():
        return [(t, m.pose.position.x, m.pose.position.y) for t, m in truth.stamped()]

    def watchdog_vents():
        return [(t, s.message) for t, m in diagnostics.stamped() for s in m.status
                if s.name.endswith('sim_hardware_node') and 'watchdog' in s.message]

    try:
        _run_flood(('--sim',), tips, watchdog_vents, ros, pressures, commands)
    finally:
        ros.shutdown()


@pytest.mark.timeout(300)
def test_goal_flood_on_the_board_over_a_pty(tmp_path):
    link = str(tmp_path / 'ttySOFTARM')
    board = BoardTruth(load_profile(PROFILE), link, period=PERIOD)
    ros = RosHarness()
    pressures = ros.record_sensor('pressure', Float64MultiArray)
    commands = ros.record('valve_command', Float64MultiArray)

    def tips():
        return board.snapshot()

    try:
        _run_flood(('--port', link), tips, board.watchdog_vents, ros, pressures, commands)
    finally:
        ros.shutdown()
        board.close()


@pytest.mark.timeout(180)
def test_unreachable_goals_do_not_stall_the_valve_path():
    """
    Five in-workspace goals the arm cannot reach, one after another.

    Each is answered on /diagnostics (ERROR, unreachable) within ik_node's deadline + 50 ms, and
    the valve commands never pause for more than three report periods.

    Machine condition: the 2-core machine with the suite alone, or beside two CPU burners
    (``make test-stress``). The deadline is wall time, so the answer's bound holds on a busy
    machine as long as the solver process and ik_node are scheduled within the 50 ms.
    """
    ros = RosHarness()
    commands = ros.record('valve_command', Float64MultiArray)
    diagnostics = ros.record('/diagnostics', DiagnosticArray)
    stack = _bringup('--sim')
    answers = []
    try:
        ros.wait_for_subscribers('tip_goal', PointStamped, timeout=STARTUP_TIMEOUT)
        wait_until(lambda: len(commands) > 30, STARTUP_TIMEOUT, 'the stack to run')
        deadline = _ik_deadline(ros)
        # The stack joined this process's participant moments ago; a join can hold a publish of
        # the stack (ik_node's answer too) for a few hundred ms (docs/architecture.md, "A new
        # participant"). In CI (2026-12-25) one answer of five came after 210 ms, 1-2 s after
        # the join. This test is about the solve's deadline, not the join.
        time.sleep(JOIN_SETTLE)
        start = time.monotonic()
        for x, y in UNREACHABLE_GOALS:
            goal = PointStamped()
            goal.header.frame_id = 'softarm_base'
            goal.point.x, goal.point.y = x, y
            seen = len(diagnostics)
            sent = time.monotonic()
            ros.publish('tip_goal', goal)
            wait_until(lambda seen=seen, x=x, y=y: _ik_answer(diagnostics, seen, (x, y))
                       is not None, 10.0, f'ik_node to answer goal {(x, y)}')
            answers.append(_ik_answer(diagnostics, seen, (x, y)) - sent)
            time.sleep(0.3)
        end = time.monotonic()
        machine = machine_state.describe()
    finally:
        rc, err = _stop(stack)
        ros.shutdown()
    _, gap = _stream_stats([t for t, _ in commands.stamped()], start, end)
    print(f'\nunreachable goals answered after {np.round(np.array(answers) * 1e3, 1)} ms '
          f'(deadline {deadline * 1e3:.0f} ms); largest valve_command gap {gap * 1e3:.0f} ms')
    assert rc == 0 and 'Traceback' not in err, err
    assert max(answers) <= deadline + 0.05, (answers, machine)
    assert gap <= 3 * PERIOD, (gap, machine)


def _ik_deadline(ros: RosHarness) -> float:
    """ik_node's ``deadline`` parameter [s], read over its parameter service."""
    from rcl_interfaces.srv import GetParameters

    response = ros.call(GetParameters, 'ik_node/get_parameters',
                        GetParameters.Request(names=['deadline']))
    return float(response.values[0].double_value)


def _ik_answer(diagnostics, seen: int, goal) -> float | None:
    """Arrival time of ik_node's first status about ``goal`` after message ``seen``."""
    for t, msg in diagnostics.stamped()[seen:]:
        for status in msg.status:
            if not status.name.endswith('ik_node'):
                continue
            values = {kv.key: kv.value for kv in status.values}
            last = values.get('last_goal', '')
            if 'unreachable' in status.message and last.startswith(
                    f'[{goal[0]:.6g}, {goal[1]:.6g}'):
                return t
    return None


@pytest.mark.timeout(300)
def test_port_stack_holds_its_rate_beside_two_cpu_burners(tmp_path):
    """
    Port stack holds its rate beside two CPU burners.

    ``bringup --port`` on the simulated board, at rest, for 60 s with two processes burning the CPU
    beside it (every core of the 2-core machine contended): the pressure readings keep their 30 Hz
    within 10 % and the board never vents on its watchdog.

    Machine condition: the 2-core test machine with the two burners this test starts, plus the
    test's own processes; under ``make test-stress`` two more burners run.
    """
    from softarm_ros.bench._load import CpuBurners

    link = str(tmp_path / 'ttySOFTARM')
    board = BoardTruth(load_profile(PROFILE), link, period=PERIOD)
    ros = RosHarness()
    pressures = ros.record_sensor('pressure', Float64MultiArray)
    stack = _bringup('--port', link)
    try:
        wait_until(lambda: len(pressures) > 60, STARTUP_TIMEOUT, 'the stack to run')
        with CpuBurners(2):
            time.sleep(1.0)
            start = time.monotonic()
            time.sleep(60.0)
            end = time.monotonic()
        vents = board.watchdog_vents()
    finally:
        rc, err = _stop(stack)
        ros.shutdown()
        board.close()
    rate, gap = _stream_stats([t for t, _ in pressures.stamped()], start, end)
    print(f'\n--port beside two CPU burners, 60 s: pressure {rate:.1f}/s, largest gap '
          f'{gap * 1e3:.0f} ms, watchdog vents {len(vents)}')
    assert rc == 0 and 'Traceback' not in err, err
    assert abs(rate - RATE) <= 0.1 * RATE, rate
    assert not vents, vents
