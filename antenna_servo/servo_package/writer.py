"""The servo's SystemStructure.ssd and .ssv documents, SSP 1.0 or 2.0, as bytes (on the general
SSP writer, antenna_servo.ssp.write).

In SSP 2.0 each component's connectors and parameters take the types of its FMU's FMI
version (ssp.write.type_name): FMI 3.0 editions of the blocks get Float64/Int32, FMI 2.0
ones Real/Integer, so one builder writes either from whatever FMUs it is given.
"""
from xml.etree import ElementTree as ET

from ..fmi import steps
from ..fmi.names import FMU_TYPE, OSP_ANNOTATION, STEP_ANNOTATION
from ..ssp.write import annotation as _annotation
from ..ssp.write import num, q, serialize, sub, type_element, type_name, units as _units
from .topology import (COMPONENTS, CONNECTIONS, DEFAULT_SET, START_TIME, STOP_TIME,
                       SYSTEM_INPUTS, SYSTEM_NAME, SYSTEM_OUTPUTS, fmu_path, ssv_path)

GENERATION_TOOL = "antenna-servo servo_package.build"
#: FMI causalities that become SSD connectors (others get none)
KINDS = ("input", "output", "parameter")


def _var_type(v, version):
    return type_name(v.type, v.fmi_type, version)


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


def ssd(infos, engine_set=None, version="1.0"):
    """The system description (SSP `version`) for {component: fmi FmuInfo} (all six,
    topology order).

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
                      {"version": version, "name": SYSTEM_NAME, "generationTool": GENERATION_TOOL})
    description = "70-m antenna axis servo (Hill 1988, TDA 42-95), six blocks"
    if engine_set:
        description += f"; engine variant with parameter set '{engine_set[0]}'"
    system = sub(root, "ssd:System", name=SYSTEM_NAME, description=description)
    if engine_set is None:
        _system_connectors(system, infos, version)
        bindings = sub(system, "ssd:ParameterBindings")
        sub(bindings, "ssd:ParameterBinding", source=ssv_path(DEFAULT_SET))

    elements = sub(system, "ssd:Elements")
    for component in COMPONENTS:
        info = infos[component]
        source = fmu_path(component) if engine_set is None else f"../../{component}.fmu"
        comp = sub(elements, "ssd:Component", name=component, type=FMU_TYPE, source=source)
        cons = sub(comp, "ssd:Connectors")
        for v in connectors(info):
            type_element(sub(cons, "ssd:Connector", name=v.name, kind=v.causality),
                         "ssc", _var_type(v, version), v.unit)
        if engine_set is not None:
            _component_binding(comp, component, *engine_set, version)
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
    return serialize(root)


def _system_connectors(system, infos, version):
    connectors = sub(system, "ssd:Connectors")
    for kind, table in (("input", SYSTEM_INPUTS), ("output", SYSTEM_OUTPUTS)):
        for name, (component, var, unit) in table.items():
            declared = infos[component].variable(var).unit
            if declared != unit:
                raise ValueError(f"system connector '{name}': unit '{unit}' but "
                                 f"{component}.{var} is in '{declared}'")
            v = infos[component].variable(var)
            type_element(sub(connectors, "ssd:Connector", name=name, kind=kind), "ssc",
                         _var_type(v, version), unit)


def _component_binding(comp, component, set_name, params, version):
    """One inline binding holding this component's part of the set (unprefixed names)."""
    prefix = component + "."
    mine = [p for p in params if p.name.startswith(prefix)]
    binding = sub(sub(comp, "ssd:ParameterBindings"), "ssd:ParameterBinding")
    pset = sub(sub(binding, "ssd:ParameterValues"), "ssv:ParameterSet", version=version,
               name=set_name)
    plist = sub(pset, "ssv:Parameters")
    for p in mine:
        type_element(sub(plist, "ssv:Parameter", name=p.name[len(prefix):], **_described(p)),
                     "ssv", type_name(p.type, p.fmi_type, version), p.unit, p.value)


def _described(p):
    """A derived value says so in its ssv:Parameter's description (`params` shows the tag)."""
    return {"description": p.derivation} if p.derivation else {}


def ssv(set_name, description, params, unit_table, version="1.0"):
    """A SystemStructureParameterValues document (SSP `version`) for [parameters.Parameter],
    with an ssv:Units block declaring every unit the values use (unit_table: name -> BaseUnit)."""
    root = ET.Element(q("ssv:ParameterSet"), {"version": version, "name": set_name,
                                              "description": description})
    plist = sub(root, "ssv:Parameters")
    for p in params:
        type_element(sub(plist, "ssv:Parameter", name=p.name, **_described(p)), "ssv",
                     type_name(p.type, p.fmi_type, version), p.unit, p.value)
    names = sorted({p.unit for p in params if p.type == "Real" and p.unit is not None})
    _units(root, "ssv:Units", {n: unit_table[n] for n in names})
    return serialize(root)
