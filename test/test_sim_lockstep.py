"""
sim_hardware_node in lockstep: event-driven stepping, time_scale cap, silence timeout.

Truths: with a silent controller the simulation still advances, once per ``lockstep_timeout``
of wall time (each such step counted), and before any controller has answered once, once per
``FIRST_COMMAND_WAIT`` (not counted); with a controller that answers every reading at once,
simulated time never runs ahead of ``time_scale`` x wall time (the pacing timer holds early
commands).
"""

import time

import pytest
from ros_harness import RosHarness, wait_until
from softarm_ros.nodes.qos import COMMAND_QOS, SENSOR_QOS
from softarm_ros.nodes.sim_hardware_node import FIRST_COMMAND_WAIT, SimHardwareNode
from std_msgs.msg import Float64MultiArray

PROFILE = 'two_segment_arm'


@pytest.fixture
def harness():
    ros = RosHarness()
    yield ros
    ros.shutdown()


def test_silent_controller_still_advances_once_per_timeout(harness):
    sim = harness.add(SimHardwareNode, profile=PROFILE, lockstep=True, time_scale=100.0,
                      lockstep_timeout=0.3, watchdog=30.0)
    readings = harness.record_sensor('pressure', Float64MultiArray)
    command = harness.probe.create_publisher(Float64MultiArray, 'valve_command', COMMAND_QOS)
    wait_until(lambda: len(readings) >= 2 and command.get_subscription_count() >= 1, 20.0,
               'the first readings')
    command.publish(Float64MultiArray(data=[0.0] * sim.n_valves))  # a controller, once
    wait_until(lambda: sim.last_command is not None, 20.0, 'the command')
    time.sleep(0.5)
    start_n, start = len(readings), time.monotonic()
    time.sleep(1.5)
    steps = len(readings) - start_n
    elapsed = time.monotonic() - start
    # one step per 0.3 s timeout (not the 3000 steps/s that time_scale alone would allow)
    assert 0.4 * elapsed / 0.3 <= steps <= 1.5 * elapsed / 0.3 + 1, steps
    assert sim.diagnostics.counters.get('lockstep_timeouts', 0) >= steps - 1


def test_before_any_command_the_wait_is_short(harness):
    """
    Until a controller has answered once, the simulation waits FIRST_COMMAND_WAIT, not the timeout.

    The first readings of a fresh stack go out while the controller is still being discovered;
    with the full timeout (2 s here) each lost one kept the stack idle for it. Those waits are
    not counted as timeouts: there was no controller to time out.
    """
    sim = harness.add(SimHardwareNode, profile=PROFILE, lockstep=True, time_scale=100.0,
                      lockstep_timeout=2.0, watchdog=30.0)
    readings = harness.record_sensor('pressure', Float64MultiArray)
    wait_until(lambda: len(readings) >= 2, 20.0, 'the first readings')
    start_n, start = len(readings), time.monotonic()
    time.sleep(1.0)
    steps = len(readings) - start_n
    elapsed = time.monotonic() - start
    assert 0.4 * elapsed / FIRST_COMMAND_WAIT <= steps <= 1.5 * elapsed / FIRST_COMMAND_WAIT + 1
    assert sim.diagnostics.counters.get('lockstep_timeouts', 0) == 0


def test_answering_controller_is_paced_by_time_scale(harness):
    sim = harness.add(SimHardwareNode, profile=PROFILE, lockstep=True, time_scale=2.0,
                      lockstep_timeout=5.0, watchdog=30.0)
    answer = harness.probe.create_publisher(Float64MultiArray, 'valve_command', COMMAND_QOS)
    zeros = Float64MultiArray(data=[0.0] * sim.n_valves)
    harness.probe.create_subscription(Float64MultiArray, 'pressure',
                                      lambda msg: answer.publish(zeros), SENSOR_QOS)
    wait_until(lambda: sim.bench.time > 0.2, 20.0, 'lockstep to run')
    t_sim, t_wall = sim.bench.time, time.monotonic()
    time.sleep(1.5)
    rate = (sim.bench.time - t_sim) / (time.monotonic() - t_wall)
    assert rate <= 2.0 * 1.1, rate  # never faster than time_scale
    assert rate >= 0.5, rate  # and the answers do drive it (not the 5 s timeout)
    assert sim.diagnostics.counters.get('lockstep_timeouts', 0) == 0
