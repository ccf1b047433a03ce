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

And two clocks, as the engines pass time to fmi2DoStep:

* "ns" (libcosim): integer nanoseconds; t_n = n*h_ns/1e9 and the step is
  t_(n+m) - t_n in doubles, so it jitters by an ulp around m*h;
* "float" (ecos): t accumulates t += h; the step is m*h.
"""
import math
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from fmpy.ssp.ssd import read_ssd

from antenna_servo.fmi.instance import open_instance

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
        self.instance = open_instance(path, f"jacobi_{name}", logging_on=False)
        self.vars = self.instance.info.variables
        self.fmu = self.instance.fmu
        self.outputs = [v.name for v in self.instance.info.outputs if v.type == "Real"]
        self.out_refs = [self.vars[n].vr for n in self.outputs]
        self.cache = {}

    def set(self, name, value):
        v = self.vars[name]
        {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
         "Boolean": self.fmu.setBoolean}[v.type]([v.vr], [value])

    def read(self):
        self.cache = dict(zip(self.outputs, self.fmu.getReal(self.out_refs)))


def component_connections(package):
    """(src, src_var, dst, dst_var) of every component-to-component connection, as
    fmpy's own SSD reader sees the package."""
    system = read_ssd(str(package)).system
    return [(c.startElement, c.startConnector, c.endElement, c.endConnector)
            for c in system.connections if c.startElement and c.endElement]


def run(package, set_name, n_steps, h, inputs, multiples, exchange, clock, record):
    """Returns (times, {"<component>.<variable>": values}) after each base step."""
    if exchange not in ("own-step", "every-step"):
        raise ValueError(f"exchange '{exchange}' is neither 'own-step' nor 'every-step'")
    if clock not in ("ns", "float"):
        raise ValueError(f"clock '{clock}' is neither 'ns' nor 'float'")
    params = read_parameter_set(package, set_name)
    connections = component_connections(package)
    with tempfile.TemporaryDirectory(prefix="jacobi_") as tmp:
        with zipfile.ZipFile(package) as z:
            z.extractall(tmp)
        names = list(params)
        fmus = {n: _Fmu(Path(tmp) / "resources" / f"{n}.fmu", n) for n in names}
        try:
            return _loop(fmus, params, connections, n_steps, h, inputs, multiples,
                         exchange, clock, record)
        finally:
            for f in fmus.values():
                f.instance.close()


def _loop(fmus, params, connections, n_steps, h, inputs, multiples, exchange, clock, record):
    m = {n: multiples.get(n, 1) for n in fmus}
    h_ns = round(h * 1e9)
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
    # What a master shows of an FMU: in "own-step" its outputs as of its last
    # finished step (a multi-rate FMU's new outputs belong to the end of its step).
    shown = {n: dict(f.cache) for n, f in fmus.items()}

    def transfer(n_done):
        for src, sv, dst, dv in connections:
            if exchange == "every-step" or n_done % math.lcm(m[src], m[dst]) == 0:
                fmus[dst].set(dv, shown[src][sv])

    def time_at(n):
        return n * h_ns / 1e9

    transfer(0)
    where = [(c, v) for c, _, v in (r.partition(".") for r in record)]
    times, rows = [], []
    t = 0.0
    for n in range(n_steps):
        if clock == "ns":
            t = time_at(n)
        for name, f in fmus.items():
            if n % m[name] == 0:
                dt = time_at(n + m[name]) - t if clock == "ns" else m[name] * h
                f.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
                f.read()
        for name, f in fmus.items():
            if exchange == "every-step" or (n + 1) % m[name] == 0:
                shown[name] = dict(f.cache)
        transfer(n + 1)
        if exchange == "every-step":
            for name, f in fmus.items():
                f.read()
                shown[name] = dict(f.cache)
        t = time_at(n + 1) if clock == "ns" else t + h
        times.append(t)
        rows.append([shown[c][v] for c, v in where])
    return times, dict(zip(record, map(list, zip(*rows))))
