"""
Two-segment arm in simulation through real rclpy nodes.

sim_hardware_node (lockstep, faster than real time) + pressure_controller_node + ik_node +
shape_node in one process on loopback. Success is measured in *simulated* time (the stamps
of sim/tip_truth); wall-clock timeouts are generous so a loaded machine does not fail them.

Truths: the goals are forward solutions of the arm model itself (so they are reachable by
construction); the simulated arm's true tip is an independent integration of the valve,
chamber and mechanical lag plants, so reaching the goal there closes the whole loop.
"""

import math

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped
import numpy as np
import pytest
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.parameter import Parameter
from ros_harness import call, RosHarness, sim_time, wait_until
from sensor_msgs.msg import JointState
from softarm_ros.models.discretized import PlanarArm
from softarm_ros.nodes.diagnostics import key_values
from softarm_ros.nodes.ik_node import IkNode
from softarm_ros.nodes.pressure_controller_node import PressureControllerNode
from softarm_ros.nodes.shape_node import ShapeNode
from softarm_ros.nodes.sim_hardware_node import SimHardwareNode
from softarm_ros.profile import load_profile
from softarm_ros.sim.bench import arm_operating_point
from std_msgs.msg import Float64MultiArray

PROFILE = 'two_segment_arm'
SETTLE = 5.0  # s of simulated time allowed per goal
PREDICTED_TOLERANCE = 1e-3  # m, tip_pose vs goal
PREDICTED_SAMPLES = 5  # tip_pose messages judged, all published after the goal's window
TRUE_TOLERANCE = 2e-3  # m, simulated true tip vs goal
WALL_TIMEOUT = 90.0  # s, per wait, generous for a loaded 2-core machine


def goal_points(n: int = 7) -> np.ndarray:
    """
    Tip goals along a closed loop (like paper 000 Fig. 4c), reachable by construction.

    Each goal is the model's tip for pressures on a circle in pressure space, under the dead
    load, rounded to 0.1 mm. Shape (n, 2) [m].
    """
    profile = load_profile(PROFILE)
    arm = PlanarArm.from_dict(profile['arm'])
    load, _ = arm_operating_point(profile)
    angles = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    pressures = np.column_stack([8e3 + 28e3 * np.cos(angles), 8e3 + 28e3 * np.sin(angles)])
    tips = arm.solve_many(pressures, tip_force=load).tip[:, :2]
    return np.round(tips, 4)


@pytest.fixture
def stack():
    ros = RosHarness()
    ros.add(SimHardwareNode, profile=PROFILE, lockstep=True, time_scale=50.0,
            lockstep_timeout=2.0, watchdog=30.0)
    # Lockstep pauses wall time whenever the machine is slow: the wall-clock safety timeouts
    # (the sim's watchdog, the controller's silent-sensor vent) are relaxed to match.
    ros.add(PressureControllerNode, profile=PROFILE, sensor_timeout=30.0)
    ros.add(IkNode, profile=PROFILE)
    ros.add(ShapeNode, profile=PROFILE)
    rec = {
        'truth': ros.record_sensor('sim/tip_truth', PoseStamped),
        'joints': ros.record_sensor('joint_states', JointState),
        'tip': ros.record('tip_pose', PoseStamped),
        'setpoint': ros.record('pressure_setpoint', Float64MultiArray),
        'valve': ros.record('valve_command', Float64MultiArray),
        'diagnostics': ros.record('/diagnostics', DiagnosticArray),
    }
    ros.wait_for_subscribers('tip_goal', PointStamped)
    wait_until(lambda: len(rec['truth']) > 3 and len(rec['tip']) > 3, WALL_TIMEOUT,
               'the stack to publish')
    yield ros, rec
    ros.shutdown()


def goal_msg(x, y, z=0.0, frame='softarm_base') -> PointStamped:
    msg = PointStamped()
    msg.header.frame_id = frame
    msg.point.x, msg.point.y, msg.point.z = float(x), float(y), float(z)
    return msg


def tip_error(pose: PoseStamped, goal) -> float:
    return math.hypot(pose.pose.position.x - goal[0], pose.pose.position.y - goal[1])


