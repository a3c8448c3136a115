"""Bring up the nodes a robot profile names, in one process (``softarm bringup`` and the demo).

The profile's ``bringup`` section::

    bringup:
      namespace: /softarm
      nodes:
        sim_hardware_node: {rate: 30.0}     # node name -> parameter overrides
        pressure_controller_node: {}
        ...

Hardware mode picks the bench: ``sim`` keeps ``sim_hardware_node``; ``port`` replaces it with
``serial_bridge_node`` (parameter ``port``). Every node receives ``profile`` = the profile's
path. Shutdown (:meth:`Bringup.shutdown`) vents first: every controller with a ``vent()``
method stops commanding and publishes all-vent, the executor keeps spinning briefly so the
hardware receives it, then the hardware vents itself and the nodes are destroyed (the
bench/bridge vents its valves again on destroy).
"""

from __future__ import annotations

import importlib
import threading
import time
from typing import Any, Callable, Mapping

from softarm_ros.nodes._common import DEFAULT_NAMESPACE, ensure_network_env, stop_executor
from softarm_ros.profile import ProfileError, section

HARDWARE_NODES = ('sim_hardware_node', 'serial_bridge_node')
VENT_SPIN = 0.5  # s of spinning after the vent commands so the hardware sees them
VENT_SPIN_MAX = 3.0  # s: longest wait for the hardware to have seen an all-vent command
HARDWARE_VENT_SPIN = 0.1  # s after the hardware's own vent, before the port closes
# multi-threaded: callbacks in parallel (a slow IK solve does not stall the pressure loop);
# events: rclpy.experimental.EventsExecutor, one thread, far steadier timers (docs/benchmarks.md)
EXECUTORS = ('multi-threaded', 'events')


def node_class(name: str):
    """The node class of ``softarm_ros.nodes.<name>``: its ``NODE``, or its one Node subclass.

    Returns ``(class, module)``.
    """
    try:
        module = importlib.import_module(f'softarm_ros.nodes.{name}')
    except ModuleNotFoundError as exc:
        raise ProfileError(f'bringup: no node named "{name}" in softarm_ros.nodes') from exc
    cls = getattr(module, 'NODE', None)
    if cls is None:
        from rclpy.node import Node

        candidates = [v for v in vars(module).values() if isinstance(v, type)
                      and issubclass(v, Node) and v.__module__ == module.__name__]
        if len(candidates) != 1:
            raise ProfileError(f'bringup: softarm_ros.nodes.{name} defines no NODE class')
        cls = candidates[0]
    return cls, module


def _construct(cls, module, namespace: str, params: dict, context):
    """Build one node: SoftarmNode subclasses take ``overrides``; any other rclpy node gets
    ``parameter_overrides`` (e.g. serial_bridge_node) and, if its module has ``autostart``,
    is configured and activated (a lifecycle node)."""
    from rclpy.parameter import Parameter

    from softarm_ros.nodes._common import SoftarmNode

    if issubclass(cls, SoftarmNode):
        return cls(namespace=namespace, overrides=params, context=context)
    overrides = [Parameter(k, value=v) for k, v in params.items()]
    node = cls(namespace=namespace, context=context, parameter_overrides=overrides)
    start = getattr(module, 'autostart', None)
    if callable(start) and node.get_parameter('autostart').value and not start(node):
        node.destroy_node()
        raise RuntimeError(f'bringup: {node.get_name()} could not configure/activate')
    return node


def plan(profile: Mapping[str, Any], mode: str = 'profile', port: str | None = None,
         extra: Mapping[str, Mapping[str, Any]] | None = None) -> tuple[str, dict]:
    """``(namespace, {node name: parameter overrides})`` for a profile and a hardware mode.

    mode: ``'sim'`` (simulated bench), ``'port'`` (serial bridge on ``port``) or ``'profile'``
    (whatever the profile lists). ``extra`` adds or overrides parameters per node.
    """
    spec = section(profile, 'bringup')
    unknown = sorted(set(spec) - {'namespace', 'nodes'})
    if unknown:
        raise ProfileError(f'bringup: unknown key(s) {unknown}; known: [namespace, nodes]')
    nodes = {name: dict(params or {}) for name, params in dict(spec.get('nodes') or {}).items()}
    if not nodes:
        raise ProfileError('bringup: the profile names no nodes')
    if mode in ('sim', 'port'):
        hardware = {name: nodes.pop(name) for name in HARDWARE_NODES if name in nodes}
        if mode == 'port':
            bridge = dict(hardware.get('serial_bridge_node', {}))
            bridge['port'] = port
            nodes = {'serial_bridge_node': bridge, **nodes}
        elif hardware:  # --sim; a shape-only profile simulates no bench
            nodes = {'sim_hardware_node': hardware.get('sim_hardware_node', {}), **nodes}
    for name, params in (extra or {}).items():
        nodes.setdefault(name, {}).update(params)
    path = profile.get('_path', '')
    for params in nodes.values():
        params.setdefault('profile', path)
    return str(spec.get('namespace', DEFAULT_NAMESPACE)), nodes


