"""
The network rule: every process that starts rclpy keeps DDS discovery on loopback.

The children below start from an environment without the rule's variables and report what
rclpy started with: the discovery range as the C library's ``getenv`` sees it when
``rclpy.init`` runs (rcl reads it there) and the domain id of the initialised context. A child
whose range is not LOCALHOST at that moment refuses to start rclpy, so a broken rule fails the
test without any DDS traffic (``rclpy.init`` alone opens no socket; no node is created).
"""

import json
import os
from pathlib import Path
import subprocess
import sys

from conftest import domain_for, TEST_DOMAINS, USER_DOMAIN
import pytest

ROOT = Path(__file__).resolve().parent.parent
CONFTEST = Path(__file__).resolve().parent / 'conftest.py'
RULE_VARIABLES = ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID', 'SOFTARM_TEST_DOMAIN_ID',
                  'PYTEST_XDIST_WORKER')

# Runs in the child after its own setup (``setup``, below): wraps rclpy.init so that the
# environment is read at the moment rclpy starts, and refuses to start it off loopback.
CHILD = """
import ctypes, json, os, sys
import rclpy

libc = ctypes.CDLL(None)
libc.getenv.restype = ctypes.c_char_p
real_init = rclpy.init
seen = {}


def guarded_init(*args, **kwargs):
    value = libc.getenv(b'ROS_AUTOMATIC_DISCOVERY_RANGE')
    seen['range'] = value.decode() if value is not None else None
    if seen['range'] != 'LOCALHOST':
        print(json.dumps(seen))
        os._exit(3)
    real_init(*args, **kwargs)
    seen['domain'] = rclpy.get_default_context().get_domain_id()


rclpy.init = guarded_init
seen['pid'] = os.getpid()
"""


def _child(setup: str, **env) -> dict:
    """
    Run CHILD then ``setup`` in a fresh interpreter without the rule's variables (plus ``env``).

    Return what it saw.
    """
    environ = {k: v for k, v in os.environ.items() if k not in RULE_VARIABLES}
    environ.update(env)
    code = CHILD + setup + '\nprint(json.dumps(seen))\n'
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            env=environ, cwd=ROOT, timeout=120)
    assert result.returncode in (0, 3), result.stderr
    return json.loads(result.stdout.strip().splitlines()[-1])


def test_domain_for_stays_in_the_test_range_and_off_the_user_domain():
    domains = [domain_for(pid) for pid in [*range(0, 5000), 2**22 - 1, 2**31 - 1]]
    assert set(domains) <= set(TEST_DOMAINS) - {USER_DOMAIN}
    # spread over every test domain, so that concurrent runs rarely share one
    assert set(domains) == set(TEST_DOMAINS) - {USER_DOMAIN}


def test_the_workers_of_one_xdist_run_get_different_domains():
    for parent in [*range(0, 200), 2**22 - 1]:
        domains = [domain_for(parent + 1 + n, worker=f'gw{n}', parent=parent) for n in range(4)]
        assert len(set(domains)) == 4, (parent, domains)
        assert set(domains) <= set(TEST_DOMAINS) - {USER_DOMAIN}


@pytest.mark.parametrize('forced, expected', [('7', 7), ('0', 0), ('101', 101),
                                              ('102', None), ('-1', None), ('x', None)])
def test_a_forced_domain_is_used_only_inside_0_101(forced, expected):
    pid = 12345
    assert domain_for(pid, forced) == (domain_for(pid) if expected is None else expected)


def test_tests_start_rclpy_on_loopback_in_their_own_domain():
    """A process set up as pytest sets up a test session (conftest loaded first)."""
    seen = _child(f'import runpy\nrunpy.run_path({str(CONFTEST)!r})\nrclpy.init()\n')
    assert seen['range'] == 'LOCALHOST'
    assert seen['domain'] == domain_for(seen['pid'])
    assert seen['domain'] in TEST_DOMAINS and seen['domain'] != USER_DOMAIN


def test_node_executables_start_rclpy_on_loopback():
    """
    The node template (every node executable).

    run_node applies the rule before rclpy.init; the node refuses to start once rclpy is up, so
    run_node returns 1.
    """
    seen = _child('from softarm_ros.nodes.runtime import run_node\n'
                  'def refuse():\n'
                  '    raise ValueError("reported")\n'
                  'seen["status"] = run_node(refuse)\n')
    assert seen == {'pid': seen['pid'], 'range': 'LOCALHOST', 'domain': USER_DOMAIN,
                    'status': 1}


@pytest.mark.parametrize('explicit_domain', [None, '7'])
def test_demo_and_benchmarks_start_rclpy_on_loopback_in_a_private_domain(explicit_domain):
    """The demo and the benchmarks: a private domain 61..100 unless one is given."""
    env = {} if explicit_domain is None else {'ROS_DOMAIN_ID': explicit_domain}
    seen = _child('from softarm_ros.nodes.runtime import ensure_network_env\n'
                  'ensure_network_env(private_domain=True)\n'
                  'rclpy.init()\n', **env)
    assert seen['range'] == 'LOCALHOST'
    if explicit_domain is None:
        assert 61 <= seen['domain'] <= 100
        assert seen['domain'] not in TEST_DOMAINS
    else:
        assert seen['domain'] == int(explicit_domain)


def test_ensure_network_env_fills_in_only_what_is_unset():
    from softarm_ros.nodes.runtime import ensure_network_env

    assert ensure_network_env({}) == {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                                      'ROS_DOMAIN_ID': str(USER_DOMAIN)}
    explicit = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF', 'ROS_DOMAIN_ID': '7'}
    assert ensure_network_env(dict(explicit), private_domain=True) == explicit


def test_ci_and_makefile_set_the_rule():
    for name in ('Makefile', '.ci/run'):
        text = (ROOT / name).read_text()
        assert 'ROS_AUTOMATIC_DISCOVERY_RANGE' in text and 'LOCALHOST' in text, name
