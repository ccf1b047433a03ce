"""SSDs that join the foreign C FMUs with each other and with the project's blocks, written
the way other tools write them: connectors without units, OSP step annotations."""
import shutil
from pathlib import Path
from xml.sax.saxutils import quoteattr

NS = ('xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
      'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
      'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
      'xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations"')


def ssd(components, connections, system_connectors=(), parameters=None, base_step=None,
        hints=None, stop_time=1.0, version="1.0", transformations=None):
    """components {name: (source, [(connector, kind, type)])}; connections
    [(start element or None, start connector, end element or None, end connector)];
    version: the SSD's SSP version (2.0 for FMI 3.0 types: Float64, Float32, Int32);
    transformations {connection index: (factor, offset)} (ssc:LinearTransformation);
    parameters {"comp.var": value} inline at system level (a str is an Enumeration item name);
    hints {comp: step s}."""
    hints = hints or {}
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           f'<ssd:SystemStructureDescription version="{version}" name="foreign" {NS}>',
           '  <ssd:System name="foreign">']
    if system_connectors:
        out.append("    <ssd:Connectors>")
        out += [f'      <ssd:Connector name="{n}" kind="{k}"><ssc:{t}/></ssd:Connector>'
                for n, k, t in system_connectors]
        out.append("    </ssd:Connectors>")
    if parameters:
        rows = []
        for name, v in parameters.items():
            tag = "Boolean" if isinstance(v, bool) else "Integer" if isinstance(v, int) else \
                "Enumeration" if isinstance(v, str) else "Real"
            text = str(v).lower() if isinstance(v, bool) else v if isinstance(v, str) else repr(v)
            rows.append(f'<ssv:Parameter name={quoteattr(name)}><ssv:{tag} value={quoteattr(text)}/>'
                        '</ssv:Parameter>')
        out.append('    <ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>'
                   '<ssv:ParameterSet version="1.0" name="inline"><ssv:Parameters>'
                   + "".join(rows) + '</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues>'
                   '</ssd:ParameterBinding></ssd:ParameterBindings>')
    out.append("    <ssd:Elements>")
    for name, (source, connectors) in components.items():
        out.append(f'      <ssd:Component name="{name}" source={quoteattr(source)}>')
        out.append("        <ssd:Connectors>")
        out += [f'          <ssd:Connector name="{c}" kind="{k}"><ssc:{t}/></ssd:Connector>'
                for c, k, t in connectors]
        out.append("        </ssd:Connectors>")
        if name in hints:
            out.append('        <ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">'
                       f'<osp:StepSizeHint value="{hints[name]!r}"/></ssc:Annotation></ssd:Annotations>')
        out.append("      </ssd:Component>")
    out.append("    </ssd:Elements>")
    out.append("    <ssd:Connections>")
    for i, (sc, sv, dc, dv) in enumerate(connections):
        s = f' startElement="{sc}"' if sc else ""
        d = f' endElement="{dc}"' if dc else ""
        line = f'      <ssd:Connection{s} startConnector="{sv}"{d} endConnector="{dv}"'
        if i in (transformations or {}):
            factor, offset = transformations[i]
            line += (f'><ssc:LinearTransformation factor="{factor!r}" offset="{offset!r}"/>'
                     '</ssd:Connection>')
        else:
            line += "/>"
        out.append(line)
    out.append("    </ssd:Connections>")
    out.append("  </ssd:System>")
    exp = f'  <ssd:DefaultExperiment startTime="0.0" stopTime="{stop_time!r}"'
    if base_step is None:
        out.append(exp + "/>")
    else:
        out += [exp + ">", '    <ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">'
                f'<osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="{base_step!r}"/>'
                '</osp:Algorithm></ssc:Annotation></ssd:Annotations>', "  </ssd:DefaultExperiment>"]
    out.append("</ssd:SystemStructureDescription>")
    return "\n".join(out) + "\n"


def package(folder, text, fmus):
    """An unpacked SSP: SystemStructure.ssd = text, resources/<file> for each FMU path."""
    folder = Path(folder)
    (folder / "resources").mkdir(parents=True, exist_ok=True)
    for f in fmus:
        shutil.copy(f, folder / "resources" / Path(f).name)
    (folder / "SystemStructure.ssd").write_text(text)
    return folder


INTEGRATOR = [("u", "input", "Real"), ("x", "output", "Real"), ("steps", "output", "Integer"),
              ("positive", "output", "Boolean")]
GAIN = [("u", "input", "Real"), ("y", "output", "Real"), ("mode", "input", "Integer"),
        ("enable", "input", "Boolean")]
MASS = [("F", "input", "Real"), ("v", "output", "Real")]
SPRING = [("v", "input", "Real"), ("F", "output", "Real")]
SELECTOR = [("u", "input", "Real"), ("y", "output", "Real"), ("enable", "input", "Boolean")]
