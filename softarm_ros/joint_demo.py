"""rPAM joint part of ``softarm demo``: SM and SM+FF tracking a sine (paper 002, Fig. 15).

Pure simulation on issue 3's layers: :class:`softarm_ros.sim.joint.JointPlant` (valves,
chambers, rPAM joint, encoder), :class:`softarm_ros.control.sliding_mode.SlidingModeController`
without (SM) and with (SM+FF) the profile's calibrated feedforward map (eq. 24-25). Reports
the amplitude ratio and phase lag from a least-squares sine fit (:func:`frequency_response`).
"""

from __future__ import annotations

import math

import numpy as np


def run_joint_sine(amplitude_deg: float = 10.0, frequency: float = 0.2,
                   duration: float = 12.0, seed: int = 0, profile: str = 'rpam_joint') -> dict:
    """SM and SM+FF on ``amplitude_deg`` · sin(2π f t); amplitude [deg], gain, phase lag [deg].

    Plant, gains (paper 002's K = 30, D = 0.0033) and the calibrated feedforward map come from
    the profile, exactly as ``softarm sim joint`` builds them.
    """
    from softarm_ros.commands.sim_joint import build
    from softarm_ros.profile import load_profile
    from softarm_ros.sim.closed_loop import frequency_response, reference_signal, run_closed_loop

    loaded = load_profile(profile)
    results, traces = {}, {}
    for name, kind in (('SM', 'sm'), ('SM+FF', 'smff')):
        plant, controller = build(loaded, kind, 'pneumatic', seed)
        run = run_closed_loop(plant, controller,
                              reference_signal('sine', math.radians(amplitude_deg), frequency),
                              duration)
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
