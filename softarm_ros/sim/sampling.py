"""
One report period of a simulated bench: the plant run, its oversampled reading, a lagged input.

Shared by the benches that report chamber pressures the way the valve board does
(:class:`~softarm_ros.sim.arm.ArmBench`, :class:`~softarm_ros.sim.bench.ChamberBench`): the
period is split into ``oversample`` chunks of whole plant steps, as evenly as possible; the
sensor reads the chamber at the end of each chunk, and the reported pressure is the mean of
those readings (an oversampled ADC). Vectorised: one plant run and one sensor call per period
(the sensor's generator draws the same numbers, in the same order, as one call per chunk).

Units: s, Pa.
"""

from __future__ import annotations

import math

import numpy as np

# Readings per 30 Hz report period that the valve board averages: the firmware reads each
# chamber every ~0.45 ms and reports the last period's mean; hardware/sim_arduino.py reads it
# every 0.5 ms (66 per period). A bench that averaged fewer would report 3x the board's noise.
BOARD_OVERSAMPLE = 66


def oversampled_period(plant, sensor, duration: float, oversample: int
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Run ``plant`` ``duration`` [s] (whole steps, at least one); read it ``oversample`` times.

    At most one reading per plant step: a plant whose step is coarser than the readings' spacing
    is read once per step (its time is never stretched to fit the readings). Returns
    ``(reading (N,) [Pa], chamber gauge pressures at each chunk's end (M, N) [Pa], chunk
    lengths (M,) [s])``, M = min(oversample, steps).
    """
    step = plant.params.step
    total = max(1, int(round(duration / step)))
    count = min(int(oversample), total)
    bounds = np.round(np.linspace(0, total, count + 1)).astype(int)
    trace = plant.advance_trace(total * step)
    ends = trace[bounds[1:] - 1]
    readings = sensor.measure(ends)
    return readings.mean(axis=0), ends, np.diff(bounds) * step


def lag_through(state: np.ndarray, inputs: np.ndarray, lengths: np.ndarray,
                time_constant: float) -> np.ndarray:
    """
    Return a first-order lag's state after ``inputs`` (M, K), each held for ``lengths`` (M,) [s].

    tau x' = u - x, solved exactly per chunk: x <- r x + (1 - r) u with r = exp(-h / tau);
    over all chunks, x = (prod r) x0 + sum_j (1 - r_j) (prod_{i > j} r_i) u_j.
    """
    lengths = np.asarray(lengths, dtype=float)
    after = np.concatenate([np.cumsum(lengths[::-1])[::-1][1:], [0.0]])  # time after chunk j
    weights = -np.expm1(-lengths / time_constant) * np.exp(-after / time_constant)
    return math.exp(-float(lengths.sum()) / time_constant) * np.asarray(state, dtype=float) \
        + weights @ np.asarray(inputs, dtype=float)


def lag_mean_through(state: np.ndarray, inputs: np.ndarray, lengths: np.ndarray,
                     time_constant: float) -> tuple[np.ndarray, np.ndarray]:
    """
    Return a first-order lag's state after ``inputs`` (M, K) and its time-mean over them.

    Each input ``u_j`` is held for ``lengths[j]`` [s] (as :func:`lag_through`). Within chunk j,
    starting from ``s_j``, x(t) = u_j + (s_j - u_j) exp(-t / tau), so its integral over the
    chunk is u_j h_j + (s_j - u_j) tau (1 - r_j), r_j = exp(-h_j / tau); the chunk starts
    s_j = exp(-L_j / tau) x0 + sum_{i < j} (1 - r_i) exp(-(L_j - L_{i+1}) / tau) u_i, with L_j
    the chunk's start time. The mean is what the elastomer's shape averages to over a report
    period: with the valves' PWM, the instantaneous state ripples at the PWM frequency about it.
    """
    lengths = np.asarray(lengths, dtype=float)
    inputs = np.asarray(inputs, dtype=float)
    state = np.asarray(state, dtype=float)
    starts = np.concatenate([[0.0], np.cumsum(lengths)])  # L_0 .. L_M
    decay = -np.expm1(-lengths / time_constant)  # 1 - r_j
    gap = starts[:-1, None] - starts[None, 1:]  # L_j - L_{i+1}
    weights = np.where(gap >= 0.0, decay[None, :] * np.exp(-np.maximum(gap, 0.0) /
                                                           time_constant), 0.0)
    chunk_starts = np.exp(-starts[:-1, None] / time_constant) * state + weights @ inputs
    integral = lengths @ inputs + (time_constant * decay) @ (chunk_starts - inputs)
    return lag_through(state, inputs, lengths, time_constant), integral / float(starts[-1])
