"""The PWM valve / chamber plant (paper 002, section 4, Fig. 11a) and the sensor models."""

import numpy as np
import pytest

from softarm_ros.sim.pneumatics import PneumaticParams, PneumaticPlant, flow_function
from softarm_ros.sim.sensors import Sensor, SensorParams, encoder_params, quantise


def test_flow_function_is_continuous_and_monotone():
    """ISO 6358: ψ = 1 when choked, 0 at equal pressures, decreasing and continuous between."""
    r = np.linspace(0.0, 1.0, 20001)
    psi = flow_function(r, 0.5)
    assert psi[0] == 1.0 and psi[-1] == 0.0
    assert np.all(np.diff(psi) <= 1e-12)
    assert np.max(np.abs(np.diff(psi))) < 1e-2  # no jump at b or at the laminar edge


def test_zero_duty_stays_vented_and_full_duty_reaches_supply():
    """Conservation limits: a vented chamber stays at atmosphere; a 100% valve fills to supply."""
    plant = PneumaticPlant(n_chambers=2)
    plant.set_duty([0.0, 1.0])
    p = plant.advance(2.0)
    assert p[0] == pytest.approx(0.0, abs=1e-9)
    assert p[1] == pytest.approx(plant.params.supply_pressure, rel=1e-3)


def test_steady_pressure_is_monotone_saturating_in_duty():
    """Fig. 11a: steady pressure rises monotonically with duty from 0 to the supply pressure."""
    duties = np.linspace(0.0, 1.0, 11)
    plant = PneumaticPlant(n_chambers=duties.size)
    steady = plant.steady_pressure(duties, settle=2.0, average=0.5)
    assert np.all(np.diff(steady) > 0.0)
    assert steady[0] == pytest.approx(0.0, abs=1.0)
    assert steady[-1] == pytest.approx(plant.params.supply_pressure, rel=1e-3)
    # Saturating: the last 10% of duty adds less pressure than a middle 10% step.
    assert steady[-1] - steady[-2] < steady[6] - steady[5]


def test_short_pulses_below_switching_time_barely_open_the_valve():
    """Paper 002: 1.6 ms switching; a pulse shorter than that cannot open the spool fully."""
    plant = PneumaticPlant()
    pulse = 0.5 * plant.params.switching_time
    plant.set_duty([pulse * plant.params.pwm_frequency])
    max_opening = 0.0
    for _ in range(40):
        plant.advance(plant.params.step)
        max_opening = max(max_opening, float(plant.valve_opening[0]))
    # Half the switching time opens the spool about half way (plus one step of rounding).
    assert max_opening <= 0.5 + plant.params.step / plant.params.switching_time + 1e-9


def test_fill_time_is_tens_of_milliseconds():
    """Order of magnitude: a 20 cm³ chamber on a ~1e-9 m³/(s·Pa) valve fills in ~0.1–0.5 s."""
    plant = PneumaticPlant()
    plant.set_duty([1.0])
    t = 0.0
    while plant.pressure[0] < 0.9 * plant.params.supply_pressure and t < 2.0:
        plant.advance(0.005)
        t += 0.005
    assert 0.05 < t < 0.5


def test_bad_input_is_rejected_and_nan_vents():
    plant = PneumaticPlant(n_chambers=2)
    plant.set_duty([0.5, 0.5])
    with pytest.raises(ValueError, match='expected 2'):
        plant.set_duty([0.5])
    np.testing.assert_array_equal(plant.duty, [0.5, 0.5])
    plant.set_duty([np.nan, 7.0])
    np.testing.assert_array_equal(plant.duty, [0.0, 1.0])
    with pytest.raises(ValueError):
        PneumaticParams(step=0.01)
    with pytest.raises(ValueError, match='unknown'):
        PneumaticParams.from_dict({'supply': 1.0})


def test_same_seed_same_trajectory():
    """Determinism (Gymnasium-style rollout check): equal seeds give identical pressures."""
    runs = []
    for _ in range(2):
        plant = PneumaticPlant(n_chambers=3, seed=7, conductance_spread=0.1)
        plant.set_duty([0.2, 0.5, 0.8])
        runs.append(plant.advance(0.5))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_sensor_quantises_clips_and_is_seeded():
    params = SensorParams(noise_std=1.0, resolution=0.5, lower=0.0, upper=10.0)
    a = Sensor(params, seed=3).measure(np.full(1000, 5.0))
    b = Sensor(params, seed=3).measure(np.full(1000, 5.0))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(a / 0.5, np.round(a / 0.5))
    assert a.min() >= 0.0 and a.max() <= 10.0
    assert abs(a.mean() - 5.0) < 0.1
    step = encoder_params(12).resolution
    assert step == pytest.approx(2 * np.pi / 4096)
    assert quantise(np.array([0.26]), 0.5)[0] == 0.5
