"""
rPAM joint through real rclpy nodes: sim_hardware_node + joint_controller_node.

The simulator runs in lockstep with the controller in event mode (one update per encoder
reading, dt from the stamps), so the closed loop is deterministic in simulated time. The
controller runs with the bringup's gains (the profile's defaults) at the 30 Hz PWM rate.
"""

import math

import numpy as np
import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from ros_harness import RosHarness, sim_time, wait_until
from sensor_msgs.msg import JointState
from softarm_ros.nodes._bringup import plan
from softarm_ros.nodes.joint_controller_node import JointControllerNode
from softarm_ros.nodes.messages import stamp_seconds
from softarm_ros.nodes.qos import SENSOR_QOS
from softarm_ros.nodes.sim_hardware_node import SimHardwareNode
from softarm_ros.profile import load_profile
from softarm_ros.sim.closed_loop import fit_sine
from std_msgs.msg import Float64, Float64MultiArray

PROFILE = 'rpam_joint'
STEP = math.radians(10.0)  # rad
BAND = math.radians(1.0)  # rad
SETTLE = 2.0  # s of simulated time
WALL_TIMEOUT = 90.0


def start_stack(controller):
    _, nodes = plan(load_profile(PROFILE), mode='sim')
    bringup = {k: v for k, v in nodes['joint_controller_node'].items() if k == 'gains'}
    ros = RosHarness()
    ros.add(SimHardwareNode, profile=PROFILE, lockstep=True, time_scale=50.0,
            lockstep_timeout=2.0, watchdog=30.0)
    ros.add(JointControllerNode, profile=PROFILE, controller=controller, rate=0.0, **bringup)
    joints = ros.record_sensor('joint_states', JointState)
    valves = ros.record('valve_command', Float64MultiArray)
    ros.wait_for_subscribers('setpoint', Float64)
    wait_until(lambda: len(joints) > 10 and len(valves) > 5, WALL_TIMEOUT, 'the loop to run')
    return ros, joints, valves


@pytest.fixture(params=['sm', 'smff', 'smff-preview'])
def joint_stack(request):
    ros, joints, valves = start_stack(request.param)
    yield ros, joints, valves
    ros.shutdown()


@pytest.mark.timeout(240)
def test_setpoint_step_of_10_degrees_settles_within_1_degree_in_2_s(joint_stack):
    """Truth: the setpoint itself; the plant is the valve + rPAM + encoder simulation."""
    ros, joints, _ = joint_stack
    wait_until(lambda: sim_time(joints) > 1.0, WALL_TIMEOUT, 'the joint to rest')
    t0 = sim_time(joints)
    start = len(joints)
    ros.publish('setpoint', Float64(data=STEP))
    wait_until(lambda: sim_time(joints) >= t0 + SETTLE + 1.0, WALL_TIMEOUT, '3 s simulated')
    msgs = joints.messages()[start:]
    t = np.array([stamp_seconds(m.header.stamp) for m in msgs]) - t0
    angle = np.array([m.position[0] for m in msgs])
    after = t >= SETTLE
    assert after.any()
    np.testing.assert_allclose(angle[after], STEP, atol=BAND)


@pytest.mark.timeout(120)
def test_out_of_range_setpoint_is_refused(joint_stack):
    """|setpoint| > max_angle and NaN are refused: the joint keeps holding its setpoint 0."""
    ros, joints, _ = joint_stack
    ros.publish('setpoint', Float64(data=math.radians(120.0)))
    ros.publish('setpoint', Float64(data=math.nan))
    t0 = sim_time(joints)
    wait_until(lambda: sim_time(joints) >= t0 + 2.0, WALL_TIMEOUT, '2 s simulated')
    assert abs(joints.last().position[0]) <= BAND


@pytest.mark.timeout(120)
def test_max_duty_is_read_only(joint_stack):
    ros, _, _ = joint_stack
    response = ros.call(SetParameters, 'joint_controller_node/set_parameters',
                        SetParameters.Request(
                            parameters=[Parameter('max_duty', value=0.5).to_parameter_msg()]))
    assert not response.results[0].successful


@pytest.mark.timeout(300)
def test_preview_tracks_a_sine_published_as_setpoints_within_10_degrees_lag():
    """
    Preview tracks a sine published as setpoints within 10 degrees lag.

    A 10°, 0.2 Hz sine published as one setpoint per encoder reading (the stream the preview
    differentiates): after the first period, the joint lags by at most 10°. Truth: the sine itself,
    fitted against the encoder angle over three whole periods.
    """
    frequency, amplitude = 0.2, STEP
    ros, joints, _ = start_stack('smff-preview')
    try:
        wait_until(lambda: sim_time(joints) > 1.0, WALL_TIMEOUT, 'the joint to rest')
        start = {'t0': None}

        def publish_reference(msg):
            if start['t0'] is not None:
                t = stamp_seconds(msg.header.stamp) - start['t0']
                ros.publish('setpoint', Float64(data=amplitude * math.sin(
                    2.0 * math.pi * frequency * t)))

        ros.probe.create_subscription(JointState, 'joint_states', publish_reference,
                                      SENSOR_QOS)
        start['t0'] = t0 = sim_time(joints)
        end = t0 + 2.0 / frequency + 3.0 / frequency
        wait_until(lambda: sim_time(joints) >= end, 4 * WALL_TIMEOUT, 'five periods simulated')
        msgs = [m for m in joints.messages() if stamp_seconds(m.header.stamp) >= t0]
        t = np.array([stamp_seconds(m.header.stamp) for m in msgs]) - t0
        angle = np.array([m.position[0] for m in msgs])
        fit = fit_sine(t, angle, frequency, start=2.0 / frequency)
        ratio = fit.amplitude / amplitude
        lag = math.degrees(-fit.phase)
        assert 0.9 <= ratio <= 1.1, ratio
        assert -2.0 <= lag <= 10.0, lag
    finally:
        ros.shutdown()
