"""
Extensor muscle, arm and NARMA-L2 (paper 003): costs of the calls a ROS node makes.

Rows: the simulated muscle's ``step(duty, 0.1)`` against the bare pneumatic plant advancing
0.1 s (the lag and sensor overhead); one ``NarmaL2Controller.update`` against one f/g
evaluation; ``ExtensorArm.backbone`` (21 points) against ``pose``; a Levenberg-Marquardt
training run on a 60 s record.
"""

from __future__ import annotations

from softarm_ros.bench._harness import summary, time_calls

NAME = 'extensor'
TITLE = 'extensor plant step, NARMA-L2 update and training, arm backbone (paper 003)'


def run(quick: bool = False) -> list[dict]:
    """Return one row per measured call (median seconds, ratio to its baseline)."""
    import numpy as np
    from softarm_ros.control.narma_l2 import (
        identification_data,
        NarmaConfig,
        NarmaL2Controller,
        train_narma,
    )
    from softarm_ros.models.extensor_arm import ExtensorArm
    from softarm_ros.sim.extensor import extensor_pneumatic_params, ExtensorPlant
    from softarm_ros.sim.pneumatics import PneumaticPlant

    repeat = 20 if quick else 200
    rows = []

    bare = PneumaticPlant(extensor_pneumatic_params())
    bare.set_duty([0.5])
    base = summary(time_calls(lambda: bare.advance(0.1), repeat))
    plant = ExtensorPlant()
    step = summary(time_calls(lambda: plant.step(0.5, 0.1), repeat))
    rows.append({'call': 'ExtensorPlant.step(duty, 0.1 s)', **step,
                 'baseline': 'PneumaticPlant.advance(0.1 s)', 'baseline_median_s':
                 base['median_s'], 'ratio': step['median_s'] / base['median_s']})

    controller = NarmaL2Controller.from_file()
    model = controller.model
    x = np.array([0.36, 0.36, 0.4, 0.4])
    base = summary(time_calls(lambda: model.f_g(x), repeat * 5))
    state = {'y': 0.36}

    def update():
        controller.update(0.37, state['y'], 0.1)

    upd = summary(time_calls(update, repeat * 5))
    rows.append({'call': 'NarmaL2Controller.update', **upd, 'baseline': 'NarmaL2Model.f_g (1)',
                 'baseline_median_s': base['median_s'], 'ratio': upd['median_s'] /
                 base['median_s']})

    arm = ExtensorArm()
    pressures = [100e3, 400e3, 150e3, 45e3]
    base = summary(time_calls(lambda: arm.pose(pressures), repeat * 5))
    back = summary(time_calls(lambda: arm.backbone(pressures, samples=21), repeat * 5))
    rows.append({'call': 'ExtensorArm.backbone (21 points)', **back,
                 'baseline': 'ExtensorArm.pose', 'baseline_median_s': base['median_s'],
                 'ratio': back['median_s'] / base['median_s']})

    config = NarmaConfig(duration=30.0 if quick else 60.0, max_iterations=100)
    ident_plant = ExtensorPlant(seed=0)
    duties, lengths = identification_data(ident_plant.step, ident_plant.measure(), config)
    fit = summary(time_calls(lambda: train_narma(duties, lengths, config), 1 if quick else 3,
                             warmup=0))
    rows.append({'call': f'train_narma ({config.duration:.0f} s record, 100 LM evaluations)',
                 **fit})
    return rows
