"""A plain fmpy Jacobi master for the servo package: the independent reference the
third-party engines are compared with.

Every FMU of the package is loaded with fmpy, given the parameter set's values
in initialization mode, and stepped at the base step h; an FMU with step
multiple m steps only at every m-th point (with step m*h).  Inputs at a
communication point are the outputs of the previous one (Jacobi).  Two ways of
exchanging with a multi-rate FMU, the two the engines use:

* "own-step" (libcosim): a connection transfers only at points where both ends
  have finished a step (multiples of lcm(m_src, m_dst)); an FMU's outputs are
  read only after its own steps.
* "every-step" (ecos): after every base step all connections transfer, and every
  FMU gets its inputs set and its outputs read, stepping or not.
"""
import math
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.ssp.ssd import read_ssd

SSV = {"ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}


def read_parameter_set(package, set_name):
    """{component: {variable: value}} from resources/<set>.ssv of the package."""
    with zipfile.ZipFile(package) as z:
        root = ET.fromstring(z.read(f"resources/{set_name}.ssv"))
    out = {}
    for p in root.iterfind("ssv:Parameters/ssv:Parameter", SSV):
        component, _, variable = p.get("name").partition(".")
        typed = p[0]
        kind = typed.tag.split("}")[1]
        text = typed.get("value")
        value = {"Real": float, "Integer": int, "Boolean": lambda s: s == "true"}[kind](text)
        out.setdefault(component, {})[variable] = value
    return out


class _Fmu:
    def __init__(self, path, name):
        self.md = read_model_description(str(path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=extract(str(path)),
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=f"jacobi_{name}")
        self.fmu.instantiate(loggingOn=False)
        self.outputs = [v.name for v in self.md.modelVariables
                        if v.causality == "output" and v.type == "Real"]
        self.out_refs = [self.vars[n].valueReference for n in self.outputs]
        self.cache = {}

    def set(self, name, value):
        v = self.vars[name]
        {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
         "Boolean": self.fmu.setBoolean}[v.type]([v.valueReference], [value])

    def read(self):
        self.cache = dict(zip(self.outputs, self.fmu.getReal(self.out_refs)))


def component_connections(package):
    """(src, src_var, dst, dst_var) of every component-to-component connection, as
    fmpy's own SSD reader sees the package."""
    system = read_ssd(str(package)).system
    return [(c.startElement, c.startConnector, c.endElement, c.endConnector)
            for c in system.connections if c.startElement and c.endElement]


def run(package, set_name, n_steps, h, inputs, multiples, exchange, record):
    """Returns (times, {"<component>.<variable>": values}) after each base step."""
    if exchange not in ("own-step", "every-step"):
        raise ValueError(f"exchange '{exchange}' is neither 'own-step' nor 'every-step'")
    params = read_parameter_set(package, set_name)
    connections = component_connections(package)
    with tempfile.TemporaryDirectory(prefix="jacobi_") as tmp:
        with zipfile.ZipFile(package) as z:
            z.extractall(tmp)
        names = list(params)
        fmus = {n: _Fmu(Path(tmp) / "resources" / f"{n}.fmu", n) for n in names}
        try:
            return _loop(fmus, params, connections, n_steps, h, inputs, multiples,
                         exchange, record)
        finally:
            for f in fmus.values():
                f.fmu.terminate()
                f.fmu.freeInstance()


def _loop(fmus, params, connections, n_steps, h, inputs, multiples, exchange, record):
    m = {n: multiples.get(n, 1) for n in fmus}
    for name, f in fmus.items():
        f.fmu.setupExperiment(startTime=0.0)
        f.fmu.enterInitializationMode()
        for var, value in params[name].items():
            f.set(var, value)
    for full, value in inputs.items():
        component, _, var = full.partition(".")
        fmus[component].set(var, value)
    for f in fmus.values():
        f.fmu.exitInitializationMode()
        f.read()

    def transfer(n_done):
        for src, sv, dst, dv in connections:
            if exchange == "every-step" or n_done % math.lcm(m[src], m[dst]) == 0:
                fmus[dst].set(dv, fmus[src].cache[sv])

    transfer(0)
    if exchange == "every-step":
        for f in fmus.values():
            f.read()
    where = [(c, v) for c, _, v in (r.partition(".") for r in record)]
    times, rows = [], []
    for n in range(n_steps):
        t = n * h
        for name, f in fmus.items():
            if n % m[name] == 0:
                f.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=m[name] * h)
                f.read()
        transfer(n + 1)
        if exchange == "every-step":
            for f in fmus.values():
                f.read()
        times.append((n + 1) * h)
        rows.append([fmus[c].cache[v] for c, v in where])
    return times, dict(zip(record, map(list, zip(*rows))))
