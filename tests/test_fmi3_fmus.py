"""The FMI 3.0 edition of the six blocks (build/fmus3/, `make fmus3`): valid by fmpy's FMI 3.0
schema and rules, the same interface as the FMI 2.0 edition (one declaration), the same results
bit for bit in fmpy, FMU state saved, serialized and restored, and its refusals."""
import math
import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

from conftest import BLOCKS, FMU3_DIR, FMU_DIR
TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}
# amplitude of each input's test signal (in its unit), so every block moves
AMPLITUDE = {"encoder_counts": 3.0, "position_command": 2e-5, "rate_command": 0.2,
             "rate_command_voltage": 2.0, "motor_rate": 5.0, "valve_current": 2.0,
             "flow": 30.0, "load_torque": 10.0, "disturbance_torque": 1e4}


def signals(md, stop, h):
    """A structured array of distinct sinusoids on every input of `md`, one row per step."""
    names = [v.name for v in md.modelVariables if v.causality == "input"]
    t = np.arange(0.0, stop + h / 2, h)
    rows = np.zeros(len(t), dtype=[("time", float)] + [(n, float) for n in names])
    rows["time"] = t
    for k, name in enumerate(names):
        rows[name] = AMPLITUDE[name] * np.sin(2 * np.pi * (3.0 + 4.0 * k) * t + k)
    return rows


@pytest.mark.parametrize("block", BLOCKS)
def test_fmpy_validate_finds_no_problems(fmu3_paths, block):
    """fmpy validates against its FMI 3.0 schema, then names, ModelStructure, starts, units."""
    assert validate_fmu(str(fmu3_paths[block])) == []
    assert read_model_description(str(fmu3_paths[block])).fmiVersion == "3.0"


def unit(variable):
    """A variable's unit: its own, or its declared type's (how the FMI 3.0 edition gives it)."""
    return variable.unit or (variable.declaredType.unit if variable.declaredType else None)


@pytest.mark.parametrize("block", BLOCKS)
def test_same_interface_as_the_fmi2_edition(fmu_paths, fmu3_paths, block):
    md2 = read_model_description(str(fmu_paths[block]))
    md3 = read_model_description(str(fmu3_paths[block]))
    vars3 = {v.name: v for v in md3.modelVariables}
    time = vars3.pop("time")
    assert time.causality == "independent" and unit(time) == "s"
    assert time.valueReference == len(md2.modelVariables)    # after the block's own
    assert set(vars3) == {v.name for v in md2.modelVariables}
    units = {u.name for u in md3.unitDefinitions}
    for v2 in md2.modelVariables:
        v3 = vars3[v2.name]
        assert (v3.type, v3.valueReference, v3.causality) == (TYPES[v2.type], v2.valueReference,
                                                              v2.causality), v2.name
        assert v3.variability == v2.variability, v2.name
        if v2.start is not None:      # pythonfmu writes 16 digits, the FMI 3.0 writer repr()
            assert float(v3.start) == pytest.approx(float(v2.start), rel=1e-15), v2.name
        assert unit(v3) == v2.unit, v2.name
        if v3.type == "Float64":
            assert unit(v3) in units, f"{block}.{v2.name}: unit {unit(v3)} not defined"
    deps2 = {u.variable.name: [d.name for d in u.dependencies] for u in md2.outputs}
    deps3 = {u.variable.name: [d.name for d in u.dependencies] for u in md3.outputs}
    assert deps3 == deps2 and deps3
    init3 = {u.variable.name: [d.name for d in u.dependencies] for u in md3.initialUnknowns}
    assert init3 == deps2

    def constraint(path, where):
        with zipfile.ZipFile(path) as z:
            root = ET.fromstring(z.read("modelDescription.xml"))
        return root.find(where).attrib

    assert constraint(fmu3_paths[block], "Annotations/Annotation[@type='org.antenna-servo."
                      "step-constraints']/StepConstraint") == \
        constraint(fmu_paths[block], "VendorAnnotations/Tool/StepConstraint")


