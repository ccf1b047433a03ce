"""getFMUstate/setFMUstate cover each block's complete internal state."""
import math

import numpy as np
import pytest

from conftest import BLOCKS

# A rich excitation per block: exercises limiters, hysteresis, friction events, sampling.
EXCITATION = {
    "controller": {"encoder_counts": lambda t: round(3 * math.sin(7 * t)),
                   "position_command": lambda t: 5e-5 * (t > 0.02)},
    "dac": {"rate_command": lambda t: 0.01 * math.sin(30 * t)},
    "amplifier": {"rate_command_voltage": lambda t: 6.0 * (t > 0.01) - 0.2 * math.sin(90 * t),
                  "motor_rate": lambda t: 3 * math.sin(50 * t)},
    "valve": {"valve_current": lambda t: 3 * math.sin(60 * t)},
    "motor": {"flow": lambda t: 40 * math.sin(20 * t), "load_torque": lambda t: 5 * math.cos(9 * t)},
    "structure": {"motor_rate": lambda t: 50 * math.sin(15 * t),
                  "disturbance_torque": lambda t: 1e5 * (t > 0.05)},
}
PARAMS = {"valve": {"hysteresis": 0.4, "deadband": 0.2}, "controller": {"ki": 2.0, "kd": 0.1}}


def outputs_of(runner):
    return [v.name for v in runner.info.outputs]


@pytest.mark.parametrize("block", BLOCKS)
@pytest.mark.parametrize("serialize", [False, True])
def test_save_step_restore_step_is_bit_identical(load, block, serialize):
    r = load(block, **PARAMS.get(block, {}))
    names = outputs_of(r)
    h, inputs = 1e-3, EXCITATION[block]
    r.run(h, 137, inputs)                      # reach a non-trivial state
    state = r.fmu.getFMUstate()
    if serialize:
        blob = r.fmu.serializeFMUstate(state)
        r.fmu.freeFMUstate(state)
        state = r.fmu.deSerializeFMUstate(blob)
    t_saved = r.time
    first = np.array(r.run(h, 300, inputs, names), dtype=float)
    r.fmu.setFMUstate(state)
    r.time = t_saved
    second = np.array(r.run(h, 300, inputs, names), dtype=float)
    assert np.any(first != first[0]), "excitation did not move the outputs"
    assert np.array_equal(first, second)
    # restoring the same state twice works too (the saved state is not aliased)
    r.fmu.setFMUstate(state)
    r.time = t_saved
    third = np.array(r.run(h, 300, inputs, names), dtype=float)
    assert np.array_equal(first, third)
