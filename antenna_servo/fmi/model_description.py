"""What an FMU declares, read from its modelDescription.xml (FMI 2.0 or 3.0): variables, units,
output dependencies, the declared step constraint, the co-simulation capabilities.

`read_fmu(path)` extracts the FMU safely (archive.py) and reads it once per process and
file version, with fmpy's validating reader.  Both the master and the SSP builder read
FMUs through it, so they see the same variables, units and constraints.  The BaseUnit
attributes and the step-constraint annotation are also kept as written, for documents
that copy them (the SSD).

Variable types are the master's value classes whatever the version: FMI 3.0's Float64 and
Int32 read as "Real" and "Integer" (what they are in FMI 2.0), so an FMI 2.0 and an FMI 3.0
FMU connect; the other FMI 3.0 types (Float32, Int8 ... UInt64, Binary, Clock) keep their
names.  `Variable.fmi_type` is the type as the FMU declares it.
"""
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from .archive import extract_once
from .errors import CorruptFileError, UnknownReferenceError, UnsupportedError
from .files import require_file
from .names import STEP_ANNOTATION
from .units import UnitTable, from_base_unit_attrs


@dataclass
class StepConstraint:
    """A block's declared step constraint (times in s).

    kind: 'sampled' (steps must land on multiples of `period`), 'continuous'
    (communication step at most `max_step`), 'memoryless' (no constraint of
    its own: it follows the rate of what feeds it) or 'none' (not declared).
    `parameter` names the FMU parameter that holds the value; the value that
    counts is that parameter's applied value.
    """
    kind: str = "none"
    value: Optional[float] = None
    parameter: Optional[str] = None
    #: the annotation's StepConstraint attributes as written
    attributes: dict = field(default_factory=dict)


#: FMI 3.0 types that are FMI 2.0 types under another name (the master's value classes)
FMI3_CLASSES = {"Float64": "Real", "Int32": "Integer"}
FMI_VERSIONS = ("2.0", "3.0")
#: value ranges of FMI 3.0's integer types other than Int32 (which reads as "Integer")
FMI3_INTEGERS = {"Int8": (-(1 << 7), (1 << 7) - 1), "UInt8": (0, (1 << 8) - 1),
                 "Int16": (-(1 << 15), (1 << 15) - 1), "UInt16": (0, (1 << 16) - 1),
                 "UInt32": (0, (1 << 32) - 1), "Int64": (-(1 << 63), (1 << 63) - 1),
                 "UInt64": (0, (1 << 64) - 1)}
#: the FMI 3.0 variable types read (all its scalar types)
FMI3_TYPES = ("Float64", "Float32", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32",
              "Int64", "UInt64", "Boolean", "String", "Enumeration", "Binary", "Clock")


@dataclass
class Variable:
    name: str
    vr: int
    type: str
    causality: str
    variability: str
    unit: Optional[str]
    start: object
    description: str = ""
    #: an Enumeration's items {name: value} from its declared type (None for other types)
    items: Optional[dict] = None
    declared_type: Optional[str] = None
    #: the type as the modelDescription spells it ("Real", "Float64", "Float32", ...)
    fmi_type: Optional[str] = None

    def item_value(self, item):
        """The value of the Enumeration item called `item`; None if the type has no such item."""
        return (self.items or {}).get(item)


@dataclass
class FmuInfo:
    path: Path
    folder: Path
    guid: str
    model_identifier: str
    variables: dict                  # name -> Variable
    units: UnitTable
    feedthrough: dict                # output name -> tuple of input names it depends on directly
    declared: dict                   # output name -> whether the FMU declared its dependencies
    constraint: StepConstraint
    can_get_set_state: bool
    default_step: Optional[float] = None
    model_name: str = ""
    #: unit name -> the attributes of its <BaseUnit> as written
    unit_attributes: dict = field(default_factory=dict)
    fmi_version: str = "2.0"
    #: CoSimulation capabilities the master can use or must respect
    can_handle_variable_step: bool = True
    #: FMI 3.0 only (False for FMI 2.0): doStep may return early / call intermediateUpdate
    might_return_early: bool = False
    provides_intermediate_update: bool = False
    has_event_mode: bool = False
    #: FMI 3.0 CoSimulation/@fixedInternalStepSize (s), or None
    fixed_internal_step: Optional[float] = None

    @property
    def inputs(self):
        return [v for v in self.variables.values() if v.causality == "input"]

    @property
    def outputs(self):
        return [v for v in self.variables.values() if v.causality == "output"]

    def variable(self, name):
        """The variable `name`; UnknownReferenceError naming the FMU if it has none."""
        try:
            return self.variables[name]
        except KeyError:
            raise UnknownReferenceError(f"{self.path}: no variable '{name}'") from None


_INFO = {}


