"""
The serial link in a process of its own: the port, the heartbeats, no ROS.

:class:`LinkProcess` has :class:`~softarm_ros.hardware.transport.SerialTransport`'s interface
(``start``, ``stop``, ``send``, ``connected``, ``state``, ``detail``, ``hello``, ``device``,
``last_rx``, ``stats``, ``last_exception``, ``wait_connected``), but the transport runs in a
``spawn``-ed child (:func:`serve`) that imports no ROS, and the child sends the heartbeats.

Why. rclpy keeps the interpreter lock through ``rcl_publish``, and Fast DDS can hold a publish
for 0.31–0.37 s while a new participant is discovered (docs/architecture.md, "A new
participant"). In one process every thread waits that long, the serial I/O thread too, and the
board's 200 ms watchdog vented the arm. The child has an interpreter of its own: it keeps
reading the port and sending heartbeats while the ROS process is held.

The heartbeat lease stays. The child sends a heartbeat when nothing went out for
``heartbeat_period`` only while the ROS side renewed its lease (:meth:`LinkProcess.renew_lease`,
from the node's executor) within ``executor_lease``, so a stuck executor still lets the board
vent on its watchdog. When the ROS process dies the child's pipe closes: it vents the board
and exits, as on SIGTERM. It ignores SIGINT (a terminal's Ctrl-C reaches the whole process
group): the ROS side vents through it on its way out, then stops it.

On the ROS side one thread (``serial-io``) takes the child's events -- board messages with the
child's receive time (``CLOCK_MONOTONIC`` is one clock for every process), link states,
counters every :data:`STATS_PERIOD` -- and calls ``on_message`` / ``on_state`` / ``on_tick``
as the transport's I/O thread did. Counters (:attr:`stats`) are at most ``STATS_PERIOD`` old.
"""

from __future__ import annotations

from collections import deque
import dataclasses
import multiprocessing
import queue
import signal
import threading
import time
from typing import Callable

from softarm_ros.hardware import protocol as p
from softarm_ros.hardware.transport import (
    CONNECTED,
    DISCONNECTED,
    LinkStats,
    SerialTransport,
    STOPPED,
    wait_for_connection,
)

STATS_PERIOD = 0.1  # s between the child's counter snapshots
RTT_SENT = 200  # round-trip times per snapshot (the newest)
START_TIMEOUT = 10.0  # s for the child to import and start its transport
POLL = 0.02  # s: the longest the ROS side's thread waits for an event
EVENT_QUEUE = 2000  # events the child holds for a ROS side that does not take them (~5 s)


def _snapshot(stats: LinkStats) -> LinkStats:
    """Return a copy of ``stats`` small enough to send often (the newest round trips only)."""
    return dataclasses.replace(stats, error_counts=dict(stats.error_counts),
                               rtt=deque(list(stats.rtt)[-RTT_SENT:], maxlen=1000))


