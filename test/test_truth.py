"""
A simulated robot that is not the model (profile section ``truth``) and the simulated tracker.

Truths: the elastica's equilibrium depends on the loads only through load / (E I), so a truth
with E and the dead load scaled alike has the model's unpressurised shape exactly; a base
offset shifts every point by itself; a tracker's sample count, delivery delay, noise and
dropout rate follow from its rate, latency, standard deviation and probability.
"""

from __future__ import annotations

import numpy as np
import pytest
from softarm_ros.profile import load_profile, ProfileError, section
from softarm_ros.sim.bench import build_bench
from softarm_ros.sim.truth import SimulatedTracker, true_arm_section, truth_params, TruthParams

VENT = np.zeros(4)  # every valve venting: no pressure, the dead load alone


def _profile(**truth):
    profile = dict(load_profile('two_segment_arm'))
    if truth is not None:
        profile['truth'] = truth
    return profile


def _rest_tip(profile):
    bench = build_bench(profile)
    return np.array(bench.step(VENT, 0.5).tip[:2])


def test_no_truth_section_is_the_model():
    assert truth_params(load_profile('two_segment_arm')) is None
    np.testing.assert_allclose(_rest_tip(_profile(stiffness_scale=1.0)),
                               _rest_tip(load_profile('two_segment_arm')), atol=1e-12)


def test_stiffness_and_load_scaled_alike_leave_the_unpressurised_shape():
    """Equilibrium under a dead load depends on P / (E I) only (elastica similarity)."""
    model = _rest_tip(load_profile('two_segment_arm'))
    same = _rest_tip(_profile(stiffness_scale=1.2, load_scale=1.2))
    stiffer = _rest_tip(_profile(stiffness_scale=1.2))
    np.testing.assert_allclose(same, model, atol=1e-9)
    assert np.linalg.norm(stiffer - model) > 1e-3  # a stiffer arm droops visibly less
    assert stiffer[1] > model[1]  # the load pulls toward -y: less droop is higher


def test_base_offset_shifts_the_true_tip_by_itself():
    model = _rest_tip(load_profile('two_segment_arm'))
    shifted = _rest_tip(_profile(base_offset=[0.001, -0.002]))
    np.testing.assert_allclose(shifted - model, [0.001, -0.002], atol=1e-12)


def test_true_arm_section_scales_every_segment_and_leaves_the_profile_alone():
    arm = section(load_profile('two_segment_arm'), 'arm')
    before = [s['youngs_modulus'] for s in arm['segments']]
    true = true_arm_section(arm, TruthParams(stiffness_scale=1.15))
    assert [s['youngs_modulus'] for s in true['segments']] == pytest.approx(
        [1.15 * e for e in before])
    assert [s['youngs_modulus'] for s in arm['segments']] == before


@pytest.mark.parametrize('truth,match', [({'stiffness_scale': 0.0}, 'stiffness_scale'),
                                         ({'tracker_rate': -1.0}, 'tracker_rate'),
                                         ({'stiffnes_scale': 1.1}, 'stiffnes_scale')])
def test_a_bad_truth_section_is_refused_by_name(truth, match):
    with pytest.raises(ProfileError, match=match):
        truth_params({'truth': truth, '_path': 'test.yaml'})


def test_tracker_rate_latency_noise_and_dropouts():
    params = TruthParams(tracker_rate=60.0, tracker_noise=3e-4, tracker_latency=0.03,
                         tracker_dropout=0.2)
    tracker = SimulatedTracker(params, seed=3)
    tip = np.array([0.1, -0.05])
    delivered = []
    step = 1.0 / 30.0
    for k in range(300):  # 10 s of 30 Hz simulation steps
        t0, t1 = k * step, (k + 1) * step
        tracker.advance(t0, t1, tip)
        for sampled, point in tracker.due(t1):
            assert t1 - sampled >= params.tracker_latency - 1e-9  # never early
            assert t1 - sampled < params.tracker_latency + step + 1e-9  # at the next step
            delivered.append(point)
    assert tracker.samples + tracker.dropped == pytest.approx(601, abs=1)  # 60 Hz over 10 s
    assert tracker.dropped / (tracker.samples + tracker.dropped) == pytest.approx(0.2, abs=0.05)
    noise = np.array(delivered) - tip
    assert np.std(noise) == pytest.approx(3e-4, rel=0.1)
    assert abs(np.mean(noise)) < 3e-5


def test_the_same_seed_gives_the_same_measurements():
    def run(seed):
        tracker = SimulatedTracker(TruthParams(tracker_dropout=0.1), seed=seed)
        tracker.advance(0.0, 1.0, [0.1, 0.0])
        return [tuple(p) for _, p in tracker.due(2.0)]

    assert run(5) == run(5)
    assert run(5) != run(6)