def read_fmu(path):
    """FmuInfo of the FMU at `path` (extracted and read once per process and file version)."""
    path = Path(path)
    require_file(path)
    folder = extract_once(path)
    st = path.stat()
    key = (str(path.resolve()), st.st_size, st.st_mtime_ns)
    if key in _INFO:
        return _INFO[key]
    md_file = folder / "modelDescription.xml"
    if not md_file.is_file():
        raise CorruptFileError(f"{path}: no modelDescription.xml in the FMU")
    from fmpy import read_model_description
    try:
        md = read_model_description(str(md_file), validate=True)
    except Exception as exc:
        # fmpy puts the problems on the lines after "Failed to validate ...:"; keep them
        lines = [line.strip(" -") for line in str(exc).strip().splitlines() if line.strip(" -")]
        reason = "; ".join(lines[1:4] if len(lines) > 1 and lines[0].endswith(":") else lines[:1]) \
            or type(exc).__name__
        raise CorruptFileError(f"{path}: invalid modelDescription.xml ({reason})") from None
    if md.fmiVersion not in FMI_VERSIONS:
        raise CorruptFileError(f"{path}: FMI {md.fmiVersion} is not supported (FMI 2.0 and 3.0)")
    fmi3 = md.fmiVersion == "3.0"
    if md.coSimulation is None:
        raise CorruptFileError(f"{path}: the FMU has no CoSimulation interface")
    units = UnitTable()
    for u in md.unitDefinitions:
        b = u.baseUnit
        attrs = {} if b is None else {k: getattr(b, k) for k in
                                     ("kg", "m", "s", "A", "K", "mol", "cd", "rad", "factor", "offset")}
        units.add(from_base_unit_attrs(u.name, attrs), path)
    variables = {}
    for v in md.modelVariables:
        unit = v.unit if v.unit else (v.declaredType.unit if v.declaredType is not None and
                                      getattr(v.declaredType, "unit", None) else None)
        dt = v.declaredType
        items = {i.name: int(i.value) for i in dt.items} if v.type == "Enumeration" and dt \
            is not None and getattr(dt, "items", None) else None
        if fmi3 and v.type not in FMI3_TYPES:
            raise CorruptFileError(f"{path}: variable '{v.name}' has FMI 3.0 type {v.type}, "
                                   "which is not supported")
        if fmi3 and v.dimensions:
            raise UnsupportedError(f"{path}: variable '{v.name}' is an array; FMI 3.0 arrays "
                                   "are not supported")
        variables[v.name] = Variable(v.name, v.valueReference,
                                     FMI3_CLASSES.get(v.type, v.type) if fmi3 else v.type,
                                     v.causality, v.variability, unit, v.start,
                                     v.description or "", items,
                                     dt.name if dt is not None else None, v.type)
    inputs = tuple(v.name for v in md.modelVariables if v.causality == "input")
    feedthrough, declared = {}, {}
    for o in md.outputs:
        deps = inputs if o.dependencies is None else tuple(
            d.name for d in o.dependencies if d.causality == "input")
        feedthrough[o.variable.name] = deps
        declared[o.variable.name] = o.dependencies is not None
    info = FmuInfo(path, folder, md.guid, md.coSimulation.modelIdentifier, variables, units,
                   feedthrough, declared, None, bool(md.coSimulation.canGetAndSetFMUstate),
                   md.defaultExperiment.stepSize if md.defaultExperiment else None,
                   md.modelName or "", fmi_version=md.fmiVersion)
    cs = md.coSimulation
    info.can_handle_variable_step = bool(cs.canHandleVariableCommunicationStepSize)
    if fmi3:
        info.might_return_early = bool(cs.mightReturnEarlyFromDoStep)
        info.provides_intermediate_update = bool(cs.providesIntermediateUpdate)
        info.has_event_mode = bool(cs.hasEventMode)
        info.fixed_internal_step = None if cs.fixedInternalStepSize is None else \
            float(cs.fixedInternalStepSize)
    _read_annotations(md_file, path, info)
    if info.default_step is not None:
        info.default_step = float(info.default_step)
    _INFO[key] = info
    return info


def _read_annotations(md_file, fmu_path, info):
    """The BaseUnit attributes as written and the step constraint, into `info`."""
    root = ET.parse(md_file).getroot()
    for unit in root.iterfind("UnitDefinitions/Unit"):
        base = unit.find("BaseUnit")
        info.unit_attributes[unit.get("name")] = dict(base.attrib) if base is not None else {}
    info.constraint = _read_constraint(root, fmu_path)


def _read_constraint(root, fmu_path):
    # FMI 2.0: VendorAnnotations/Tool[@name]; FMI 3.0: Annotations/Annotation[@type]
    tools = [t for t in root.iterfind("VendorAnnotations/Tool") if t.get("name") == STEP_ANNOTATION]
    tools += [t for t in root.iterfind("Annotations/Annotation") if t.get("type") == STEP_ANNOTATION]
    for tool in tools:
        c = tool.find("StepConstraint")
        if c is None:
            continue
        kind = c.get("kind", "none")
        raw = c.get("samplePeriod") if kind == "sampled" else c.get("maxStepSize")
        try:
            value = None if raw is None else float(raw)
        except ValueError:
            raise CorruptFileError(f"{fmu_path}: step constraint value '{raw}' is not a number") from None
        if kind not in ("sampled", "continuous", "memoryless"):
            raise CorruptFileError(f"{fmu_path}: unknown step constraint kind '{kind}'")
        if kind in ("sampled", "continuous") and value is None and c.get("parameter") is None:
            raise CorruptFileError(f"{fmu_path}: {kind} step constraint without a value")
        return StepConstraint(kind, value, c.get("parameter"), dict(c.attrib))
    return StepConstraint()


