"""SSD, SSV and SSM XML as bytes, for SSP 1.0 or 2.0 (deterministic: same input, same bytes).

Prefixes are fixed (ssd, ssc, ssv, ssm, osp): libcosim's parser matches element names with
their prefixes literally.  A type element follows the version and the variable's FMU: in
SSP 2.0 an FMI 3.0 variable is written with its FMI 3.0 type (Float64, Int32, ...), an FMI
2.0 one with its FMI 2.0 type (Real, Integer: SSP 2.0 keeps them); SSP 1.0 has only the
FMI 2.0 names.
"""
import os
from xml.etree import ElementTree as ET

from ..fmi.names import FMU_TYPE, NS, OSP_ANNOTATION
from ..fmi.units import BASE

for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)

#: the value classes SSP 1.0 can write (read.TYPES less Binary)
SSP1_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")
#: value classes and FMI 3.0 types of real numbers (a unit, a double's text)
REALS = ("Real", "Float64", "Float32")


def q(tag):
    prefix, name = tag.split(":")
    return f"{{{NS[prefix]}}}{name}"


def sub(parent, tag, **attrib):
    return ET.SubElement(parent, q(tag), {k: str(v) for k, v in attrib.items()})


def num(x):
    """Shortest text that reads back as the same double."""
    return repr(float(x))


def type_name(value_class, fmi_type, version):
    """The type element's name of a variable of `value_class` (and FMI type `fmi_type`) in
    SSP `version`; ValueError if SSP 1.0 has none for it."""
    if version == "2.0":
        return fmi_type or value_class
    if value_class not in SSP1_TYPES:
        raise ValueError(f"an FMI {fmi_type or value_class} variable has no SSP 1.0 type")
    return value_class


def value_text(name, value):
    """A value's text for type element `name` (Real, Float64, Int32, Boolean, ...)."""
    if name in REALS:
        return num(value)
    if name == "Boolean":
        return "true" if value else "false"
    if name in ("String", "Enumeration"):
        return str(value)
    return str(int(value))


def type_element(parent, prefix, name, unit, value=None):
    """<prefix:name unit=... value=...> under parent (the unit on real numbers only)."""
    attrib = {} if value is None else {"value": value_text(name, value)}
    if name in REALS and unit is not None:
        attrib["unit"] = unit
    return sub(parent, f"{prefix}:{name}", **attrib)


def annotation(parent, type_, tag, attrib):
    """An ssc:Annotation of `type_` holding one element `tag` (a full '{uri}name' or a bare name)."""
    ann = sub(parent, "ssc:Annotation", type=type_)
    ET.SubElement(ann, tag, attrib)


def units(parent, tag, table):
    """A Units element `tag` under parent: {unit name: BaseUnit attributes}."""
    el = sub(parent, tag)
    for name, base in table.items():
        unit = sub(el, "ssc:Unit", name=name)
        sub(unit, "ssc:BaseUnit", **base)
    return el


def serialize(root):
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def unit_attributes(unit):
    """The <BaseUnit> attributes of a fmi.units.Unit (those that differ from the default)."""
    attrs = {b: str(e) for b, e in zip(BASE, unit.exponents) if e}
    if unit.factor != 1.0:
        attrs["factor"] = num(unit.factor)
    if unit.offset != 0.0:
        attrs["offset"] = num(unit.offset)
    return attrs


def _connectors(parent, connectors, version):
    if not connectors:
        return
    holder = sub(parent, "ssd:Connectors")
    for c in connectors.values():
        el = sub(holder, "ssd:Connector", name=c.name, kind=c.kind)
        if c.type is not None:
            type_element(el, "ssc", type_name(c.type, c.ssp_type, version), c.unit)


