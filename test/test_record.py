"""
``softarm bringup --record`` and ``softarm record``: rosbag2 MCAP bags that other readers take.

The bag is read back twice, independently: with ``mcap`` + ``mcap_ros2`` (the libraries that
ROS 2's own MCAP plugin and Foxglove build on) and with ``rosbags`` (a separate pure-Python
rosbag2 implementation, which starts from metadata.yaml). Both must decode every message and
agree with each other and with metadata.yaml on topics, types and counts; timestamps rise per
topic; no simulator step and no shape_node prediction is missing (its own published count);
the controller's answers hold the readings' rate x duration within 2 %.

Machine condition: counts are checked against what the stack itself published (its simulated
clock, shape_node's counter), not against 30 Hz of wall time, which a loaded 2-core machine does
not hold (26.7 Hz seen beside other test runs).
"""

from collections import defaultdict
import subprocess
import sys

from bag_runs import arm_goals, arm_recording, record_arm
import numpy as np
import pytest
from softarm_ros.recording.bag import BagReader
import yaml

pytestmark = pytest.mark.ros

SIM_RATE = 30.0  # Hz: sim_hardware_node's step, shape_node's rate (two_segment_arm.yaml)
SIM_TOPICS = ('/softarm/pressure', '/softarm/joint_states', '/softarm/sim/tip_truth')
SHAPE_TOPICS = ('/softarm/shape', '/softarm/tip_pose', '/softarm/shape_markers')
RATED = ('/clock', *SIM_TOPICS, '/softarm/valve_command', *SHAPE_TOPICS)
RATE_TOLERANCE = 0.02
SETTLE = 1.0  # s after the first IK answer before rates are counted


