"""
TipCorrector: integral tip correction from a tracker, against a plant that is not the model.

Truth: a simulated robot whose true tip is the commanded target plus a fixed model error b
(what an IK exact in the model's world gives on a robot that differs from it), seen by a
tracker with 0.3 mm noise at 60 Hz (seeded). The goal is judged on the *true* tip.
"""

import math

import numpy as np
import pytest
from softarm_ros.control.tip_correction import TipCorrectionParams, TipCorrector

RATE = 60.0  # Hz
NOISE = 3e-4  # m
BIAS = np.array([0.004, -0.003, 0.002])  # m, model error (5.4 mm)
GOAL = np.array([0.01, 0.02, 0.05])


def run(corrector, seconds, rng, t0=0.0, silent=(), outliers=(), saturated=False):
    """Close the loop for ``seconds``; returns (times, true tips, commanded targets)."""
    times, tips, targets = [], [], []
    for k in range(int(seconds * RATE)):
        t = t0 + k / RATE
        target = corrector.target(GOAL)
        true_tip = target + BIAS
        if not any(a <= t < b for a, b in silent):
            measured = true_tip + rng.normal(0.0, NOISE, 3)
            if any(abs(t - o) < 0.5 / RATE for o in outliers):
                measured = measured + np.array([0.02, 0.0, 0.0])
            corrector.update(GOAL, measured, t, saturated=saturated)
        times.append(t)
        tips.append(true_tip)
        targets.append(target)
    return np.array(times), np.array(tips), np.array(targets)


def test_true_tip_converges_within_half_a_millimetre_in_3_s():
    """Open loop the true tip misses by |b| = 5.4 mm; closed loop within 0.5 mm after 3 s."""
    rng = np.random.default_rng(0)
    corrector = TipCorrector(3)
    _, tips, _ = run(corrector, 3.0, rng)
    assert np.linalg.norm(tips[0] - GOAL) == pytest.approx(np.linalg.norm(BIAS))
    assert np.linalg.norm(tips[-1] - GOAL) <= 5e-4
    _, tips, _ = run(corrector, 2.0, rng, t0=3.0)
    assert np.max(np.linalg.norm(tips - GOAL, axis=1)) <= 5e-4  # and stays there


def test_silent_tracker_goes_stale_and_holds_the_correction():
    """
    Tracker silent for 1 s.

    Stale after 0.5 s, the commanded target does not move (no jump > 1 mm, in fact none), and the
    loop resumes when measurements return.
    """
    rng = np.random.default_rng(1)
    corrector = TipCorrector(3)
    run(corrector, 3.0, rng)
    times, _, targets = run(corrector, 1.0, rng, t0=3.0, silent=[(3.0, 4.0)])
    assert not corrector.stale(3.0 + 0.4)
    assert corrector.stale(3.0 + 0.6)
    assert np.max(np.linalg.norm(np.diff(targets, axis=0), axis=1)) <= 1e-3
    np.testing.assert_array_equal(targets[1:], targets[:1].repeat(len(targets) - 1, axis=0))
    _, tips, _ = run(corrector, 1.0, rng, t0=4.0)
    assert not corrector.stale(5.0)
    assert np.linalg.norm(tips[-1] - GOAL) <= 5e-4


def test_one_20_mm_outlier_is_ignored():
    """A single measurement 20 mm off is rejected; the true tip moves by < 0.5 mm."""
    rng = np.random.default_rng(2)
    corrector = TipCorrector(3)
    run(corrector, 3.0, rng)
    _, tips, _ = run(corrector, 1.0, rng, t0=3.0, outliers=[3.5])
    assert corrector.rejected == 1
    assert np.max(np.linalg.norm(tips - GOAL, axis=1)) <= 5e-4


def test_a_consistent_jump_is_taken_as_the_new_reference():
    """
    A consistent jump is taken as the new reference.

    After reseat_after consistent samples far from the last accepted one (the tracker re-acquired
    the tip elsewhere), they are accepted and the loop goes on.
    """
    corrector = TipCorrector(3, TipCorrectionParams(reseat_after=3))
    corrector.update(GOAL, GOAL, 0.0)
    far = GOAL + np.array([0.02, 0.0, 0.0])
    assert not corrector.update(GOAL, far, 0.1)
    assert not corrector.update(GOAL, far, 0.2)
    assert corrector.update(GOAL, far, 0.3)
    np.testing.assert_array_equal(corrector.correction, 0.0)  # the jump is not integrated
    assert corrector.update(GOAL, far, 0.4)
    assert corrector.correction[0] < 0.0


