"""SerialTransport against a scripted board on a real pty: handshake without sleeping through
the bootloader, re-finding the device, silence, exclusive open. Every wait has a timeout."""

import os
import select
import time
import tty

import pytest
import serial

from softarm_ros.hardware import protocol as p
from softarm_ros.hardware.transport import (CONNECTED, DISCONNECTED, HANDSHAKE,
                                            SerialTransport, find_device)

pytestmark = pytest.mark.hardware

HELLO = p.Hello(firmware_version=(1, 0, 0), n_valves=4, n_sensors=4, n_encoders=1,
                name='scripted')


class ScriptedBoard:
    """The board side of a pty, driven by the test byte by byte."""

    def __init__(self, link):
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.link = link
        os.symlink(os.ttyname(self.slave), link)
        self.decoder = p.FrameDecoder()
        self.seq = 0

    def read(self, timeout):
        """Host messages arriving within ``timeout`` [s], with their arrival times."""
        out = []
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            ready, _, _ = select.select([self.master], [], [], 0.005)
            if ready:
                now = time.monotonic()
                out += [(now, m) for m in self.decoder.feed(os.read(self.master, 4096))]
        return out

    def send(self, message):
        os.write(self.master, p.encode(message, seq=self.seq))
        self.seq = (self.seq + 1) % 256

    def close(self):
        if os.path.islink(self.link):
            os.unlink(self.link)
        os.close(self.master)
        os.close(self.slave)


def wait_until(predicate, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.005)
    return bool(predicate())


def test_handshake_polls_through_a_slow_boot(tmp_path):
    """A board that boots 1.5 s after the port opens (an Arduino bootloader): the host asks
    for HELLO right away and every 250 ms, and is connected as soon as HELLO arrives."""
    board = ScriptedBoard(str(tmp_path / 'tty'))
    transport = SerialTransport(board.link, handshake_timeout=3.0).start()
    try:
        opened = time.monotonic()
        requests = [t for t, m in board.read(1.5) if isinstance(m, p.HelloRequest)]
        assert requests and requests[0] - opened < 0.2  # no sleep after opening
        assert 5 <= len(requests) <= 8  # every 250 ms
        assert transport.state == HANDSHAKE
        board.send(HELLO)
        sent = time.monotonic()
        assert wait_until(lambda: transport.connected, 1.0)
        assert time.monotonic() - sent < 0.2
        assert transport.hello == HELLO
        assert transport.send(p.Heartbeat())
        (_, heartbeat), = [(t, m) for t, m in board.read(0.3) if isinstance(m, p.Heartbeat)]
        assert heartbeat.seq >= 1
    finally:
        transport.stop()
        board.close()


def test_silent_board_is_reopened_and_missing_device_retried(tmp_path):
    board = ScriptedBoard(str(tmp_path / 'tty'))
    states = []
    transport = SerialTransport(board.link, silence_timeout=0.3, backoff=(0.05, 0.2),
                                on_state=lambda s, d: states.append((s, d))).start()
    try:
        board.read(0.1)
        board.send(HELLO)
        assert wait_until(lambda: transport.connected, 2.0)
        assert wait_until(lambda: transport.state != CONNECTED, 2.0)  # nothing after HELLO
        assert any('silent' in d for s, d in states if s == DISCONNECTED)
        assert wait_until(lambda: transport.state == HANDSHAKE, 2.0)  # opened again
        board.close()  # the device disappears
        assert wait_until(lambda: 'not found' in transport.detail, 2.0)
        board = ScriptedBoard(str(tmp_path / 'tty'))  # and comes back as another pts
        board.read(0.3)
        board.send(HELLO)
        assert wait_until(lambda: transport.connected, 3.0)
        assert transport.stats.reconnects >= 2
    finally:
        transport.stop()
        board.close()


def test_port_held_exclusively(tmp_path):
    board = ScriptedBoard(str(tmp_path / 'tty'))
    transport = SerialTransport(board.link).start()
    try:
        assert wait_until(lambda: transport.state == HANDSHAKE, 2.0)
        with pytest.raises(serial.SerialException, match='lock'):
            serial.Serial(board.link, 115200, exclusive=True)
    finally:
        transport.stop()
        board.close()


def test_find_device(tmp_path):
    assert find_device(str(tmp_path / 'missing')) is None
    assert find_device(str(tmp_path / 'missing'), serial_number='no-such-serial') is None
    link = tmp_path / 'dangling'
    link.symlink_to(tmp_path / 'nothing')
    assert find_device(str(link)) is None
