"""SystemStructure.ssd and .ssv documents as bytes (deterministic: same input, same bytes).

Prefixes are fixed (ssd, ssc, ssv, osp): libcosim's parser matches element
names with their prefixes literally.
"""
from xml.etree import ElementTree as ET

from ..fmi import steps
from ..fmi.names import FMU_TYPE, NS, OSP_ANNOTATION, STEP_ANNOTATION
from .topology import (COMPONENTS, CONNECTIONS, DEFAULT_SET, START_TIME, STOP_TIME,
                       SYSTEM_INPUTS, SYSTEM_NAME, SYSTEM_OUTPUTS, fmu_path, ssv_path)

for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)

GENERATION_TOOL = "antenna-servo ssp.build"
#: FMI causalities that become SSD connectors (others get none)
KINDS = ("input", "output", "parameter")


def q(tag):
    prefix, name = tag.split(":")
    return f"{{{NS[prefix]}}}{name}"


def sub(parent, tag, **attrib):
    return ET.SubElement(parent, q(tag), {k: str(v) for k, v in attrib.items()})


def num(x):
    """Shortest text that reads back as the same double."""
    return repr(float(x))


def _type_element(parent, prefix, var_type, unit, value=None):
    attrib = {} if value is None else {"value": _value_text(var_type, value)}
    if var_type == "Real" and unit is not None:
        attrib["unit"] = unit
    return sub(parent, f"{prefix}:{var_type}", **attrib)


def _value_text(var_type, value):
    if var_type == "Real":
        return num(value)
    if var_type == "Boolean":
        return "true" if value else "false"
    return str(int(value))


def _annotation(parent, type_, tag, attrib):
    ann = sub(parent, "ssc:Annotation", type=type_)
    ET.SubElement(ann, tag, attrib)


def connectors(info):
    """The variables of an FMU (fmi.model_description.FmuInfo) that become SSD connectors."""
    return [v for v in info.variables.values() if v.causality in KINDS]


def plan(infos):
    """The schedule the master negotiates from the FMUs' declared step constraints
    (fmi.steps, the one rule): its base step is what osp:FixedStepAlgorithm carries."""
    for info in infos.values():
        if info.constraint.kind == "none":
            raise ValueError(f"{info.path}: no {STEP_ANNOTATION} vendor annotation")
    return steps.negotiate({c: (i.constraint.kind, i.constraint.value, i.constraint.parameter)
                            for c, i in infos.items()})


def units_used(infos):
    """{unit name: BaseUnit attributes} over every connector; one definition per name."""
    units, origin = {}, {}
    for component, info in infos.items():
        for v in connectors(info):
            if v.unit is None:
                continue
            if v.unit not in info.unit_attributes:
                raise ValueError(f"{info.path}: variable '{v.name}' has unit '{v.unit}' "
                                 "missing from UnitDefinitions")
            base = info.unit_attributes[v.unit]
            if v.unit in units and units[v.unit] != base:
                raise ValueError(f"unit '{v.unit}' is defined differently in "
                                 f"{origin[v.unit]} and {info.path.name}")
            units[v.unit], origin[v.unit] = base, info.path.name
    return dict(sorted(units.items()))


def _units(parent, tag, units):
    el = sub(parent, tag)
    for name, base in units.items():
        unit = sub(el, "ssc:Unit", name=name)
        sub(unit, "ssc:BaseUnit", **base)


