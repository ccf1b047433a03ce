"""What third-party FMI tools rely on, checked on the built FMUs themselves."""
import math
import xml.etree.ElementTree as ET
import zipfile

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from conftest import BLOCKS
from fmu_runner import FmuRunner

EXPECTED_STEP = {
    "controller": ("sampled", "samplePeriod", 0.05),
    "dac": ("memoryless", None, None),
    "amplifier": ("continuous", "maxStepSize", 1e-3),
    "valve": ("continuous", "maxStepSize", 1e-3),
    "motor": ("continuous", "maxStepSize", 1e-3),
    "structure": ("continuous", "maxStepSize", 1e-3),
}
FEEDTHROUGH = {
    "controller": {"rate_command": {"encoder_counts", "position_command"},
                   "position_estimate": {"encoder_counts", "position_command"}},
    "dac": {"voltage": {"rate_command"}},
}


def model_xml(path):
    with zipfile.ZipFile(path) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


@pytest.mark.parametrize("block", BLOCKS)
def test_fmpy_validate_finds_no_problems(fmu_paths, block):
    assert validate_fmu(str(fmu_paths[block])) == []


@pytest.mark.parametrize("block", BLOCKS)
def test_every_real_variable_has_a_defined_unit(fmu_paths, block):
    root = model_xml(fmu_paths[block])
    defined = {u.get("name") for u in root.iter("Unit")}
    reals = [sv for sv in root.iter("ScalarVariable") if sv.find("Real") is not None]
    assert reals
    for sv in reals:
        unit = sv.find("Real").get("unit")
        assert unit, f"{block}.{sv.get('name')} has no unit"
        assert unit in defined, f"{block}.{sv.get('name')}: unit {unit} not in UnitDefinitions"


@pytest.mark.parametrize("block", BLOCKS)
def test_capabilities_and_step_constraint(fmu_paths, block):
    root = model_xml(fmu_paths[block])
    cs = root.find("CoSimulation")
    assert cs.get("needsExecutionTool") == "false"
    assert cs.get("canGetAndSetFMUstate") == "true"
    assert cs.get("modelIdentifier") == block
    tool = root.find("VendorAnnotations/Tool[@name='org.antenna-servo.step-constraints']")
    constraint = tool.find("StepConstraint")
    kind, attr, value = EXPECTED_STEP[block]
    assert constraint.get("kind") == kind
    if attr:
        assert float(constraint.get(attr)) == value
        # the named parameter exists and holds the same value
        md = read_model_description(str(fmu_paths[block]))
        param = next(v for v in md.modelVariables if v.name == constraint.get("parameter"))
        assert param.causality == "parameter" and float(param.start) == value
        assert float(root.find("DefaultExperiment").get("stepSize")) == value


@pytest.mark.parametrize("block", BLOCKS)
def test_output_dependencies_declare_feedthrough(fmu_paths, block):
    md = read_model_description(str(fmu_paths[block]))
    outputs = md.outputs
    assert outputs and len(outputs) == len([v for v in md.modelVariables if v.causality == "output"])
    for unknown in outputs:
        assert unknown.dependencies is not None, f"{block}.{unknown.variable.name} undeclared"
        deps = {d.name for d in unknown.dependencies}
        expected = FEEDTHROUGH.get(block, {}).get(unknown.variable.name, set())
        assert deps == expected, f"{block}.{unknown.variable.name}"


def test_all_six_load_together_and_twice_each_without_interfering(fmu_paths):
    """Two instances of every block in one process, stepped differently, stay independent."""
    runners = {}
    try:
        for block in BLOCKS:
            for k in (1, 2):
                runners[block, k] = FmuRunner(fmu_paths[block], f"{block}{k}")
                runners[block, k].initialize()
        # drive instance 2 of the valve and the structure; instance 1 stays at rest
        v1, v2 = runners["valve", 1], runners["valve", 2]
        v2.set("valve_current", 2.0)
        for _ in range(10):
            v1.step(1e-3)
            v2.step(1e-3)
        assert v1.get("flow") == 0.0
        expected = 38.3 * 2.0 * (1 - math.exp(-10e-3 / 5e-3))
        assert v2.get("flow") == pytest.approx(expected, rel=1e-12)
        s1, s2 = runners["structure", 1], runners["structure", 2]
        s2.set("motor_rate", 100.0)
        s1.step(1e-3)
        s2.step(1e-3)
        assert s1.get("encoder_angle") == 0.0 and s2.get("encoder_angle") > 0.0
        # every instance not driven steps too and stays exactly at rest: no cross-talk
        for (block, k), r in runners.items():
            if (block, k) in (("valve", 2), ("structure", 2)):
                continue
            r.step(1e-3) if r.time == 0.0 else None
            reals = [v.vr for v in r.info.outputs if v.type == "Real"]
            assert r.fmu.getReal(reals) == [0.0] * len(reals), (block, k)
    finally:
        for r in runners.values():
            r.close()
