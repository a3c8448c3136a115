"""
Every written file is announced, and long commands show progress on a terminal.

Every file a command writes is announced (``wrote PATH`` on stderr), and commands that run
for seconds show progress on stderr when it is a terminal -- and only then.

Real ``python -m softarm_ros.cli`` processes; the terminal is a real pseudo-terminal.
"""

from __future__ import annotations

import os
import select
import subprocess
import sys


def softarm(*args, timeout=120.0, **kwargs):
    return subprocess.run([sys.executable, '-m', 'softarm_ros.cli', *args], text=True,
                          timeout=timeout, env=os.environ.copy(), **kwargs)


def wrote(stderr: str) -> list[str]:
    return [line[len('wrote '):] for line in stderr.splitlines() if line.startswith('wrote ')]


def test_sim_extensor_announces_the_csv_and_the_plot(tmp_path):
    csv = tmp_path / 'ext_run.csv'
    done = softarm('sim', 'extensor', '--duration', '2', '--csv', str(csv), '--plot',
                   capture_output=True)
    assert done.returncode == 0, done.stderr
    assert wrote(done.stderr) == [str(csv), str(tmp_path / 'ext_run.png')]
    assert (tmp_path / 'ext_run.png').stat().st_size > 1000


def test_sim_joint_and_shape_planar_announce_their_files(tmp_path):
    csv, png = tmp_path / 'j.csv', tmp_path / 'j.png'
    done = softarm('sim', 'joint', '--controller', 'sm', '--reference', 'step', '--duration',
                   '1', '--csv', str(csv), '--plot', str(png), capture_output=True)
    assert done.returncode == 0, done.stderr
    assert wrote(done.stderr) == [str(csv), str(png)]
    module = tmp_path / 'module.png'
    done = softarm('shape', 'planar', '--pressures-bar', '1.0', '0', '0', '-0.8', '--plot',
                   str(module), '--json', capture_output=True)
    assert done.returncode == 0, done.stderr
    assert wrote(done.stderr) == [str(module)] and module.exists()


def test_progress_on_a_terminal_not_in_a_pipe(tmp_path):
    args = ('calibrate', 'feedforward', '--duties', '12', '--hold', '6', '--json')
    piped = softarm(*args, capture_output=True)
    assert 'running' not in piped.stderr and 'softarm calibrate' not in piped.stderr

    master, slave = os.openpty()
    try:
        done = softarm(*args, stdout=subprocess.PIPE, stderr=slave)
        os.close(slave)
        slave = None
        chunks = []
        while True:
            try:
                chunk = os.read(master, 4096)
            except OSError:  # EIO: the terminal's other end is closed and drained
                break
            if not chunk:
                break
            chunks.append(chunk)
    finally:
        if slave is not None:
            os.close(slave)
        os.close(master)
    terminal = b''.join(chunks).decode().replace('\r\n', '\n')
    assert done.returncode == piped.returncode, terminal
    lines = [line for line in terminal.splitlines() if line.startswith('softarm calibrate')]
    assert lines, terminal
    # A fast machine finishes within one period, so "running" lines may be absent; the
    # closing line is always there (the period itself is checked in the test below).
    assert lines[-1].startswith('softarm calibrate feedforward: done in ')
    assert all(line.startswith('softarm calibrate feedforward: running, ') and
               line.endswith(' s') for line in lines[:-1]), terminal
    assert done.stdout == piped.stdout  # the result itself is the same


def test_progress_lines_come_every_period_on_a_terminal():
    """
    Check the progress helper's period on a real pseudo-terminal.

    A 0.2 s period around 0.7 s of work: three 'running' lines (due at 0.2, 0.4 and 0.6 s), then
    'done'. Truth: the period and the work's length.

    Machine condition: the line thread runs within 0.1 s of each due time (the suite on the
    2-core machine, also beside two CPU burners).
    """
    import time

    from softarm_ros.commands._common import progress

    master, slave = os.openpty()
    stream = os.fdopen(slave, 'w')
    try:
        assert stream.isatty()
        with progress('test', period=0.2, stream=stream):
            time.sleep(0.7)
        stream.flush()
        # One read returns what the pty has delivered so far (in CI once without the last
        # line): read until the 'done' line has come.
        text = ''
        deadline = time.monotonic() + 5.0
        while 'done' not in text and time.monotonic() < deadline:
            if select.select([master], [], [], 0.1)[0]:
                text += os.read(master, 4096).decode()
        text = text.replace('\r\n', '\n')
    finally:
        stream.close()
        os.close(master)
    lines = text.splitlines()
    assert [line.rsplit(',', 1)[0] for line in lines[:-1]] == ['softarm test: running'] * 3, text
    assert lines[-1].startswith('softarm test: done in 0.'), text
