"""
A stack split over two hosts: the valve board's PC and a workstation, joined by one link.

The test makes two network namespaces of its own joined by a veth pair with addresses of its
own: ``hw`` runs ``softarm bringup two_segment_arm --port LINK --nodes hardware,control`` (the
serial bridge and the pressure controller) beside the simulated Arduino on a pty, ``ws`` runs
``--nodes ik,shape`` and sends the goals. DDS discovery inside the namespaces covers their
subnet (``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``) over UDP only (no shared-memory shortcut
between the two "hosts"); everything outside them, this test process included, keeps
``LOCALHOST``. The root namespace's interfaces are never touched, and the namespaces are
removed even when the test fails. Skipped where ``ip netns`` is not permitted.

Checks: the seven demo goals are reached (true tip within 1 mm) with the stack split across the
two namespaces; the link cut for 2 s (``ip link set ... down``) leaves the hardware side holding
its last setpoint with no watchdog vent from the board while the bridge lives; a goal sent
after the link returns is reached. Truth: the board's own chamber pressures through the arm
mechanics, as the demo computes it.

Machine condition: the 2-core test machine; goal windows of 5 s (the demo's goals settle in
under 1 s on one host).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time

from board_truth import BoardTruth
import numpy as np
import pytest
from softarm_ros.bench._netns import NetnsRefused, TwoHosts
from softarm_ros.bench._stack import interrupt
from softarm_ros.demos.arm_model import demo_targets
from softarm_ros.models.discretized import arm_operating_point, PlanarArm
from softarm_ros.profile import load_profile, section

pytestmark = [pytest.mark.ros, pytest.mark.hardware, pytest.mark.slow]

PROFILE = 'two_segment_arm'
HOLD = 5.0  # s each goal is held
REACHED = 1e-3  # m
CUT = 2.0  # s the link is down
# s between the sender seeing the hardware side's subscriber and its first goal: the IK node's
# own participant may match that subscriber later than the sender sees it (CI, 2026-12-18:
# the first goal's setpoint was lost once, the six after it reached).
SETTLE = 3.0
STARTUP_TIMEOUT = 90.0  # s


def _open_hosts() -> TwoHosts:
    try:
        return TwoHosts().open()
    except NetnsRefused as exc:
        pytest.skip(str(exc))


def _finish(proc: subprocess.Popen) -> tuple[int, str]:
    rc, _, err = interrupt(proc)  # SIGINT, kill after 30 s
    return rc, err


def _goal_windows(report: dict):
    return [(goal, sent, sent + report['hold'])
            for goal, sent in zip(report['goals'], report['sent'], strict=True)]


@pytest.mark.timeout(420)
@pytest.mark.skipif(shutil.which('ip') is None, reason='iproute2 (ip) is not installed')
def test_split_stack_reaches_goals_and_survives_a_link_cut(tmp_path):
    profile = load_profile(PROFILE)
    arm_section = section(profile, 'arm')
    goals = demo_targets(PlanarArm.from_dict(arm_section), arm_operating_point(arm_section)[0])
    hosts = _open_hosts()
    link = str(tmp_path / 'ttySOFTARM')
    truth = board = BoardTruth(profile, link)
    python = sys.executable
    procs = []
    try:
        hardware = hosts.run(hosts.hw, python, '-m', 'softarm_ros.cli', 'bringup', PROFILE,
                             '--port', link, '--nodes', 'hardware,control')
        workstation = hosts.run(hosts.ws, python, '-m', 'softarm_ros.cli', 'bringup', PROFILE,
                                '--sim', '--nodes', 'ik,shape')
        procs += [hardware, workstation]
        goal_args = [arg for g in goals for arg in ('--goal', str(g[0]), str(g[1]))]
        sender = hosts.run(hosts.ws, python, '-m', 'softarm_ros.bench._load', 'goals',
                           '--hold', str(HOLD), '--ready', 'pressure_setpoint',
                           '--settle', str(SETTLE), *goal_args)
        out, err = sender.communicate(timeout=STARTUP_TIMEOUT + HOLD * len(goals) + 60)
        assert sender.returncode == 0, err
        report = json.loads(out.strip().splitlines()[-1])
        errors = [truth.error_at_end(goal, start, end) for goal, start, end in
                  _goal_windows(report)]
        print(f'\nsplit stack: true-tip errors {np.round(np.array(errors) * 1e3, 3)} mm')
        assert max(errors) <= REACHED, errors

        # Cut the link for 2 s: the hardware side holds its last setpoint; the bridge lives, so
        # the board hears its heartbeats and never vents on its watchdog.
        held = goals[-1]
        hosts.link(False)
        cut_start = time.monotonic()
        time.sleep(CUT)
        hosts.link(True)
        cut_end = time.monotonic()
        held_error = truth.error_at_end(held, cut_start, cut_end)
        assert held_error <= REACHED, f'the arm left its goal during the cut: {held_error} m'
        vents = [e for e in board.events
                 if e['event'] == 'vent' and e.get('reason') == 'watchdog']
        assert not vents, [(e, round(e['mono'] - cut_start, 3)) for e in vents]

        # After the link returns, goals work again.
        again = goals[0]
        sender = hosts.run(hosts.ws, python, '-m', 'softarm_ros.bench._load', 'goals',
                           '--hold', str(HOLD), '--goal', str(again[0]), str(again[1]))
        out, err = sender.communicate(timeout=STARTUP_TIMEOUT + HOLD + 60)
        assert sender.returncode == 0, err
        report = json.loads(out.strip().splitlines()[-1])
        (_, start, end), = _goal_windows(report)
        after = truth.error_at_end(again, start, end)
        print(f'after the link cut: true-tip error {after * 1e3:.3f} mm')
        assert after <= REACHED, after
    finally:
        results = [_finish(proc) for proc in procs]
        truth.close()
        hosts.close()
    for rc, text in results:
        assert rc == 0 and 'Traceback' not in text, text
