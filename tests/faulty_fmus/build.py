"""Build the faulty valves (faulty_valve.c) with gcc: one FMU per fault, each with the
servo valve's interface (so `--swap valve=<fault>.fmu` puts it into the servo) and its own
model identifier."""
import subprocess
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
FAULTS = ("segv", "abort", "exit", "hang_step", "hang_term", "leak", "log", "segv_above")

# name, causality, unit, start, value reference (the valve's, plus fault_time)
_VARIABLES = [("valve_current", "input", "mA", 0.0, 0), ("flow", "output", "in3/s", None, 1),
              ("spool_current", "output", "mA", None, 2),
              ("flow_gain", "parameter", "in3/(s.mA)", 38.3, 3),
              ("rolloff_time_constant", "parameter", "s", 0.005, 4),
              ("hysteresis", "parameter", "mA", 0.0, 5), ("deadband", "parameter", "mA", 0.0, 6),
              ("max_step", "parameter", "s", 0.001, 7), ("fault_time", "parameter", "s", 0.5, 8)]
_UNITS = {"in3/(s.mA)": 'm="3" s="-1" A="-1" factor="0.016387064"',
          "in3/s": 'm="3" s="-1" factor="1.6387064e-05"', "mA": 'A="1" factor="0.001"', "s": 's="1"'}


def model_description(identifier):
    units = "".join(f'<Unit name="{u}"><BaseUnit {b}/></Unit>' for u, b in _UNITS.items())
    rows = []
    for name, causality, unit, start, vr in _VARIABLES:
        fixed = ' variability="fixed"' if causality == "parameter" else ""
        st = f' start="{start!r}"' if start is not None else ""
        rows.append(f'<ScalarVariable name="{name}" valueReference="{vr}" causality="{causality}"'
                    f'{fixed}><Real unit="{unit}"{st}/></ScalarVariable>')
    return ('<?xml version="1.0" encoding="UTF-8"?>\n'
            f'<fmiModelDescription fmiVersion="2.0" modelName="{identifier}" '
            f'guid="{{faulty-{identifier}}}" variableNamingConvention="flat">'
            f'<CoSimulation modelIdentifier="{identifier}" canHandleVariableCommunicationStepSize="true"/>'
            f'<UnitDefinitions>{units}</UnitDefinitions>'
            '<DefaultExperiment startTime="0.0" stepSize="0.001"/>'
            '<VendorAnnotations><Tool name="org.antenna-servo.step-constraints">'
            '<StepConstraint kind="continuous" maxStepSize="0.001" parameter="max_step"/>'
            '</Tool></VendorAnnotations>'
            '<ModelVariables>' + "".join(rows) + '</ModelVariables>'
            '<ModelStructure><Outputs><Unknown index="2" dependencies=""/>'
            '<Unknown index="3" dependencies=""/></Outputs><InitialUnknowns>'
            '<Unknown index="2" dependencies=""/><Unknown index="3" dependencies=""/>'
            '</InitialUnknowns></ModelStructure></fmiModelDescription>\n')


def build(fault, out_dir):
    """Compile the valve with `fault` and package it as out_dir/<fault>.fmu."""
    import fmpy
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    identifier = f"faulty_{fault}"
    lib = out_dir / f"{identifier}.so"
    subprocess.run(["gcc", "-shared", "-fPIC", "-O1", "-Wall", "-Wno-unused-parameter",
                    "-Wno-format", f"-DFAULT_{fault.upper()}",
                    f"-I{Path(fmpy.__file__).parent / 'c-code'}", str(HERE / "faulty_valve.c"),
                    "-o", str(lib), "-lm"], check=True, capture_output=True, text=True)
    fmu = out_dir / f"{fault}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", model_description(identifier))
        z.write(lib, f"binaries/linux64/{identifier}.so")
    return fmu
