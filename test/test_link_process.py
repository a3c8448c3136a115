"""
A serial link in a process of its own feeds the board's watchdog while the ROS process is held.

rclpy keeps the interpreter lock through ``rcl_publish``, and Fast DDS can hold a publish for
~0.35 s while a new participant is discovered (docs/architecture.md, "A new participant"). The
test holds this process's interpreter lock itself, in one C call (the ``re`` engine does not let
go of it), while the bridge in this process drives the valves of a simulated board in a process
of its own:

* a 0.35 s hold (the stall measured) with the link in a child (``link_process``, the default):
  no watchdog vent;
* the same hold with the link on a thread of this process: the board vents on its watchdog
  (200 ms), which is what the child is for;
* a 0.8 s hold, longer than ``executor_lease`` (0.5 s): the child stops its heartbeats and the
  board vents on its watchdog, so a stuck host still lets the arm deflate; afterwards control
  resumes.
"""

import math
import re
import subprocess
import sys
import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from ros_harness import Spinner
from softarm_ros.hardware.link_process import LinkProcess
from softarm_ros.hardware.transport import CONNECTED
from softarm_ros.nodes.serial_bridge_node import autostart, SerialBridgeNode
from softarm_ros.profile import load_profile
from softarm_ros.sim.board_process import BoardProcess
from test_serial_bridge import Probe, unique_namespace, wait_until

pytestmark = [pytest.mark.ros, pytest.mark.hardware, pytest.mark.solo]

STALL = 0.35  # s: the longest publish stall measured (docs/architecture.md)
UNDER_LEASE = 0.45  # s: the longest hold that must not vent (executor_lease 0.5 s, renewed
# every 20 ms)
BEYOND_LEASE = 0.8  # s: longer than executor_lease (0.5 s)
SETTLE = 1.0  # s of streaming before a hold (the probe and bridge have matched long before)


@pytest.fixture(scope='module')
def ros():
    rclpy.init()
    yield
    rclpy.try_shutdown()


_BACKTRACK = re.compile(r'a*a*a*c')  # on 'a' * n: ~n³ steps in one call; never matches


def hold_interpreter_lock(seconds: float, at_most: float = math.inf, tries: int = 8) -> float:
    """
    Keep the interpreter lock for ``seconds`` to ``at_most`` in one C call; return how long [s].

    The input's length comes from a short call (30–60 ms) timed first and the n³ growth, aiming
    5 % over ``seconds`` (or between ``seconds`` and ``at_most``). Each long call follows a pause
    that lets the host renew its lease. A call that came out shorter or longer (the machine's
    load changes its speed: the same input took 0.12–0.45 s on the idle machine) is not
    counted: the length is scaled by the miss and tried again.
    """
    n = 200
    while (short := _timed_match(n)) < 0.03:
        n = math.ceil(n * 1.26)  # each step at most twice as long: no long hold here
    aim = 1.05 * seconds if math.isinf(at_most) else (seconds + at_most) / 2.0
    n = math.ceil(n * (aim / short) ** (1.0 / 3.0))
    for _ in range(tries):
        time.sleep(SETTLE)  # the host renews its lease: the hold starts with a fresh one
        held = _timed_match(n)
        if seconds <= held <= at_most:
            return held
        n = max(1, math.ceil(n * (aim / held) ** (1.0 / 3.0)))
    raise AssertionError(f'no hold of {seconds}-{at_most} s in {tries} tries (the last {held:.3f}'
                         ' s): the machine is too busy for this test')


def _timed_match(n: int) -> float:
    start = time.monotonic()
    _BACKTRACK.match('a' * n)
    return time.monotonic() - start


class BridgeOnBoard:
    """serial_bridge_node in this process, on a simulated board in a process of its own."""

    def __init__(self, tmp_path, link_process: bool) -> None:
        profile = load_profile('two_segment_arm')
        link = str(tmp_path / 'tty')
        self.board = BoardProcess(profile, link, seed=5, truth_period=None).start()
        namespace = unique_namespace()
        self.bridge = SerialBridgeNode(namespace=namespace, parameter_overrides=[
            Parameter('port', value=link), Parameter('link_process', value=link_process)])
        self.probe = Probe(namespace)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.bridge)
        self.executor.add_node(self.probe.node)
        self.spinner = Spinner(self.executor)
        assert autostart(self.bridge)
        self.probe.stream([(0.3, 0.3, 0.3, 0.3)])
        assert wait_until(self.driving, 10.0), 'the bridge never drove the valves'

    def driving(self) -> bool:
        duties = [e for e in list(self.board.events) if e['event'] == 'duties']
        return bool(duties) and max(duties[-1]['duties']) > 0.05

    def vents_since(self, t: float) -> list[dict]:
        return [e for _, e in self.board.watchdog_vents() if e['mono'] >= t]

    def close(self) -> None:
        self.probe.stop_stream()
        self.bridge.close()
        self.spinner.stop()
        self.bridge.destroy_node()
        self.probe.node.destroy_node()
        self.board.stop()


