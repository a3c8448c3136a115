"""
The simulated valve board, and the true arm it drives, in a process of their own.

A real board is a chip of its own: whatever the host's processes do, its loop runs on time and
the arm it inflates moves in physical time. A :class:`~softarm_ros.hardware.sim_arduino.
SimArduino` started inside the process that also runs the stack, a test's recorders or a demo's
operator shares that process's interpreter lock with them: when they keep it, the board's
physics catches up at most ``MAX_CATCH_UP`` per pass and the simulated arm falls behind wall
time by an amount that depends on scheduling. :class:`BoardProcess` runs the board (at the
valve path's priority, as ``softarm sim arduino`` does) and the true arm's mechanics in a
``spawn``-ed child process, so neither depends on how the parent's threads are scheduled.

The child sends, over a pipe, every board event and, every ``truth_period``, the true tip: the
arm mechanics (:class:`~softarm_ros.sim.arm.ArmMechanics`, the profile's ``truth`` section
applied, :func:`true_arm_mechanics`) driven by the mean chamber pressures the board's plant
integrated since the previous sample (no PWM aliasing). Times are ``time.monotonic()`` [s],
which is one clock for every process of the machine.

No ROS here.
"""

from __future__ import annotations

from collections import deque
import multiprocessing
import threading
import time
from typing import Any, Callable, Mapping

import numpy as np

__all__ = ['BoardProcess', 'true_arm_mechanics']

READY_TIMEOUT = 60.0  # s for the child to import, open the pty and start the board
STOP_TIMEOUT = 5.0  # s for the child to stop the board and exit before it is killed


def true_arm_mechanics(profile: Mapping[str, Any]):
    """
    Return ``(mechanics, base_offset)``: the true planar arm of ``profile`` and its base offset.

    The arm the simulated bench simulates (:func:`~softarm_ros.sim.bench.true_arm`: the
    profile's ``truth`` section applied; without one the model), as an
    :class:`~softarm_ros.sim.arm.ArmMechanics` (its dead load [N], the bench's first-order lag
    ``sim.mechanical_time_constant``); ``base_offset`` (2,) [m] is added to its tip.
    """
    from softarm_ros.sim.arm import ArmMechanics
    from softarm_ros.sim.bench import sim_params, true_arm

    arm, load, offset = true_arm(profile)
    mechanics = ArmMechanics(arm, load, sim_params(profile).mechanical_time_constant)
    return mechanics, np.asarray(offset, dtype=float)[:2]


def _serve(conn, profile: dict, link: str, seed: int, truth_period: float | None) -> None:
    """Child process: run the board (and the true arm) until the parent says stop or goes."""
    from softarm_ros.hardware.sim_arduino import from_profile
    from softarm_ros.thread_priority import raise_priority

    raise_priority()  # a simulated microcontroller: as a chip of its own, never kept waiting
    send_lock = threading.Lock()

    def send(message) -> None:
        with send_lock:
            try:
                conn.send(message)
            except (BrokenPipeError, EOFError, OSError):
                pass  # the parent has gone; the loop below ends on its own

    board = from_profile(profile, link=link, seed=seed)
    board.on_event = lambda event: send(('event', event))
    mechanics, offset = true_arm_mechanics(profile) if truth_period else (None, None)
    board.start()
    send(('ready', None))
    last = board.pressure_integral
    period = truth_period or 0.1
    try:
        while True:
            try:
                if conn.poll(period) and conn.recv() == 'stop':
                    break
            except (EOFError, OSError):
                break  # the parent died: stop the board (its pty closes, the host sees it)
            if mechanics is None:
                continue
            (t0, i0), (t1, i1) = last, board.pressure_integral
            last = (t1, i1)
            if t1 <= t0:
                continue
            shape = mechanics.update((i1 - i0) / (t1 - t0), t1 - t0)
            tip = np.asarray(shape.tip[:2], dtype=float) + offset
            send(('tip', (time.monotonic(), float(tip[0]), float(tip[1]),
                          float(shape.tip[2]))))
    finally:
        board.stop()
        send(('stopped', {'error': board.error and repr(board.error),
                          'rx_errors': board.rx_errors,
                          'applied': [(t, tuple(d)) for t, d in board.applied]}))
        conn.close()