def test_anti_windup_saturated_and_bounded():
    """
    The anti-windup: the correction saturates and stays bounded.

    While the IK reports saturation the correction may only shrink, and it never exceeds
    max_correction however long a large error persists.
    """
    params = TipCorrectionParams(gain=5.0, max_correction=0.002)
    corrector = TipCorrector(3, params)
    rng = np.random.default_rng(3)
    run(corrector, 3.0, rng)  # the 5.4 mm error wants more than 2 mm
    assert np.linalg.norm(corrector.correction) == pytest.approx(0.002)
    held = TipCorrector(3, params)
    run(held, 2.0, rng, saturated=True)
    np.testing.assert_array_equal(held.correction, 0.0)


def test_bad_input_raises():
    corrector = TipCorrector(2)
    with pytest.raises(ValueError):
        corrector.update([np.nan, 0.0], [0.0, 0.0], 0.0)
    with pytest.raises(ValueError):
        TipCorrectionParams(gain=0.0)
    with pytest.raises(ValueError):
        TipCorrector(4)


# -- CorrectedGoal: the node's bookkeeping around the corrector ------------------------------

def _feedback(**kwargs):
    from softarm_ros.control.tip_correction import CorrectedGoal

    defaults = {'resolve_step': 1e-4, 'resolve_period': 0.05, 'timeout': 0.5,
                'settle_distance': 2e-3, 'delay': 0.0, 'time_constant': 0.2, 'damping': 0.0}
    # robustness_filter 0: these tests check the plain law's arithmetic (the filter's own
    # tests are at the end).
    return CorrectedGoal(2, TipCorrectionParams(gain=2.0, fine_gain=2.0,
                                                max_correction=0.05, robustness_filter=0.0),
                         **{**defaults, **kwargs})


def test_no_goal_no_correction_and_re_solves_at_most_every_50_ms():
    """
    Measured 2 mm short in x at rest: the correction grows toward +x, posted at <= 20 Hz.

    An actuator lag of 1 ms: each posted correction is predicted done at once, so no move is
    pending and the law is the bare integral, once the gate has seen the tip at rest for 80 %
    of its 0.3 s window (t = 0.25 s, the 16th sample).
    """
    fb = _feedback(time_constant=1e-3)
    assert fb.measure([0.1, 0.0], 0.0, 0.0) is None  # no goal in force: nothing to correct
    fb.commanded([0.1, 0.0], [0.1, 0.0], [0.1, 0.0], wall=-10.0)  # long since: at rest
    targets = [fb.measure([0.098, 0.0], k / 60.0, k / 60.0) for k in range(61)]
    posted = [t for t in targets if t is not None]
    assert 12 <= len(posted) <= 16
    assert all(b[0] > a[0] for a, b in zip(posted, posted[1:], strict=False))
    # Truth: the integral of gain * error, 2/s * 2 mm over the 0.75 s after the gate opened.
    np.testing.assert_allclose(fb.correction, [2.0 * 0.75 * 0.002, 0.0], atol=1e-4)