def reach(ros, rec, goal) -> dict:
    """Send ``goal``, run SETTLE s of simulated time, return what was reached."""
    n_setpoints = len(rec['setpoint'])
    t0 = sim_time(rec['truth'])
    ros.publish('tip_goal', goal_msg(*goal))
    wait_until(lambda: len(rec['setpoint']) > n_setpoints, WALL_TIMEOUT, 'a pressure_setpoint')
    wait_until(lambda: sim_time(rec['truth']) >= t0 + SETTLE, WALL_TIMEOUT,
               f'{SETTLE} s of simulated time')
    truth = [m for m in rec['truth'].messages()
             if t0 <= m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 <= t0 + SETTLE]
    errors = np.array([tip_error(m, goal) for m in truth])
    times = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in truth]) - t0
    outside = np.flatnonzero(errors > TRUE_TOLERANCE)
    settle = times[outside[-1] + 1] if outside.size and outside[-1] + 1 < len(times) else (
        0.0 if not outside.size else math.inf)
    # shape_node publishes at 30 Hz of wall time, and lockstep runs up to 50x faster than real
    # time: a fast machine covers the SETTLE s in a few of its periods. The prediction is
    # judged on the tip_pose messages published after the window (the goal still held).
    published = len(rec['tip'])
    wait_until(lambda: len(rec['tip']) >= published + PREDICTED_SAMPLES, WALL_TIMEOUT,
               'tip_pose after the window')
    predicted = float(np.median([tip_error(m, goal)
                                 for m in rec['tip'].messages()[published:]]))
    return {'true_error': float(errors[-1]), 'predicted_error': predicted, 'settle': settle}


@pytest.mark.timeout(300)
def test_reachable_goal_is_reached_within_5_s_of_simulated_time(stack):
    """Truth: the model's own tip for given pressures; reached by the closed sim loop."""
    ros, rec = stack
    goal = goal_points()[1]
    result = reach(ros, rec, goal)
    assert result['predicted_error'] <= PREDICTED_TOLERANCE, result
    assert result['true_error'] <= TRUE_TOLERANCE, result
    assert result['settle'] <= SETTLE, result


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_seven_goals_in_sequence_all_succeed(stack):
    """Seven goals around a closed loop (paper 000 Fig. 4c style), each within 5 s sim."""
    ros, rec = stack
    results = [reach(ros, rec, goal) for goal in goal_points(7)]
    print(results)
    for goal, result in zip(goal_points(7), results, strict=True):
        assert result['predicted_error'] <= PREDICTED_TOLERANCE, (goal, result)
        assert result['true_error'] <= TRUE_TOLERANCE, (goal, result)
        assert result['settle'] <= SETTLE, (goal, result)


def ik_statuses(rec) -> list:
    return [s for m in rec['diagnostics'].messages() for s in m.status
            if s.name.endswith('ik_node')]


BAD_GOALS = {
    'nan': goal_msg(math.nan, 0.0),
    'inf': goal_msg(0.1, math.inf),
    'outside_workspace': goal_msg(0.5, 0.0),
    'wrong_frame': goal_msg(0.12, -0.05, frame='world'),
    'off_plane': goal_msg(0.12, -0.05, z=0.05),
}


@pytest.mark.timeout(300)
def test_bad_goals_are_rejected_with_a_diagnostic_and_change_nothing(stack):
    """At rest every valve vents (duty 0); bad goals must keep it so and publish nothing."""
    ros, rec = stack
    n_setpoints = len(rec['setpoint'])
    for name, msg in BAD_GOALS.items():
        before = len([s for s in ik_statuses(rec) if 'rejected' in s.message])
        n_valve = len(rec['valve'])
        ros.publish('tip_goal', msg)
        wait_until(lambda b=before: len(
            [s for s in ik_statuses(rec) if 'rejected' in s.message]) > b, WALL_TIMEOUT,
            f'a rejection diagnostic for {name}')
        status = [s for s in ik_statuses(rec) if 'rejected' in s.message][-1]
        assert status.level == status.WARN, name
        wait_until(lambda n=n_valve: len(rec['valve']) > n + 10, WALL_TIMEOUT, 'valve commands')
    assert len(rec['setpoint']) == n_setpoints
    duties = np.array([m.data for m in rec['valve'].messages()])
    np.testing.assert_array_equal(duties, 0.0)


@pytest.mark.timeout(300)
def test_bad_goal_after_a_good_one_keeps_the_arm_where_it_is(stack):
    """After reaching a goal, a rejected goal changes neither setpoint nor the true tip."""
    ros, rec = stack
    goal = goal_points()[3]
    reach(ros, rec, goal)
    setpoints = len(rec['setpoint'])
    t0 = sim_time(rec['truth'])
    for msg in BAD_GOALS.values():
        ros.publish('tip_goal', msg)
    wait_until(lambda: sim_time(rec['truth']) >= t0 + 2.0, WALL_TIMEOUT, '2 s simulated')
    assert len(rec['setpoint']) == setpoints
    assert tip_error(rec['truth'].last(), goal) <= TRUE_TOLERANCE


