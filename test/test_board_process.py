"""
The simulated board and the true arm in a process of their own (sim/board_process.py).

Truth: with no command the board vents, so the true arm hangs under its dead load at zero
pressure -- the model's own tip there (the profile has no ``truth`` section); a profile whose
``truth`` section moves the base moves that tip by exactly the offset. A board that cannot
start (its pty's directory does not exist) is an error at ``start()``, not a silent child.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from softarm_ros.models.discretized import arm_operating_point, PlanarArm
from softarm_ros.profile import load_profile, section
from softarm_ros.sim.board_process import BoardProcess

pytestmark = [pytest.mark.hardware]


def _rest_tip(profile) -> np.ndarray:
    arm = section(profile, 'arm')
    shape = PlanarArm.from_dict(arm).solve([0.0, 0.0], tip_force=arm_operating_point(arm)[0])
    return np.asarray(shape.tip[:2], dtype=float)


def _tips_after(board: BoardProcess, count: int, timeout: float = 20.0) -> list:
    deadline = time.monotonic() + timeout
    while len(board.tips()) < count and time.monotonic() < deadline:
        time.sleep(0.05)
    return board.tips()


@pytest.mark.parametrize('offset', [(0.0, 0.0), (0.001, -0.002)], ids=['model', 'offset'])
def test_vented_board_leaves_the_true_arm_at_its_rest_tip(tmp_path, offset):
    profile = load_profile('two_segment_arm')
    if any(offset):
        profile['truth'] = {'base_offset': list(offset)}
    board = BoardProcess(profile, str(tmp_path / 'tty'), seed=1).start()
    try:
        assert (tmp_path / 'tty').exists()  # the pty the host opens
        tips = _tips_after(board, 20)
        assert len(tips) >= 20
        t = np.array([s[0] for s in tips])
        assert np.all(np.diff(t) > 0) and abs(t[-1] - time.monotonic()) < 5.0  # monotonic clock
        last = np.array(tips[-1][1:3])
        np.testing.assert_allclose(last, _rest_tip(profile) + np.array(offset), atol=1e-6)
    finally:
        board.stop()
    assert board.rx_errors == 0 and board.applied == []  # nobody spoke to it


def test_a_board_that_cannot_start_is_an_error(tmp_path):
    started = time.monotonic()
    with pytest.raises(RuntimeError, match='did not start'):
        BoardProcess(load_profile('two_segment_arm'), str(tmp_path / 'missing' / 'tty')).start()
    assert time.monotonic() - started < 30.0  # the child's exit ends the wait