def test_the_move_to_a_new_goal_is_not_integrated_then_the_gate_stays_open():
    """
    The gate: no integration until the move is predicted done and the measured tip has stopped.

    Predicted done: the move still to come within 2 mm; stopped: the tip's last 0.3 s within
    2 mm of their mean. Truth: the first-order lag of the predicted model tip (``damping`` 0),
    20 mm away with T = 0.2 s, is within 2 mm after T ln 10 = 0.46 s; the measured tip is the
    same lag, and the time its last 0.3 s of samples come within 2 mm of their mean is computed
    from that closed form (:func:`_at_rest_from`); a correction's own later steps do not close
    the gate again.
    """
    fb = _feedback()
    assert fb.measure([0.08, 0.0], 0.0, 0.0) is None  # the arm, seen 20 mm away, no goal yet
    fb.commanded([0.1, 0.0], [0.1, 0.0], [0.1, 0.0], wall=0.0)
    closed, times = [], []
    for k in range(1, 90):
        t = k / 60.0
        tip = 0.1 - 0.02 * np.exp(-t / 0.2) - 0.002  # the lag, and 2 mm of model error
        fb.measure([tip, 0.0], t, t)
        closed.append(fb.settling)
        times.append(t)
    opened = times[closed.index(False)]
    tips = 0.1 - 0.02 * np.exp(-np.array(times) / 0.2) - 0.002
    assert opened == pytest.approx(max(0.2 * np.log(10.0), _at_rest_from(times, tips)),
                                   abs=1.5 / 60.0)
    assert not any(closed[closed.index(False):])
    # What was integrated is the model error alone (2 mm), not the move: the integrand is
    # g - m - pending = 2 mm while the arm is on its way.
    assert 0.0 < fb.correction[0] <= 2.0 * 0.002 * (times[-1] - opened) + 1e-4


def test_a_swing_the_prediction_calls_arrived_keeps_the_gate_closed():
    """
    A big move's swing is not integrated: the prediction says "arrived", the tip still rings.

    Truth: the predicted move is done (the commanded tip is where the arm was seen, so
    ``pending`` is zero) while the measured tip swings 5 mm at 1 Hz about the goal, decaying
    with a 0.3 s time constant; the gate opens only once the swing's last 0.3 s are within
    2 mm of their mean (computed from that closed form), and nothing is integrated before.
    """
    fb = _feedback()
    goal = np.array([0.1, 0.0])
    fb.measure(goal, 0.0, 0.0)  # seen at the goal: the prediction starts there
    fb.commanded(goal, goal, goal, wall=0.0)
    times = np.arange(1, 120) / 60.0
    swing = 0.005 * np.exp(-times / 0.3) * np.sin(2.0 * np.pi * times)
    opened = None
    for t, x in zip(times, swing, strict=True):
        fb.measure(goal + [x, 0.0], t, t)
        if fb.settling:
            assert np.all(fb.correction == 0.0), (t, fb.correction)
        elif opened is None:
            opened = t
    assert opened == pytest.approx(_at_rest_from(times, goal[0] + swing, since=1 / 60.0),
                                   abs=1.5 / 60.0)
    assert opened > 0.25  # the prediction alone would have opened at once
    assert float(np.linalg.norm(fb.correction)) < 1e-3


def _at_rest_from(times, xs, since: float = 0.0, window: float = 0.3,
                  spread: float = 2e-3) -> float:
    """First time [s] the samples of the last ``window`` s (80 % of it seen) lie in ``spread``."""
    times, xs = np.asarray(times), np.asarray(xs)
    for t in times:
        sel = (times >= t - window) & (times <= t) & (times >= since)
        if t - times[sel][0] >= 0.8 * window and \
                np.abs(xs[sel] - xs[sel].mean()).max() <= spread:
            return float(t)
    return float('inf')


def test_a_new_goal_starts_from_no_correction():
    fb = _feedback()
    fb.commanded([0.1, 0.0], [0.1, 0.0], [0.1, 0.0], wall=-10.0)
    for k in range(60):
        fb.measure([0.098, 0.0], k / 60.0, k / 60.0)
    assert fb.correction[0] > 0.001
    fb.commanded([0.12, 0.01], [0.12, 0.01], [0.12, 0.01], wall=1.0)
    np.testing.assert_array_equal(fb.correction, [0.0, 0.0])
    assert fb.settling


def test_back_calculation_keeps_the_correction_to_what_the_model_reaches():
    fb = _feedback()
    fb.commanded([0.1, 0.0], [0.1, 0.0], [0.1, 0.0], wall=0.0)
    fb.achieved([0.103, 0.001])  # the nearest solution of a target out of reach
    np.testing.assert_allclose(fb.correction, [0.003, 0.001], atol=1e-12)
    fb.achieved([0.2, 0.0])  # never more than max_correction
    assert np.linalg.norm(fb.correction) == pytest.approx(0.05)