@pytest.mark.timeout(120)
@pytest.mark.parametrize('node,name,value', [
    ('ik_node', 'max_pressure', 1e5),
    ('pressure_controller_node', 'max_pressure', 1e5),
    ('pressure_controller_node', 'max_duty', 0.5),
    ('sim_hardware_node', 'max_pressure', 1e5),
])
def test_safety_limits_are_read_only_at_run_time(stack, node, name, value):
    """Setting a safety limit over the parameter service is refused; the value stays."""
    ros, _ = stack
    setter = ros.probe.create_client(SetParameters, f'{node}/set_parameters')
    getter = ros.probe.create_client(GetParameters, f'{node}/get_parameters')
    before = call(getter, GetParameters.Request(names=[name])).values[0]
    request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    result = call(setter, request).results[0]
    assert not result.successful
    after = call(getter, GetParameters.Request(names=[name])).values[0]
    assert after.double_value == before.double_value != value


@pytest.mark.timeout(120)
def test_parameter_validation_refuses_bad_values_and_accepts_good_ones(stack):
    """Out-of-range and malformed values are refused; a valid tuning change is accepted."""
    ros, _ = stack
    setter = ros.probe.create_client(SetParameters, 'ik_node/set_parameters')

    def set_one(name, value):
        request = SetParameters.Request(
            parameters=[Parameter(name, value=value).to_parameter_msg()])
        return call(setter, request).results[0]

    assert not set_one('tolerance', 1.0).successful  # above the 0.05 m range
    assert not set_one('workspace', [0.2, 0.1, -0.1, 0.1]).successful  # x_min > x_max
    assert set_one('tolerance', 2e-3).successful


@pytest.mark.timeout(300)
def test_unreachable_goal_inside_the_workspace_is_reported_and_not_published(stack):
    """(0.05, 0) m lies in the goal box but 75 mm from anything the loaded arm reaches."""
    ros, rec = stack
    n_setpoints = len(rec['setpoint'])
    ros.publish('tip_goal', goal_msg(0.05, 0.0))
    wait_until(lambda: any('unreachable' in s.message for s in ik_statuses(rec)),
               WALL_TIMEOUT, 'an unreachable-goal diagnostic')
    status = [s for s in ik_statuses(rec) if 'unreachable' in s.message][-1]
    assert status.level == status.ERROR
    assert len(rec['setpoint']) == n_setpoints


@pytest.mark.timeout(300)
def test_a_burst_of_goals_is_coalesced_and_the_newest_is_solved(stack):
    """
    200 in-workspace goals published back to back, the last one reachable by construction.

    ik_node's executor only validates them and its solver thread takes the newest each time, so
    goals are superseded (counted on /diagnostics) and the last setpoint published puts the model
    tip on the last goal. Truth: forward model of the published setpoint.
    """
    ros, rec = stack
    rng = np.random.default_rng(7)
    final = tuple(goal_points(8)[3])
    for x, y in zip(rng.uniform(0.02, 0.14, 199), rng.uniform(-0.12, 0.12, 199), strict=True):
        ros.publish('tip_goal', goal_msg(x, y))
    ros.publish('tip_goal', goal_msg(*final))

    def last_goal_answered():
        statuses = ik_statuses(rec)
        return bool(statuses) and statuses[-1].message == 'goal accepted' and \
            key_values(statuses[-1]).get('last_goal', '').startswith(
                f'[{final[0]:.6g}, {final[1]:.6g}')

    wait_until(last_goal_answered, WALL_TIMEOUT, 'the last goal to be solved')
    values = key_values(ik_statuses(rec)[-1])
    assert int(values['superseded_goals']) > 0, values
    profile = load_profile(PROFILE)
    arm = PlanarArm.from_dict(profile['arm'])
    load, _ = arm_operating_point(profile)
    setpoint = np.asarray(rec['setpoint'].messages()[-1].data)
    tip = arm.solve(setpoint[0::2] - setpoint[1::2], tip_force=load).tip
    assert math.dist(tip[:2], final) < PREDICTED_TOLERANCE
