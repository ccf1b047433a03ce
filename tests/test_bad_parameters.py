"""Bad parameter values are refused at initialization with a logged reason, not a crash.

The native layer reports the refusal as fmi2Error (fmi2Fatal is left for a broken runtime);
the instance is then in FMI's error state, where freeing it is allowed, and these tests free
every refused instance: a heap error would show as a crash of the test process.
"""
import gc
import math

import fmpy
import pytest
from fmpy.fmi1 import FMICallException

from fmu_runner import FmuRunner

CASES = [
    ("motor", {"inertia": -1.0}, "inertia"),
    ("motor", {"static_friction": 10.0}, "static_friction"),
    ("controller", {"sample_period": 0.0}, "sample_period"),
    ("controller", {"mode": 7}, "mode"),
    ("structure", {"gear_stiffness": math.nan}, "gear_stiffness"),
    ("structure", {"modal_damping": 1.5}, "modal_damping"),
    ("amplifier", {"tach_pole": math.inf}, "tach_pole"),
    ("valve", {"hysteresis": -0.1}, "hysteresis"),
    ("dac", {"bits": 0}, "bits"),
]


@pytest.mark.parametrize("block,params,name", CASES)
def test_refused_at_initialization_with_the_parameter_named(fmu_paths, block, params, name):
    runner = FmuRunner(fmu_paths[block], block)
    with pytest.raises(FMICallException, match=r"fmi2ExitInitializationMode failed with status 3"):
        runner.initialize(0.0, params)
    errors = [m for status, m in runner.log if status >= 3]
    assert any(f"'{name}'" in m for m in errors), runner.log
    assert all("\n" not in m.strip() for m in errors if f"'{name}'" in m)
    # in the error state: doStep is refused with a message, freeing is fine
    with pytest.raises(FMICallException, match="status 3"):
        runner.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
    assert "fmi2DoStep is not allowed in state 'error'" in runner.log[-1][1]
    runner.free()


def test_fmpy_simulate_fmu_reports_the_refusal_and_the_host_survives(fmu_paths):
    for _ in range(3):
        with pytest.raises(FMICallException, match="fmi2ExitInitializationMode"):
            fmpy.simulate_fmu(str(fmu_paths["motor"]), start_values={"inertia": -1.0},
                              stop_time=0.01, output_interval=1e-3)
        gc.collect()


def test_nan_input_mid_run_is_an_error_status_with_the_input_named(load):
    motor = load("motor")
    motor.run(1e-3, 5, {"flow": lambda t: 1.0})
    motor.set("flow", math.nan)
    with pytest.raises(FMICallException):
        motor.step(1e-3)
    assert any("'flow'" in m for _, m in motor.log)
