"""
Serial transport to the valve board: pyserial, one I/O thread, handshake and reconnect.

:class:`SerialTransport` owns the port. Its I/O thread opens the device (``exclusive=True``, so
a second process cannot open it while we hold it), sends HELLO requests until the board
answers instead of sleeping through the reset that opening an Arduino's port causes, checks
the protocol version, then reads frames and hands each message to ``on_message``. When the
device disappears (read or write fails, the path vanishes) it closes the port and retries
with exponential backoff, re-finding the device each time by USB serial number (if given) or by
its path, which may be a ``/dev/serial/by-id/...`` or any other symlink.

Writes (:meth:`send`) come from any thread and never block longer than ``write_timeout``.
Link statistics: frames, decoder errors by reason, board sequence gaps, round-trip times of
host frames (time from sending a frame to the first sensor report that acknowledges it).
No ROS here; the serial bridge node wraps it.

The I/O thread is supervised: an exception anywhere in its loop (decoding, accounting, the
``on_message``/``on_state`` callbacks) does not end it. It is counted
(``LinkStats.io_exceptions``) and recorded (:attr:`SerialTransport.last_exception`), the board
is told to vent while the port still works, the port is closed, the state goes to
DISCONNECTED with the reason, and the thread reconnects after the backoff. :attr:`connected`
is False whenever the I/O thread is not running.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
import math
import os
import select
import threading
import time
import traceback
from typing import Callable

import serial
from serial.tools import list_ports
from softarm_ros.hardware import protocol as p

DISCONNECTED = 'disconnected'
HANDSHAKE = 'handshake'
CONNECTED = 'connected'
INCOMPATIBLE = 'incompatible'
STOPPED = 'stopped'

SEQ_MODULUS = 256  # host sequence numbers; one send-time slot each
ACK_MAX_AGE = 1.0  # s: an acknowledgement of an older frame is not a round trip
STABLE_LINK = 1.0  # s connected before the reconnect backoff starts again from its minimum
READ_CHUNK = 4096  # bytes per read of the port


@dataclass
class LinkStats:
    """Counters of one transport (monotonic over reconnects)."""

    frames_rx: int = 0
    frames_tx: int = 0
    decode_errors: int = 0  # frames dropped by the host decoder (CRC, COBS, length, ...)
    error_counts: dict = field(default_factory=lambda: dict.fromkeys(p.ERROR_REASONS, 0))
    seq_gaps: int = 0  # board frames missed, from sequence numbers
    board_rx_errors: int = 0  # host frames the board dropped (from its reports, unwrapped)
    board_rx_gaps: int = 0
    reconnects: int = 0
    write_failures: int = 0
    io_exceptions: int = 0  # exceptions the I/O thread's supervisor caught (then reconnected)
    events_dropped: int = 0  # link process only: events the ROS side did not take in time
    rtt: deque = field(default_factory=lambda: deque(maxlen=1000))  # s


def find_device(port: str, serial_number: str = '') -> str | None:
    """
    Return the device path to open: the port whose USB serial number matches, else ``port``.

    Returns None when a serial number is configured and no port has it, or when ``port`` does
    not exist (a dangling symlink counts as missing).
    """
    if serial_number:
        for info in list_ports.comports():
            if info.serial_number == serial_number:
                return info.device
        return None
    return port if os.path.exists(port) else None


def wait_for_connection(link, stopped: threading.Event, timeout: float) -> bool:
    """
    Block up to ``timeout`` [s] until ``link.connected``, or until ``stopped`` is set.

    The wait of :meth:`SerialTransport.wait_connected` and of the link process's twin
    (:class:`softarm_ros.hardware.link_process.LinkProcess`). Returns ``link.connected``.
    """
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not stopped.is_set():
        if link.connected:
            return True
        time.sleep(0.005)
    return link.connected


class SerialTransport:
    """
    Framed link to the board over pyserial, with a reader thread and reconnect.

    Parameters
    ----------
    port : str
        Device path or symlink (``/dev/ttyACM0``, ``/dev/serial/by-id/...``, a sim's link).
    baud : int
        Bit rate [bit/s].
    serial_number : str
        If not empty, find the device by its USB serial number instead of ``port``.
    on_message : callable(message, t_monotonic)
        Called from the I/O thread for every valid board message.
    on_state : callable(state, detail)
        Called from the I/O thread when the link state changes.
    on_tick : callable(t_monotonic) -> float or None
        Called from the I/O thread after every pass while connected; returns the monotonic
        time [s] by which it wants to be called again (None: no wish), which shortens the
        next wait for data. A timer on the I/O thread, for work that follows the data.
    read_timeout, write_timeout : float
        pyserial timeouts [s].
    handshake_timeout : float
        Time [s] to wait for HELLO after opening before trying again (an Arduino's bootloader
        takes about 1–2 s after the reset that opening the port causes).
    hello_interval : float
        Period [s] of HELLO requests during the handshake.
    backoff : (float, float)
        First and largest wait [s] between reconnect attempts (doubling in between).
    silence_timeout : float
        A connected board that sends no valid frame for this long [s] (it reports every
        10 ms) is treated as gone: the port is closed and opened again, with a new handshake.

    """

    def __init__(self, port: str, baud: int = 115200, serial_number: str = '',
                 on_message: Callable | None = None, on_state: Callable | None = None,
                 on_tick: Callable | None = None,
                 read_timeout: float = 0.02, write_timeout: float = 0.1,
                 handshake_timeout: float = 3.0, hello_interval: float = 0.25,
                 backoff: tuple[float, float] = (0.1, 1.0),
                 silence_timeout: float = 2.0) -> None:
        self.port = port
        self.baud = int(baud)
        self.serial_number = serial_number
        self.on_message = on_message
        self.on_state = on_state
        self.on_tick = on_tick
        self._wake_at: float | None = None  # on_tick's wish
        self.read_timeout = read_timeout
        self.write_timeout = write_timeout
        self.handshake_timeout = handshake_timeout
        self.hello_interval = hello_interval
        self.backoff = backoff
        self.silence_timeout = silence_timeout
        self.stats = LinkStats()
        self.state = DISCONNECTED
        self.detail = 'not started'
        self.hello: p.Hello | None = None
        self.device: str | None = None
        self.last_rx = 0.0  # monotonic time of the last valid board frame
        self._serial: serial.Serial | None = None
        self._decoder = p.FrameDecoder()
        self._write_lock = threading.Lock()
        self._stop = threading.Event()
        self._broken = threading.Event()
        self._thread: threading.Thread | None = None
        self._tx_seq = 0
        # monotonic send time per host seq (NaN: acknowledged or never sent); fixed size, so
        # frames the board never acknowledges cannot make it grow
        self._sent = [math.nan] * SEQ_MODULUS
        self._sent_lock = threading.Lock()
        self.last_exception = ''  # the latest exception the I/O supervisor caught, one line
        self.last_traceback = ''  # ... and its traceback
        self._wait = backoff[0]  # current reconnect backoff [s]
        self._first_open = True
        self._opened = 0.0  # monotonic time the port was opened
        self._connected_since = 0.0
        self._last_request = -1.0  # monotonic time of the last HELLO request
        self._board_seq: int | None = None
        self._board_errors_seen: int | None = None
        self._board_gaps_seen: int | None = None

    # --- control -------------------------------------------------------------------------------

    def start(self) -> 'SerialTransport':
        """Start the I/O thread (it connects, handshakes and reconnects on its own)."""
        if self._thread is None:
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name='serial-io', daemon=True)
            self._thread.start()
        return self

    def stop(self, timeout: float = 2.0) -> None:
        """Stop the I/O thread and close the port."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None
        self._close()
        self._set_state(STOPPED, 'stopped')

    @property
    def connected(self) -> bool:
        """
        Return True after a valid HELLO of the right protocol version, until the link breaks.

        Never while the I/O thread is not running.
        """
        thread = self._thread
        return self.state == CONNECTED and thread is not None and thread.is_alive()

    def pending_acks(self, now: float | None = None) -> int:
        """Host frames younger than ``ACK_MAX_AGE`` not yet acknowledged (at most 256)."""
        now = time.monotonic() if now is None else now
        with self._sent_lock:
            return sum(1 for t in self._sent if now - t <= ACK_MAX_AGE)

    def wait_connected(self, timeout: float) -> bool:
        """Block up to ``timeout`` [s] for the handshake; True if connected."""
        return wait_for_connection(self, self._stop, timeout)

    def send(self, message) -> bool:
        """Send one message with the next sequence number; False if not sent (no link)."""
        with self._write_lock:
            ser = self._serial
            if ser is None:
                return False
            seq = self._tx_seq
            wire = p.encode(message, seq=seq)
            try:
                ser.write(wire)
            except (serial.SerialException, OSError, TypeError, AttributeError) as exc:
                self.stats.write_failures += 1
                self.detail = f'write failed: {exc}'
                self._broken.set()
                return False
            self._tx_seq = (seq + 1) % SEQ_MODULUS
            with self._sent_lock:
                self._sent[seq] = time.monotonic()
            self.stats.frames_tx += 1
            return True

    # --- I/O thread ----------------------------------------------------------------------------

    def _set_state(self, state: str, detail: str) -> None:
        changed = state != self.state
        self.state, self.detail = state, detail
        if changed and self.on_state is not None:
            self.on_state(state, detail)

    def _close(self) -> None:
        with self._write_lock:
            ser, self._serial = self._serial, None
        if ser is not None:
            try:
                ser.close()
            except (serial.SerialException, OSError):
                pass

    def _open(self) -> bool:
        device = find_device(self.port, self.serial_number)
        if device is None:
            what = f'serial number {self.serial_number}' if self.serial_number else self.port
            self._set_state(DISCONNECTED, f'device not found: {what}')
            return False
        try:
            ser = serial.Serial(device, self.baud, timeout=self.read_timeout,
                                write_timeout=self.write_timeout, exclusive=True)
            ser.reset_input_buffer()
        except (serial.SerialException, OSError, ValueError) as exc:
            self._set_state(DISCONNECTED, f'cannot open {device}: {exc}')
            return False
        self.device = device
        self._decoder.reset()
        self._board_seq = None
        self._broken.clear()
        with self._write_lock:
            self._serial = ser
            with self._sent_lock:
                self._sent[:] = [math.nan] * SEQ_MODULUS
            self._tx_seq = 1  # a board's ack_seq is 0 until its first host frame
        self._set_state(HANDSHAKE, f'opened {device}, waiting for HELLO')
        return True

    def _run(self) -> None:
        """Run the I/O thread: :meth:`_step` until stopped, every exception supervised."""
        try:
            while not self._stop.is_set():
                try:
                    self._step()
                except Exception as exc:  # noqa: BLE001 - counted, vented, reconnected
                    self._recover(exc)
        finally:
            if not self._stop.is_set():  # only a BaseException ends the loop this way
                self.state, self.detail = DISCONNECTED, 'I/O thread ended'

    def _backoff(self) -> None:
        """Wait the current backoff (or until stopped), then double it up to the largest."""
        self._stop.wait(self._wait)
        self._wait = min(self._wait * 2.0, self.backoff[1])

    def _connect(self) -> bool:
        """Open the port (counting a reconnect after the first attempt); False if not."""
        if not self._first_open:
            self.stats.reconnects += 1
        self._first_open = False
        if not self._open():
            self._backoff()
            return False
        self._opened = time.monotonic()
        self._last_request = -1.0
        return True

    def _drop_link(self, detail: str) -> None:
        self._close()
        self._set_state(DISCONNECTED, detail)

    def _step(self) -> None:
        """One pass of the I/O loop: (re)open, read and dispatch, handshake, silence."""
        if self._serial is None and not self._connect():
            return
        wait = self.read_timeout
        if self._wake_at is not None:
            wait = min(wait, max(0.0, self._wake_at - time.monotonic()))
        try:
            data = self._read_available(self._serial, wait)
        except (serial.SerialException, OSError, TypeError, AttributeError, ValueError) as exc:
            self._drop_link(f'link lost: {exc}')
            return
        now = time.monotonic()
        if data:
            self._receive(data, now)
        self._wake_at = None
        if self.on_tick is not None and self.state == CONNECTED:
            self._wake_at = self.on_tick(time.monotonic())
        if self._broken.is_set():
            self._drop_link(self.detail)
        elif self.state == HANDSHAKE:
            self._handshake(now)
        elif self.state == INCOMPATIBLE:
            self._close()
            self._stop.wait(self.backoff[1])
        elif now - self.last_rx > self.silence_timeout:
            self._drop_link(f'board silent for {now - self.last_rx:.1f} s')
        elif now - self._connected_since >= STABLE_LINK:
            self._wait = self.backoff[0]

    def _read_available(self, ser: serial.Serial, wait: float) -> bytes:
        """
        Every byte the port holds, waiting up to ``wait`` [s] for the first.

        One select and one read of the descriptor per wake-up: pyserial's ``read`` costs
        several times that in Python per call, and a frame arriving in pieces cost a call each.
        """
        fd = ser.fileno()
        ready, _, _ = select.select([fd], [], [], wait)
        if not ready:
            return b''
        data = os.read(fd, READ_CHUNK)
        if not data:  # readable but empty: the other side hung up
            raise serial.SerialException('device disconnected (readable, no data)')
        return data

    def _handshake(self, now: float) -> None:
        """Ask for HELLO every ``hello_interval``; give up after ``handshake_timeout``."""
        if now - self._opened > self.handshake_timeout:
            self._drop_link('no HELLO from the board')
            self._backoff()
        elif now - self._last_request >= self.hello_interval:
            self._last_request = now
            self.send(p.HelloRequest())

    def _recover(self, exc: Exception) -> None:
        """
        Recover from an exception that escaped the I/O loop.

        An exception escaped the I/O loop: record it, vent, close, reconnect after backoff.

        Never raises: a failure while recovering (e.g. in the ``on_state`` callback) is
        recorded too, and the port is closed regardless.
        """
        self.stats.io_exceptions += 1
        frame = traceback.extract_tb(exc.__traceback__)[-1] if exc.__traceback__ else None
        where = f' at {os.path.basename(frame.filename)}:{frame.lineno} in {frame.name}' \
            if frame else ''
        self.last_exception = f'{type(exc).__name__}: {exc}{where}'
        self.last_traceback = ''.join(traceback.format_exception(type(exc), exc,
                                                                 exc.__traceback__))
        try:
            vented = self._serial is not None and self.send(p.Vent())
            self._drop_link(f'I/O thread error ({"vented" if vented else "could not vent"}'
                            f', reconnecting): {self.last_exception}')
        except Exception as again:  # noqa: BLE001 - the supervisor itself must not die
            self._close()
            self.state = DISCONNECTED
            self.detail = f'I/O thread error, reconnecting: {self.last_exception}; ' \
                          f'then {type(again).__name__}: {again}'
        self._backoff()

    def _receive(self, data: bytes, now: float) -> None:
        before = self._decoder.errors
        messages = self._decoder.feed(data)
        stats = self.stats
        stats.decode_errors += self._decoder.errors - before
        stats.error_counts = dict(self._decoder.error_counts)
        for message in messages:
            stats.frames_rx += 1
            self.last_rx = now
            if isinstance(message, p.Hello):
                self._board_seq = message.seq  # the board may have rebooted: seq restarts
                self._board_errors_seen = self._board_gaps_seen = None
                self.hello = message
                if message.protocol_version != p.PROTOCOL_VERSION:
                    self._set_state(INCOMPATIBLE, f'board speaks protocol '
                                    f'{message.protocol_version}, host {p.PROTOCOL_VERSION}')
                elif self.state != CONNECTED:
                    self._connected_since = now
                    self._set_state(CONNECTED, f'{message.name} on {self.device}')
            else:
                stats.seq_gaps += p.seq_gap(self._board_seq, message.seq)
                self._board_seq = message.seq
            if isinstance(message, p.SensorReport):
                self._account_report(message, now)
            if self.on_message is not None and self.state == CONNECTED:
                self.on_message(message, now)

    def _account_report(self, report: p.SensorReport, now: float) -> None:
        with self._sent_lock:
            sent = self._sent[report.ack_seq]
            self._sent[report.ack_seq] = math.nan
        if now - sent <= ACK_MAX_AGE:  # False for NaN: acknowledged before, or never sent
            self.stats.rtt.append(now - sent)
        # the board's 16-bit counters wrap; accumulate their increments
        if self._board_errors_seen is not None:
            self.stats.board_rx_errors += (report.rx_errors - self._board_errors_seen) & 0xFFFF
            self.stats.board_rx_gaps += (report.rx_gaps - self._board_gaps_seen) & 0xFFFF
        self._board_errors_seen, self._board_gaps_seen = report.rx_errors, report.rx_gaps