def test_a_gap_is_not_integrated_as_one_step():
    """After a 1 s silence one measurement integrates at most MAX_STEP_TIME of error."""
    from softarm_ros.control.tip_correction import MAX_STEP_TIME

    corrector = TipCorrector(2, TipCorrectionParams(gain=10.0, fine_gain=10.0))
    corrector.update([0.1, 0.0], [0.1, 0.0], 0.0)
    corrector.update([0.1, 0.0], [0.099, 0.0], 1.0)
    assert corrector.correction[0] == pytest.approx(10.0 * MAX_STEP_TIME * 0.001)


def test_the_gain_falls_to_fine_gain_near_the_goal():
    """Truth: the step is (fine_gain + (gain - fine_gain) min(1, |e|/fine_band)) dt e."""
    params = TipCorrectionParams(gain=10.0, fine_gain=2.0, fine_band=1e-3)
    small, large = TipCorrector(2, params), TipCorrector(2, params)
    for corrector, error in ((small, 1e-5), (large, 5e-3)):
        corrector.update([0.1, 0.0], [0.1 - error, 0.0], 0.0)
        for k in range(1, 200):  # the smoothed error settles on the constant error
            corrector.correction[:] = 0.0
            corrector.update([0.1, 0.0], [0.1 - error, 0.0], k * 0.01)
    assert small.correction[0] == pytest.approx(0.01 * 1e-5 * (2.0 + 8.0 * 0.01), rel=1e-3)
    assert large.correction[0] == pytest.approx(0.01 * 5e-3 * 10.0, rel=1e-6)


def test_stale_after_the_timeout_in_wall_time():
    fb = _feedback(timeout=0.5)
    assert fb.stale(0.0)  # nothing yet
    fb.measure([0.1, 0.0], 10.0, 100.0)
    assert not fb.stale(100.4) and fb.stale(100.6)


def test_bad_settings_raise():
    with pytest.raises(ValueError):
        _feedback(time_constant=0.0)
    with pytest.raises(ValueError):
        _feedback(delay=-1.0)
    with pytest.raises(ValueError):
        _feedback(damping=-0.1)
    with pytest.raises(ValueError):
        _feedback(damping=math.nan)
    with pytest.raises(ValueError):
        TipCorrectionParams(fine_gain=0.0)


def test_an_unmet_correction_leaves_the_prediction_on_the_setpoint_in_force():
    """A posted target the solver could not meet is not predicted as a move still to come."""
    fb = _feedback(time_constant=0.2)
    fb.measure([0.1, 0.0], -10.5, -10.5)  # the arm, seen before the goal: at rest there
    fb.commanded([0.1, 0.0], [0.1, 0.0], [0.1, 0.0], wall=-10.0)
    posted = None
    for k in range(30):
        posted = fb.measure([0.098, 0.0], k / 60.0, k / 60.0) if posted is None else posted
    assert posted is not None
    fb.unmet()
    fb.measure([0.098, 0.0], 0.6, 0.6)
    np.testing.assert_allclose(fb.pending, [0.0, 0.0], atol=1e-12)  # the arm is where it was
    assert fb.saturated


@pytest.mark.parametrize('back', [0.0, 0.03])
def test_the_second_order_prediction_is_the_closed_form_step_response(back):
    """
    The default actuator model: x'' = w^2 (c - x) - 2 zeta w x', w = 1 / T.

    Truth: the closed-form step response of an underdamped second-order system,
    x(t) = c - (c - x0) e^(-zeta w t) (cos(w_d t) + zeta / sqrt(1 - zeta^2) sin(w_d t)),
    w_d = w sqrt(1 - zeta^2), for a 20 mm step from rest; the prediction is read ``back`` s
    before the measurement arrived (the tracker's latency), the gate opens when the step's
    remaining move first comes within 2 mm (before the overshoot).
    """
    from scipy.optimize import brentq
    from softarm_ros.control.tip_correction import CorrectedGoal

    T, zeta = CorrectedGoal.TIME_CONSTANT, CorrectedGoal.DAMPING
    w = 1.0 / T
    wd = w * math.sqrt(1.0 - zeta ** 2)

    def remaining(t):  # c - x(t) [m]
        return 0.02 * math.exp(-zeta * w * t) * (math.cos(wd * t)
                                                 + zeta / math.sqrt(1 - zeta ** 2)
                                                 * math.sin(wd * t))

    fb = _feedback(time_constant=T, damping=zeta, delay=back, resolve_step=1.0)  # no re-solve
    assert fb.measure([0.08, 0.0], 0.0, 0.0) is None  # the arm, seen 20 mm away, no goal yet
    fb.commanded([0.1, 0.0], [0.1, 0.0], [0.1, 0.0], wall=0.0)
    opened = None
    for k in range(1, 90):
        t = k / 60.0
        fb.measure([0.1, 0.0], t, t)
        if t >= back:  # (before the command the model is only extrapolated back)
            assert fb.pending[0] == pytest.approx(remaining(t - back), abs=1e-9), t
        if opened is None and not fb.settling:
            opened = t
    first = brentq(lambda t: remaining(t) - 0.002, 0.0, math.pi / (2 * wd) + 0.5 / w)
    assert first + back <= opened < first + back + 1 / 60.0
    assert min(remaining(k / 600.0) for k in range(600)) < -0.2 * 0.02  # it does overshoot


