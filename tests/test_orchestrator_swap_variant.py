"""Swapping the valve for the shipped hardware-tuned variant, through the orchestrator."""
import numpy as np
import pytest

from antenna_servo import orchestrator
from antenna_servo.servo import system as servo_system
from conftest import ROOT

SSP = ROOT / "build" / "antenna_servo.ssp"
VARIANT = ROOT / "build" / "fmus" / "variants" / "valve_measured.fmu"


@pytest.fixture(scope="module")
def runs():
    stim = {"position_command": "step:3counts@0"}
    base = servo_system.load(SSP).run(stop_time=12.0, inputs=stim)
    swapped = servo_system.load(SSP, swaps={"valve": str(VARIANT)}).run(stop_time=12.0, inputs=stim)
    return base, swapped


def test_the_variant_runs_in_place_of_the_valve_with_its_own_flow_curve(runs):
    base, swapped = runs
    assert swapped.complete
    # the recorded flow is the variant's table applied to its own spool position
    breakpoints = np.linspace(-10, 10, 9)
    table = 38.3 * breakpoints * (1 - 0.08 * (breakpoints / 10) ** 2)
    spool, flow = swapped["valve.spool_current"], swapped["valve.flow"]
    assert np.max(np.abs(spool)) > 0.05
    assert np.allclose(flow, np.interp(spool, breakpoints, table), rtol=1e-9, atol=1e-12)
    # a different structure gives a different trajectory, but the friction limit cycle remains
    assert not np.array_equal(base["motor.pressure"], swapped["motor.pressure"])
    late = swapped.time > 6.0
    assert swapped["motor.pressure"][late].max() > 420 and swapped["motor.pressure"][late].min() < -420


def test_parameters_the_variant_lacks_are_reported_not_applied(runs):
    _, swapped = runs
    skipped = [w for w in swapped.warnings if "has no parameter" in w]
    assert any("'flow_gain'" in w for w in skipped) and any("'rolloff_time_constant'" in w for w in skipped)


def test_an_explicit_override_of_a_missing_parameter_is_still_an_error():
    with pytest.raises(orchestrator.OrchestratorError, match="flow_gain"):
        servo_system.load(SSP, swaps={"valve": str(VARIANT)}, parameters={"valve.flow_gain": 40.0})
