"""
One report period of a simulated bench (sim/sampling.py): the oversampled reading and the lag.

Truths: the exact solution of a first-order lag under a constant input, x(t) = u + (x0 - u)
exp(-t / tau); the chunk-by-chunk recurrence the benches ran before it was vectorised; the
plant's own trace.
"""

import copy
import math

import numpy as np
from softarm_ros.sim.pneumatics import PneumaticParams, PneumaticPlant
from softarm_ros.sim.sampling import lag_through, oversampled_period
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
