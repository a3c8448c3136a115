"""
The simulated board and the arm's true tip from its chamber pressures, in a process of their own.

:class:`~softarm_ros.sim.board_process.BoardProcess` runs the board and the true arm (the
profile's ``truth`` section applied; the model without one) in a child process, so neither
shares this test process's interpreter lock with its recorders. Every ``period`` s the mean
chamber pressure since the last sample (the board's pressure integral, so no PWM aliasing)
drives the arm mechanics' first-order lag and quasi-static shape. Shared by the tests that run
the stack on the simulated board over a pty.
"""

from __future__ import annotations

import numpy as np
from softarm_ros.sim.board_process import BoardProcess


class BoardTruth:
    """The simulated board on ``link`` (a pty) and the true tip, until :meth:`close`."""

    def __init__(self, profile, link: str, seed: int = 0, period: float = 1.0 / 30.0) -> None:
        self.process = BoardProcess(profile, link, seed=seed, truth_period=period).start()

    @property
    def events(self) -> list[dict]:
        """Return the board's events so far (a copy)."""
        return list(self.process.events)

    def snapshot(self) -> list[tuple[float, float, float]]:
        """(monotonic time [s], x [m], y [m]) of the true tip so far."""
        return [(t, x, y) for t, x, y, _ in self.process.tips()]

    def watchdog_vents(self) -> list[tuple[float, dict]]:
        """(monotonic time [s], event) of every watchdog vent of the board."""
        return self.process.watchdog_vents()

    def error_at_end(self, goal, start: float, end: float) -> float:
        """Largest distance [m] of the tip to ``goal`` over the last 0.5 s of [start, end]."""
        window = [(x, y) for t, x, y in self.snapshot() if end - 0.5 <= t <= end and t >= start]
        if not window:
            return float('inf')
        return float(max(np.hypot(x - goal[0], y - goal[1]) for x, y in window))

    def close(self) -> None:
        self.process.stop()