class _Child:
    """What runs in the child: the transport, the heartbeat lease, the pipe to the ROS side."""

    def __init__(self, conn, port: str, baud: int, serial_number: str, options: dict) -> None:
        self.conn = conn
        # Events go out from a thread of their own: a ROS side held for long stops reading the
        # pipe, and a full pipe must not stop the I/O thread's reads and heartbeats.
        self.events: queue.Queue = queue.Queue(maxsize=EVENT_QUEUE)
        self.dropped = 0  # events not queued: the ROS side did not take them
        self.heartbeat_period = float(options.pop('heartbeat_period'))
        self.executor_lease = float(options.pop('executor_lease'))
        self.alive: float | None = None  # the ROS side's last lease renewal; None: not yet
        self.last_tx = 0.0
        self.last_stats = 0.0
        self.transport = SerialTransport(port, baud=baud, serial_number=serial_number,
                                         on_message=self.on_message, on_state=self.on_state,
                                         on_tick=self.on_tick, **options)

    def event(self, *event) -> None:
        """Queue an event for the ROS side; never blocks (dropped and counted when full)."""
        try:
            self.events.put_nowait(event)
        except queue.Full:
            self.dropped += 1

    def forward(self) -> None:
        """Sender thread: the queued events to the ROS side, until ``None``."""
        while (event := self.events.get()) is not None:
            try:
                self.conn.send(event)
            except (OSError, ValueError):
                return  # the ROS side is gone; the main thread sees it too

    def snapshot(self) -> tuple:
        t = self.transport
        stats = _snapshot(t.stats)
        stats.events_dropped = self.dropped
        return (t.state, t.detail, t.hello, t.device, t.last_rx, stats, t.last_exception,
                t.last_traceback)

    def on_message(self, message, t: float) -> None:
        self.event('message', message, t)

    def on_state(self, state: str, detail: str) -> None:
        self.event('state', self.snapshot())

    def on_tick(self, t: float) -> float:
        """I/O thread: a heartbeat when due and the lease holds; counters now and then."""
        lease_ok = self.alive is None or t - self.alive <= self.executor_lease
        if t - self.last_tx >= self.heartbeat_period and lease_ok:
            self.send(p.Heartbeat(), t)
        if t - self.last_stats >= STATS_PERIOD:
            self.last_stats = t
            self.event('stats', self.snapshot())
        return min(self.last_tx + self.heartbeat_period, self.last_stats + STATS_PERIOD)

    def send(self, message, t: float | None = None) -> None:
        if self.transport.send(message):
            self.last_tx = time.monotonic() if t is None else t

    def run(self) -> None:
        """Serve the ROS side's requests (main thread) until it says stop or its pipe closes."""
        sender = threading.Thread(target=self.forward, name='link-events', daemon=True)
        sender.start()
        self.transport.start()
        self.event('started', self.snapshot())
        said = (self.transport.state, self.transport.detail)
        checked = time.monotonic()
        try:
            while True:
                if time.monotonic() - checked >= STATS_PERIOD:
                    # a new detail in the same state (the transport says only changes of
                    # state): why the link is down, for the ROS side's errors and diagnostics
                    checked = time.monotonic()
                    now = (self.transport.state, self.transport.detail)
                    if now != said:
                        said = now
                        self.event('state', self.snapshot())
                if not self.conn.poll(STATS_PERIOD):
                    continue
                request = self.conn.recv()
                kind = request[0]
                if kind == 'send':
                    self.send(request[1])
                elif kind == 'alive':
                    _, self.alive, self.heartbeat_period, self.executor_lease = request
                elif kind == 'stop':
                    break
        except (EOFError, OSError):
            pass  # the ROS process is gone: vent below
        finally:
            if self.transport.connected:
                self.transport.send(p.Vent())
            self.transport.stop()
            for last in (('stopped', self.snapshot()), None):
                try:
                    self.events.put(last, timeout=1.0)
                except queue.Full:  # nobody takes them: the ROS side is gone
                    break
            sender.join(2.0)


def _terminate(signum, frame) -> None:
    raise SystemExit(128 + signum)