@pytest.mark.parametrize('zeta', [0.0, 0.43, 1.0, 1.0 + 1e-7, 2.5])
@pytest.mark.parametrize('t', [-0.03, 0.02, 0.5])
def test_the_oscillator_transition_is_the_matrix_exponential(zeta, t):
    """Truth: scipy.linalg.expm of M t, M = [[0, 1], [-w^2, -2 zeta w]] (w = 6.7 rad/s)."""
    from scipy.linalg import expm
    from softarm_ros.control.tip_correction import _oscillator_transition

    w = 1.0 / 0.15
    expected = expm(np.array([[0.0, 1.0], [-w * w, -2.0 * zeta * w]]) * t)
    np.testing.assert_allclose(_oscillator_transition(w, zeta, t), expected, rtol=1e-9,
                               atol=1e-9)


def test_a_goal_commanded_before_any_measurement_is_predicted_from_the_first_one():
    """
    No measurement before the first goal: the move is predicted from where the tip is first seen.

    Truth: the gate. The first measurement is 20 mm short of the commanded tip, so the move
    still to come is 20 mm (minus the tracker's latency's worth of it) and nothing is
    integrated; predicting from the commanded tip would open the gate at once and integrate
    the whole move as model error.
    """
    fb = _feedback()
    fb.commanded([0.12, 0.0], [0.12, 0.0], [0.12, 0.0], wall=0.0)
    assert fb.measure([0.10, 0.0], 0.0, 0.0) is None
    assert fb.settling and np.linalg.norm(fb.pending) > 0.019
    np.testing.assert_allclose(fb.correction, [0.0, 0.0])


# -- the robustness filter (filtered Smith predictor) ----------------------------------------

def _model_error_loop(robustness_filter, model_error, seconds=12.0, rate=60.0, gain=5.0):
    """
    Close the corrector's loop on a tip the model gets wrong by ``model_error(t)`` [m].

    The tip is where the model puts the corrected target, plus the model error (the actuators
    instant: nothing pending); returns (times [s], corrections (T, 2) [m]).
    """
    corrector = TipCorrector(2, TipCorrectionParams(gain=gain, fine_gain=gain,
                                                    robustness_filter=robustness_filter))
    goal = np.array([0.1, 0.0])
    times, corrections = [], []
    for k in range(int(seconds * rate)):
        t = k / rate
        measured = goal + corrector.correction + model_error(t)
        corrector.update(goal, measured, t, pending=np.zeros(2))
        times.append(t)
        corrections.append(corrector.correction.copy())
    return np.array(times), np.array(corrections)


@pytest.mark.parametrize('robustness_filter', [0.0, 0.3])
def test_a_constant_model_error_is_removed_exactly_with_or_without_the_filter(robustness_filter):
    """Truth: at rest the tip is on the goal, so the correction is minus the model error."""
    delta = np.array([2e-3, -1e-3])
    _, corrections = _model_error_loop(robustness_filter, lambda t: delta)
    np.testing.assert_allclose(corrections[-1], -delta, atol=1e-7)


