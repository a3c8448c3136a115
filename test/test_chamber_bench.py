"""
ChamberBench: the simulated chambers of robots whose shape follows from pressures alone.

Truths: the shared plant's own steady state (``PneumaticPlant.steady_pressure``: the bench adds
only the sensor, whose noise averages out); atmosphere after venting (mass conservation: no
inflow, open exhaust); the chamber orders the shape predictors read (models/predictors.py);
determinism by seed.
"""

import copy

import numpy as np
import pytest
from softarm_ros.models.planar_module import PlanarModule
from softarm_ros.models.predictors import predictor_for
from softarm_ros.models.timoshenko import TimoshenkoSegment
from softarm_ros.profile import load_profile, ProfileError
from softarm_ros.sim.bench import build_bench, CHAMBER_ROBOTS, ChamberBench, pneumatic_params
from softarm_ros.sim.pneumatics import PneumaticPlant
from softarm_ros.sim.sensors import SensorParams

PROFILES = ['planar_module', 'timoshenko_segment', 'extensor_arm']
STEP = 1.0 / 30.0  # s, one report period of these profiles
DUTIES = {  # distinct duties per chamber, 0..1
    'planar_module': [0.0, 0.15, 0.3, 0.45, 0.6, 0.75, 0.9, 1.0],
    'timoshenko_segment': [0.2, 0.5, 0.8],
    'extensor_arm': [0.1, 0.4, 0.7, 1.0],
}


def _run(bench: ChamberBench, duration: float) -> np.ndarray:
    """Return readings of ``duration`` s of steps, shape (n_steps, N) [Pa]."""
    return np.array([bench.step(bench.duty, STEP).pressure
                     for _ in range(int(round(duration / STEP)))])


@pytest.mark.parametrize('name', PROFILES)
def test_profile_builds_a_chamber_bench_in_the_order_shape_node_reads(name):
    """build_bench picks ChamberBench; its chamber count is the predictor's and the board's."""
    profile = load_profile(name)
    bench = build_bench(profile, seed=0)
    model, n_chambers, _ = predictor_for(profile)
    assert isinstance(bench, ChamberBench)
    assert bench.chambers == CHAMBER_ROBOTS[model][1]
    assert bench.n_valves == n_chambers == profile['hardware']['valves'] \
        == profile['hardware']['sensors']
    reading = bench.step(bench.duty, STEP)
    assert reading.joint_names == () and reading.joint_positions.shape == (0,)
    assert reading.tip is None and reading.pressure.shape == (n_chambers,)


@pytest.mark.parametrize('name', PROFILES)
def test_steady_reading_equals_the_plants_steady_pressure(name):
    """
    Truth: PneumaticPlant.steady_pressure of the profile's chambers for the same duties.

    1 s of readings after 3 s of settling; the mean of 30 x 33 readings (the profile's 66, one
    per 1 ms plant step) has noise 300 Pa / sqrt(990) = 10 Pa and the 10-bit quantisation
    (0.2-0.7 kPa steps) is dithered by that noise, so 0.5 kPa covers sampling the PWM ripple at
    33 points per period.
    """
    profile = load_profile(name)
    bench = build_bench(profile, seed=3)
    duty = DUTIES[name]
    bench.set_duty(duty)
    _run(bench, 3.0)
    measured = _run(bench, 1.0).mean(axis=0)
    expected = PneumaticPlant(pneumatic_params(profile), len(duty)).steady_pressure(duty)
    np.testing.assert_allclose(measured, expected, atol=500.0)
    assert np.all(np.diff(expected) > 0.0)  # the duties really give distinct pressures


def test_vent_returns_every_chamber_to_atmosphere():
    """Truth: with the exhaust open and the inlet shut the chambers empty to 0 Pa gauge."""
    bench = build_bench(load_profile('planar_module'), seed=0)
    bench.set_duty(np.ones(bench.n_valves))
    _run(bench, 1.0)
    assert np.all(bench.true_pressure > 200e3)
    bench.vent()
    _run(bench, 2.0)
    np.testing.assert_allclose(bench.true_pressure, 0.0, atol=100.0)
    np.testing.assert_array_equal(bench.plant.duty, 0.0)


def test_nan_duty_vents_that_chamber_and_duties_are_clipped():
    bench = build_bench(load_profile('timoshenko_segment'), seed=0)
    bench.step([np.nan, 1.7, -0.3], STEP)
    np.testing.assert_array_equal(bench.plant.duty, [0.0, 1.0, 0.0])


@pytest.mark.parametrize('duty', [[0.5, 0.5], [0.5] * 4, [[0.5, 0.5, 0.5]] * 2])
def test_wrong_length_duty_raises_and_changes_nothing(duty):
    """A wrong duty vector is refused; the bench then steps exactly like an untouched twin."""
    profile = load_profile('timoshenko_segment')
    bench, twin = build_bench(profile, seed=5), build_bench(profile, seed=5)
    for b in (bench, twin):
        b.set_duty([0.3, 0.6, 0.9])
    with pytest.raises(ValueError, match='expected 3 duty values'):
        bench.set_duty(duty)
    np.testing.assert_array_equal(_run(bench, 0.5), _run(twin, 0.5))