class BoardProcess:
    """
    A simulated board on ``link`` (a pty it creates), and optionally the true arm, in a child.

    Parameters
    ----------
    profile : mapping
        Robot profile: ``hardware`` (and ``pneumatics``) for the board; ``arm`` and an optional
        ``truth`` section for the true arm.
    link : str
        Path of the pty's symlink the host opens.
    seed : int
        The board's noise seed.
    truth_period : float or None
        Period [s] of the true tip's samples; ``None``: no arm (a board alone).
    on_tip : callable, optional
        Called from the reader thread with each ``(time [s, monotonic], x [m], y [m],
        angle [rad])``.

    """

    def __init__(self, profile: Mapping[str, Any], link: str, seed: int = 0,
                 truth_period: float | None = 1.0 / 30.0,
                 on_tip: Callable[[tuple], None] | None = None) -> None:
        self.profile = dict(profile)
        self.link = link
        self.seed = seed
        self.truth_period = truth_period
        self.on_tip = on_tip
        self.events: deque = deque(maxlen=10_000)
        self.error: str | None = None
        #: after :meth:`stop`: corrupted or invalid host frames the board dropped, and
        #: ``(time [s], duties)`` of every ValveCommand it applied
        self.rx_errors: int | None = None
        self.applied: list[tuple[float, tuple]] = []
        self._tips: list[tuple[float, float, float, float]] = []
        self._lock = threading.Lock()
        self._ready = threading.Event()  # set when the child is ready, or has gone
        self._started = False  # the child said it is ready
        self._process = None
        self._conn = None
        self._reader = None

    def start(self) -> 'BoardProcess':
        """Start the child and wait until its board holds the pty; raises if it does not."""
        context = multiprocessing.get_context('spawn')  # never fork a process running DDS
        self._conn, child = context.Pipe()
        self._process = context.Process(
            target=_serve, args=(child, self.profile, self.link, self.seed, self.truth_period),
            name='softarm-sim-board', daemon=True)
        self._process.start()
        child.close()
        self._reader = threading.Thread(target=self._read, name='board-process-reader',
                                        daemon=True)
        self._reader.start()
        self._ready.wait(READY_TIMEOUT)
        if not self._started:
            process = self._process
            self.stop()
            code = process.exitcode if process is not None else None
            raise RuntimeError(f'the simulated board did not start on {self.link} within '
                               f'{READY_TIMEOUT:g} s (its process exited with {code}; its '
                               'traceback, if any, is on stderr)')
        return self

    def _read(self) -> None:
        while True:
            try:
                kind, data = self._conn.recv()
            except (EOFError, OSError):
                break
            if kind == 'tip':
                with self._lock:
                    self._tips.append(data)
                if self.on_tip is not None:
                    self.on_tip(data)
            elif kind == 'event':
                self.events.append(data)
            elif kind == 'ready':
                self._started = True
                self._ready.set()
            elif kind == 'stopped':
                self.error = data['error']
                self.rx_errors, self.applied = data['rx_errors'], data['applied']
        self._ready.set()  # the child has gone: start() must not wait for it any longer

    def tips(self) -> list[tuple[float, float, float, float]]:
        """Return the true tip so far, ``(time [s, monotonic], x [m], y [m], angle [rad])``."""
        with self._lock:
            return list(self._tips)

    def watchdog_vents(self) -> list[tuple[float, dict]]:
        """(monotonic time [s], event) of every vent of the board on its host watchdog."""
        return [(e['mono'], e) for e in list(self.events)
                if e['event'] == 'vent' and e.get('reason') == 'watchdog']

    def stop(self) -> None:
        """Stop the board and the child (killed after ``STOP_TIMEOUT``). Safe to call twice."""
        process, self._process = self._process, None
        if process is None:
            return
        try:
            self._conn.send('stop')
        except (BrokenPipeError, OSError):
            pass
        process.join(STOP_TIMEOUT)
        if process.is_alive():
            process.kill()
            process.join(STOP_TIMEOUT)
        if self._reader is not None:
            self._reader.join(STOP_TIMEOUT)
        self._conn.close()

    def __enter__(self) -> 'BoardProcess':
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