def held_then_vents(rig: BridgeOnBoard, seconds: float,
                    at_most: float = math.inf) -> tuple[float, float, list]:
    """
    Hold the lock for ``seconds`` (to ``at_most``) while the valves are open.

    Return (the hold's end [s, monotonic], how long it lasted [s], the board's watchdog vents
    since the hold began).
    """
    held = hold_interpreter_lock(seconds, at_most)
    end = time.monotonic()
    time.sleep(0.3)  # the board's events of the hold reach us
    return end, held, rig.vents_since(end - held)


def test_a_held_interpreter_does_not_vent_the_board_with_the_link_in_a_process(ros, tmp_path):
    rig = BridgeOnBoard(tmp_path, link_process=True)
    try:
        holds = []
        for _ in range(3):
            _, held, vents = held_then_vents(rig, STALL, UNDER_LEASE)
            holds.append(held)
            assert not vents, (held, vents)
            assert rig.bridge._transport.state == CONNECTED
            assert wait_until(rig.driving, 2.0)
        print(f'\nlink process: interpreter held {", ".join(f"{h * 1e3:.0f}" for h in holds)} '
              'ms, no watchdog vent')
    finally:
        rig.close()


def test_a_held_interpreter_vents_the_board_with_the_link_on_a_thread(ros, tmp_path):
    rig = BridgeOnBoard(tmp_path, link_process=False)
    try:
        _, held, vents = held_then_vents(rig, STALL)
        assert vents, f'held {held:.3f} s with the link on a thread and the board did not vent'
        print(f'\nlink thread: interpreter held {held * 1e3:.0f} ms, the board vented on its '
              f'watchdog {vents[0]["since_last_frame"] * 1e3:.0f} ms after the last frame')
    finally:
        rig.close()


def test_a_host_held_past_its_lease_lets_the_board_vent_then_control_resumes(ros, tmp_path):
    rig = BridgeOnBoard(tmp_path, link_process=True)
    try:
        end, held, vents = held_then_vents(rig, BEYOND_LEASE)
        assert held >= BEYOND_LEASE
        assert vents, f'held {held:.3f} s, past the 0.5 s lease, and the board did not vent'
        lease = rig.bridge.get_parameter('executor_lease').value
        # the child stopped at the lease, not before (the hold began at end - held)
        assert vents[0]['mono'] >= end - held + lease, (vents[0]['mono'] - (end - held), lease)
        assert wait_until(rig.driving, 5.0), 'control did not resume after the hold'
    finally:
        rig.close()


def test_a_program_that_ends_without_stopping_its_link_vents_the_board_and_exits(tmp_path):
    """
    The owner of a link ends without :meth:`LinkProcess.stop`.

    Python's exit terminates daemonic children (SIGTERM) and then joins them: the child vents
    the board on SIGTERM and ends, so the program neither hangs nor leaves the valves open.
    """
    link = str(tmp_path / 'tty')
    board = BoardProcess(load_profile('two_segment_arm'), link, seed=6, truth_period=None).start()
    program = (
        'import time\n'
        'from softarm_ros.hardware import protocol as p\n'
        'from softarm_ros.hardware.link_process import LinkProcess\n'
        "if __name__ == '__main__':\n"
        f'    link = LinkProcess({link!r}).start()\n'
        '    assert link.wait_connected(10.0), link.detail\n'
        '    link.send(p.ValveCommand(duties=(0.3, 0.3, 0.3, 0.3)))\n'
        '    time.sleep(0.5)\n')
    script = tmp_path / 'owner.py'
    script.write_text(program)
    try:
        started = time.monotonic()
        result = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                                timeout=60)
        took = time.monotonic() - started
        assert result.returncode == 0, result.stderr
        assert wait_until(lambda: any(e['event'] == 'vent' for e in list(board.events)), 2.0)
        events = list(board.events)
        opened = [i for i, e in enumerate(events)
                  if e['event'] == 'duties' and max(e['duties']) > 0.05]
        vents = [i for i, e in enumerate(events) if e['event'] == 'vent']
        assert opened and vents and vents[-1] > opened[0], events[-6:]
        assert events[vents[-1]]['reason'] == 'host', events[-6:]  # the child's, not the watchdog
        print(f'\nowner ended without stop(): exited after {took:.1f} s, the board vented')
    finally:
        board.stop()


def test_a_link_process_that_dies_at_start_is_reported_at_once(tmp_path):
    """A child that cannot start (here: an option SerialTransport does not take) ends its link."""
    link = LinkProcess(str(tmp_path / 'tty'), no_such_option=1)
    started = time.monotonic()
    try:
        link.start()
        assert time.monotonic() - started < 5.0, 'start() waited for a child that had gone'
        assert not link.wait_connected(0.5)
        assert 'link process ended' in link.detail, link.detail
    finally:
        link.stop()