class Bringup:
    """Every node of a plan in one context, spun by one executor.

    ``executor``: ``'events'`` (default; rclpy's EventsExecutor, one thread) or
    ``'multi-threaded'`` (``MultiThreadedExecutor`` with ``threads`` workers). The issue asked
    for a multi-threaded executor; measured on this stack (docs/benchmarks.md, "Node suite"),
    rclpy's spent so long per wake-up (ros2/rclpy#1223, #1452) that with ``--port`` the
    bridge's writes hit their 0.1 s timeout, the link reconnected and reset the board, and the
    pressure loop got as few as 2 of its 30 readings per second; the EventsExecutor held 30/s, no
    link error. The multi-threaded one stays available.
    """

    def __init__(self, profile: Mapping[str, Any], mode: str = 'profile',
                 port: str | None = None, extra: Mapping[str, Mapping[str, Any]] | None = None,
                 args: list[str] | None = None, threads: int = 4,
                 executor: str = 'events') -> None:
        ensure_network_env()
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import MultiThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        if executor not in EXECUTORS:
            raise ValueError(f'executor must be one of {EXECUTORS}, got {executor!r}')

        self.namespace, self.plan = plan(profile, mode, port, extra)
        classes = {name: node_class(name) for name in self.plan}  # fail before rclpy.init
        self.context = Context()
        # Our own SIGINT handling: rclpy's would shut the context down before we can vent.
        rclpy.init(args=args, context=self.context,
                   signal_handler_options=SignalHandlerOptions.NO)
        if executor == 'events':
            from rclpy.experimental import EventsExecutor

            self.executor = EventsExecutor(context=self.context)
        else:
            self.executor = MultiThreadedExecutor(num_threads=threads, context=self.context)
        self.nodes: dict[str, Any] = {}
        try:
            for name, params in self.plan.items():
                node = _construct(*classes[name], self.namespace, params, self.context)
                self.nodes[name] = node
                self.executor.add_node(node)
        except Exception:
            self._destroy()
            raise

    def spin_once(self, timeout: float = 0.1) -> None:
        """Run ready callbacks for up to ``timeout`` s (returns so signals are handled)."""
        self.executor.spin_once(timeout_sec=timeout)

    def spin_for(self, duration: float) -> None:
        """Spin for ``duration`` wall seconds."""
        end = time.monotonic() + duration
        while time.monotonic() < end:
            self.spin_once(min(0.05, max(0.0, end - time.monotonic())))

    def spin_in_thread(self) -> Callable[[], None]:
        """Spin in a daemon thread (for callers that drive the stack from this one).

        Returns ``stop()``, which ends the spinning and joins the thread (up to 10 s); call it
        before :meth:`shutdown`.
        """
        done = threading.Event()

        def spin() -> None:
            while not done.is_set():
                self.spin_once(0.05)

        thread = threading.Thread(target=spin, daemon=True)
        thread.start()

        def stop() -> None:
            done.set()
            thread.join(timeout=10.0)

        return stop

    def shutdown(self) -> None:
        """Vent, let the hardware hear it, destroy the nodes, shut the context down.

        Order matters: the controllers stop first (all-vent commands), the executor spins so
        the hardware forwards them, and only then does the hardware vent itself. Venting the
        board first (as node order once allowed) left a window in which a controller's last
        non-zero command, still in flight, reached the board after its vent. The spin lasts
        ``VENT_SPIN`` and then goes on (up to ``VENT_SPIN_MAX``) until every hardware node's
        last command is all-vent, so a loaded machine does not cut it short.
        """
        if not self.context.ok():
            return
        ventable = {name: node for name, node in self.nodes.items()
                    if callable(getattr(node, 'vent', None))}
        for name, node in ventable.items():
            if name not in HARDWARE_NODES:
                node.vent()
        self.spin_for(VENT_SPIN)
        deadline = time.monotonic() + VENT_SPIN_MAX - VENT_SPIN
        while not self._hardware_saw_vent() and time.monotonic() < deadline:
            self.spin_once(0.05)
        if not self._hardware_saw_vent():
            next(iter(self.nodes.values())).get_logger().warning(
                f'the hardware did not see an all-vent command within {VENT_SPIN_MAX} s; '
                'it vents itself now')
        for name, node in ventable.items():
            if name in HARDWARE_NODES:
                node.vent()
        # Give the hardware's own vent time on the wire: bytes written to a pseudo-terminal
        # right before its last descriptor closes can be dropped unread.
        self.spin_for(HARDWARE_VENT_SPIN)
        self._destroy()

    def _hardware_saw_vent(self) -> bool:
        """True when no hardware node's last ``valve_command`` has a non-zero duty."""
        for name in HARDWARE_NODES:
            last = getattr(self.nodes.get(name), 'last_command', None)
            if last is not None and any(value != 0.0 for value in last):
                return False
        return True

    def _destroy(self) -> None:
        import rclpy

        stop_executor(self.executor)
        # Hardware last: the controllers' final vent is already on the wire.
        for name in sorted(self.nodes, key=lambda n: n in HARDWARE_NODES):
            node = self.nodes[name]
            close = getattr(node, 'close', None)
            if name == 'serial_bridge_node' and callable(close):
                close()  # vents the board and closes the port
            node.destroy_node()
        self.nodes = {}
        rclpy.try_shutdown(context=self.context)
