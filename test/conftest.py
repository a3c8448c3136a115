"""Test-wide setup. The network rule comes first: DDS discovery stays on 127.0.0.1.

These variables must be set before any test imports rclpy, so they are set at import of this
file, which pytest loads before collecting any test module. Each pytest process picks its own
domain id (unless one is given) so that concurrent runs on one machine do not see each other.
"""

import os

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
# Always a per-process domain, also under `make test`, whose exported default (42) is the same
# for every run on the machine: two concurrent runs on one domain see each other's nodes (seen:
# one run's valve_command stream driving another run's simulator). SOFTARM_TEST_DOMAIN_ID
# forces a given id.
os.environ['ROS_DOMAIN_ID'] = os.environ.get('SOFTARM_TEST_DOMAIN_ID',
                                             str(100 + os.getpid() % 100))
# Per-process domain ids must stay in the range Fast DDS maps to valid ports (0..232).
if not 0 <= int(os.environ['ROS_DOMAIN_ID']) <= 232:
    os.environ['ROS_DOMAIN_ID'] = str(100 + os.getpid() % 100)
os.environ.setdefault('MPLBACKEND', 'Agg')
