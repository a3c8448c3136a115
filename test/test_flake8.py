# Copyright 2017 Open Source Robotics Foundation, Inc.
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

from pathlib import Path
import re
import subprocess
import sys

import pytest

# ament_flake8 in a fresh interpreter: flake8 forks a pool of workers, and a worker forked from
# this test process, which by then has run rclpy nodes, DDS threads and child processes, hung
# (test_flake8 timed out after the serial-bridge tests in one process, 2026-12-25).
FLAKE8 = ('import sys\n'
          'from ament_flake8.main import main_with_errors\n'
          'rc, errors = main_with_errors(argv=[])\n'
          'print("\\n".join(errors))\n'
          'sys.exit(rc)\n')


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    proc = subprocess.run([sys.executable, '-c', FLAKE8], capture_output=True, text=True,
                          cwd=Path(__file__).resolve().parents[1], timeout=280)
    errors = [line for line in proc.stdout.splitlines() if re.search(r': [A-Z]\d{3} ', line)]
    assert proc.returncode == 0, \
        'Found %d code style errors / warnings:\n' % len(errors) + \
        proc.stdout + proc.stderr[-2000:]