@pytest.mark.parametrize('robustness_filter', [0.0, 0.3])
def test_the_filter_attenuates_a_model_error_at_the_arms_resonance_as_its_transfer_function(
        robustness_filter):
    """
    A model error swinging at 1 Hz (the arm's resonance) reaches the correction attenuated.

    Truth: the linear loop's frequency response. With the model error d(t) independent of the
    correction, the law is c' = -k (c + F d), F = 1 / (tau s + 1): the correction's amplitude is
    A k / sqrt(k^2 + w^2) / sqrt(1 + (w tau)^2) (k = 5/s, w = 2 pi rad/s; within 5 %: the
    60 Hz discretisation).
    """
    amplitude, w, k, tau = 1e-3, 2 * np.pi, 5.0, robustness_filter
    times, corrections = _model_error_loop(
        tau, lambda t: np.array([amplitude * np.sin(w * t), 0.0]), gain=k)
    late = times >= 6.0  # the start's transient gone
    swing = (corrections[late, 0].max() - corrections[late, 0].min()) / 2
    expected = amplitude * k / np.hypot(k, w) / np.hypot(1.0, w * tau)
    assert swing == pytest.approx(expected, rel=0.05)


def test_settled_tip_is_the_mean_of_the_last_half_second_once_the_goal_has_settled():
    """
    The sample a goal leaves for the model's scale fit: only once it settled, and its mean.

    Truth: the mean of the measurements of the last 0.5 s (alternating +-0.2 mm about a point:
    the point itself); None before any goal, while the gate is closed, and when the tracker is
    stale; a new goal starts afresh.
    """
    fb = _feedback(time_constant=1e-3)
    assert fb.settled_tip(0.0) is None  # no goal
    fb.commanded([0.1, 0.0], [0.1, 0.0], [0.1, 0.0], wall=-10.0)
    centre = np.array([0.099, 0.001])
    seen = []
    for k in range(90):  # 1.5 s at 60 Hz
        fb.measure(centre + [0.0, 2e-4 * (-1) ** k], k / 60.0, k / 60.0)
        seen.append(fb.settled_tip(k / 60.0))
    assert seen[5] is None  # the gate is still closed: the rest test has not seen 0.3 s yet
    np.testing.assert_allclose(seen[-1], centre, atol=1e-5)
    assert fb.settled_tip(89 / 60.0 + 1.0) is None  # the tracker silent for 1 s: stale
    fb.commanded([0.12, 0.0], [0.12, 0.0], [0.12, 0.0], wall=1.5)  # a new goal: moving
    fb.measure(centre, 1.52, 1.52)
    assert fb.settled_tip(1.52) is None


@pytest.mark.parametrize('latency', [0, 5])
def test_the_filters_model_error_is_taken_against_the_setpoint_in_force(latency):
    """
    The setpoint in force lags the correction (the solve's latency, ``latency`` samples at 60 Hz).

    Truth: the model error the tip carries (1 mm, 0.5 mm), removed exactly either way. Told the
    model's tip for the setpoint in force, the estimate of the model error is that constant
    itself, so the correction approaches it as the first-order loop c' = -k (c + F d) does,
    without overshoot, latency or not; taking the setpoint for goal + correction counts the
    latency's lag as model error, and with 83 ms of latency the correction overshoots (0.07 mm).
    """
    delta, goal, gain = np.array([1e-3, -5e-4]), np.array([0.1, 0.0]), 5.0

    def loop(told: bool):
        corrector = TipCorrector(2, TipCorrectionParams(gain=gain, fine_gain=gain,
                                                        robustness_filter=0.3))
        commanded = [goal.copy()] * (latency + 1)
        worst = 0.0
        for k in range(600):
            in_force = commanded[-latency - 1]
            corrector.update(goal, in_force + delta, k / 60.0, pending=np.zeros(2),
                             commanded=in_force if told else None)
            commanded.append(goal + corrector.correction)
            worst = max(worst, float((-corrector.correction[0]) - delta[0]))
        return corrector.correction, worst

    told, told_overshoot = loop(True)
    assumed, assumed_overshoot = loop(False)
    np.testing.assert_allclose(told, -delta, atol=1e-7)
    np.testing.assert_allclose(assumed, -delta, atol=1e-7)
    assert told_overshoot <= 1e-12
    if latency:
        assert assumed_overshoot > 0.05e-3
