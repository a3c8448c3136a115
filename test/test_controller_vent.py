"""Controllers' vent is final: no non-zero ``valve_command`` ever follows it.

Bringup's multi-threaded executor may run a control step on a worker thread while the main
thread calls ``vent()``. A step that read "not stopped" just before the vent used to publish its
non-zero duty just after the vent's zeros, so the hardware's last command was not all-vent
(seen once in CI: ``test_bringup::test_sigint_vents_and_exits_cleanly``). Truth: the invariant
itself, checked on the real messages one real controller node publishes while threads hammer
its command path across the vent.
"""

import sys
import threading
import time

import numpy as np
import pytest
from std_msgs.msg import Float64MultiArray
from ros_harness import RosHarness, wait_until

from softarm_ros.nodes.joint_controller_node import JointControllerNode
from softarm_ros.nodes.narma_controller_node import NarmaControllerNode
from softarm_ros.nodes.pressure_controller_node import PressureControllerNode

CONTROLLERS = {
    'pressure': (PressureControllerNode, {'profile': 'two_segment_arm'}, 4),
    'joint': (JointControllerNode, {'profile': 'rpam_joint', 'rate': 0.0}, 2),
    'narma': (NarmaControllerNode, {'profile': 'extensor_muscle', 'event_mode': True}, 1),
}
THREADS = 3
SWITCH_INTERVAL = 1e-6  # s: switch threads as often as CPython allows, to open the race
HAMMER_AFTER_VENT = 0.2  # s the threads go on commanding after the vent


@pytest.mark.parametrize('name', sorted(CONTROLLERS))
def test_no_nonzero_command_follows_the_vent(name):
    node_class, overrides, valves = CONTROLLERS[name]
    ros = RosHarness()
    try:
        node = ros.add(node_class, **overrides)
        commands = ros.record('valve_command', Float64MultiArray)
        wait_until(lambda: node.command_pub.get_subscription_count() >= 1, 20.0,
                   'the recorder to match valve_command')
        stop = threading.Event()

        def hammer():
            while not stop.is_set():
                node.publish_duty(np.full(valves, 0.5))

        workers = [threading.Thread(target=hammer) for _ in range(THREADS)]
        interval = sys.getswitchinterval()
        sys.setswitchinterval(SWITCH_INTERVAL)
        try:
            for worker in workers:
                worker.start()
            time.sleep(0.05)
            node.vent()
            time.sleep(HAMMER_AFTER_VENT)
        finally:
            stop.set()
            for worker in workers:
                worker.join()
            sys.setswitchinterval(interval)
        node.vent()  # a marker: the last message of the run
        wait_until(lambda: len(commands) and not any(commands.last().data), 10.0,
                   'the marker vent')
        duties = np.array([m.data for m in commands.messages()])
        assert duties.shape[1] == valves
        zero = np.flatnonzero(~duties.any(axis=1))
        assert np.any(duties[: zero[0]] > 0.0), 'the threads commanded before the vent'
        after = duties[zero[0]:]
        assert not after.any(), f'{int(after.any(axis=1).sum())} non-zero command(s) after ' \
                                f'the vent of {name}'
        # The safety limit still applies to every command.
        assert duties.max() <= node.params['max_duty']
    finally:
        ros.shutdown()
