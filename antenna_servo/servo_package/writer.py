"""The servo's SystemStructure.ssd and .ssv documents, SSP 1.0 or 2.0, as bytes (on the general
SSP writer, antenna_servo.ssp.write).

In SSP 2.0 each component's connectors and parameters take the types of its FMU's FMI
version (ssp.write.type_name): FMI 3.0 editions of the blocks get Float64/Int32, FMI 2.0
ones Real/Integer, so one builder writes either from whatever FMUs it is given.
"""
from pathlib import PurePosixPath
from xml.etree import ElementTree as ET

from ..fmi import steps
from ..fmi.names import OSP_ANNOTATION, STEP_ANNOTATION
from ..ssp import write
from ..ssp.model import Binding, ComponentSpec, Connection, Connector, ParameterValue, SystemSpec
from ..ssp.write import num, q, serialize, sub, type_element, type_name, units as _units
from .topology import (COMPONENTS, CONNECTIONS, DEFAULT_SET, SSD_NAME, START_TIME, STOP_TIME,
                       SYSTEM_INPUTS, SYSTEM_NAME, SYSTEM_OUTPUTS, engine_ssd_path, fmu_path,
                       ssv_path)

GENERATION_TOOL = "antenna-servo servo_package.build"
#: FMI causalities that become SSD connectors (others get none)
KINDS = ("input", "output", "parameter")


#: where the package's files are, for the relative URIs of its SSDs (never on disk)
PACKAGE = PurePosixPath("/package")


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
    topology order): the servo's system spec, written by the general SSP writer.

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
    folder = PACKAGE if engine_set is None else (PACKAGE / engine_ssd_path(engine_set[0])).parent
    description = "70-m antenna axis servo (Hill 1988, TDA 42-95), six blocks"
    if engine_set:
        description += f"; engine variant with parameter set '{engine_set[0]}'"
    spec = SystemSpec(SYSTEM_NAME, folder / SSD_NAME, start_time=START_TIME, stop_time=STOP_TIME,
                      base_step=base, description=description)
    spec.annotations = [(STEP_ANNOTATION, "StepConstraint",
                         {"kind": "system", "baseStepSize": num(base)})]
    if engine_set is None:
        spec.connectors = _system_connectors(infos)
        spec.bindings = [Binding(None, PACKAGE / ssv_path(DEFAULT_SET))]
    for component in COMPONENTS:
        info = infos[component]
        comp = ComponentSpec(component, PACKAGE / fmu_path(component),
                             {v.name: Connector(v.name, v.causality, v.type, v.unit, v.fmi_type)
                              for v in connectors(info)})
        if engine_set is not None:
            comp.bindings = [_component_binding(component, *engine_set)]
        block = schedule.blocks[component]
        if block.kind in ("sampled", "continuous"):     # its period or largest accurate step
            comp.annotations.append((OSP_ANNOTATION, q("osp:StepSizeHint"),
                                     {"value": num(block.value)}))
        comp.annotations.append((STEP_ANNOTATION, "StepConstraint", info.constraint.attributes))
        spec.components[component] = comp
    for start, start_con, end, end_con in CONNECTIONS:
        for component, var in ((start, start_con), (end, end_con)):
            infos[component].variable(var)          # fails with the FMU and name
        spec.connections.append(Connection(start, start_con, end, end_con))
    if engine_set is None:
        for name, (component, var, _) in SYSTEM_INPUTS.items():
            spec.connections.append(Connection(None, name, component, var))
        for name, (component, var, _) in SYSTEM_OUTPUTS.items():
            spec.connections.append(Connection(component, var, None, name))
    return write.system_description(spec, folder, version, GENERATION_TOOL, units_used(infos))


def _system_connectors(infos):
    out = {}
    for kind, table in (("input", SYSTEM_INPUTS), ("output", SYSTEM_OUTPUTS)):
        for name, (component, var, unit) in table.items():
            v = infos[component].variable(var)
            if v.unit != unit:
                raise ValueError(f"system connector '{name}': unit '{unit}' but "
                                 f"{component}.{var} is in '{v.unit}'")
            out[name] = Connector(name, kind, v.type, unit, v.fmi_type)
    return out


def _component_binding(component, set_name, params):
    """One inline binding holding this component's part of the set (unprefixed names)."""
    prefix = component + "."
    return Binding(component, None, [
        ParameterValue(p.name[len(prefix):], p.type, p.value, p.unit, "", p.derivation or "",
                       p.fmi_type) for p in params if p.name.startswith(prefix)], set_name)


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
