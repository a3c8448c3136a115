"""rPAM joint part of ``softarm demo``: SM and SM+FF tracking a sine (paper 002, Fig. 15).

Pure simulation on issue 3's layers: :class:`softarm_ros.sim.joint.JointPlant` (valves,
chambers, rPAM joint, encoder), :class:`softarm_ros.control.sliding_mode.SlidingModeController`
without (SM) and with (SM+FF) the feedforward map, which is fitted here from a static duty
sweep of the same plant (the calibration step of paper 002, eq. 24). Reports the amplitude
ratio and phase lag from a least-squares sine fit (:func:`frequency_response`).
"""

from __future__ import annotations

import math

import numpy as np

FF_SWEEP_DUTIES = np.linspace(0.2, 0.8, 13)  # duty sweep of the feedforward calibration


def fit_feedforward(plant):
    """Map(α) -> duty fitted (3rd order, paper 002 eq. 24) to the plant's static sweep."""
    from softarm_ros.control.feedforward import FeedforwardMap

    angles = [plant.static_angle(float(d)) for d in FF_SWEEP_DUTIES]
    return FeedforwardMap.fit(angles, FF_SWEEP_DUTIES)


def run_joint_sine(amplitude_deg: float = 10.0, frequency: float = 0.2,
                   duration: float = 12.0, seed: int = 0) -> dict:
    """SM and SM+FF on ``amplitude_deg`` · sin(2π f t); amplitude [deg], gain, phase lag [deg]."""
    from softarm_ros.control.sliding_mode import SlidingModeController
    from softarm_ros.sim.closed_loop import frequency_response, reference_signal, run_closed_loop
    from softarm_ros.sim.joint import JointPlant

    amplitude = math.radians(amplitude_deg)
    feedforward = fit_feedforward(JointPlant(seed=seed))
    results, traces = {}, {}
    for name, ff in (('SM', None), ('SM+FF', feedforward)):
        plant = JointPlant(seed=seed)
        run = run_closed_loop(plant, SlidingModeController(feedforward=ff),
                              reference_signal('sine', amplitude, frequency), duration)
        gain, lag = frequency_response(run, frequency)
        results[name] = {'gain': gain, 'amplitude_deg': gain * amplitude_deg,
                         'phase_deg': -math.degrees(lag)}
        traces[name] = np.column_stack([run.t, run.reference, run.true_angle])
    return {'amplitude_deg': amplitude_deg, 'frequency': frequency, 'controllers': results,
            'traces': traces}


def plot_joint_sine(result: dict, path) -> None:
    """PNG: reference and joint angle of SM and SM+FF against time."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 3.6))
    first = next(iter(result['traces'].values()))
    ax.plot(first[:, 0], np.degrees(first[:, 1]), 'k--', lw=1, label='reference')
    for name, trace in result['traces'].items():
        ax.plot(trace[:, 0], np.degrees(trace[:, 2]), lw=1.2, label=name)
    ax.set_xlabel('t [s]')
    ax.set_ylabel('joint angle [deg]')
    ax.set_title(f'rPAM joint, {result["amplitude_deg"]:g} deg {result["frequency"]:g} Hz sine')
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