def _bindings(parent, bindings, folder, version):
    """Each binding as written: a source file (relative to `folder`) or an inline set."""
    if not bindings:
        return
    holder = sub(parent, "ssd:ParameterBindings")
    for b in bindings:
        if b.source is not None:
            sub(holder, "ssd:ParameterBinding", source=os.path.relpath(b.source, folder))
            continue
        binding = sub(holder, "ssd:ParameterBinding")
        pset = sub(sub(binding, "ssd:ParameterValues"), "ssv:ParameterSet", version=version,
                   name=b.name or "inline")
        plist = sub(pset, "ssv:Parameters")
        for v in b.values:
            attrs = {"description": v.description} if v.description else {}
            type_element(sub(plist, "ssv:Parameter", name=v.name, **attrs), "ssv",
                         type_name(v.type, v.ssp_type, version), v.unit, v.value)


def system_description(spec, folder, version="1.0", generation_tool="antenna-servo ssp.write",
                       unit_table=None):
    """The SSD (SSP `version`) of a model.SystemSpec, its sources relative to `folder` (where
    the SSD is to be written): components with their connectors, inline or file parameter
    bindings and annotations, system connectors and bindings, connections with their linear
    transformations, units (`unit_table` {name: BaseUnit attributes as written}, else from
    spec.units), the default experiment and its osp:FixedStepAlgorithm.  What ssp.read reads
    back from it is `spec` again (tests/test_ssp_layer.py)."""
    root = ET.Element(q("ssd:SystemStructureDescription"),
                      {"version": version, "name": spec.name, "generationTool": generation_tool})
    system = sub(root, "ssd:System", name=spec.name,
                 **({"description": spec.description} if spec.description else {}))
    _connectors(system, spec.connectors, version)
    _bindings(system, spec.bindings, folder, version)
    elements = sub(system, "ssd:Elements")
    for c in spec.components.values():
        attrs = {} if c.implementation == "any" else {"implementation": c.implementation}
        comp = sub(elements, "ssd:Component", name=c.name, type=FMU_TYPE,
                   source=os.path.relpath(c.source, folder), **attrs)
        _connectors(comp, c.connectors, version)
        _bindings(comp, c.bindings, folder, version)
        notes = list(c.annotations)
        if c.step_constraint is not None and c.step_constraint[0] == "continuous":
            notes.insert(0, (OSP_ANNOTATION, q("osp:StepSizeHint"),
                             {"value": num(c.step_constraint[1])}))
        if notes:
            anns = sub(comp, "ssd:Annotations")
            for note in notes:
                annotation(anns, *note)
    connections = sub(system, "ssd:Connections")
    for c in spec.connections:
        attrs = {}
        if c.start_element is not None:
            attrs["startElement"] = c.start_element
        attrs["startConnector"] = c.start_connector
        if c.end_element is not None:
            attrs["endElement"] = c.end_element
        attrs["endConnector"] = c.end_connector
        if c.suppress_unit_conversion:
            attrs["suppressUnitConversion"] = "true"
        el = sub(connections, "ssd:Connection", **attrs)
        if c.transformation is not None:
            sub(el, "ssc:LinearTransformation", factor=num(c.transformation.factor),
                offset=num(c.transformation.offset))
    table = unit_table if unit_table is not None else \
        {n: unit_attributes(u) for n, u in sorted(spec.units.units.items())}
    if table:
        units(root, "ssd:Units", table)
    exp = {k: num(v) for k, v in (("startTime", spec.start_time), ("stopTime", spec.stop_time))
           if v is not None}
    if exp or spec.base_step is not None or spec.annotations:
        el = sub(root, "ssd:DefaultExperiment", **exp)
        anns = sub(el, "ssd:Annotations") if spec.base_step is not None or spec.annotations \
            else None
        if spec.base_step is not None:
            osp = sub(anns, "ssc:Annotation", type=OSP_ANNOTATION)
            sub(sub(osp, "osp:Algorithm"), "osp:FixedStepAlgorithm", baseStepSize=num(spec.base_step))
        for note in spec.annotations:
            annotation(anns, *note)
    return serialize(root)