def ssd(infos, engine_set=None):
    """The system description for {component: fmi FmuInfo} (all six, topology order).

    engine_set=(name, [parameters.Parameter]) writes the engine variant instead
    (resources/engines/<name>/SystemStructure.ssd): libcosim 0.11 and ecos 0.7
    both reject connections without startElement/endElement, so the variant has
    no system connectors or system connections, and it carries the set as
    component-level bindings (both engines ignore system-level bindings).
    """
    missing = [c for c in COMPONENTS if c not in infos]
    if missing:
        raise ValueError(f"no FMU for components {missing}")
    schedule = plan(infos)
    base = schedule.base_step
    root = ET.Element(q("ssd:SystemStructureDescription"),
                      {"version": "1.0", "name": SYSTEM_NAME, "generationTool": GENERATION_TOOL})
    description = "70-m antenna axis servo (Hill 1988, TDA 42-95), six blocks"
    if engine_set:
        description += f"; engine variant with parameter set '{engine_set[0]}'"
    system = sub(root, "ssd:System", name=SYSTEM_NAME, description=description)
    if engine_set is None:
        _system_connectors(system, infos)
        bindings = sub(system, "ssd:ParameterBindings")
        sub(bindings, "ssd:ParameterBinding", source=ssv_path(DEFAULT_SET))

    elements = sub(system, "ssd:Elements")
    for component in COMPONENTS:
        info = infos[component]
        source = fmu_path(component) if engine_set is None else f"../../{component}.fmu"
        comp = sub(elements, "ssd:Component", name=component, type=FMU_TYPE, source=source)
        cons = sub(comp, "ssd:Connectors")
        for v in connectors(info):
            _type_element(sub(cons, "ssd:Connector", name=v.name, kind=v.causality),
                          "ssc", v.type, v.unit)
        if engine_set is not None:
            _component_binding(comp, component, *engine_set)
        anns = sub(comp, "ssd:Annotations")
        block = schedule.blocks[component]
        if block.kind in ("sampled", "continuous"):     # its period or largest accurate step
            _annotation(anns, OSP_ANNOTATION, q("osp:StepSizeHint"), {"value": num(block.value)})
        _annotation(anns, STEP_ANNOTATION, "StepConstraint", info.constraint.attributes)

    connections = sub(system, "ssd:Connections")
    for start, start_con, end, end_con in CONNECTIONS:
        for component, var in ((start, start_con), (end, end_con)):
            infos[component].variable(var)          # fails with the FMU and name
        sub(connections, "ssd:Connection", startElement=start, startConnector=start_con,
            endElement=end, endConnector=end_con)
    if engine_set is None:
        for name, (component, var, _) in SYSTEM_INPUTS.items():
            sub(connections, "ssd:Connection", startConnector=name, endElement=component,
                endConnector=var)
        for name, (component, var, _) in SYSTEM_OUTPUTS.items():
            sub(connections, "ssd:Connection", startElement=component, startConnector=var,
                endConnector=name)

    _units(root, "ssd:Units", units_used(infos))
    exp = sub(root, "ssd:DefaultExperiment", startTime=num(START_TIME), stopTime=num(STOP_TIME))
    anns = sub(exp, "ssd:Annotations")
    osp = sub(anns, "ssc:Annotation", type=OSP_ANNOTATION)
    algorithm = sub(osp, "osp:Algorithm")
    sub(algorithm, "osp:FixedStepAlgorithm", baseStepSize=num(base))
    _annotation(anns, STEP_ANNOTATION, "StepConstraint", {"kind": "system", "baseStepSize": num(base)})
    return _serialize(root)


def _system_connectors(system, infos):
    connectors = sub(system, "ssd:Connectors")
    for kind, table in (("input", SYSTEM_INPUTS), ("output", SYSTEM_OUTPUTS)):
        for name, (component, var, unit) in table.items():
            declared = infos[component].variable(var).unit
            if declared != unit:
                raise ValueError(f"system connector '{name}': unit '{unit}' but "
                                 f"{component}.{var} is in '{declared}'")
            _type_element(sub(connectors, "ssd:Connector", name=name, kind=kind), "ssc", "Real", unit)


def _component_binding(comp, component, set_name, params):
    """One inline binding holding this component's part of the set (unprefixed names)."""
    prefix = component + "."
    mine = [p for p in params if p.name.startswith(prefix)]
    binding = sub(sub(comp, "ssd:ParameterBindings"), "ssd:ParameterBinding")
    pset = sub(sub(binding, "ssd:ParameterValues"), "ssv:ParameterSet", version="1.0", name=set_name)
    plist = sub(pset, "ssv:Parameters")
    for p in mine:
        _type_element(sub(plist, "ssv:Parameter", name=p.name[len(prefix):], **_described(p)),
                      "ssv", p.type, p.unit, p.value)


def _described(p):
    """A derived value says so in its ssv:Parameter's description (`params` shows the tag)."""
    return {"description": p.derivation} if p.derivation else {}


def ssv(set_name, description, params, unit_table):
    """A SystemStructureParameterValues document for [parameters.Parameter], with
    an ssv:Units block declaring every unit the values use (unit_table: name -> BaseUnit)."""
    root = ET.Element(q("ssv:ParameterSet"), {"version": "1.0", "name": set_name,
                                              "description": description})
    plist = sub(root, "ssv:Parameters")
    for p in params:
        _type_element(sub(plist, "ssv:Parameter", name=p.name, **_described(p)), "ssv", p.type,
                      p.unit, p.value)
    names = sorted({p.unit for p in params if p.type == "Real" and p.unit is not None})
    _units(root, "ssv:Units", {n: unit_table[n] for n in names})
    return _serialize(root)


def _serialize(root):
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"
