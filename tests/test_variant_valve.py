"""The hardware-tuned valve variant: a drop-in with another structure, checked like the blocks."""
import math

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from conftest import FMU_DIR
from fmu_runner import FmuRunner

VARIANT = FMU_DIR / "variants" / "valve_measured.fmu"
WN, ZETA = 250.0, 0.7


@pytest.fixture
def variant():
    r = FmuRunner(VARIANT, "valve_measured")
    r.initialize()
    yield r
    r.close()


def interface(path):
    md = read_model_description(str(path))
    return {(v.name, v.type, v.causality, v.unit) for v in md.modelVariables
            if v.causality in ("input", "output")}


def test_variant_is_valid_and_has_the_valve_interface(fmu_paths):
    assert validate_fmu(str(VARIANT)) == []
    assert interface(VARIANT) == interface(fmu_paths["valve"])


def test_second_order_rolloff_step_response(variant):
    i0, h, n = 0.5, 2e-4, 200
    rows = np.array(variant.run(h, n, {"valve_current": lambda t: i0}, ["spool_current", "flow"]))
    t = h * np.arange(1, n + 1)
    wd = WN * math.sqrt(1 - ZETA ** 2)
    phi = math.acos(ZETA)
    expected = i0 * (1 - np.exp(-ZETA * WN * t) * np.sin(wd * t + phi) / math.sqrt(1 - ZETA ** 2))
    assert np.allclose(rows[:, 0], expected, rtol=1e-9, atol=1e-12)
    overshoot = rows[:, 0].max() / i0 - 1
    assert overshoot == pytest.approx(math.exp(-ZETA * math.pi / math.sqrt(1 - ZETA ** 2)), rel=1e-3)


def test_tabulated_flow_curve_droops_at_large_current(variant):
    breakpoints = np.linspace(-10, 10, 9)
    flows = 38.3 * breakpoints * (1 - 0.08 * (breakpoints / 10) ** 2)
    for current in (1.0, 6.0, -7.0, 10.0):
        variant.run(1e-3, 200, {"valve_current": lambda t: current})
        assert variant.get("flow") == pytest.approx(np.interp(current, breakpoints, flows), rel=1e-9)
    assert variant.get("flow") == pytest.approx(38.3 * 10 * 0.92, rel=1e-9)    # 8 % droop


def test_state_save_restore_is_bit_identical(variant):
    inputs = {"valve_current": lambda t: 3 * math.sin(40 * t)}
    variant.run(1e-3, 50, inputs)
    state, t_saved = variant.fmu.getFMUstate(), variant.time
    first = variant.run(1e-3, 100, inputs, ["flow", "spool_current"])
    variant.fmu.setFMUstate(state)
    variant.time = t_saved
    assert variant.run(1e-3, 100, inputs, ["flow", "spool_current"]) == first
