"""``softarm demo``: the full stack in simulation, as ``make demo`` runs it (subprocess)."""

import json
import os
import subprocess
import sys

import pytest


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_full_stack_demo_reaches_every_goal_and_saves_the_plot(tmp_path):
    """Every Fig. 4-like goal reached by the simulated true tip within 2 mm; exit 0; a PNG.

    Started without ROS_AUTOMATIC_DISCOVERY_RANGE: the demo sets LOCALHOST itself.
    """
    env = dict(os.environ)
    env.pop('ROS_AUTOMATIC_DISCOVERY_RANGE')
    run = subprocess.run([sys.executable, '-m', 'softarm_ros.cli', 'demo', '--json',
                          '--out', str(tmp_path)], capture_output=True, text=True, env=env,
                         timeout=280)
    assert run.returncode == 0, run.stderr
    assert 'Traceback' not in run.stderr
    result = json.loads(run.stdout.strip().splitlines()[-1])
    assert result['ok'] and len(result['goals']) == 7
    assert max(result['error']) <= result['tolerance'] == pytest.approx(2e-3)
    assert all(t <= 5.0 for t in result['settle_time'])
    assert (tmp_path / 'demo_arm_stack.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