def test_same_seed_same_readings_other_seed_other_noise():
    profile = load_profile('extensor_arm')
    runs = {}
    for key, seed in (('a', 11), ('b', 11), ('c', 12)):
        bench = build_bench(profile, seed=seed)
        bench.set_duty(DUTIES['extensor_arm'])
        runs[key] = _run(bench, 0.5)
    np.testing.assert_array_equal(runs['a'], runs['b'])
    assert not np.array_equal(runs['a'], runs['c'])
    # The noise differs, the physics does not (identical chambers: no conductance spread).
    np.testing.assert_allclose(runs['a'].mean(axis=0), runs['c'].mean(axis=0), atol=1e3)


def test_time_advances_by_whole_plant_steps():
    bench = build_bench(load_profile('planar_module'), seed=0)
    plant_step = bench.plant.params.step
    for _ in range(30):
        bench.step(bench.duty, STEP)
    assert bench.time == pytest.approx(30 * round(STEP / plant_step) * plant_step)
    with pytest.raises(ValueError, match='dt'):
        bench.step(bench.duty, 0.0)


def test_readings_are_the_mean_of_oversampled_noisy_readings():
    """Truth: the mean of k independent readings has standard deviation sigma / sqrt(k)."""
    sigma = 2000.0  # Pa, large against the quantisation so that it dominates the spread
    spread = {}
    for oversample in (1, 16):
        bench = ChamberBench(['a', 'b'], pneumatic_params(load_profile('planar_module')),
                             pressure_sensor=SensorParams(noise_std=sigma),
                             oversample=oversample, seed=2)
        spread[oversample] = _run(bench, 20.0).std()  # vented chambers: 0 Pa true
    np.testing.assert_allclose(spread[1], sigma, rtol=0.1)
    np.testing.assert_allclose(spread[16], sigma / 4.0, rtol=0.1)


@pytest.mark.parametrize('key,value,message', [
    ('valves', 4, 'hardware.valves is 4'),
    ('sensors', 7, 'hardware.sensors is 7'),
    ('pressure_full_scale', 250e3, 'must exceed max_pressure'),
    ('bogus', 1.0, r"hardware: unknown key\(s\) \['bogus'\]"),
])
def test_inconsistent_hardware_section_is_a_profile_error(key, value, message):
    profile = copy.deepcopy(load_profile('planar_module'))
    profile['hardware'][key] = value
    with pytest.raises(ProfileError, match=message):
        build_bench(profile)


@pytest.mark.parametrize('kwargs,message', [
    ({'chambers': []}, 'at least one chamber'),
    ({'chambers': ['a', 'a']}, 'distinct'),
    ({'chambers': ['a'], 'oversample': 0}, 'oversample'),
])
def test_bad_construction_raises(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ChamberBench(**kwargs)


def test_profile_precedence_is_kept_for_arm_joint_and_muscle():
    """The arm, joint and muscle benches keep their precedence over a chamber-only section."""
    profile = copy.deepcopy(load_profile('extensor_muscle'))
    assert type(build_bench(profile)).__name__ == 'ExtensorBench'
    arm = copy.deepcopy(load_profile('two_segment_arm'))
    arm['timoshenko'] = load_profile('timoshenko_segment')['timoshenko']
    assert type(build_bench(arm)).__name__ == 'ArmBench'


def _model_accepts(profile: dict, pressure: float) -> bool:
    """
    Tell whether the profile's model evaluates ``pressure`` [Pa].

    Whether the profile's model evaluates ``pressure`` [Pa] on its first chamber (others vented)
    without raising ValueError.
    """
    try:
        if 'timoshenko' in profile:
            TimoshenkoSegment.from_dict(profile['timoshenko']).tip_pose([pressure, 0.0, 0.0])
        else:
            module = PlanarModule.from_dict(profile['planar_module'])
            module.solve(module.bending_angles([pressure, 0.0, 0.0, 0.0]))
    except ValueError:
        return False
    return True


def test_planar_module_range_ends_where_phi_reaches_pi():
    """
    Eq. 1-3 (phi = l / r) pass pi at 296.6 kPa, below the nominal 3 bar.

    The model refuses pressures above it (the profile's vent limit is chosen below it).
    """
    profile = load_profile('planar_module')
    assert _model_accepts(profile, 296.5e3)
    assert not _model_accepts(profile, 296.7e3)


@pytest.mark.parametrize('name', ['planar_module', 'timoshenko_segment'])
def test_vent_limit_keeps_a_full_duty_chamber_inside_the_models_range(name):
    """
    The vent limit keeps a full-duty chamber inside the model's range.

    Worst case of sim_hardware_node's firmware-like rule (a chamber above max_pressure vents,
    checked once per report): full duty against the limit, over PWM phases.

    Truth: the models' own ranges -- TimoshenkoSegment accepts 0..160 kPa, PlanarModule
    needs phi = l / r <= pi (eq. 1-3), which its 3 bar top exceeds (296.6 kPa is the edge).
    The peak is the true (instantaneous) pressure, above any report mean.
    """
    profile = load_profile(name)
    limit = float(profile['hardware']['max_pressure'])
    peak = 0.0
    for phase in np.linspace(0.0, STEP, 5, endpoint=False):
        plant = PneumaticPlant(pneumatic_params(profile), 1)
        plant.set_duty([1.0])
        plant.advance(phase)
        for _ in range(90):  # 3 s of reports
            plant.set_duty([0.0 if plant.pressure[0] > limit else 1.0])
            peak = max(peak, float(plant.advance_trace(STEP).max()))
    assert peak > limit  # the rule really was exercised
    assert _model_accepts(profile, peak), f'{name}: {peak:.0f} Pa'