def test_the_closed_loop_demo_writes_a_loadable_profile_with_its_truth(tmp_path):
    from softarm_ros.demos.closed_loop import MISMATCH, write_profile_with_truth

    written = write_profile_with_truth(load_profile('two_segment_arm'), tmp_path / 'a.yaml')
    assert dict(written['truth']) == MISMATCH
    assert truth_params(written).stiffness_scale == 1.15
    again = write_profile_with_truth(written, tmp_path / 'b.yaml', truth={'load_scale': 0.9})
    assert dict(again['truth']) == {'load_scale': 0.9}  # replaced, not merged
    assert section(again, 'arm') == section(load_profile('two_segment_arm'), 'arm')


def test_segment_bench_tip_is_the_true_segment_at_the_lagged_pressures():
    """
    The Timoshenko segment's bench with a truth section reports the true segment's tip.

    Truths: one valve held open for 3 s (no PWM ripple: the chamber at the supply), the
    effective pressures (a lag of 0.1 s) equal the true chamber pressures, so the tip is the
    true model's ``tip_pose`` at them (clipped to the model's 0..160 kPa); a stiffer
    truth (E and G x 1.5, small deflection: a linear beam) bends 1/1.5 as far from the
    unpressurised tip; without a truth section there is no tip; the base offset shifts it.
    """
    from softarm_ros.models.timoshenko import TimoshenkoSegment
    from softarm_ros.sim.truth import true_segment_section

    base = dict(load_profile('timoshenko_segment'))
    assert build_bench(base).step(np.full(3, 0.3), 0.1).tip is None
    model = TimoshenkoSegment.from_dict(section(base, 'timoshenko'))
    rest = np.asarray(model.tip_pose(np.zeros(3)).tip)
    tips = {}
    for scale in (1.0, 1.5):
        profile = {**base, 'truth': {'stiffness_scale': scale, 'base_offset': [0.001, 0.0]}}
        bench = build_bench(profile)
        for _ in range(90):
            reading = bench.step([1.0, 0.0, 0.0], 1 / 30)
        true = TimoshenkoSegment.from_dict(true_segment_section(
            section(base, 'timoshenko'), TruthParams(stiffness_scale=scale)))
        held = np.clip(bench.true_pressure, 0.0, true.max_pressure)
        expected = np.asarray(true.tip_pose(held).tip) + [0.001, 0.0, 0.0]
        np.testing.assert_allclose(reading.tip[:3], expected, atol=2e-6)
        tips[scale] = np.asarray(reading.tip[:3]) - [0.001, 0.0, 0.0] - rest
    assert np.linalg.norm(tips[1.0]) > 1e-3  # it bends, visibly
    np.testing.assert_allclose(tips[1.5][:2], tips[1.0][:2] / 1.5, rtol=0.05)


def test_extensor_arm_bench_tip_is_the_true_arm_at_the_lagged_pressures():
    """
    The extensor arm's bench with a truth section reports the true arm's tip.

    Truths: one valve held open for 3 s (no PWM ripple: the chamber at the supply), the
    effective pressures (a lag of 0.1 s) equal the true chamber pressures, so the tip is the
    model's ``tip_position`` at them when truth = model, and at them / 1.5 for muscles 1.5
    times stiffer (the pressure-scale reading, sim/truth.py), which bend less; without a truth
    section there is no tip; the base offset shifts it.
    """
    from softarm_ros.models.extensor_arm import ExtensorArm
    from softarm_ros.models.extensor_muscle import ExtensorMuscle

    base = dict(load_profile('extensor_arm'))
    assert build_bench(base).step(np.full(4, 0.3), 0.1).tip is None
    model = ExtensorArm.from_dict(section(base, 'extensor_arm'),
                                  muscle=ExtensorMuscle.from_dict(section(base, 'extensor')))
    bends = {}
    for scale in (1.0, 1.5):
        profile = {**base, 'truth': {'stiffness_scale': scale, 'base_offset': [0.001, 0.0]}}
        bench = build_bench(profile)
        for _ in range(90):
            reading = bench.step([0.0, 1.0, 0.0, 0.0], 1 / 30)
        expected = np.asarray(model.tip_position(bench.true_pressure / scale)) \
            + [0.001, 0.0, 0.0]
        np.testing.assert_allclose(reading.tip[:3], expected, atol=2e-6)
        bends[scale] = np.hypot(reading.tip[0] - 0.001, reading.tip[1])
    assert bends[1.0] > 5e-3  # it bends, visibly
    assert bends[1.5] < 0.9 * bends[1.0]
