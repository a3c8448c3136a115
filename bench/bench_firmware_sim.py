"""Firmware in the loop: simavr harness speed and command -> report round trip per board.

* ``harness`` rows: simulated clock rate of firmware/sim/simavr_board running the firmware
  unthrottled (``--speed 1000``) for 2 s wall time, against the 16 MHz real-time baseline
  (ratio > 1: headroom for the real-time throttle on this machine).
* ``round trip`` rows: a host (pyserial + protocol decoder) sends a Heartbeat and waits for
  the first SensorReport acknowledging it, on the Python simulated board (baseline) and the
  firmware under simavr. Both model a 115200 baud UART, so the floor is the two frames' wire
  time (10 bits per byte).
"""

from __future__ import annotations

import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import serial

from softarm_ros.hardware import protocol as p
from softarm_ros.hardware import simavr
from softarm_ros.hardware.board import HardwareParams
from softarm_ros.hardware.sim_arduino import SimArduino

NAME = 'firmware_sim'
TITLE = 'Firmware in the loop: simavr speed, command -> report round trip per board'
BAUD = 115200  # bit/s


def _round_trips(link: str, n: int) -> np.ndarray:
    port = serial.Serial(link, BAUD, timeout=0.01)
    decoder = p.FrameDecoder()
    try:
        times = []
        for seq in range(n + 3):
            port.write(p.encode(p.Heartbeat(), seq=seq % 256))
            start = time.perf_counter()
            deadline = start + 1.0
            done = False
            while not done and time.perf_counter() < deadline:
                for m in decoder.feed(port.read(max(1, port.in_waiting))):
                    if isinstance(m, p.SensorReport) and m.ack_seq == seq % 256:
                        done = True
            if done and seq >= 3:  # the first three warm up
                times.append(time.perf_counter() - start)
            time.sleep(0.02)
        return np.asarray(times)
    finally:
        port.close()


def run(quick: bool) -> list[dict]:
    missing = simavr.missing_tools()
    if missing:
        return [{'case': 'skipped', 'reason': f'missing: {missing}'}]
    n = 50 if quick else 300
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        harness = simavr.build_harness(Path(tmp) / 'harness')
        elfs = simavr.build_firmware(Path(tmp) / 'fw')
        for mcu, elf in elfs.items():
            proc = subprocess.Popen([str(harness), '--mcu', mcu, '--link', f'{tmp}/{mcu}',
                                     '--speed', '1000', str(elf)], stdin=subprocess.PIPE,
                                    stdout=subprocess.PIPE, text=True)
            time.sleep(2.0)
            out = proc.communicate('QUIT\n', timeout=10)[0]
            cycles = int([line for line in out.splitlines() if line.startswith('EXIT')][0]
                         .split()[2])
            rate = cycles / 2.0
            rows.append({'case': f'harness {mcu} unthrottled', 'mhz': rate / 1e6,
                         'ratio_vs_real_time': rate / simavr.CPU_HZ})
        wire = (len(p.encode(p.Heartbeat())) + len(p.encode(p.SensorReport(
            pressures=(0.0,) * 4, encoder_counts=(0,))))) * 10 / BAUD
        sim = SimArduino(HardwareParams(), link=f'{tmp}/py').start()
        try:
            base = _round_trips(sim.link, n)
        finally:
            sim.stop()
        rows.append({'case': 'round trip python board (baseline)',
                     'median_s': float(np.median(base)),
                     'p99_s': float(np.percentile(base, 99)), 'n': len(base),
                     'wire_floor_s': wire})
        for mcu, elf in elfs.items():
            with simavr.SimavrBoard(elf, f'{tmp}/fw-{mcu}', mcu=mcu, harness=harness) as board:
                rt = _round_trips(board.link, n)
            rows.append({'case': f'round trip firmware {mcu} (simavr)',
                         'median_s': float(np.median(rt)), 'p99_s': float(np.percentile(rt, 99)),
                         'n': len(rt), 'ratio_vs_python': float(np.median(rt) / np.median(base)),
                         'wire_floor_s': wire})
    return rows
