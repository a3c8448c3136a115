"""
``softarm bringup --foxglove`` and ``softarm view``.

A WebSocket client (``websockets``, the Foxglove protocol) subscribes to the scene and chamber
channels, decodes them (protobuf from the advertised FileDescriptorSet, JSON), and finds
shape_node's tip in the scene.
"""

import asyncio
import base64
import json
import re
import signal
import struct
import subprocess
import sys
import time

from geometry_msgs.msg import PointStamped, PoseStamped
import pytest
from ros_harness import RosHarness, wait_until

pytestmark = pytest.mark.ros

WALL_TIMEOUT = 60.0
# foxglove-sdk 0.30 speaks foxglove.sdk.v1 (the foxglove.websocket.v1 framing); offer both.
SUBPROTOCOLS = ['foxglove.sdk.v1', 'foxglove.websocket.v1']
GOAL = (0.1245, -0.0592)  # m


def _message_class(channel):
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    files = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel['schema']))
    pool = descriptor_pool.DescriptorPool()
    for file in files.file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(channel['schemaName']))


async def _watch(port: int, topics: list, count: int, timeout: float) -> dict:
    """Subscribe to ``topics`` and collect ``count`` decoded messages of each."""
    import websockets

    got = {t: [] for t in topics}
    async with websockets.connect(f'ws://127.0.0.1:{port}', subprotocols=SUBPROTOCOLS,
                                  max_size=None) as ws:
        channels, by_subscription = {}, {}
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and any(len(v) < count for v in got.values()):
            try:
                frame = await asyncio.wait_for(ws.recv(), 1.0)
            except asyncio.TimeoutError:
                continue
            if isinstance(frame, str):
                op = json.loads(frame)
                if op['op'] == 'advertise':
                    subscriptions = []
                    for channel in op['channels']:
                        if channel['topic'] in got and channel['topic'] not in channels:
                            channels[channel['topic']] = channel
                            sid = len(by_subscription) + 1
                            by_subscription[sid] = channel
                            subscriptions.append({'id': sid, 'channelId': channel['id']})
                    if subscriptions:
                        await ws.send(json.dumps({'op': 'subscribe',
                                                  'subscriptions': subscriptions}))
                continue
            opcode, sid, _log_time = struct.unpack_from('<BIQ', frame)
            assert opcode == 1
            channel = by_subscription[sid]
            payload = frame[13:]
            if channel['encoding'] == 'protobuf':
                got[channel['topic']].append(_message_class(channel).FromString(payload))
            else:
                got[channel['topic']].append(json.loads(payload))
    return got


def _start(args):
    proc = subprocess.Popen([sys.executable, '-m', 'softarm_ros.cli', *args],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    deadline = time.monotonic() + WALL_TIMEOUT
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        found = re.search(r'ws://127\.0\.0\.1:(\d+)', line)
        if found:
            return proc, int(found.group(1))
        if not line and proc.poll() is not None:
            break
    proc.kill()
    raise AssertionError(f'no Foxglove address from {args}')


def _stop(proc):
    proc.send_signal(signal.SIGINT)
    try:
        out, _ = proc.communicate(timeout=WALL_TIMEOUT)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, out


def _check_view(port, ros, tips):
    goal = PointStamped()
    goal.header.frame_id = 'softarm_base'
    goal.point.x, goal.point.y = GOAL
    # ik_node and the view: the view must see ik_node's setpoint, published once
    ros.wait_for_subscribers('tip_goal', PointStamped, count=2, timeout=WALL_TIMEOUT)
    time.sleep(1.0)  # the view's other subscriptions match about as fast
    # ... but not always: in a fresh-clone CI run (two test workers) ik_node published its one
    # setpoint before it had matched the view's subscription, and the view never saw one. The
    # goal is idempotent, so it is sent again (at most twice more) until the view shows the
    # setpoint, as ros_harness.call re-sends an idempotent request.
    for _ in range(3):
        ros.publish('tip_goal', goal)
        wait_until(lambda: len(tips) > 10, WALL_TIMEOUT, 'tip_pose')
        got = asyncio.run(_watch(port, ['/softarm/scene', '/softarm/chambers'], 20,
                                 WALL_TIMEOUT))
        if got['/softarm/chambers'] and got['/softarm/chambers'][-1]['setpoint'] is not None:
            break
    scenes, chambers = got['/softarm/scene'], got['/softarm/chambers']
    assert len(scenes) >= 20 and len(chambers) >= 20
    recorded = {(m.header.stamp.sec, m.header.stamp.nanosec): m.pose.position
                for m in tips.messages()}
    matched = 0
    for scene in scenes:
        entities = {e.id: e for e in scene.entities}
        assert {'shape', 'tip'} <= set(entities)
        assert all(e.frame_id == 'softarm_base' for e in scene.entities)
        tip = entities['tip']
        position = recorded.get((tip.timestamp.seconds, tip.timestamp.nanos))
        if position is None:
            continue
        sphere = tip.spheres[0].pose.position
        assert abs(sphere.x - position.x) <= 1e-6 and abs(sphere.y - position.y) <= 1e-6 \
            and abs(sphere.z - position.z) <= 1e-6
        line = entities['shape'].lines[0].points
        assert abs(line[-1].x - position.x) <= 1e-6 and abs(line[-1].y - position.y) <= 1e-6
        matched += 1
    assert matched >= 10, f'{matched} scene tips matched a tip_pose stamp'
    assert any('goal' in {e.id for e in s.entities} for s in scenes)
    last = chambers[-1]
    assert len(last['measured']) == 4 and len(last['setpoint']) == 4 and len(last['duty']) == 4


@pytest.mark.timeout(200)
def test_bringup_foxglove_serves_the_scene_and_the_chambers():
    ros = RosHarness()
    tips = ros.record('tip_pose', PoseStamped)
    proc, port = _start(['bringup', 'two_segment_arm', '--sim', '--foxglove', '0'])
    try:
        _check_view(port, ros, tips)
    finally:
        status, _ = _stop(proc)
        ros.shutdown()
    assert status == 0


@pytest.mark.timeout(200)
def test_softarm_view_watches_a_running_stack():
    ros = RosHarness()
    tips = ros.record('tip_pose', PoseStamped)
    stack = subprocess.Popen([sys.executable, '-m', 'softarm_ros.cli', 'bringup',
                              'two_segment_arm', '--sim'],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    view = None
    try:
        view, port = _start(['view', '--port', '0'])
        _check_view(port, ros, tips)
    finally:
        if view is not None:
            status, out = _stop(view)
        _stop(stack)
        ros.shutdown()
    assert status == 0 and 'scenes' in out
