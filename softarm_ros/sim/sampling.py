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


def oversampled_period(plant, sensor, duration: float, oversample: int
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Run ``plant`` for ``duration`` [s] and read it ``oversample`` times.

    At least ``oversample`` plant steps are run (one per reading). Returns ``(reading (N,)
    [Pa], chamber gauge pressures at each chunk's end (oversample, N) [Pa], chunk lengths
    (oversample,) [s])``.
    """
    step = plant.params.step
    total = max(int(oversample), int(round(duration / step)))
    bounds = np.round(np.linspace(0, total, int(oversample) + 1)).astype(int)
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