def serve(conn, port: str, baud: int, serial_number: str, options: dict) -> None:
    """
    Child process: run the link until the ROS side stops it or goes away.

    SIGINT is ignored (a terminal's Ctrl-C reaches the whole process group; the ROS side vents
    through the link, then stops it). SIGTERM vents the board and ends the child, as does its
    pipe closing.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _terminate)
    _Child(conn, port, baud, serial_number, dict(options)).run()


class LinkProcess:
    """
    A :class:`SerialTransport` in a child process, with the heartbeats sent there.

    Parameters are :class:`SerialTransport`'s, plus ``heartbeat_period`` [s] (a heartbeat
    when nothing was sent for this long) and ``executor_lease`` [s] (heartbeats stop when
    :meth:`renew_lease` was not called for this long). The callbacks run on this process's
    ``serial-io`` thread.
    """

    def __init__(self, port: str, baud: int = 115200, serial_number: str = '',
                 on_message: Callable | None = None, on_state: Callable | None = None,
                 on_tick: Callable | None = None, heartbeat_period: float = 0.05,
                 executor_lease: float = 0.5, **options) -> None:
        self.port = port
        self.baud = int(baud)
        self.serial_number = serial_number
        self.on_message = on_message
        self.on_state = on_state
        self.on_tick = on_tick
        self.heartbeat_period = float(heartbeat_period)
        self.executor_lease = float(executor_lease)
        self.options = dict(options)
        self.state = DISCONNECTED
        self.detail = 'not started'
        self.hello: p.Hello | None = None
        self.device: str | None = None
        self.last_rx = 0.0
        self.stats = LinkStats()
        self.last_exception = ''
        self.last_traceback = ''
        self._conn = None
        self._process = None
        self._thread: threading.Thread | None = None
        self._send_lock = threading.Lock()
        self._stop = threading.Event()
        self._stopping = False  # stop() asked the child to end: its pipe's end is expected
        self._started = threading.Event()
        self._wake_at: float | None = None

    # --- control -------------------------------------------------------------------------------

    def start(self) -> 'LinkProcess':
        """Start the child and the thread that takes its events; wait until it runs."""
        if self._process is not None:
            return self
        self._stopping = False
        context = multiprocessing.get_context('spawn')
        ours, theirs = context.Pipe(duplex=True)
        options = {**self.options, 'heartbeat_period': self.heartbeat_period,
                   'executor_lease': self.executor_lease}
        self._process = context.Process(
            target=serve, args=(theirs, self.port, self.baud, self.serial_number, options),
            name='softarm-serial-link', daemon=True)
        self._process.start()
        theirs.close()  # the child's end: only the child holds it, so its death closes ours
        self._conn = ours
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name='serial-io', daemon=True)
        self._thread.start()
        if not self._started.wait(START_TIMEOUT):
            self.detail = f'the serial link process did not start within {START_TIMEOUT} s'
        return self  # not connected yet: wait_connected() says when, .detail why not

    def stop(self, timeout: float = 2.0) -> None:
        """Stop the child (it vents a connected board first) and the event thread."""
        process, conn, thread = self._process, self._conn, self._thread
        self._stopping = True
        if process is not None:
            self._request('stop')
            process.join(timeout)
            if process.is_alive():
                process.kill()
                process.join(timeout)
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout)  # it takes the child's last events, then its pipe's end
        self._stop.set()
        self._thread = None
        if conn is not None:
            conn.close()
        self._process = self._conn = None
        self._set_state(STOPPED, 'stopped')

    def renew_lease(self, now: float, heartbeat_period: float | None = None,
                    executor_lease: float | None = None) -> None:
        """Renew the heartbeat lease at ``now`` [s, monotonic] (and update its figures)."""
        if heartbeat_period is not None:
            self.heartbeat_period = float(heartbeat_period)
        if executor_lease is not None:
            self.executor_lease = float(executor_lease)
        self._request('alive', now, self.heartbeat_period, self.executor_lease)

    @property
    def connected(self) -> bool:
        """Return True after the child's handshake, until the link breaks or the child ends."""
        process, thread = self._process, self._thread
        return (self.state == CONNECTED and process is not None and process.is_alive()
                and thread is not None and thread.is_alive())

    def wait_connected(self, timeout: float) -> bool:
        """Block up to ``timeout`` [s] for the handshake; True if connected."""
        return wait_for_connection(self, self._stop, timeout)

    def send(self, message) -> bool:
        """Hand one message to the child; False if there is no link (or no child)."""
        return self.connected and self._request('send', message)

    # --- internals -----------------------------------------------------------------------------

    def _request(self, *request) -> bool:
        conn = self._conn
        if conn is None:
            return False
        try:
            with self._send_lock:
                conn.send(request)
        except (OSError, ValueError):
            return False
        return True

    def _set_state(self, state: str, detail: str) -> None:
        changed = state != self.state
        self.state, self.detail = state, detail
        if changed and self.on_state is not None:
            self.on_state(state, detail)

    def _take(self, snapshot: tuple) -> tuple[str, str]:
        (state, detail, self.hello, self.device, self.last_rx, self.stats, self.last_exception,
         self.last_traceback) = snapshot
        return state, detail

    def _run(self) -> None:
        """``serial-io``: the child's events, and ``on_tick`` while connected."""
        conn = self._conn
        while not self._stop.is_set():
            wait = POLL
            if self._wake_at is not None:
                wait = min(wait, max(0.0, self._wake_at - time.monotonic()))
            try:
                if conn.poll(wait):
                    self._dispatch(conn.recv())
            except (EOFError, OSError):
                if not self._stopping:
                    code = self._process.exitcode if self._process is not None else None
                    self._set_state(DISCONNECTED, 'the serial link process ended (exit code '
                                    f'{code}; its traceback, if any, is on stderr)')
                self._started.set()  # start() must not wait for a child that has gone
                return
            self._wake_at = None
            if self.on_tick is not None and self.state == CONNECTED:
                self._wake_at = self.on_tick(time.monotonic())

    def _dispatch(self, event: tuple) -> None:
        kind = event[0]
        if kind == 'message':
            _, message, t = event
            self.last_rx = max(self.last_rx, t)
            if isinstance(message, p.Hello):
                self.hello = message
            if self.on_message is not None:
                self.on_message(message, t)
        elif kind == 'state':
            self._set_state(*self._take(event[1]))
        elif kind == 'stats':
            _, _, _, _, _, self.stats, self.last_exception, self.last_traceback = event[1]
        elif kind == 'started':
            self._set_state(*self._take(event[1]))
            self._started.set()
        elif kind == 'stopped':
            self._take(event[1])
