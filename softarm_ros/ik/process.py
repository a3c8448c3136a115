"""
A :class:`~softarm_ros.ik.goal.GoalSolver` in a process of its own.

Why a process: a tip solve is seconds of pure-Python and numpy work when the goal is hard
(scipy's least squares around the arm's forward model). In a thread of the node's process it
competes for the interpreter lock with everything else there -- in ``softarm bringup`` that is
the valve path (serial bridge, pressure controller, simulator). Measured on the 2-core machine
under a second test suite's load, a 1 kHz goal flood with the solver on a thread dropped the
simulated stack's pressure readings from 30 to 20 per second with a 970 ms gap; with the solver
in its own process the valve path keeps its rate (docs/benchmarks.md, "Valve path under load").

The child is started with the ``spawn`` method (never ``fork``: the parent runs DDS threads), does
not start rclpy, ignores SIGINT (a terminal's Ctrl-C reaches the whole process group; the parent
decides when the child stops) and exits when its pipe closes, so it never outlives its parent.
Each request carries a deadline; the parent waits that long plus :data:`GRACE` and, if no answer
comes (a child that hung or died), kills the child, starts a new one and reports the goal as
failed.
"""

from __future__ import annotations

from dataclasses import dataclass
import multiprocessing
import signal

from softarm_ros.ik.goal import GoalOutcome, GoalSolver
from softarm_ros.ik.scale_fit import fit_arm_scales, ScaleFit
from softarm_ros.thread_priority import set_priority

GRACE = 2.0  # s beyond a request's deadline before the child is taken for dead
# nice value of the solver process where permitted: above the machine's other work (the
# deadline is wall time, so a solver starved by a neighbour refuses reachable goals), below
# the valve path's threads (softarm_ros/thread_priority.py: -10), which must never wait for it.
SOLVER_NICE = -5
START_TIMEOUT = 60.0  # s for a new child to import numpy/scipy and answer (a loaded machine)
# s a scale fit may take (20 samples: 0.13 s idle on the 2-core machine) before the child is
# taken for dead
FIT_TIMEOUT = 5.0


class SolverDied(RuntimeError):
    """The solver process did not answer in time (or exited); it has been restarted."""


@dataclass(frozen=True)
class SolverSettings:
    """
    What a :class:`GoalSolver` is built with (see there); sent to the child.

    stiffness_scale, load_scale: the model's fitted scales (:meth:`GoalSolver.rescale
    <softarm_ros.ik.goal.GoalSolver.rescale>`; planar arm), 1 and 1: the profile's model.
    """

    tip_force: tuple[float, float]
    max_pressure: float
    tolerance: float
    ik_tolerance: float
    deadline: float | None
    stiffness_scale: float = 1.0
    load_scale: float = 1.0


