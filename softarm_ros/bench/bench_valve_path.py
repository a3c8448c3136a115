"""
Valve path under load: valve_command gaps and periods; the stack's CPU at rest.

``softarm bringup two_segment_arm --sim`` runs as a subprocess, as a user starts it; this
process records the arrival times of ``valve_command`` (the pressure controller answers every
30 Hz reading) and reports the rate, the largest gap and the 99th percentile of the period in
three conditions: idle, a 1 kHz flood of random tip goals (a separate process,
:mod:`softarm_ros.bench._load`), and two CPU-burning processes beside the stack. Baseline in
the same run: the same stack with every node on one executor thread (``--single-executor``),
the layout before the valve path got a thread of its own.

Participant joins: a short-lived process (one node, a ``tip_goal`` publisher, one goal a
second for 1 s) joins the stack's domain again and again; the largest ``valve_command`` gap
while each one lives, against windows of the same length with nobody joining (baseline, same
run). A participant's discovery can hold a publish of the stack for ~0.35 s
(docs/architecture.md, "A new participant").

CPU at rest: the stack's processor time, its child processes' included (the serial link, the
IK solver), over a window with no goal (``/proc/PID/stat``, percent of one core), for
``--port`` on the simulated Arduino (the board process measured apart) and for ``--sim``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from softarm_ros.bench._stack import ArrivalProbe, bringup, cpu_seconds, STARTUP_TIMEOUT, stop

NAME = 'valve_path'
TITLE = 'valve path under load: valve_command gaps/periods (idle, goal flood, CPU burners); CPU'
PROFILE = 'two_segment_arm'


def _period_row(case: str, arrivals: np.ndarray, start: float, end: float) -> dict:
    t = arrivals[(arrivals >= start) & (arrivals <= end)]
    periods = np.diff(np.concatenate([[start], t, [end]]))
    return {'case': case, 'rate_hz': float(len(t) / (end - start)),
            'max_gap_s': float(periods.max()), 'p99_period_s': float(np.percentile(periods, 99)),
            'n': int(len(t))}


def _condition(condition: str, duration: float) -> tuple[float, float]:
    """Run one load ``condition`` for ``duration`` s; return its (start, end) times."""
    from softarm_ros.bench._load import CpuBurners

    if condition == 'idle':
        start = time.monotonic()
        time.sleep(duration)
        return start, time.monotonic()
    if condition == 'two CPU burners':
        with CpuBurners(2):
            time.sleep(1.0)  # the scheduler settles
            start = time.monotonic()
            time.sleep(duration)
            return start, time.monotonic()
    flood = subprocess.run([sys.executable, '-m', 'softarm_ros.bench._load', 'flood',
                            '--rate', '1000', '--duration', str(duration)],
                           capture_output=True, text=True, timeout=duration + 120)
    report = json.loads(flood.stdout.strip().splitlines()[-1])
    return report['start'], report['end']


def _gaps(quick: bool) -> list[dict]:
    duration = 5.0 if quick else 20.0
    rows = []
    for layout, flags in (('single executor (baseline)', ('--single-executor',)),
                          ('valve path on its own thread', ())):
        for condition in ('idle', 'goal flood 1 kHz', 'two CPU burners'):
            probe = ArrivalProbe('bench_valve_probe', ['valve_command'])
            stack = bringup(PROFILE, '--sim', *flags)
            try:
                probe.wait_for('valve_command', 30)
                start, end = _condition(condition, duration)
            finally:
                stop(stack)
                probe.close()
            rows.append(_period_row(f'valve_command, --sim, {condition}, {layout}',
                                    np.array(probe.arrivals['valve_command']), start, end))
    return rows


JOIN_WINDOW_PAUSE = 0.3  # s between one joining process's exit and the next one's start
GAP_BOUND = 0.1  # s, three report periods: the valve path's stated largest gap


def _join_row(case: str, gaps: np.ndarray) -> dict:
    return {'case': case, 'windows': int(len(gaps)),
            'windows_over_100ms': int(np.sum(gaps > GAP_BOUND)),
            'median_max_gap_s': float(np.median(gaps)), 'worst_max_gap_s': float(gaps.max())}


def _joins(quick: bool) -> list[dict]:
    """Largest valve_command gap per window: a participant joining vs nobody joining."""
    count = 5 if quick else 40
    probe = ArrivalProbe('bench_valve_probe', ['valve_command'])
    stack = bringup(PROFILE, '--sim')
    joins, quiet = [], []
    try:
        probe.wait_for('valve_command', 30)
        for _ in range(count):
            start = time.monotonic()
            subprocess.run([sys.executable, '-m', 'softarm_ros.bench._load', 'flood', '--rate',
                            '1', '--duration', '1.0'], capture_output=True, timeout=120)
            joins.append((start, time.monotonic()))
            time.sleep(JOIN_WINDOW_PAUSE)
        length = float(np.median([b - a for a, b in joins]))
        for _ in range(max(3, count // 4)):
            start = time.monotonic()
            time.sleep(length)
            quiet.append((start, time.monotonic()))
    finally:
        stop(stack)
        probe.close()
    arrivals = np.array(probe.arrivals['valve_command'])

    def largest(windows) -> np.ndarray:
        return np.array([_period_row('', arrivals, a, b)['max_gap_s'] for a, b in windows])

    return [_join_row('valve_command, --sim, no participant joining (baseline)', largest(quiet)),
            _join_row('valve_command, --sim, a participant joining per window', largest(joins))]


def _cpu(quick: bool) -> list[dict]:
    duration = 5.0 if quick else 20.0
    rows = []
    for mode in ('--port', '--sim'):
        probe = ArrivalProbe('bench_valve_probe', ['valve_command'])
        with tempfile.TemporaryDirectory(prefix='softarm_bench_') as tmp:
            board = None
            args = ['--sim']
            if mode == '--port':
                link = f'{tmp}/tty'
                board = subprocess.Popen([sys.executable, '-m', 'softarm_ros.cli', 'sim',
                                          'arduino', '--config', PROFILE, '--link', link],
                                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                deadline = time.monotonic() + STARTUP_TIMEOUT
                while not os.path.exists(link) and time.monotonic() < deadline:
                    time.sleep(0.05)
                args = ['--port', link]
            stack = bringup(PROFILE, *args)
            try:
                probe.wait_for('valve_command', 60)
                time.sleep(1.0)
                pids = {'stack': stack.pid, **({'board': board.pid} if board else {})}
                # the stack with its child processes (serial link, IK solver)
                before = {k: cpu_seconds(pid, children=True) for k, pid in pids.items()}
                start = time.monotonic()
                time.sleep(duration)
                elapsed = time.monotonic() - start
                used = {k: cpu_seconds(pid, children=True) - before[k]
                        for k, pid in pids.items()}
            finally:
                stop(stack)
                if board is not None:
                    stop(board)
                probe.close()
        row = {'case': f'CPU at rest, bringup {PROFILE} {mode}',
               'stack_cpu_percent': 100.0 * used['stack'] / elapsed}
        if 'board' in used:
            row['board_cpu_percent'] = 100.0 * used['board'] / elapsed
        rows.append(row)
    return rows


def run(quick: bool) -> list[dict]:
    from softarm_ros.nodes.runtime import ensure_network_env

    ensure_network_env(private_domain=True)
    load = os.getloadavg()[0]
    rows = _gaps(quick) + _joins(quick) + _cpu(quick)
    for row in rows:
        row['load_before'] = round(load, 2)
    return rows