@pytest.mark.parametrize("block", [*BLOCKS, "variants/valve_measured"])
def test_results_bit_identical_to_the_fmi2_edition_in_fmpy(fmu_paths, fmu3_paths, block):
    h, stop = 1e-3, 0.3
    fmu2, fmu3 = FMU_DIR / f"{block}.fmu", FMU3_DIR / f"{block}.fmu"
    assert validate_fmu(str(fmu3)) == []
    md3 = read_model_description(str(fmu3))
    inputs = signals(md3, stop, h)
    outputs = [v.name for v in md3.modelVariables if v.causality == "output"]
    runs = [simulate_fmu(str(path), stop_time=stop, step_size=h, output_interval=h,
                         input=inputs, output=outputs)
            for path in (fmu2, fmu3)]
    assert len(runs[0]) == len(runs[1]) == len(inputs)
    moved = 0
    for name in outputs:
        assert np.array_equal(runs[0][name], runs[1][name]), f"{block}.{name}"
        moved += np.ptp(runs[1][name].astype(float)) > 0
    assert moved, f"{block}: no output moved, the comparison says nothing"


class Fmu3:
    """One FMI 3.0 instance in fmpy, by variable name, with its logged messages."""

    def __init__(self, path, name, unzipped):
        self.md = read_model_description(str(path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.messages = []
        self.fmu = FMU3Slave(guid=self.md.guid, unzipDirectory=unzipped, instanceName=name,
                             modelIdentifier=self.md.coSimulation.modelIdentifier)
        self.fmu.instantiate(logMessage=lambda env, status, category, text:
                             self.messages.append((status, text.decode())))

    def set(self, name, value):
        v = self.vars[name]
        {"Float64": self.fmu.setFloat64, "Int32": self.fmu.setInt32,
         "Boolean": self.fmu.setBoolean}[v.type]([v.valueReference], [value])

    def get(self, name):
        v = self.vars[name]
        return {"Float64": self.fmu.getFloat64, "Int32": self.fmu.getInt32,
                "Boolean": self.fmu.getBoolean}[v.type]([v.valueReference])[0]

    def outputs(self):
        return [self.get(n) for n, v in self.vars.items() if v.causality == "output"]

    def close(self):
        self.fmu.freeInstance()


@pytest.fixture
def open3(fmu3_paths):
    folders, opened = {}, []

    def _open(block, name=None):
        if block not in folders:
            folders[block] = extract(str(fmu3_paths[block]))
        opened.append(Fmu3(fmu3_paths[block], name or block, folders[block]))
        return opened[-1]

    yield _open
    for f in opened:
        f.close()
    for folder in folders.values():
        shutil.rmtree(folder, ignore_errors=True)


def _drive(fmu, t0, n, h=1e-3):
    """n steps from t0 with a moving flow and load; the outputs after each."""
    rows = []
    for k in range(n):
        t = t0 + k * h
        fmu.set("flow", 10.0 * math.sin(9.0 * t))
        fmu.set("load_torque", 5.0 * math.cos(5.0 * t))
        fmu.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        rows.append(fmu.outputs())
    return rows


def test_state_saved_serialized_and_restored_bit_for_bit(open3):
    """The motor (friction events, Boolean output): a state taken mid-run, serialized, and set
    into a fresh uninitialized instance continues exactly as the original did."""
    a = open3("motor", "a")
    a.fmu.enterInitializationMode(startTime=0.0)
    a.fmu.exitInitializationMode()
    _drive(a, 0.0, 150)
    state = a.fmu.getFMUState()
    data = a.fmu.serializeFMUState(state)
    assert a.get("time") == pytest.approx(0.15, abs=1e-12)
    ahead = _drive(a, 0.15, 150)
    assert {row[-1] for row in ahead} == {True, False}       # it stuck and slipped
    a.fmu.setFMUState(state)                                # back in the same instance
    assert _drive(a, 0.15, 150) == ahead
    a.fmu.freeFMUState(state)

    b = open3("motor", "b")                                  # fresh, not initialized
    b.fmu.setFMUState(b.fmu.deserializeFMUState(data))
    assert b.get("time") == pytest.approx(0.15, abs=1e-12)
    assert _drive(b, 0.15, 150) == ahead


def test_a_state_of_another_fmu_or_corrupted_bytes_is_refused(open3, fmu_paths):
    m = open3("motor")
    m.fmu.enterInitializationMode(startTime=0.0)
    m.fmu.exitInitializationMode()
    data = bytearray(m.fmu.serializeFMUState(m.fmu.getFMUState()))
    data[-20] ^= 1
    with pytest.raises(FMICallException):
        m.fmu.deserializeFMUState(bytes(data))
    assert "corrupted serialized state" in m.messages[-1][1]
    v = open3("valve")
    v.fmu.enterInitializationMode(startTime=0.0)
    v.fmu.exitInitializationMode()
    data[-20] ^= 1
    with pytest.raises(FMICallException):
        v.fmu.deserializeFMUState(bytes(data))
    assert "GUID differs" in v.messages[-1][1]


def test_values_types_and_the_valve_step_response(open3):
    """Float64 in and out against the valve's analytic first-order response, Int32 parameters
    (the DAC's resolution), Boolean outputs (the motor's stuck flag)."""
    v = open3("valve")
    v.fmu.enterInitializationMode(startTime=0.0)
    v.fmu.exitInitializationMode()
    v.set("valve_current", 2.0)
    for k in range(10):
        v.fmu.doStep(currentCommunicationPoint=k * 1e-3, communicationStepSize=1e-3)
    assert v.get("flow") == pytest.approx(38.3 * 2.0 * (1 - math.exp(-10e-3 / 5e-3)), rel=1e-12)
    d = open3("dac")
    d.fmu.enterInitializationMode(startTime=0.0)
    d.set("bits", 4)                      # 16 levels over +-10 V: 1.25 V apart
    d.fmu.exitInitializationMode()
    assert d.get("bits") == 4
    d.set("rate_command", 0.1)            # 1.948 V -> the nearest level
    assert d.get("voltage") == pytest.approx(2.5)
    m = open3("motor")
    m.fmu.enterInitializationMode(startTime=0.0)
    m.fmu.exitInitializationMode()
    assert m.get("stuck") is True         # at rest, held by static friction


def test_calls_out_of_order_and_bad_values_are_refused_with_a_reason(open3):
    v = open3("valve")
    with pytest.raises(FMICallException):
        v.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
    assert "fmi3DoStep is not allowed in state 'instantiated'" in v.messages[-1][1]
    v.fmu.enterInitializationMode(startTime=0.0)
    v.set("flow_gain", -1.0)
    with pytest.raises(FMICallException):
        v.fmu.exitInitializationMode()
    assert "parameter 'flow_gain' = -1.0 must be > 0" in v.messages[-1][1]

    w = open3("valve", "w")
    w.fmu.enterInitializationMode(startTime=0.0)
    w.fmu.exitInitializationMode()
    with pytest.raises(FMICallException):
        w.set("flow_gain", 2.0)          # a fixed parameter, now in step mode
    assert f"valueReference {w.vars['flow_gain'].valueReference} cannot be set in state " \
           "'step mode'" in w.messages[-1][1]
    with pytest.raises(FMICallException):
        w.fmu.setInt32([w.vars["flow"].valueReference], [1])
    assert "is not a Int32 variable" in w.messages[-1][1]
    w.set("valve_current", math.nan)
    with pytest.raises(FMICallException):
        w.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
    assert "input 'valve_current' is nan" in w.messages[-1][1]


def test_no_model_exchange_and_no_event_mode(fmu3_paths, open3):
    v = open3("valve")
    with pytest.raises(FMICallException):
        v.fmu.fmi3EnterEventMode(v.fmu.component)
    assert "no event mode" in v.messages[-1][1]
    folder = Path(tempfile.mkdtemp(prefix="fmi3_me_"))
    try:
        with zipfile.ZipFile(fmu3_paths["valve"]) as z:
            z.extractall(folder)
        from fmpy.fmi3 import FMU3Model
        md = read_model_description(str(fmu3_paths["valve"]))
        model = FMU3Model(guid=md.guid, unzipDirectory=str(folder), modelIdentifier="valve",
                          instanceName="me")
        with pytest.raises(Exception, match="instantiate"):
            model.instantiate()
    finally:
        shutil.rmtree(folder, ignore_errors=True)