def _serve(conn, arm, settings: SolverSettings) -> None:
    """
    Serve in the child until the pipe closes.

    Requests: ('solve', target, settings, best_effort, local, fresh) and ('fit', samples,
    tip_force, start) (:func:`~softarm_ros.ik.scale_fit.fit_arm_scales` on the profile's model).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    refused = set_priority(SOLVER_NICE)  # below a raised parent (-10), above a normal one
    # Warm up on a throw-away solver: the first solve's lazy imports happen here, not on a goal.
    warm_up = GoalSolver(arm, settings.tip_force, settings.max_pressure)
    warm_up.solve(warm_up.rest_target())
    solver = GoalSolver(arm, settings.tip_force, settings.max_pressure, settings.tolerance,
                        settings.ik_tolerance, settings.deadline)
    conn.send(('ready', refused))
    while True:
        try:
            request = conn.recv()
        except (EOFError, OSError):
            return
        if request is None:
            return
        try:
            if request[0] == 'fit':
                _, samples, tip_force, start = request
                conn.send(('outcome', fit_arm_scales(arm, tip_force, samples, start)))
                continue
            _, target, new, best_effort, local, fresh = request
            solver.tip_force, solver.tolerance = new.tip_force, new.tolerance
            solver.ik_tolerance, solver.deadline = new.ik_tolerance, new.deadline
            if (new.stiffness_scale, new.load_scale) != (solver.stiffness_scale,
                                                         solver.load_scale):
                solver.rescale(new.stiffness_scale, new.load_scale)
            conn.send(('outcome', solver.solve(target, best_effort=best_effort, local=local,
                                               fresh=fresh)))
        except Exception as exc:  # noqa: BLE001 - reported to the parent, the child lives on
            conn.send(('error', repr(exc)))


class SolverProcess:
    """
    Solves goals in a child process.

    :meth:`solve` blocks the calling thread only (the wait is on a pipe, so the caller's other
    threads run meanwhile).
    """

    def __init__(self, arm, settings: SolverSettings) -> None:
        """arm: a tip-goal model (:func:`softarm_ros.ik.goal.goal_model`)."""
        self._arm = arm
        self.settings = settings
        self.restarts = 0
        self.priority_refused: str | None = None  # why the child keeps a normal priority
        self._context = multiprocessing.get_context('spawn')
        self._process = None
        self._conn = None
        self._start()

    def _start(self) -> None:
        parent, child = self._context.Pipe()
        self._process = self._context.Process(target=_serve, args=(child, self._arm,
                                                                   self.settings),
                                              name='ik-solver', daemon=True)
        self._process.start()
        child.close()
        self._conn = parent
        if not parent.poll(START_TIMEOUT):
            self._kill()
            raise SolverDied(f'the solver process did not start within {START_TIMEOUT:.0f} s')
        _, self.priority_refused = parent.recv()

    def solve(self, target, best_effort: bool = False, local: bool = False,
              fresh: bool = False) -> GoalOutcome:
        """
        Return the outcome for ``target`` (x, y) or (x, y, z) [m].

        ``best_effort``, ``local``, ``fresh``: see :meth:`GoalSolver.solve
        <softarm_ros.ik.goal.GoalSolver.solve>`.
        Raises :class:`SolverDied` (after restarting the child) or ``RuntimeError`` (the solver
        raised) instead of hanging.
        """
        settings = self.settings
        return self._ask(('solve', tuple(float(v) for v in target), settings, bool(best_effort),
                          bool(local), bool(fresh)), (settings.deadline or 600.0) + GRACE)

    def fit(self, samples, start: ScaleFit | None = None) -> ScaleFit:
        """
        Return the model's scale fit to ``samples``, computed in the child.

        :func:`~softarm_ros.ik.scale_fit.fit_arm_scales` with the settings' ``tip_force``.
        Raises :class:`SolverDied` or ``RuntimeError`` as :meth:`solve` does.
        """
        samples = [(tuple(float(v) for v in p), tuple(float(v) for v in t)) for p, t in samples]
        return self._ask(('fit', samples, tuple(self.settings.tip_force), start),
                         FIT_TIMEOUT + GRACE)

    def _ask(self, request, wait: float):
        """Send ``request``; return the answer within ``wait`` s, or restart and raise."""
        self._conn.send(request)
        if not self._conn.poll(wait):
            self._restart()
            raise SolverDied(f'no answer within {wait:.3g} s; solver process restarted')
        try:
            kind, payload = self._conn.recv()
        except (EOFError, OSError) as exc:
            self._restart()
            raise SolverDied(f'the solver process exited ({exc!r}); restarted') from exc
        if kind == 'error':
            raise RuntimeError(payload)
        return payload

    @property
    def pid(self) -> int | None:
        return None if self._process is None else self._process.pid

    def _restart(self) -> None:
        self._kill()
        self.restarts += 1
        self._start()

    def _kill(self) -> None:
        if self._process is not None and self._process.is_alive():
            self._process.kill()
        if self._process is not None:
            self._process.join(timeout=5.0)
        if self._conn is not None:
            self._conn.close()

    def close(self, timeout: float = 2.0) -> None:
        """Ask the child to exit; kill it if it has not within ``timeout`` s."""
        if self._process is None:
            return
        try:
            self._conn.send(None)
        except (OSError, ValueError):
            pass
        self._process.join(timeout=timeout)
        self._kill()
        self._process = None