def read_with_mcap_ros2(bag):
    """
    Return topic -> (type, [log time ns]) with every message decoded by mcap_ros2.

    The MCAP metadata records; the simulated times [s] /clock carried; shape_node's (log time,
    shapes_published) reports.
    """
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    (mcap_file,) = bag.glob('*.mcap')
    seen = defaultdict(list)
    types = {}
    clock = []
    published = []
    with open(mcap_file, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None, 'no summary: the file was not closed'
        assert reader.get_header().profile == 'ros2'
        assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
        assert {c.message_encoding for c in summary.channels.values()} == {'cdr'}
        assert all('offered_qos_profiles' in c.metadata for c in summary.channels.values())
        for channel in summary.channels.values():
            types[channel.topic] = summary.schemas[channel.schema_id].name
        for _schema, channel, message, decoded in reader.iter_decoded_messages(
                log_time_order=False):
            assert decoded is not None
            seen[channel.topic].append(message.log_time)
            if channel.topic == '/clock':
                clock.append(decoded.clock.sec + decoded.clock.nanosec * 1e-9)
            if channel.topic == '/diagnostics':
                for status in decoded.status:
                    values = {kv.key: kv.value for kv in status.values}
                    if status.name.endswith('shape_node') and 'shapes_published' in values:
                        published.append((message.log_time, int(values['shapes_published'])))
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    return ({topic: (types[topic], seen.get(topic, [])) for topic in types}, metadata,
            np.array(clock), published)


def read_with_rosbags(bag):
    """Return topic -> (type, [time ns]) with every message deserialized by rosbags."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import get_types_from_msg, get_typestore, Stores

    store = get_typestore(Stores.EMPTY)
    out = {}
    with Reader(bag) as reader:
        for connection in reader.connections:
            store.register(get_types_from_msg(connection.msgdef.data, connection.msgtype))
        times = defaultdict(list)
        for connection, timestamp, raw in reader.messages():
            store.deserialize_cdr(raw, connection.msgtype)
            times[connection.topic].append(timestamp)
        for connection in reader.connections:
            out[connection.topic] = (connection.msgtype, times.get(connection.topic, []))
            assert connection.msgcount == len(out[connection.topic][1])
    return out


def check_recording(recording):
    assert recording.returncode == 0, recording.log
    assert 'Traceback' not in recording.log, recording.log
    bag = recording.bag
    assert sorted(p.name for p in bag.iterdir()) == sorted(['metadata.yaml', f'{bag.name}_0.mcap'])
    assert f'recorded {bag}' in recording.log  # the one-line summary
    by_mcap, records, clock_values, shapes_published = read_with_mcap_ros2(bag)
    by_rosbags = read_with_rosbags(bag)
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    by_metadata = {t['topic_metadata']['name']: (t['topic_metadata']['type'], t['message_count'])
                   for t in info['topics_with_message_count']}
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert set(RATED) <= set(by_mcap)
    assert {t: (ty, len(ts)) for t, (ty, ts) in by_mcap.items()} == by_metadata
    assert {t: (ty, len(ts)) for t, (ty, ts) in by_rosbags.items()} == by_metadata
    assert sum(c for _, c in by_metadata.values()) == info['message_count']
    # the bag's start (which "s since the start" counts from) is its first message, any topic
    first = min(min(stamps) for _, stamps in by_mcap.values() if stamps)
    assert BagReader(bag).start_ns == first == info['starting_time']['nanoseconds_since_epoch']
    for topic, (_, stamps) in by_mcap.items():
        assert all(b >= a for a, b in zip(stamps[:-1], stamps[1:], strict=True)), topic
        assert stamps == sorted(by_rosbags[topic][1]), topic
    # Nothing lost: the simulator advances by one fixed step (1/30 s, rounded to its plant's
    # integration step) per message, and every step is in the bag.
    sim_steps = np.diff(clock_values)
    step = float(np.median(sim_steps))
    assert abs(step * SIM_RATE - 1.0) < 0.01
    assert np.all(np.abs(sim_steps - step) < 1e-6), 'a /clock step is missing'
    # Every sensor report is in the bag: pressure, joint_states and the true tip go out with each
    # /clock step.
    for topic in SIM_TOPICS:
        assert abs(len(by_mcap[topic][1]) - len(clock_values)) <= 1, topic
    # Every prediction is in the bag: shape_node counts what it published (/diagnostics, 1 Hz).
    (t_first, n_first), (t_last, n_last) = shapes_published[0], shapes_published[-1]
    published = n_last - n_first
    assert published > 20 * (t_last - t_first) * 1e-9
    for topic in SHAPE_TOPICS:
        recorded = sum(1 for t in by_mcap[topic][1] if t_first < t <= t_last)
        assert abs(recorded - published) <= max(2, RATE_TOLERANCE * published), \
            f'{topic}: {recorded} recorded, {published} published'
    # Rate x duration: the pressure controller answers each reading, from SETTLE s after the
    # first IK answer on (ik_node imports its solver at the first goal, 1.4 s, which holds the
    # planning thread and, on a busy machine, the interpreter).
    settled = by_mcap['/softarm/pressure_setpoint'][1][0] + SETTLE * 1e9
    readings = [t for t in by_mcap['/softarm/pressure'][1] if t >= settled]
    answers = [t for t in by_mcap['/softarm/valve_command'][1] if t >= settled]
    span = (readings[-1] - readings[0]) * 1e-9
    rate = (len(readings) - 1) / span
    assert rate > 0.8 * SIM_RATE, f'the simulator ran at {rate:.1f} Hz'
    assert abs(len(answers) - rate * span - 1) <= RATE_TOLERANCE * rate * span, \
        f'valve_command: {len(answers)} in {span:.1f} s at {rate:.2f} Hz'
    softarm = records['softarm_ros']
    assert softarm['version'] and softarm['profile'].endswith('two_segment_arm.yaml')
    assert 'arm' in yaml.safe_load(softarm['profile_yaml'])
    assert records['rosbag2']['ROS_DISTRO'] == 'jazzy'
    assert info['custom_data']['softarm_ros.version'] == softarm['version']
    # every goal and its IK answer are in the bag
    assert by_metadata['/softarm/tip_goal'][1] == len(recording.goals)
    assert by_metadata['/softarm/pressure_setpoint'][1] == len(recording.goals)


@pytest.mark.slow
@pytest.mark.timeout(420)
def test_a_60_s_recording_with_seven_goals_reads_back_with_two_readers():
    check_recording(arm_recording(60.0, goals=7))


@pytest.mark.timeout(240)
def test_a_short_recording_reads_back_with_two_readers():
    check_recording(arm_recording(12.0, goals=2))


@pytest.mark.timeout(240)
def test_sigint_during_softarm_record_leaves_a_readable_bag(tmp_path):
    """
    A separate ``softarm record`` stopped by Ctrl-C mid-recording.

    Summary, index and metadata.yaml are written, and both readers take the file.
    """
    recording = record_arm(tmp_path / 'bag', 6.0, arm_goals(1),
                           record_args=['--profile', 'two_segment_arm'])
    assert recording.returncode == 0, recording.log
    assert 'recorded ' in recording.log and 'wrote ' in recording.log, recording.log
    by_mcap, records, _, _ = read_with_mcap_ros2(recording.bag)
    by_rosbags = read_with_rosbags(recording.bag)
    assert {t: len(s) for t, (_, s) in by_mcap.items()} == \
        {t: len(s) for t, (_, s) in by_rosbags.items()}
    assert len(by_mcap['/softarm/pressure'][1]) > 60  # > 2 s of readings at 30 Hz
    assert records['softarm_ros']['profile'].endswith('two_segment_arm.yaml')


def test_record_refuses_an_existing_bag_directory(tmp_path):
    (tmp_path / 'old.txt').write_text('keep me')
    proc = subprocess.run([sys.executable, '-m', 'softarm_ros.cli', 'record', '-o',
                           str(tmp_path), '--duration', '1'],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1
    assert proc.stderr.strip().startswith('softarm: error:') and \
        len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert (tmp_path / 'old.txt').read_text() == 'keep me'


def test_message_definitions_are_rosbag2_s_concatenated_msg_files():
    """Schema text: the .msg file, then each dependency once after an 80-'=' separator."""
    from softarm_ros.recording.msgdefs import full_text, SEPARATOR

    text = full_text('geometry_msgs/msg/PoseStamped')
    sections = text.split(f'\n{SEPARATOR}\nMSG: ')
    names = [s.split('\n', 1)[0] for s in sections[1:]]
    assert names == ['geometry_msgs/Pose', 'geometry_msgs/Point', 'geometry_msgs/Quaternion',
                     'std_msgs/Header', 'builtin_interfaces/Time']
    assert sections[0].rstrip().endswith('Pose pose')
