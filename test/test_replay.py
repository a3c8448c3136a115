"""
``softarm replay``: the original timing and /clock.

``--check`` reproduces the recorded shapes from the recorded pressures (within 1e-9 m) and reports
a corrupted reading's time.
"""

from collections import Counter
import json
import subprocess
import sys

from bag_runs import arm_recording
import numpy as np
import pytest
from ros_harness import RosHarness, wait_until
from rosgraph_msgs.msg import Clock
from softarm_ros.recording.bag import BagReader, BagWriter
from softarm_ros.recording.check import check_bag, LOOKAHEAD, WINDOW
from std_msgs.msg import Float64MultiArray

pytestmark = pytest.mark.ros


def softarm(*args, timeout=300):
    return subprocess.run([sys.executable, '-m', 'softarm_ros.cli', *args],
                          capture_output=True, text=True, timeout=timeout)


def check_json(bag):
    proc = softarm('replay', str(bag), '--check', '--json')
    assert proc.returncode in (0, 2), proc.stderr
    return proc.returncode, json.loads(proc.stdout)


def copy_bag(src, dst, edit=None):
    """
    Return a copy of a bag, message by message.

    ``edit(topic, index, data) -> data`` may change the serialized bytes of the index-th message of
    a topic (``None`` leaves the message out).
    """
    reader = BagReader(src)
    topics = reader.topics()
    qos = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles']
           for t in reader.metadata['topics_with_message_count']}
    writer = BagWriter(dst, softarm=reader.softarm_metadata())
    for name, type_name in topics.items():
        writer.add_topic(name, type_name, qos.get(name) or [])
    counts = dict.fromkeys(topics, 0)
    for message in reader.messages():
        data = message.data
        if edit is not None:
            data = edit(message.topic, counts[message.topic], data)
        counts[message.topic] += 1
        if data is not None:
            writer.write(message.topic, data, message.log_time)
    writer.close()
    return dst


def assert_check_reproduces(recording):
    report = check_bag(recording.bag)
    assert report.ok, [m.message for m in report.mismatches[:5]]
    assert report.tips > 0 and report.tips_checked == report.tips
    assert report.largest_tip_difference <= 1e-9
    assert report.goals == len(recording.goals)
    assert report.setpoints == len(recording.goals)
    return report


@pytest.mark.slow
@pytest.mark.timeout(420)
def test_check_reproduces_every_tip_of_the_60_s_recording():
    assert_check_reproduces(arm_recording(60.0, goals=7))


