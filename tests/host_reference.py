"""What the non-Python host tests share: the seven FMUs, their excitation, and the same input
sequence replayed through fmpy in the test process (the reference a host must reproduce)."""
import math
import zipfile
from pathlib import Path

import numpy as np
from fmpy import read_model_description

from antenna_servo.fmi.instance import open_instance
from antenna_servo.fmus.blocks import NAMES

ROOT = Path(__file__).resolve().parents[1]
FMUS = {b: ROOT / "build" / "fmus" / f"{b}.fmu"
        for b in NAMES}
FMUS["valve_measured"] = ROOT / "build" / "fmus" / "variants" / "valve_measured.fmu"
# input amplitudes: u_k = amplitude/2 at initialization, then amplitude * sin((k + 1) 7 t)
AMPLITUDE = {"encoder_counts": 3.0, "position_command": 5e-5, "rate_command": 0.01,
             "rate_command_voltage": 0.1, "motor_rate": 20.0, "valve_current": 3.0,
             "flow": 40.0, "load_torque": 5.0, "disturbance_torque": 1e4}
H = 1e-3


def describe(path, folder=None):
    """(folder, model identifier, guid, [(input vr, amplitude)], [Real output vr]); the FMU is
    extracted into `folder` if given."""
    if folder is not None:
        zipfile.ZipFile(path).extractall(folder)
    md = read_model_description(str(path))
    ins = [(v.valueReference, AMPLITUDE[v.name]) for v in md.modelVariables
           if v.causality == "input"]
    outs = [v.valueReference for v in md.modelVariables
            if v.causality == "output" and v.type == "Real"]
    return folder, md.coSimulation.modelIdentifier, md.guid, ins, outs


def sine_inputs(ins, steps):
    """[(t, [u...])] of the default excitation."""
    return [(k * H, [a * math.sin((i + 1) * 7.0 * (k * H)) for i, (_, a) in enumerate(ins)])
            for k in range(steps)]


def fmpy_replay(path, ins, outs, inputs):
    """Rows [t + h, y...] after each step of `inputs` [(t, [u...])] through fmpy in this process
    (the FMU at `path`, on the project's FMI layer), with the inputs at half their amplitude
    during initialization."""
    with open_instance(path, f"ref_{Path(path).stem}", logging_on=False) as instance:
        fmu = instance.fmu
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.setReal([vr for vr, _ in ins], [0.5 * a for _, a in ins])
        fmu.exitInitializationMode()
        rows = []
        for t, u in inputs:
            fmu.setReal([vr for vr, _ in ins], u)
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=H)
            rows.append([t + H] + fmu.getReal(outs))
    return np.array(rows)


def parse_lines(stdout, tag):
    """{model identifier: array of the float rows of lines "TAG id values..."}."""
    rows = {}
    for line in stdout.splitlines():
        if line.startswith(tag + " "):
            _, ident, *values = line.split()
            rows.setdefault(ident, []).append([float(v) for v in values])
    return {k: np.array(v) for k, v in rows.items()}
