"""Write minimal SSP 1.0 systems around the built block FMUs, for the orchestrator tests.

The layout follows the project's package conventions (SystemStructure.ssd at
the root, FMUs under resources/, parameter sets resources/az.ssv and
resources/el.ssv) but every piece can be changed to provoke an error.
"""
import shutil
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

from antenna_servo.fmus.blocks import NAMES

BLOCKS = NAMES

# (component, connector, kind, unit)
CONNECTORS = {
    "controller": [("encoder_counts", "input", "count"), ("position_command", "input", "rad"),
                   ("rate_command", "output", "deg/s")],
    "dac": [("rate_command", "input", "deg/s"), ("voltage", "output", "V")],
    "amplifier": [("rate_command_voltage", "input", "V"), ("motor_rate", "input", "rad/s"),
                  ("valve_current", "output", "mA")],
    "valve": [("valve_current", "input", "mA"), ("flow", "output", "in3/s")],
    "motor": [("flow", "input", "in3/s"), ("load_torque", "input", "ft.lbf"),
              ("motor_rate", "output", "rad/s"), ("bullgear_rate", "output", "rad/s"),
              ("pressure", "output", "psi")],
    "structure": [("motor_rate", "input", "rad/s"), ("disturbance_torque", "input", "ft.lbf"),
                  ("reaction_torque", "output", "ft.lbf"), ("encoder_rate", "output", "rad/s"),
                  ("encoder_counts", "output", "count"), ("encoder_angle", "output", "rad")],
}

CONNECTIONS = [
    ("controller", "rate_command", "dac", "rate_command"),
    ("dac", "voltage", "amplifier", "rate_command_voltage"),
    ("amplifier", "valve_current", "valve", "valve_current"),
    ("valve", "flow", "motor", "flow"),
    ("motor", "motor_rate", "amplifier", "motor_rate"),
    ("motor", "motor_rate", "structure", "motor_rate"),
    ("structure", "reaction_torque", "motor", "load_torque"),
    ("structure", "encoder_counts", "controller", "encoder_counts"),
    (None, "position_command", "controller", "position_command"),
    (None, "disturbance_torque", "structure", "disturbance_torque"),
    ("motor", "pressure", None, "pressure"),
    ("motor", "bullgear_rate", None, "axis_rate"),
    ("amplifier", "valve_current", None, "valve_current"),
    ("controller", "rate_command", None, "rate_command"),
    ("structure", "encoder_angle", None, "encoder_angle"),
]

SYSTEM_CONNECTORS = [("position_command", "input", "rad"), ("disturbance_torque", "input", "ft.lbf"),
                     ("pressure", "output", "psi"), ("axis_rate", "output", "rad/s"),
                     ("valve_current", "output", "mA"), ("rate_command", "output", "deg/s"),
                     ("encoder_angle", "output", "rad")]

# name -> (exponents, factor)
UNITS = {
    "count": ({}, 1.0), "rad": ({"rad": 1}, 1.0), "deg/s": ({"rad": 1, "s": -1}, 0.017453292519943295),
    "V": ({"kg": 1, "m": 2, "s": -3, "A": -1}, 1.0), "rad/s": ({"rad": 1, "s": -1}, 1.0),
    "mA": ({"A": 1}, 0.001), "in3/s": ({"m": 3, "s": -1}, 1.6387064e-05),
    "ft.lbf": ({"kg": 1, "m": 2, "s": -2}, 1.3558179483314004),
    "psi": ({"kg": 1, "m": -1, "s": -2}, 6894.757293168361), "deg": ({"rad": 1}, 0.017453292519943295),
}

AZ = {"controller.sample_period": 0.05, "motor.inertia": 1.0, "structure.gear_stiffness": 2.1654e11}
EL = {"controller.sample_period": 0.05, "motor.inertia": 0.664, "structure.gear_stiffness": 3.0759e11}

NS = ('xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
      'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
      'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"')


def ssv_text(name, params, units=None):
    """An .ssv parameter set; params {name: value} (int -> ssv:Integer) or {name: (value, unit)}."""
    rows = []
    for p, v in params.items():
        unit = ""
        if isinstance(v, tuple):
            v, u = v
            unit = f" unit={quoteattr(u)}"
        tag = "Integer" if isinstance(v, int) and not isinstance(v, bool) else "Real"
        rows.append(f'    <ssv:Parameter name={quoteattr(p)}><ssv:{tag} value="{v!r}"{unit}/></ssv:Parameter>')
    unit_block = ""
    if units:
        unit_block = "  <ssv:Units>\n" + "\n".join(_unit_xml(u) for u in units) + "\n  </ssv:Units>\n"
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<ssv:ParameterSet version="1.0" name={quoteattr(name)} '
            f'{NS}>\n  <ssv:Parameters>\n' + "\n".join(rows) + "\n  </ssv:Parameters>\n" + unit_block
            + "</ssv:ParameterSet>\n")


def _unit_xml(name):
    exps, factor = UNITS[name]
    attrs = " ".join(f'{k}="{v}"' for k, v in exps.items())
    f = f' factor="{factor!r}"' if factor != 1.0 else ""
    return f'    <ssc:Unit name={quoteattr(name)}><ssc:BaseUnit {attrs}{f}/></ssc:Unit>'