@pytest.mark.timeout(300)
def test_check_reproduces_the_short_recording_and_reports_a_corrupted_pressure(tmp_path):
    from rclpy.serialization import deserialize_message, serialize_message

    recording = arm_recording(12.0, goals=2)
    status, clean = check_json(recording.bag)
    assert status == 0 and clean['ok'], clean['mismatches'][:5]
    assert clean['largest_tip_difference'] <= 1e-9
    assert clean['tips_checked'] == clean['tips'] > 200
    # ik_node says, per goal, whether its deadline stopped the solve (the check relies on it)
    reports = [{kv.key: kv.value for kv in s.values}
               for m in BagReader(recording.bag).messages(['/diagnostics'], decode=True)
               for s in m.decoded.status
               if s.name.endswith('ik_node') and s.message == 'goal accepted']
    assert reports and all(r['deadline_stopped'] in ('True', 'False') for r in reports)
    # A reading a tip was computed from, and unlike every other the check may try for it
    # (the 10-bit ADC makes repeated readings common: a repeat would reproduce the tip).
    messages = list(BagReader(recording.bag).messages(['/softarm/pressure'], decode=True))
    readings = [np.asarray(m.decoded.data) for m in messages]
    times = np.array([m.time for m in messages])
    used = sorted({n for _, n in clean['matched_inputs']})

    def unique(n):
        near = np.flatnonzero(np.abs(times - times[n]) <= 2 * (WINDOW + LOOKAHEAD))
        return not any(np.array_equal(readings[n], readings[k]) for k in near if k != n)

    victim = next(n for n in used[len(used) // 2:] if unique(n))

    def corrupt(topic, index, data):
        if topic != '/softarm/pressure' or index != victim:
            return data
        msg = deserialize_message(data, Float64MultiArray)
        msg.data[0] += 5000.0  # +5 kPa on seg1_A
        return serialize_message(msg)

    bad = copy_bag(recording.bag, tmp_path / 'corrupted', corrupt)
    status, report = check_json(bad)
    assert status == 2 and not report['ok']
    shape = [m for m in report['mismatches'] if m['kind'] == 'shape']
    assert shape, report['mismatches']
    # s since the bag's first message, of any topic (the first may be /rosout, /clock, ...)
    reading_time = [m.time for m in BagReader(bad).messages(['/softarm/pressure'])][victim] - \
        next(BagReader(bad).messages()).time
    for m in shape:  # every mismatch names the corrupted reading among its candidates
        assert any(c['index'] == victim and abs(c['time'] - reading_time) < 1e-6
                   for c in m['candidates']), m
    assert all(0.0 <= m['time'] - reading_time <= WINDOW for m in shape), shape
    text = softarm('replay', str(bad), '--check')
    assert text.returncode == 2
    assert f'mismatch (shape) at t={shape[0]["time"]:.3f} s' in text.stdout, text.stdout


@pytest.mark.timeout(240)
def test_replay_keeps_the_timing_and_publishes_clock():
    """At --rate 2 the recording plays in half its duration; /clock follows the bag's time."""
    recording = arm_recording(12.0, goals=2)
    reader = BagReader(recording.bag)
    recorded = [(m.log_time * 1e-9, tuple(m.decoded.data))
                for m in reader.messages(['/softarm/pressure'], decode=True)]
    times = [t for t, _ in recorded]
    ros = RosHarness()
    try:
        pressure = ros.record_sensor('pressure', Float64MultiArray)
        clock = ros.record_sensor('/clock', Clock)
        proc = subprocess.Popen([sys.executable, '-m', 'softarm_ros.cli', 'replay',
                                 str(recording.bag), '--rate', '2', '--topics', 'pressure'],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err
        # best effort, as recorded: a loaded machine drops a few
        wait_until(lambda: len(pressure) >= 0.8 * len(times), 10.0, 'the replayed readings')
    finally:
        ros.shutdown()
    assert 'replayed' in out
    # Each arrival is matched to the recorded reading it carries (by its values), so the rate
    # is judged from the readings that arrived, wherever in the bag a loaded machine lost some:
    # arrival time against recorded time is a line of slope 1 / rate.
    counts = Counter(values for _, values in recorded)
    recorded_time = {values: t for t, values in recorded if counts[values] == 1}
    pairs = np.array([(recorded_time[tuple(m.data)], t) for t, m in pressure.stamped()
                      if tuple(m.data) in recorded_time])
    assert len(pairs) >= 0.8 * len(times)
    assert pairs[-1, 0] - pairs[0, 0] >= 0.5 * (times[-1] - times[0])
    slope = np.polyfit(pairs[:, 0], pairs[:, 1], 1)[0]
    assert slope == pytest.approx(0.5, rel=0.15)
    ticks = [m.clock.sec + m.clock.nanosec * 1e-9 for m in clock.messages()]
    assert ticks == sorted(ticks) and len(ticks) > 50
    assert times[0] - 0.1 <= ticks[0] and ticks[-1] <= times[-1] + 0.1


def test_goals_of_a_closed_loop_session_are_counted_not_compared():
    """
    After a tip_measurement, ik_node's setpoints follow the tracker: nothing to re-derive.

    Truth: the replay's own rules. A goal before any measurement is solved and compared (its
    setpoint is what the solver gives); one after is counted as closed loop and a setpoint
    that differs from the open-loop solution is no mismatch.
    """
    from geometry_msgs.msg import PointStamped
    from softarm_ros.profile import load_profile
    from softarm_ros.recording.check import _IkReplay, CheckReport

    ik = _IkReplay(load_profile('two_segment_arm'), {'closed_loop': True}, pressure_tolerance=1.0)
    report = CheckReport()
    goal = PointStamped()
    goal.header.frame_id = 'softarm_base'
    goal.point.x, goal.point.y = 0.1245, -0.0592  # the model tip at (20, -20) kPa
    ik.goal(report, goal, 1.0)
    ik.setpoint(report, Float64MultiArray(data=[0.0, 0.0, 0.0, 0.0]), 1.1)  # not the solution
    ik.finish(report)
    assert len(report.mismatches) == 1 and report.closed_loop_goals == 0
    ik.measured()
    ik.goal(report, goal, 2.0)
    ik.setpoint(report, Float64MultiArray(data=[1.0, 0.0, 2.0, 0.0]), 2.1)  # corrected
    ik.finish(report)
    assert len(report.mismatches) == 1 and report.closed_loop_goals == 1 and report.goals == 2


GOAL = (0.1245, -0.0592)  # m: the model tip at (20, -20) kPa, reachable


def _goal_message(x, y):
    from geometry_msgs.msg import PointStamped

    goal = PointStamped()
    goal.header.frame_id = 'softarm_base'
    goal.point.x, goal.point.y = x, y
    return goal


def _ik_report(goal, message='goal accepted', **values):
    """Return ik_node's /diagnostics report on ``goal``, as the node formats it (6 digits)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    items = {'last_goal': '[' + ', '.join(f'{v:.6g}' for v in (*goal, 0.0)) + ']', **values}
    return DiagnosticArray(status=[DiagnosticStatus(
        name='softarm/ik_node', message=message,
        values=[KeyValue(key=k, value=str(v)) for k, v in items.items()])])


def _replay():
    from softarm_ros.profile import load_profile
    from softarm_ros.recording.check import _IkReplay, CheckReport

    return _IkReplay(load_profile('two_segment_arm'), {}, pressure_tolerance=1e-3), CheckReport()


def _hurried_setpoint():
    """Return a setpoint for GOAL the rule accepts, not the unhurried solve's (50x coarser)."""
    from softarm_ros.ik import GoalSolver

    ik, _ = _replay()
    exact = ik.solver.solve(GOAL).setpoint
    coarse = GoalSolver(ik.solver.arm, ik.solver.tip_force, ik.solver.max_pressure,
                        ik.solver.tolerance, 5e-4).solve(GOAL).setpoint
    assert np.max(np.abs(np.subtract(coarse, exact))) > 1.0  # Pa: it does differ
    return coarse


@pytest.mark.parametrize('stopped, values, mismatch', [
    (True, {'deadline_stopped': True}, None),
    (False, {'deadline_stopped': False}, 'differs by'),
    (True, {'solve_time': 0.15}, None),  # a bag from before deadline_stopped: its solve time
], ids=['deadline-stopped', 'not-stopped', 'older-bag'])
def test_a_deadline_stopped_goal_is_judged_by_its_tip(stopped, values, mismatch):
    """
    A solve ik_node's deadline stopped has a load-dependent answer: judged by the acceptance rule.

    Truth: the acceptance rule on the forward model. A coarser solution of a reachable goal
    (its tip within the 1 mm tolerance, its pressures other than the unhurried solve's by more
    than 1 Pa) is accepted when ik_node reported the deadline stopped the solve (and becomes
    the warm start, so the next goal replays from where ik_node's did), a mismatch otherwise.
    """
    from softarm_ros.ik.goal import GoalSolver

    ik, report = _replay()
    setpoint = _hurried_setpoint()
    ik.goal(report, _goal_message(*GOAL), 1.0)
    ik.setpoint(report, Float64MultiArray(data=setpoint), 1.05)
    ik.diagnostics(_ik_report((0.0, 0.0), deadline_stopped=True))  # another goal's: ignored
    ik.diagnostics(_ik_report(GOAL, **values))
    ik.finish(report)
    assert report.deadline_goals == int(stopped)
    if mismatch is None:
        assert report.ok, [m.message for m in report.mismatches]
        assert isinstance(ik.solver, GoalSolver)
        np.testing.assert_array_equal(ik.solver.warm_start, ik.solver.solution_of(setpoint))
    else:
        assert [m.kind for m in report.mismatches] == ['ik']
        assert mismatch in report.mismatches[0].message


def test_a_deadline_stopped_setpoint_the_rule_refuses_is_a_mismatch():
    """Truth: the forward model at no pressure puts the tip ~30 mm from GOAL (tolerance 1 mm)."""
    ik, report = _replay()
    ik.goal(report, _goal_message(*GOAL), 1.0)
    ik.setpoint(report, Float64MultiArray(data=[0.0, 0.0, 0.0, 0.0]), 1.05)
    ik.diagnostics(_ik_report(GOAL, deadline_stopped=True))
    ik.finish(report)
    assert report.deadline_goals == 1 and len(report.mismatches) == 1
    assert 'not acceptable' in report.mismatches[0].message
    assert 'from the goal' in report.mismatches[0].message


def test_a_goal_refused_for_the_deadline_is_no_mismatch_and_keeps_the_warm_start():
    """Truth: ik_node keeps its warm start when it refuses a goal; so does the replay."""
    ik, report = _replay()
    ik.goal(report, _goal_message(0.1, -0.07), 0.5)
    ik.setpoint(report, Float64MultiArray(data=ik.pending.expected.tolist()), 0.55)
    ik.finish(report)
    before = ik.solver.warm_start.copy()
    ik.goal(report, _goal_message(*GOAL), 1.0)  # live: refused, the deadline stopped it
    ik.diagnostics(_ik_report(GOAL, 'goal unreachable: not reached within the 0.1 s deadline',
                              deadline_stopped=True))
    ik.finish(report)
    assert report.ok and report.deadline_goals == 1 and report.goals == 2
    np.testing.assert_array_equal(ik.solver.warm_start, before)
