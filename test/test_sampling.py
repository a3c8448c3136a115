"""
One report period of a simulated bench (sim/sampling.py): the oversampled reading and the lag.

Truths: the exact solution of a first-order lag under a constant input, x(t) = u + (x0 - u)
exp(-t / tau), and its time-mean u + (x0 - u) tau / T (1 - exp(-T / tau)); the chunk-by-chunk
recurrence the benches ran before it was vectorised; numerical quadrature (scipy) of the
piecewise exact solution; the plant's own trace.
"""

import copy
import math

import numpy as np
from scipy.integrate import quad
from softarm_ros.sim.pneumatics import PneumaticParams, PneumaticPlant
from softarm_ros.sim.sampling import lag_mean_through, lag_through, oversampled_period
from softarm_ros.sim.sensors import Sensor, SensorParams


def test_lag_under_a_constant_input_is_the_exact_exponential():
    lengths = np.array([0.003, 0.0005, 0.011, 0.0042])  # uneven chunks [s]
    u = np.array([[2000.0, -500.0]] * lengths.size)
    x = lag_through(np.array([100.0, 300.0]), u, lengths, 0.1)
    expected = u[0] + (np.array([100.0, 300.0]) - u[0]) * math.exp(-lengths.sum() / 0.1)
    np.testing.assert_allclose(x, expected, rtol=1e-12)


def test_lag_equals_the_chunk_by_chunk_recurrence():
    rng = np.random.default_rng(4)
    lengths = rng.uniform(1e-4, 5e-3, 66)
    u = rng.normal(0.0, 1e4, (66, 3))
    state = rng.normal(0.0, 1e3, 3)
    x = state.copy()
    for h, row in zip(lengths, u, strict=True):
        x = x + (1.0 - math.exp(-h / 0.07)) * (row - x)
    np.testing.assert_allclose(lag_through(state, u, lengths, 0.07), x, rtol=1e-12, atol=1e-9)


def test_lag_mean_under_a_constant_input_is_the_exact_mean():
    lengths = np.array([0.003, 0.0005, 0.011, 0.0042])
    u = np.array([[2000.0, -500.0]] * lengths.size)
    x0 = np.array([100.0, 300.0])
    end, mean = lag_mean_through(x0, u, lengths, 0.1)
    total = lengths.sum()
    np.testing.assert_allclose(end, lag_through(x0, u, lengths, 0.1), rtol=1e-12)
    np.testing.assert_allclose(mean, u[0] + (x0 - u[0]) * 0.1 / total *
                               -math.expm1(-total / 0.1), rtol=1e-12)


def test_lag_mean_is_the_quadrature_of_the_piecewise_solution():
    rng = np.random.default_rng(5)
    tau, lengths = 0.07, rng.uniform(1e-4, 5e-3, 20)
    u, x0 = rng.normal(0.0, 1e4, 20), 300.0
    starts = np.concatenate([[0.0], np.cumsum(lengths)])
    chunk_start = [x0]
    for h, uj in zip(lengths, u, strict=True):
        chunk_start.append(uj + (chunk_start[-1] - uj) * math.exp(-h / tau))

    def x(t):
        j = min(int(np.searchsorted(starts, t, side='right')) - 1, lengths.size - 1)
        return u[j] + (chunk_start[j] - u[j]) * math.exp(-(t - starts[j]) / tau)

    integral = sum(quad(x, a, b)[0] for a, b in zip(starts[:-1], starts[1:], strict=True))
    _, mean = lag_mean_through(np.array([x0]), u[:, None], lengths, tau)
    np.testing.assert_allclose(mean, [integral / starts[-1]], rtol=1e-9)


def test_reading_is_the_mean_of_the_plant_at_each_chunks_end_and_draws_as_per_chunk_calls():
    plant = PneumaticPlant(PneumaticParams(), n_chambers=2)
    plant.set_duty([0.6, 0.3])
    twin = copy.deepcopy(plant)
    sensor = Sensor(SensorParams(noise_std=300.0), seed=5)
    reading, ends, lengths = oversampled_period(plant, sensor, 1.0 / 30.0, 8)
    assert lengths.shape == (8,) and math.isclose(lengths.sum(), 133 * plant.params.step)
    # The same period chunk by chunk: the same pressures, the same noise, the same mean.
    per_chunk = Sensor(SensorParams(noise_std=300.0), seed=5)
    rows = [twin.advance(h) for h in lengths]
    np.testing.assert_allclose(ends, rows, rtol=1e-12)
    np.testing.assert_allclose(reading, np.mean([per_chunk.measure(r) for r in rows], axis=0),
                               rtol=1e-12)
    assert plant.time == twin.time


def test_more_readings_than_steps_read_once_per_step_and_keep_the_plants_time():
    plant = PneumaticPlant(PneumaticParams(), n_chambers=1)
    _, ends, lengths = oversampled_period(plant, Sensor(), 2 * plant.params.step, 5)
    assert ends.shape == (2, 1) and np.allclose(lengths, plant.params.step)
    assert math.isclose(plant.time, 2 * plant.params.step)
