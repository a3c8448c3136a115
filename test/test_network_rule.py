"""The network rule: every process that starts rclpy keeps DDS discovery on loopback."""

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_discovery_range_is_localhost():
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'


def test_domain_id_is_set_and_valid():
    # 0..101: DDS ports below Linux's ephemeral range; 42 is left to a user's bringup
    assert 0 <= int(os.environ['ROS_DOMAIN_ID']) <= 101
    assert int(os.environ['ROS_DOMAIN_ID']) != 42


def test_ci_and_makefile_set_the_rule():
    for name in ('Makefile', '.ci/run'):
        text = (ROOT / name).read_text()
        assert 'ROS_AUTOMATIC_DISCOVERY_RANGE' in text and 'LOCALHOST' in text, name