def _connector(name, kind, unit):
    u = f" unit={quoteattr(unit)}" if unit else ""
    return f'        <ssd:Connector name={quoteattr(name)} kind="{kind}"><ssc:Real{u}/></ssd:Connector>'


def ssd_text(blocks=BLOCKS, connectors=None, connections=None, system_connectors=None,
             sources=None, binding="resources/az.ssv", transformations=None, stop_time=40.0,
             component_bindings=None, inline_parameters=None):
    """SystemStructure.ssd text.  transformations: {(start comp, start conn): (factor, offset)}."""
    connectors = CONNECTORS if connectors is None else connectors
    connections = CONNECTIONS if connections is None else connections
    system_connectors = SYSTEM_CONNECTORS if system_connectors is None else system_connectors
    sources = sources or {}
    transformations = transformations or {}
    component_bindings = component_bindings or {}
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           f'<ssd:SystemStructureDescription version="1.0" name="antenna_servo" {NS}>',
           '  <ssd:System name="antenna_servo">']
    if system_connectors:
        out.append('    <ssd:Connectors>')
        out += ["    " + _connector(*c).strip() for c in system_connectors]
        out.append('    </ssd:Connectors>')
    if binding or inline_parameters:
        out.append('    <ssd:ParameterBindings>')
        if binding:
            out.append(f'      <ssd:ParameterBinding source={quoteattr(binding)}/>')
        if inline_parameters:
            body = ssv_text("inline", inline_parameters).split("\n", 1)[1]
            out.append(f'      <ssd:ParameterBinding><ssd:ParameterValues>{body}</ssd:ParameterValues>'
                       '</ssd:ParameterBinding>')
        out.append('    </ssd:ParameterBindings>')
    out.append('    <ssd:Elements>')
    for b in blocks:
        src = sources.get(b, f"resources/{b}.fmu")
        out.append(f'      <ssd:Component name="{b}" source={quoteattr(src)}>')
        if connectors.get(b):
            out.append('        <ssd:Connectors>')
            out += [_connector(*c) for c in connectors.get(b, [])]
            out.append('        </ssd:Connectors>')
        if b in component_bindings:
            body = ssv_text(b, component_bindings[b]).split("\n", 1)[1]
            out.append('        <ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>'
                       f'{body}</ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>')
        out.append('      </ssd:Component>')
    out.append('    </ssd:Elements>')
    out.append('    <ssd:Connections>')
    for sc, sv, dc, dv in connections:
        s = f' startElement={quoteattr(sc)}' if sc else ""
        d = f' endElement={quoteattr(dc)}' if dc else ""
        ends = f'{s} startConnector={quoteattr(sv)}{d} endConnector={quoteattr(dv)}'
        tr = transformations.get((sc, sv, dc, dv))
        if tr is None:
            out.append(f'      <ssd:Connection{ends}/>')
        else:   # a str factor/offset is written as it is (e.g. the xs:double 'NaN' or 'INF')
            f, o = (x if isinstance(x, str) else repr(x) for x in tr)
            out.append(f'      <ssd:Connection{ends}>'
                       f'<ssc:LinearTransformation factor={quoteattr(f)} offset={quoteattr(o)}/></ssd:Connection>')
    out.append('    </ssd:Connections>')
    out.append('  </ssd:System>')
    out.append('  <ssd:Units>')
    out += [_unit_xml(u) for u in UNITS]
    out.append('  </ssd:Units>')
    out.append(f'  <ssd:DefaultExperiment startTime="0.0" stopTime="{stop_time!r}"/>')
    out.append('</ssd:SystemStructureDescription>')
    return "\n".join(out) + "\n"


def write_package(folder, fmu_dir, ssd=None, az=None, el=None, extra_files=None):
    """An unpacked SSP in `folder` (FMUs copied from `fmu_dir`); returns the folder."""
    folder = Path(folder)
    res = folder / "resources"
    res.mkdir(parents=True, exist_ok=True)
    for b in BLOCKS:
        shutil.copy(Path(fmu_dir) / f"{b}.fmu", res / f"{b}.fmu")
    (folder / "SystemStructure.ssd").write_text(ssd or ssd_text())
    (res / "az.ssv").write_text(ssv_text("az", AZ if az is None else az))
    (res / "el.ssv").write_text(ssv_text("el", EL if el is None else el))
    for rel, text in (extra_files or {}).items():
        p = folder / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(text if isinstance(text, bytes) else text.encode())
    return folder


def zip_package(folder, ssp_file, extra_entries=None):
    """Zip an unpacked package into an .ssp; extra_entries {arcname: bytes} are added verbatim."""
    folder = Path(folder)
    with zipfile.ZipFile(ssp_file, "w", zipfile.ZIP_DEFLATED) as z:
        for p in sorted(folder.rglob("*")):
            if p.is_file():
                z.write(p, p.relative_to(folder).as_posix())
        for name, data in (extra_entries or {}).items():
            z.writestr(name, data)
    return Path(ssp_file)
